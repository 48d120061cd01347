//! End to end: `zson-train` trains, checkpoints, resumes exactly, writes curves that rerun
//! accepts, and its checkpoint runs in `zson-eval`; bad input is refused with a clear error.

use std::path::Path;
use std::process::Output;

use zson_record::tools::PythonEnv;

const TRAIN: &str = env!("CARGO_BIN_EXE_zson-train");
const EVAL: &str = env!("CARGO_BIN_EXE_zson-eval");
const ANALYZE: &str = env!("CARGO_BIN_EXE_zson-analyze");

mod common;
use common::{run, text};

/// A tiny run: 4 environments in 2 houses (the paper's 64-step rollouts: 256 steps an update).
fn train(out: &Path, steps: u64, extra: &[&str]) -> Output {
    train_command(out, steps, extra)
        .output()
        .expect("the binary runs")
}

fn train_command(out: &Path, steps: u64, extra: &[&str]) -> std::process::Command {
    let steps = steps.to_string();
    let mut args = vec![
        "--out",
        out.to_str().unwrap(),
        "--steps",
        &steps,
        "--envs",
        "4",
        "--houses",
        "2",
        "--max-steps",
        "40",
        "--checkpoint-every",
        "2",
        "--image-size",
        "40",
        "--distance",
        "1.5-4",
    ];
    args.extend_from_slice(extra);
    let mut c = std::process::Command::new(TRAIN);
    c.args(&args);
    c
}

