"""What the experiment scripts share: running zson's programs, the budget, and Markdown tables.

Programs run as `./zson eval …` (which sets up and builds first), or straight from the folder
ZSON_BIN_DIR when set (the tests point it at their build). The budget comes from
ZSON_EPISODES, ZSON_SEEDS and ZSON_MAX_STEPS (the scripts' defaults are the README's); runs go under
ZSON_EXPERIMENTS_OUT (default recordings/experiments) and each table to
experiments/results/<name>.md, or ZSON_EXPERIMENTS_OUT/<name>.md when that is set.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def budget(episodes: int, seeds: int) -> tuple[int, int]:
    """The episodes and seeds to run: the defaults, or ZSON_EPISODES / ZSON_SEEDS."""
    return (
        int(os.environ.get("ZSON_EPISODES", episodes)),
        int(os.environ.get("ZSON_SEEDS", seeds)),
    )


def max_steps() -> str:
    """The step limit of every episode: Habitat's 500, or ZSON_MAX_STEPS (the tests' budget)."""
    return os.environ.get("ZSON_MAX_STEPS", "500")


def out_dir(name: str) -> Path:
    """Where the runs of experiment `name` go."""
    base = os.environ.get("ZSON_EXPERIMENTS_OUT")
    d = Path(base) / name if base else ROOT / "recordings" / "experiments" / name
    d.mkdir(parents=True, exist_ok=True)
    return d


def program(name: str, *args: str) -> str:
    """Runs zson program `name` (eval, gen, analyze) with `args`; its standard output. A
    failure stops the experiment with the program's own message."""
    bin_dir = os.environ.get("ZSON_BIN_DIR")
    cmd = [str(Path(bin_dir) / f"zson-{name}")] if bin_dir else [str(ROOT / "zson"), name]
    done = subprocess.run(cmd + list(args), capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        sys.stderr.write(done.stderr)
        raise SystemExit(f"{name} {' '.join(args)}: exit {done.returncode}")
    return done.stdout


def summary(run: Path) -> dict:
    """A zson-eval run's summary.json."""
    return json.loads((run / "summary.json").read_text())


def mean_std(values: list[float], scale: float = 1.0, digits: int = 3) -> str:
    """`mean ± std` (sample std; 0 for one value), scaled."""
    m = statistics.fmean(values) * scale
    s = statistics.stdev(values) * scale if len(values) > 1 else 0.0
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def plots(name: str, runs: list[tuple[str, Path]]) -> Path:
    """`zson-analyze plot` over the runs' tables (label, run folder), side by side, into the
    results folder's `<name>/`: SR and SPL by category and by start distance, episode lengths."""
    base = os.environ.get("ZSON_EXPERIMENTS_OUT")
    d = Path(base) / name if base else ROOT / "experiments" / "results" / name
    tables = [str(run / "episodes.parquet") for _, run in runs]
    labels = [a for label, _ in runs for a in ("--label", label)]
    program("analyze", "plot", *tables, *labels, "--goal-encoder", "none", "--out", str(d))
    return d


def write_table(
    name: str,
    title: str,
    head: list[str],
    rows: list[list[str]],
    note: str,
    figures: tuple[str, ...] = (),
) -> Path:
    """Writes the Markdown table of experiment `name`, with the charts `figures` of its
    [`plots`] below it, and prints it; its path."""
    lines = [f"## {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    lines += ["", note, ""]
    lines += [f"![{f.replace('_', ' ')}]({name}/{f}.png)" for f in figures]
    if figures:
        lines.append("")
    text = "\n".join(lines)
    base = os.environ.get("ZSON_EXPERIMENTS_OUT")
    path = Path(base) / f"{name}.md" if base else ROOT / "experiments" / "results" / f"{name}.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(text)
    return path
