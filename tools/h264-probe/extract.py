#!/usr/bin/env python3
"""Writes the raw RGB frames of a zson MCAP recorded with `--raw-rgb` for h264-probe.

Usage: extract.py IN.mcap OUT.frames

Each frame is written as a little-endian u32 episode number, u32 width, u32 height, then its
width × height × 3 bytes of RGB, in recording order.
"""

import struct
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def main(src: str, dst: str) -> None:
    with open(src, "rb") as f:
        # The `/episode` topic has a start and an end message an episode.
        times = sorted(m.log_time for _, _, m in make_reader(f).iter_messages(topics=["/episode"]))
    starts = times[::2]
    n = 0
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, msg, img in reader.iter_decoded_messages(topics=["/camera/rgb_raw"]):
            if img.encoding != "rgb8":
                sys.exit(f"{src}: frames are {img.encoding}, expected rgb8 (record with --raw-rgb)")
            episode = sum(1 for s in starts if s <= msg.log_time)
            out.write(struct.pack("<III", episode, img.width, img.height))
            out.write(bytes(img.data)[: img.width * img.height * 3])
            n += 1
    if n == 0:
        sys.exit(f"{src}: no /camera/rgb_raw frames (record with --raw-rgb)")
    print(f"{n} frames")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
