#!/usr/bin/env python3
"""Zero-shot ObjectNav on the validation houses (the README's Results): every agent on the same
episodes, configuration B, 500 steps, seeds 0, 1 and 2 × 20 episodes, mean ± std over the seeds.

    python3 experiments/zero_shot_objectnav.py     # writes experiments/results/zero_shot_objectnav.md
"""

from _common import budget, max_steps, mean_std, out_dir, plots, program, summary, write_table

# (label, goal encoder shown, zson-eval arguments); the plots' short labels below
SHORT = ["random", "semnav", "frontier", "semnav-concept", "frontier-concept", "oracle"]
AGENTS = [
    ("random (uniform over the four actions)", "—", ["--agent", "random"]),
    ("semnav, the shipped checkpoint (actions sampled, as in the paper)", "zclip", ["--agent", "semnav"]),
    ("frontier (CoW-style)", "zclip", ["--agent", "frontier"]),
    (
        "semnav trained with `concept`",
        "concept",
        ["--agent", "semnav", "--checkpoint", "checkpoints/semnav-concept.zsck", "--goal-encoder", "concept"],
    ),
    ("frontier (CoW-style)", "concept", ["--agent", "frontier", "--goal-encoder", "concept"]),
    ("oracle (plans with the body's own motion)", "—", ["--agent", "oracle"]),
]


def main() -> None:
    episodes, seeds = budget(20, 3)
    out = out_dir("zero_shot_objectnav")
    rows = []
    for k, (label, encoder, args) in enumerate(AGENTS):
        runs = []
        for seed in range(seeds):
            run = out / f"{k}-seed{seed}"
            program("eval", *args, "--config", "B", "--seed", str(seed), "--episodes", str(episodes),
                    "--threads", "2", "--max-steps", max_steps(), "--out", str(run))
            runs.append(summary(run))
        why = runs[0]["privileged"]
        privileged = "yes: " + "; ".join(why) if why else "no"
        metric = lambda m: [r["overall"][m] for r in runs]  # noqa: E731
        rows.append([
            label, encoder, privileged,
            mean_std(metric("success"), 100, 1), mean_std(metric("spl")), mean_std(metric("soft_spl")),
        ])
    # The plots compare the agents on the first seed's episodes.
    plots("zero_shot_objectnav", [(SHORT[k], out / f"{k}-seed0") for k in range(len(AGENTS))])
    write_table(
        "zero_shot_objectnav",
        "Zero-shot ObjectNav, val houses, configuration B",
        ["agent", "goal encoder", "privileged", "SR (%)", "SPL", "SoftSPL"],
        rows,
        f"Seeds 0–{seeds - 1} × {episodes} episodes (the same for every agent), mean ± std over the seeds: "
        "`zson-eval --agent AGENT --seed S --episodes N --threads 2`.",
        figures=("sr_by_category", "spl_by_category", "sr_by_distance"),
    )


if __name__ == "__main__":
    main()
