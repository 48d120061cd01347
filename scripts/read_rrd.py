#!/usr/bin/env python3
"""Read one episode (recording) out of a multi-recording zson `.rrd` file.

Usage: read_rrd.py PATH RECORDING_ID
       read_rrd.py PATH --all        # every recording: {"recordings": [...], "episodes": {id: {...}}}

Prints JSON:
  {"recordings": [{"id", "name", "application_id"}...],  # every recording, in file order
   "blueprint_views": N,                    # views in the file's blueprint
   "timelines": [...],                      # every timeline of the chosen recording's chunks
   "steps": [...],                          # union of `step` values of the entities below, sorted
   "rgb_sizes", "rgb_sha256",               # EncodedImage:blob at world/agent/camera/rgb
   "translations", "rotations",             # Transform3D at world/agent ([x,y,z], [x,y,z,w])
   NAME...,                                 # Scalars at metrics/NAME: every series step field
                                            # (reward, distance_to_goal, goal_visible, ...)
   "action_probs",                          # BarChart:values at policy/action_probs (the tensor's buffer)
   "reward_terms",                          # the Scalars batch at reward_terms, a list a step
   "actions",                               # TextLog:text at actions
   "reward_term_names",                     # SeriesLines:names at reward_terms (static)
   "goal_image_sha256",                     # EncodedImage:blob at episode/goal_image (static)
   "info"}                                  # the JSON of the episode/info document (static)
Arrays are aligned with "steps"; a step where an entity has no row gives null.

Works with rerun-sdk 0.36 (no `rerun.dataframe` any more). Uses `rerun.experimental.RrdReader`
and plain pyarrow: offline, no server, no network port, no `datafusion` dependency.
"""

from __future__ import annotations

import hashlib
import json
import sys
from typing import Any

import pyarrow as pa
import rerun.experimental as rrx

TIMELINE = "step"
PROPERTIES = "/__properties"
RGB = ("/world/agent/camera/rgb", "EncodedImage:blob")
TRANSLATION = ("/world/agent", "Transform3D:translation")
ROTATION = ("/world/agent", "Transform3D:quaternion")
TERMS = ("/reward_terms", "Scalars:scalars")
TERM_NAMES = ("/reward_terms", "SeriesLines:names")
ACTIONS = ("/actions", "TextLog:text")
GOAL_IMAGE = ("/episode/goal_image", "EncodedImage:blob")
INFO = ("/episode/info", "TextDocument:text")
PROBS = ("/policy/action_probs", "BarChart:values")
# Series step fields are logged at /metrics/<field name>; they are found, not listed.
SERIES_ROOT = "/metrics/"
SCALARS = "Scalars:scalars"


def _column(rb: pa.RecordBatch, component: str) -> pa.Array | None:
    """The column of `component` (e.g. "Scalars:scalars"), found by its rerun metadata or name."""
    for i, field in enumerate(rb.schema):
        meta = field.metadata or {}
        if meta.get(b"rerun:component") == component.encode() or field.name == component:
            return rb.column(i)
    return None


def _row_ids(rb: pa.RecordBatch) -> list[bytes]:
    for i, field in enumerate(rb.schema):
        if (field.metadata or {}).get(b"rerun:kind") == b"control":
            return rb.column(i).to_pylist()
    return [b""] * rb.num_rows


def _stream(reader: rrx.RrdReader, entry: rrx.StoreEntry) -> rrx.LazyChunkStream:
    """Chunks of one recording: lazily through the footer's manifest when the file has one,
    else (an interrupted run, no footer) by scanning the whole file."""
    try:
        return reader.store(store=entry).stream()
    except Exception:  # noqa: BLE001 - legacy / footer-less RRD
        return reader.stream(store=entry)


def static_cell(reader: rrx.RrdReader, entry: rrx.StoreEntry, entity: str, component: str) -> Any:
    """The batch of a static component of `entity` (a Python list; None if never sent)."""
    found = None
    for chunk in _stream(reader, entry).filter(content=entity, components=component):
        if chunk.entity_path != entity:
            continue
        col = _column(chunk.to_record_batch(), component)
        for cell in col.to_pylist() if col is not None else []:
            if cell:
                found = cell  # latest write wins
    return found


def recording_name(reader: rrx.RrdReader, entry: rrx.StoreEntry) -> str | None:
    """`RecordingInfo:name`, a static component of the `/__properties` entity (None if never sent)."""
    name = static_cell(reader, entry, PROPERTIES, "RecordingInfo:name")
    return name[-1] if name else None


def timelines(reader: rrx.RrdReader, entry: rrx.StoreEntry) -> list[str]:
    """The names of the index (timeline) columns of every chunk of the recording."""
    names = set()
    for chunk in _stream(reader, entry):
        for field in chunk.to_record_batch().schema:
            if (field.metadata or {}).get(b"rerun:kind") == b"index":
                names.add(field.name)
    return sorted(names)


