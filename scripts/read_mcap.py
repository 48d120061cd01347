#!/usr/bin/env python3
"""Read a zson `.mcap` with Python's `mcap` reader and its protobuf decoder (the Foxglove schemas).

Usage: read_mcap.py PATH  -> prints JSON: per-topic message counts and schema names, every
`/episode` and `/step` message (decoded JSON), for each image message its format/encoding, size
and the SHA-256 of its bytes, the world->agent transforms, every other transform edge
("parent->child": [translation, rotation xyzw] as first seen), and from the summary the topics of
every channel declared and each chunk's compression and the number of channels its message
indexes cover. A file whose writer was killed
(no footer) is read linearly up to its torn tail; "torn" says whether one was met.
"""
from __future__ import annotations

import hashlib
import json
import sys

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap_protobuf.decoder import DecoderFactory


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    protobuf = DecoderFactory()
    out: dict = {"topics": {}, "episode": [], "step": [], "images": [], "tf": [], "torn": False}
    with open(argv[1], "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except Exception:  # noqa: BLE001 - no footer: a killed writer
            summary = None
        if summary is not None:
            out["channels"] = sorted(c.topic for c in summary.channels.values())
            out["chunks"] = [
                {"compression": c.compression, "indexed_channels": len(c.message_index_offsets)}
                for c in summary.chunk_indexes
            ]
        f.seek(0)
        reader = make_reader(f) if summary is not None else NonSeekingReader(f)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                t = out["topics"].setdefault(channel.topic, {"count": 0, "schema": schema.name})
                t["count"] += 1
                if channel.message_encoding == "json":
                    value = json.loads(message.data)
                    key = "episode" if channel.topic == "/episode" else "step"
                    out[key].append({"log_time": message.log_time, **value})
                    continue
                decoded = protobuf.decoder_for(channel.message_encoding, schema)(message.data)
                if schema.name in ("foxglove.CompressedImage", "foxglove.RawImage"):
                    data = bytes(decoded.data)
                    out["images"].append({
                        "topic": channel.topic,
                        "log_time": message.log_time,
                        "format": getattr(decoded, "format", None) or getattr(decoded, "encoding", None),
                        "width": getattr(decoded, "width", None),
                        "bytes": len(data),
                        "sha256": hashlib.sha256(data).hexdigest(),
                    })
                elif schema.name == "foxglove.FrameTransform" and decoded.child_frame_id == "agent":
                    tr = decoded.translation
                    out["tf"].append([message.log_time, tr.x, tr.y, tr.z])
                elif schema.name == "foxglove.FrameTransform":
                    tr, q = decoded.translation, decoded.rotation
                    edge = f"{decoded.parent_frame_id}->{decoded.child_frame_id}"
                    out.setdefault("tf_edges", {}).setdefault(
                        edge, [[tr.x, tr.y, tr.z], [q.x, q.y, q.z, q.w]]
                    )
                elif schema.name == "foxglove.SceneUpdate":
                    out.setdefault("scene_cubes", []).append(sum(len(e.cubes) for e in decoded.entities))
                elif schema.name == "foxglove.CameraCalibration":
                    out.setdefault("calibration", []).append([decoded.width, decoded.height, list(decoded.K)])
        except (McapError, EOFError, ValueError) as e:  # a torn tail ends the read
            out["torn"] = True
            out["error"] = str(e)
    json.dump(out, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
