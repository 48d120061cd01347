#!/usr/bin/env python3
"""Check that the blueprint of a zson `.rrd` is whole, reading the file with rerun's own SDK.

Usage: check_blueprint.py FILE.rrd

Checks that:
  * the file holds a blueprint store, and its `viewport` entity's `ViewportBlueprint:root_container`
    names a logged `container/<uuid>` entity;
  * every container's `ContainerBlueprint:contents` entries are logged `container/...` or `view/...`
    entities (and every container is reachable from the root);
  * for every view reachable from the root, each recording of the file holds data at the view's
    space origin or under it.
Prints JSON {"root_ok", "root", "missing", "unreachable", "views": [{"id", "name", "class",
"origin", "visible", "recordings_with_data", "recordings"}], "recordings", "problems"} and exits 1
on any problem (2 on bad usage). `visible` says whether the view is on screen when the layout opens
(a view in a Tabs container is shown only while its tab is active). `scripts/viewer-check` imports
`read_layout` from here.

Works with rerun-sdk 0.36 (`rerun.experimental.RrdReader`, as scripts/read_rrd.py does).
"""

from __future__ import annotations

import json
import sys
import uuid
from dataclasses import dataclass, field
from typing import Any

import rerun.experimental as rrx

# `ContainerBlueprint:container_kind` values (rerun.blueprint.components.ContainerKind).
KINDS = {1: "Tabs", 2: "Horizontal", 3: "Vertical", 4: "Grid"}


@dataclass
class Node:
    """A `container/<uuid>` or `view/<uuid>` entity of the blueprint (path without leading '/')."""

    path: str
    fields: dict[str, Any] = field(default_factory=dict)  # component -> latest cell

    def get(self, component: str, default: Any = None) -> Any:
        cell = self.fields.get(component)
        return cell if cell else default

    def first(self, component: str, default: Any = None) -> Any:
        cell = self.get(component)
        return cell[0] if cell else default

    @property
    def id(self) -> str:
        return self.path.split("/", 1)[1]


@dataclass
class Layout:
    """The blueprint as logged: its nodes by path and the viewport's root container."""

    nodes: dict[str, Node]
    root: str | None  # "container/<uuid>" named by the viewport, None if the viewport names none
    blueprint_stores: int

    def kind(self, path: str) -> str | None:
        node = self.nodes.get(path)
        return KINDS.get(node.first("ContainerBlueprint:container_kind")) if node else None

    def children(self, path: str) -> list[str]:
        node = self.nodes.get(path)
        return list(node.get("ContainerBlueprint:contents", [])) if node else []

    def visible(self, path: str) -> bool:
        node = self.nodes.get(path)
        vis = node and (node.first("ContainerBlueprint:visible") if path.startswith("container/") else node.first("ViewBlueprint:visible"))
        return vis is not False

    def active_tab(self, path: str) -> str | None:
        """The child a Tabs container shows: its `active_tab`, else its first visible child."""
        node = self.nodes[path]
        kids = [c for c in self.children(path) if self.visible(c)]
        active = node.first("ContainerBlueprint:active_tab")
        return active if active in kids else (kids[0] if kids else None)

    def walk(self) -> list[tuple[str, bool]]:
        """(path, shown) of every node reachable from the root, depth first, in layout order."""
        out: list[tuple[str, bool]] = []

        def go(path: str, shown: bool) -> None:
            if any(p == path for p, _ in out):  # a cycle or a node listed twice
                return
            shown = shown and self.visible(path)
            out.append((path, shown))
            if path.startswith("container/") and path in self.nodes:
                tab = self.active_tab(path) if self.kind(path) == "Tabs" else None
                for child in self.children(path):
                    go(child, shown and (tab is None or child == tab))

        if self.root:
            go(self.root, True)
        return out


