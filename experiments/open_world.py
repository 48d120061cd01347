#!/usr/bin/env python3
"""The open-world study: room-qualified and compound goals (`zson-gen objectnav --open-world`),
each against its control (the same start with the bare category), for frontier and semnav with
zclip: SR and how often each stops in the room the goal names (`zson-analyze openworld`).

    python3 experiments/open_world.py     # writes experiments/results/open_world.md
"""

import json
import os

from _common import budget, max_steps, out_dir, program, write_table

AGENTS = [("frontier (zclip)", "frontier"), ("semnav (zclip)", "semnav")]


def pct(k: int, n: int) -> str:
    return f"{100 * k / n:.0f}%" if n else "-"


def main() -> None:
    per_house, _ = budget(4, 1)
    # Every episode of the dataset, or the first ZSON_OPEN_WORLD_EPISODES (the tests' budget).
    limit = os.environ.get("ZSON_OPEN_WORLD_EPISODES", "100000")
    out = out_dir("open_world")
    data = out / "open_world.json.gz"
    program("gen", "objectnav", "--per-scene", "1", "--open-world", str(per_house), "--out", str(data))
    rows = []
    for label, agent in AGENTS:
        mcap = out / f"{agent}.mcap"
        program("eval", "--agent", agent, "--dataset", str(data), "--episodes", limit,
                "--threads", "2", "--max-steps", max_steps(), "--mcap", str(mcap), "--out", str(out / agent))
        study = json.loads(program("analyze", "openworld", str(mcap), "--format", "json"))
        for g in study["goals"]:
            room = g["named_room"] is not None
            rows.append([
                label, g["goal"], str(g["episodes"]), pct(g["successes"], g["episodes"]),
                pct(g["stopped_in_room"], g["episodes"]) if room else "-",
                str(g["controls"]), pct(g["control_successes"], g["controls"]),
                pct(g["control_stopped_in_room"], g["controls"]) if room else "-",
            ])
    write_table(
        "open_world",
        "Open-world goals against their controls, val houses, configuration B",
        ["agent", "goal", "n", "SR", "stops in the named room", "controls", "controls' SR",
         "controls' stops in that room"],
        rows,
        f"`zson-gen objectnav --per-scene 1 --open-world {per_house}`: each qualified episode is followed by "
        "its control, the same start with the bare category.",
    )


if __name__ == "__main__":
    main()
