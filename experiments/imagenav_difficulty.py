#!/usr/bin/env python3
"""ImageNav by difficulty (the design note's bins: easy 1.5–3 m, medium 3–5 m, hard 5–10 m
geodesic), configuration A: semnav and random on the same episodes of each bin (`zson-gen
imagenav --difficulty D`), under 3 evaluation seeds (`zson-eval --seeds 3`), mean ± std.

    python3 experiments/imagenav_difficulty.py     # writes experiments/results/imagenav_difficulty.md
"""

from _common import budget, max_steps, out_dir, plots, program, summary, write_table

AGENTS = [("random", ["--agent", "random"]), ("semnav (zclip)", ["--agent", "semnav"])]


def main() -> None:
    episodes, seeds = budget(20, 3)
    out = out_dir("imagenav_difficulty")
    per_scene = max(1, -(-episodes // 20))
    rows = []
    runs = []
    for difficulty in ["easy", "medium", "hard"]:
        data = out / f"{difficulty}.json.gz"
        program("gen", "imagenav", "--difficulty", difficulty, "--per-scene", str(per_scene),
                "--out", str(data))
        for label, args in AGENTS:
            run = out / f"{difficulty}-{args[1]}"
            program("eval", *args, "--dataset", str(data), "--config", "A", "--episodes", str(episodes),
                    "--seeds", str(seeds), "--threads", "2", "--max-steps", max_steps(), "--out", str(run))
            runs.append((f"{difficulty}-{args[1]}", run))
            s = summary(run)
            if seeds > 1:
                st = s["seeds"]
                sr = f"{100 * st['success'][0]:.1f} ± {100 * st['success'][1]:.1f}"
                spl = f"{st['spl'][0]:.3f} ± {st['spl'][1]:.3f}"
            else:
                sr = f"{100 * s['overall']['success']:.1f}"
                spl = f"{s['overall']['spl']:.3f}"
            rows.append([difficulty, label, str(s["episodes"] // seeds), sr, spl])
    plots("imagenav_difficulty", runs)
    write_table(
        "imagenav_difficulty",
        "ImageNav by difficulty, val houses, configuration A",
        ["difficulty", "agent", "episodes", "SR (%)", "SPL"],
        rows,
        f"{seeds} evaluation seeds on the same episodes (`zson-eval --dataset D --seeds {seeds}`), "
        "mean ± std over the seeds.",
        figures=("sr_by_distance", "episode_length"),
    )


if __name__ == "__main__":
    main()