#[test]
fn training_resumes_exactly_and_its_checkpoint_evaluates() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    // Four updates straight; two, then two more after a resume. Imitation for the first two.
    let o = train(&a, 4 * 256, &["--imitation-steps", "512"]);
    assert!(o.status.success(), "{}", text(&o));
    // The log names libtorch's threads and how they wait (the test command sets OpenMP's
    // policy; libgomp's default spins), and without a terminal a line per checkpoint stands in
    // for the hidden bar.
    let bare = train_command(&dir.path().join("bare"), 2 * 256, &[])
        .env_remove("OMP_WAIT_POLICY")
        .output()
        .unwrap();
    let log = text(&bare);
    assert!(bare.status.success(), "{log}");
    assert!(log.contains("OpenMP wait default (spinning)"), "{log}");
    assert!(log.contains("zson-train: update 2 at 512 steps"), "{log}");
    let o = train(&b, 2 * 256, &["--imitation-steps", "512"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = train(&b, 4 * 256, &["--imitation-steps", "512", "--resume"]);
    assert!(o.status.success(), "{}", text(&o));
    let read = |p: &Path| std::fs::read(p).unwrap();
    assert_eq!(
        read(&a.join("checkpoint.zsck")),
        read(&b.join("checkpoint.zsck")),
        "a resumed run must end with the uninterrupted run's weights"
    );
    let csv = String::from_utf8(read(&a.join("curves.csv"))).unwrap();
    assert_eq!(csv, String::from_utf8(read(&b.join("curves.csv"))).unwrap());
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 4);
    assert_eq!(rows[3][1], 1024.0, "env_steps");
    // Imitation follows the oracle: its episodes (1.5–4 m, well inside the step limit) succeed.
    assert!(rows[1][3] > 0.9, "success under imitation {}", rows[1][3]);

    // The curves open in rerun.
    let env = PythonEnv::locate();
    let mut cmd = env.rerun().expect("rerun CLI");
    cmd.args(["rrd", "verify"]).arg(a.join("curves.rrd"));
    let (ok, out, err) = PythonEnv::run(cmd, "rerun").expect("rerun runs");
    assert!(ok, "rerun rrd verify: {out}\n{err}");

    // zson-analyze draws them, the two runs as stages one after the other.
    let plots = dir.path().join("plots");
    let o = run(
        ANALYZE,
        &[
            "curves",
            a.to_str().unwrap(),
            b.join("curves.csv").to_str().unwrap(),
            "--chain",
            "--out",
            plots.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let svg = std::fs::read_to_string(plots.join("curves_success.svg")).unwrap();
    // plotters writes each text on a line of its own.
    let texts: Vec<&str> = svg.lines().map(str::trim).collect();
    assert!(
        texts.contains(&"environment steps") && texts.contains(&"b"),
        "{svg:.300}"
    );
    // Chained, the second run ends at 1024 + 1024 steps: the x axis goes past 1024.
    let ticks: Vec<f64> = texts.iter().filter_map(|t| t.parse().ok()).collect();
    assert!(ticks.iter().any(|&t| t > 1024.0), "x ticks {ticks:?}");
    assert!(plots.join("curves_policy_loss.png").is_file());
    // The success curve's points, read back out of the SVG (scripts/read_plot.py), are the CSV's
    // (env_steps, success) rows: run a's, then run b's 1024 steps later.
    let mut cmd = env.python().expect("python");
    cmd.arg(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/read_plot.py"))
        .arg(plots.join("curves_success.svg"));
    let (ok, out, err) = PythonEnv::run(cmd, "python").expect("python runs");
    assert!(ok, "read_plot.py: {err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let lines = v["lines"].as_array().unwrap();
    assert_eq!(lines.len(), 2, "one line a stage: {v}");
    let (lo, hi) = rows
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
            (a.min(r[3]), b.max(r[3]))
        });
    // A pixel is under 1/400 of either axis.
    let (dx, dy) = (2048.0 / 400.0, (hi - lo).max(1e-3) / 400.0 + 1e-9);
    for (stage, shift) in [(0, 0.0), (1, 1024.0)] {
        let pts = lines[stage]["points"].as_array().unwrap();
        assert_eq!(pts.len(), rows.len(), "stage {stage}: {pts:?}");
        for (p, r) in pts.iter().zip(&rows) {
            let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
            assert!(
                (x - (r[1] + shift)).abs() <= dx && (y - r[3]).abs() <= dy,
                "stage {stage}: drawn ({x}, {y}), CSV ({}, {})",
                r[1] + shift,
                r[3]
            );
        }
    }

    // The checkpoint is an agent for zson-eval.
    let eval_out = dir.path().join("eval");
    let o = run(
        EVAL,
        &[
            "--agent",
            "semnav",
            "--checkpoint",
            a.join("checkpoint.zsck").to_str().unwrap(),
            "--episodes",
            "2",
            "--max-steps",
            "30",
            "--out",
            eval_out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    // The checkpoint names the goal encoder it was trained with, the default, and the hash of
    // its weights' file; another encoder is refused.
    let (config, _, _) =
        zson_agent::semnav::load_checkpoint(&a.join("checkpoint.zsck"), tch::Device::Cpu).unwrap();
    assert_eq!(config.goal_encoder, "zclip");
    let shipped_zclip = std::fs::read(zson_agent::registry::shipped_zclip()).unwrap();
    assert_eq!(
        config.goal_encoder_fingerprint,
        zson_agent::encoder::fingerprint_of(&shipped_zclip)
    );
    let o = run(
        EVAL,
        &[
            "--agent",
            "semnav",
            "--checkpoint",
            a.join("checkpoint.zsck").to_str().unwrap(),
            "--goal-encoder",
            "concept",
            "--episodes",
            "1",
            "--out",
            dir.path().join("refused").to_str().unwrap(),
        ],
    );
    assert!(!o.status.success());
    assert!(
        text(&o).contains(&format!(
            "trained with the goal encoder zclip ({}), not concept (sha256:",
            config.goal_encoder_fingerprint
        )),
        "{}",
        text(&o)
    );
    // The trained network ran: two episodes of at most 30 steps, by the semnav agent from that
    // checkpoint, each step with the policy's action probabilities.
    let rows = zson_record::table::read_table(&eval_out.join("episodes.parquet")).unwrap();
    assert_eq!(rows.len(), 2);
    for r in &rows {
        assert_eq!(r.agent, "semnav");
        assert!(
            r.checkpoint
                .as_deref()
                .is_some_and(|c| c.ends_with("checkpoint.zsck")),
            "{r:?}"
        );
        assert!((1..=30).contains(&r.outcome.num_steps), "{r:?}");
    }
    // And it is the trained network that acted, not the shipped one: on the same first step the
    // shipped checkpoint gives other action probabilities.
    let probs = |extra: &[&str], name: &str| -> Vec<f32> {
        let mcap = dir.path().join(format!("{name}.mcap"));
        let mut args = vec![
            "--agent",
            "semnav",
            "--episodes",
            "1",
            "--max-steps",
            "2",
            "--mcap",
            mcap.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let out = dir.path().join(name);
        args.extend(["--out", out.to_str().unwrap()]);
        let o = run(EVAL, &args);
        assert!(o.status.success(), "{}", text(&o));
        let eps = zson_record::mcap::read_episodes(&mcap, Default::default()).unwrap();
        eps[0].steps[1]
            .action_probs
            .expect("probabilities")
            .to_vec()
    };
    let ckpt = a.join("checkpoint.zsck");
    let trained = probs(&["--checkpoint", ckpt.to_str().unwrap()], "trained");
    let shipped = probs(&[], "shipped");
    let differ = trained
        .iter()
        .zip(&shipped)
        .any(|(x, y)| (x - y).abs() > 1e-4);
    assert!(differ, "trained {trained:?}, shipped {shipped:?}");
    assert_eq!(
        trained,
        probs(&["--checkpoint", ckpt.to_str().unwrap()], "again")
    );
}

#[test]
fn bad_training_input_is_refused_with_the_flag_named() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = train(&out, 256, &["--resume"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("trainer.zstr"), "{}", text(&o));
    for (flag, value, says) in [
        ("--lr", "0", "--lr 0"),
        ("--dagger-beta", "2", "--dagger-beta 2"),
        ("--visual", "vgg", "--visual vgg"),
        ("--task", "pointnav", "--task pointnav"),
        (
            "--goal-encoder",
            "clip:/no/such.pt",
            "--goal-encoder clip:/no/such.pt",
        ),
        ("--init", "/no/such.zsck", "--init /no/such.zsck"),
    ] {
        let o = train(&out, 256, &[flag, value]);
        assert!(!o.status.success(), "{flag} {value} was accepted");
        assert!(text(&o).contains(says), "{flag} {value}: {}", text(&o));
        assert!(!text(&o).contains("panicked"), "{}", text(&o));
    }
    // A folder with a run in it is not overwritten without --resume.
    let o = train(&out, 256, &[]);
    assert!(o.status.success(), "{}", text(&o));
    let o = train(&out, 256, &[]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--resume"), "{}", text(&o));
    // A resume with other options names the difference.
    let o = train(&out, 512, &["--resume", "--seed", "3"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("other options"), "{}", text(&o));
}