def read_columns(
    reader: rrx.RrdReader, entry: rrx.StoreEntry, wanted: list[tuple[str, str]]
) -> dict[tuple[str, str], dict[int, Any]]:
    """For each (entity, component): {step: cell}, cell being the component batch of that row
    (a Python list). Several rows at one step: the last-logged one (highest RowId) wins."""
    entities = sorted({e for e, _ in wanted})
    stream = _stream(reader, entry).filter(
        content=entities, has_timeline=TIMELINE, components=sorted({c for _, c in wanted})
    )
    rows: dict[tuple[str, str], dict[int, tuple[bytes, Any]]] = {w: {} for w in wanted}
    for chunk in stream:
        rb = chunk.to_record_batch()
        steps = _column(rb, TIMELINE)
        if steps is None:
            continue
        steps = steps.to_pylist()
        rids = _row_ids(rb)
        for ent, comp in wanted:
            if ent != chunk.entity_path:
                continue
            col = _column(rb, comp)
            if col is None:
                continue
            out = rows[(ent, comp)]
            for step, rid, cell in zip(steps, rids, col.to_pylist()):
                if cell is None:  # component not logged in this row
                    continue
                if step not in out or out[step][0] <= rid:
                    out[step] = (rid, cell)
    return {w: {s: v for s, (_, v) in d.items()} for w, d in rows.items()}


def episode(reader: rrx.RrdReader, entry: rrx.StoreEntry) -> dict[str, Any]:
    """The step fields of one recording, aligned with its sorted `step` values."""
    series = sorted(
        {c.entity_path for c in _stream(reader, entry) if c.entity_path.startswith(SERIES_ROOT)}
    )
    wanted = [RGB, TRANSLATION, ROTATION, TERMS, ACTIONS, PROBS] + [(e, SCALARS) for e in series]
    cols = read_columns(reader, entry, wanted)
    steps = sorted(set().union(*(cols[w].keys() for w in wanted)))

    def first(w: tuple[str, str]) -> list[Any]:  # first instance of each row's batch
        return [cols[w][s][0] if cols[w].get(s) else None for s in steps]

    def whole(w: tuple[str, str]) -> list[Any]:  # each row's whole batch
        return [cols[w].get(s) for s in steps]

    blobs = [bytes(b) if b is not None else None for b in first(RGB)]
    goal_blob = static_cell(reader, entry, *GOAL_IMAGE)
    goal_image = hashlib.sha256(bytes(goal_blob[0])).hexdigest() if goal_blob else None
    return {
        "steps": steps,
        "rgb_sizes": [len(b) if b is not None else None for b in blobs],
        "rgb_sha256": [hashlib.sha256(b).hexdigest() if b is not None else None for b in blobs],
        "translations": first(TRANSLATION),
        "rotations": first(ROTATION),
        **{e[len(SERIES_ROOT):]: first((e, SCALARS)) for e in series},
        "reward_terms": whole(TERMS),
        # A BarChart's values are one tensor a row: its flat buffer.
        "action_probs": [c[0]["buffer"] if c else None for c in whole(PROBS)],
        "actions": first(ACTIONS),
        "reward_term_names": static_cell(reader, entry, *TERM_NAMES),
        "goal_image_sha256": goal_image,
        "info": _info(reader, entry),
        "timelines": timelines(reader, entry),
    }


def _info(reader: rrx.RrdReader, entry: rrx.StoreEntry) -> Any:
    """The episode's start as episode/info holds it: the JSON inside its Markdown code fence."""
    cell = static_cell(reader, entry, *INFO)
    if not cell:
        return None
    text = cell[0].strip()
    return json.loads(text.removeprefix("```json").removesuffix("```"))


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    path, rec_id = argv[1], argv[2]
    reader = rrx.RrdReader(path)
    entries = reader.recordings()
    recordings = [
        {"id": e.recording_id, "name": recording_name(reader, e), "application_id": e.application_id}
        for e in entries
    ]
    if rec_id == "--all":
        result = {"recordings": recordings, "episodes": {e.recording_id: episode(reader, e) for e in entries}}
        json.dump(result, sys.stdout)
        print()
        return 0
    entry = next((e for e in entries if e.recording_id == rec_id), None)
    if entry is None:
        print(f"no recording {rec_id!r} in {path}; have {[e.recording_id for e in entries]}", file=sys.stderr)
        return 1
    # The layout: the views of the file's blueprint store(s).
    views = set()
    for bp in reader.blueprints():
        for chunk in _stream(reader, bp):
            p = chunk.entity_path
            if p.startswith("/view/") and p.count("/") == 2:
                views.add(p)
    result = {"recordings": recordings, "blueprint_views": len(views), **episode(reader, entry)}
    json.dump(result, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
