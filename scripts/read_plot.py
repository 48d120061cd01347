#!/usr/bin/env python3
"""Read the values a zson chart draws back out of its SVG (plotters' output), independently of
the code that drew it: the axes' tick labels give the pixel ↔ value map, and each filled
rectangle becomes a bar in data units.

Usage: read_plot.py FILE.svg

Prints JSON:
  {"texts": [...],                         # every text element's content, in file order
   "x_labels": [{"text", "x"}],            # category labels under the x axis (pixel x)
   "y_ticks": [{"value", "y"}],            # numeric labels left of the y axis (pixel y)
   "x_ticks": [{"value", "x"}],            # numeric labels under the x axis (pixel x)
   "bars": [{"fill", "x0", "x1", "bottom", "top", "group"}],
       # filled rectangles in the plot area, in drawing order: x0/x1 in x units when the x
       # axis is numeric (else pixels), bottom/top in y units; `group` is the nearest x label
   "lines": [{"stroke", "points"}]}        # polylines in the plot area, points in axis units
Legend swatches (12 × 12 pixel squares, 14 pixel lines) and the white background and legend
box are left out.
Python's standard library only.
"""

from __future__ import annotations

import json
import re
import sys
import xml.etree.ElementTree as ET

NS = "{http://www.w3.org/2000/svg}"
NUMBER = re.compile(r"^-?\d+(\.\d+)?(e-?\d+)?$")


def tag(e: ET.Element) -> str:
    return e.tag.replace(NS, "")


def fit(points: list[tuple[float, float]]) -> tuple[float, float] | None:
    """Least-squares value = a + b·pixel through the tick labels."""
    if len(points) < 2:
        return None
    n = len(points)
    mx = sum(p for p, _ in points) / n
    my = sum(v for _, v in points) / n
    sxx = sum((p - mx) ** 2 for p, _ in points)
    if sxx == 0:
        return None
    b = sum((p - mx) * (v - my) for p, v in points) / sxx
    return my - b * mx, b


def main(argv: list[str]) -> int:
    args = [a for a in argv[1:] if not a.startswith("--")]
    if len(args) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    root = ET.parse(args[0]).getroot()
    width = float(root.get("width", "0"))
    height = float(root.get("height", "0"))
    texts, rects, polylines = [], [], []
    for e in root.iter():
        t = tag(e)
        if t == "text":
            content = "".join(e.itertext()).strip()
            texts.append(
                {
                    "text": content,
                    "x": float(e.get("x", "0")),
                    "y": float(e.get("y", "0")),
                    "anchor": e.get("text-anchor", "start"),
                    "rotated": "rotate" in (e.get("transform") or ""),
                }
            )
        elif t == "polyline":
            pts = []
            for pair in (e.get("points") or "").split():
                x, y = pair.split(",")
                pts.append((float(x), float(y)))
            polylines.append({"stroke": e.get("stroke", "none"), "points": pts})
        elif t == "rect":
            rects.append(
                {
                    "x": float(e.get("x", "0")),
                    "y": float(e.get("y", "0")),
                    "w": float(e.get("width", "0")),
                    "h": float(e.get("height", "0")),
                    "fill": e.get("fill", "none"),
                }
            )
    # Numeric labels: anchored at their end left of the plot (y ticks), centred below it (x ticks).
    y_ticks = [
        {"value": float(t["text"]), "y": t["y"]}
        for t in texts
        if t["anchor"] == "end" and NUMBER.match(t["text"]) and not t["rotated"]
    ]
    below = [t for t in texts if t["anchor"] == "middle" and t["y"] > height * 0.6]
    x_ticks = [{"value": float(t["text"]), "x": t["x"]} for t in below if NUMBER.match(t["text"])]
    # Category labels share one row under the axis (or are rotated); the axis description sits
    # alone below them.
    under = [
        t
        for t in texts
        if (t["anchor"] == "middle" or t["rotated"]) and t["y"] > height * 0.6 and t["text"]
    ]
    rows: dict[float, int] = {}
    for t in under:
        rows[t["y"]] = rows.get(t["y"], 0) + 1
    desc_y = max(rows) if len(rows) > 1 else None
    x_labels = [
        {"text": t["text"], "x": t["x"]}
        for t in under
        if not NUMBER.match(t["text"]) and (t["y"] != desc_y or t["rotated"])
    ]
    fy = fit([(t["y"], t["value"]) for t in y_ticks])
    fx = fit([(t["x"], t["value"]) for t in x_ticks]) if len(x_ticks) >= 2 else None
    bars = []
    for r in rects:
        if r["fill"] in ("none", "#FFFFFF") or (r["w"] == 12 and r["h"] == 12):
            continue
        if r["w"] >= width * 0.9:  # the background
            continue
        bar = {"fill": r["fill"], "px": [r["x"], r["y"], r["w"], r["h"]]}
        if fy:
            a, b = fy
            bar["top"] = a + b * r["y"]
            bar["bottom"] = a + b * (r["y"] + r["h"])
        if fx:
            a, b = fx
            bar["x0"] = a + b * r["x"]
            bar["x1"] = a + b * (r["x"] + r["w"])
        centre = r["x"] + r["w"] / 2
        if x_labels:
            bar["group"] = min(x_labels, key=lambda l: abs(l["x"] - centre))["text"]
        bars.append(bar)
    lines = []
    if fx and fy:
        (ax, bx), (ay, by) = fx, fy
        for pl in polylines:
            if len(pl["points"]) < 2 or pl["stroke"] in ("#000000", "none"):
                continue
            (x0, y0), (x1, y1) = pl["points"][0], pl["points"][-1]
            if len(pl["points"]) == 2 and y0 == y1 and abs(x1 - x0) == 14:  # a legend swatch
                continue
            lines.append({"stroke": pl["stroke"], "points": [[ax + bx * x, ay + by * y] for x, y in pl["points"]]})
    json.dump(
        {
            "lines": lines,
            "texts": [t["text"] for t in texts],
            "x_labels": x_labels,
            "y_ticks": y_ticks,
            "x_ticks": x_ticks,
            "bars": bars,
        },
        sys.stdout,
    )
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