def _latest_cells(reader: rrx.RrdReader, entry: rrx.StoreEntry) -> dict[str, dict[str, Any]]:
    """entity path (no leading '/') -> component -> its latest non-empty cell (by blueprint time,
    then RowId: the value the viewer uses)."""
    best: dict[tuple[str, str], tuple[tuple, Any]] = {}
    for chunk in _stream(reader, entry):
        rb = chunk.to_record_batch()
        ent = chunk.entity_path.lstrip("/")
        kinds = [(f.metadata or {}).get(b"rerun:kind") for f in rb.schema]
        index = [rb.column(i).cast("int64").to_pylist() for i, k in enumerate(kinds) if k == b"index"]
        rids = next((rb.column(i).to_pylist() for i, k in enumerate(kinds) if k == b"control"), [b""] * rb.num_rows)
        for i, k in enumerate(kinds):
            if k != b"data":
                continue
            comp = (rb.schema.field(i).metadata or {}).get(b"rerun:component", rb.schema.field(i).name.encode()).decode()
            for row, cell in enumerate(rb.column(i).to_pylist()):
                if cell is None:
                    continue
                key = (tuple(ix[row] if ix[row] is not None else -(2**63) for ix in index), rids[row])
                old = best.get((ent, comp))
                if old is None or old[0] <= key:
                    best[(ent, comp)] = (key, cell)
    cells: dict[str, dict[str, Any]] = {}
    for (ent, comp), (_, cell) in best.items():
        cells.setdefault(ent, {})[comp] = cell
    return cells


def _stream(reader: rrx.RrdReader, entry: rrx.StoreEntry) -> rrx.LazyChunkStream:
    """Chunks of one store: through the footer's manifest when the file has one, else by scanning."""
    try:
        return reader.store(store=entry).stream()
    except Exception:  # noqa: BLE001 - footer-less RRD
        return reader.stream(store=entry)


def read_layout(reader: rrx.RrdReader) -> Layout:
    """The layout of the file's blueprint store (the last one, if there are several)."""
    stores = reader.blueprints()
    if not stores:
        return Layout({}, None, 0)
    cells = _latest_cells(reader, stores[-1])
    nodes = {
        ent: Node(ent, comps)
        for ent, comps in cells.items()
        if ent.count("/") == 1 and ent.split("/")[0] in ("container", "view")
    }
    root_cell = cells.get("viewport", {}).get("ViewportBlueprint:root_container")
    root = f"container/{uuid.UUID(bytes=bytes(root_cell[0]))}" if root_cell else None
    return Layout(nodes, root, len(stores))


def entities_with_data(reader: rrx.RrdReader, entry: rrx.StoreEntry) -> set[str]:
    """Entity paths (no leading '/') of a recording that have at least one chunk."""
    return {chunk.entity_path.lstrip("/") for chunk in _stream(reader, entry)}


def check(path: str) -> dict[str, Any]:
    reader = rrx.RrdReader(path)
    layout = read_layout(reader)
    recordings = reader.recordings()
    data = {e.recording_id: entities_with_data(reader, e) for e in recordings}
    problems: list[str] = []
    if layout.blueprint_stores == 0:
        problems.append("no blueprint store")
    elif layout.root is None:
        problems.append("the viewport names no root container")
    root_ok = layout.root is not None and layout.root in layout.nodes
    if layout.root is not None and not root_ok:
        problems.append(f"root container {layout.root} is not logged")
    reached = layout.walk()
    missing = sorted({p for p, _ in reached if p not in layout.nodes})
    problems += [f"{p} is listed in a container but not logged" for p in missing if p != layout.root]
    unreachable = sorted(set(layout.nodes) - {p for p, _ in reached})
    views = []
    for p, shown in reached:
        if not p.startswith("view/") or p not in layout.nodes:
            continue
        node = layout.nodes[p]
        origin = node.first("ViewBlueprint:space_origin", "/").strip("/")
        with_data = [
            rid for rid, ents in data.items()
            if any(origin == "" or e == origin or e.startswith(origin + "/") for e in ents)
        ]
        name = node.first("ViewBlueprint:display_name", node.id)
        views.append({
            "id": node.id,
            "name": name,
            "class": node.first("ViewBlueprint:class_identifier"),
            "origin": "/" + origin,
            "visible": shown,
            "recordings_with_data": len(with_data),
            "recordings": len(recordings),
        })
        for rid in data:
            if rid not in with_data:
                problems.append(f"view {name!r}: recording {rid} has no data at or under /{origin}")
    if not recordings:
        problems.append("no recording")
    if root_ok and not views:
        problems.append("the layout holds no view")
    return {
        "root_ok": root_ok,
        "root": layout.root,
        "missing": missing,
        "unreachable": unreachable,
        "views": views,
        "recordings": [e.recording_id for e in recordings],
        "problems": problems,
    }


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    result = check(argv[1])
    json.dump(result, sys.stdout, indent=1)
    print()
    return 1 if result["problems"] else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
