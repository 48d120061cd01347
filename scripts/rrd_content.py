#!/usr/bin/env python3
"""The content of `.rrd` files as rerun's Python SDK reads them, as one digest a recording.

Usage: rrd_content.py FILE...

For each file, prints `<sha256> <rows> <file> <recording id>` a recording, in file order. A
recording's content is the sorted list of its rows: each row's entity, index (timeline) values
and component values, as JSON. Row and chunk ids, chunking and row order are left out, so two
files with the same entities, times and values give the same lines whatever their bytes. Uses
`rerun.experimental.RrdReader` (rerun-sdk 0.36): offline, no server.
"""

from __future__ import annotations

import hashlib
import json
import sys

import rerun.experimental as rrx


def recordings(path: str) -> list[tuple[str, str, int]]:
    """(recording id, digest, rows) for each recording of the file."""
    reader = rrx.RrdReader(path)
    out = []
    for entry in reader.recordings():
        rows = []
        for chunk in reader.stream(store=entry):
            rb = chunk.to_record_batch()
            cols = [
                (field.name, rb.column(i).to_pylist())
                for i, field in enumerate(rb.schema)
                if (field.metadata or {}).get(b"rerun:kind") != b"control"
            ]
            for k in range(rb.num_rows):
                row = [chunk.entity_path] + [(name, values[k]) for name, values in cols]
                rows.append(json.dumps(row, default=str, sort_keys=True))
        rows.sort()
        digest = hashlib.sha256("\n".join(rows).encode()).hexdigest()
        out.append((entry.recording_id, digest, len(rows)))
    return out


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    for path in argv[1:]:
        for rec, digest, rows in recordings(path):
            print(f"{digest} {rows} {path} {rec}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
