"""Plots zclip training curves (docs/images/zclip_curves.png): retrieval on the val views and the
modality gap, for the shipped recipe and the previous one.

Usage: .venv/bin/python scripts/plot_zclip_curves.py [SHIPPED.csv PREVIOUS.csv OUT.png]
"""

import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ARGS = sys.argv[1:] or [
    "docs/training/zclip_curves.csv",
    "docs/training/zclip_previous_recipe_curves.csv",
    "docs/images/zclip_curves.png",
]


def evaluations(path):
    """The rows of a curves.csv that carry an evaluation."""
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f) if r["image_to_text_top1"]]


def main():
    shipped, previous, out = ARGS
    fig, ax = plt.subplots(1, 2, figsize=(10.5, 3.8))
    for path, label, style in [
        (shipped, "shipped: subject targets, learned pooling", "-"),
        (previous, "previous recipe", "--"),
    ]:
        rows = evaluations(path)
        steps = [int(r["step"]) for r in rows]
        for column, colour, name in [
            ("image_to_text_top1", "C0", "image→text top-1"),
            ("image_to_text_top5", "C1", "image→text top-5"),
            ("text_to_image_top1", "C2", "text→image top-1"),
        ]:
            values = [100 * float(r[column]) for r in rows]
            ax[0].plot(steps, values, colour + style, label=f"{name}, {label}")
        ax[1].plot(steps, [float(r["modality_gap"]) for r in rows], "C3" + style, label=label)
    for target in (60, 90):
        ax[0].axhline(target, color="grey", lw=0.8)
    ax[0].set_xlabel("step")
    ax[0].set_ylabel("% (of 905 views / of 25 category texts)")
    ax[0].set_title("zclip retrieval on the val houses, configuration A")
    ax[0].legend(fontsize=6.5, loc="lower right")
    ax[1].set_xlabel("step")
    ax[1].set_ylabel("‖mean image − mean text‖")
    ax[1].set_title("modality gap")
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main()
