#!/usr/bin/env python3
"""Time Pillow's JPEG encoder (libjpeg-turbo) on raw RGB frames: the side of zson's JPEG benchmark
(benches/jpeg.rs) that Python holds.

Usage: jpeg_pillow.py FRAMES WIDTH HEIGHT QUALITY SUBSAMPLING ITERS

FRAMES is a file of whole WIDTH×HEIGHT RGB frames, one after another. SUBSAMPLING is Pillow's:
0 (4:4:4) or 2 (4:2:0). Encodes every frame ITERS times over (each from its bytes, as
`Image.frombytes` then `save` to memory, at QUALITY, without Huffman optimisation) and prints
the nanoseconds that took, then the bytes of one pass's JPEGs.
"""

from __future__ import annotations

import io
import sys
import time

from PIL import Image


def main(argv: list[str]) -> int:
    if len(argv) != 7:
        print(__doc__, file=sys.stderr)
        return 2
    path, width, height, quality, subsampling, iters = argv[1], *map(int, argv[2:])
    data = open(path, "rb").read()
    size = width * height * 3
    frames = [data[i : i + size] for i in range(0, len(data), size)]
    total = 0
    start = time.perf_counter_ns()
    for _ in range(iters):
        total = 0
        for f in frames:
            out = io.BytesIO()
            Image.frombytes("RGB", (width, height), f).save(
                out, "JPEG", quality=quality, subsampling=subsampling
            )
            total += out.tell()
    print(time.perf_counter_ns() - start, total)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
