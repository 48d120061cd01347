//! The baselines as zson-eval runs them: the CoW-style frontier explorer finds object goals
//! zero-shot on the validation houses, the same way whatever the thread count.

use std::process::Command;

use zson_record::table::read_table;

mod common;
use common::read_rrd_all;

fn eval(out: &std::path::Path, extra: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_zson-eval"))
        .args(["--agent", "frontier", "--episodes", "8", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    // No terminal here: progress comes as lines instead of the hidden bar.
    assert!(err.contains("zson-eval: 8/8 episodes  SR "), "{err}");
}

#[test]
fn frontier_finds_object_goals_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        dir.path().join("a"),
        dir.path().join("b"),
        dir.path().join("c"),
    );
    // With zclip (the default: RGB alone) and with the privileged concept encoder.
    eval(&a, &["--threads", "1"]);
    eval(&b, &["--threads", "2"]);
    eval(&c, &["--threads", "1", "--goal-encoder", "concept"]);
    for (run, privileged) in [(&a, false), (&c, true)] {
        let rows = read_table(&run.join("episodes.parquet")).unwrap();
        assert_eq!(rows.len(), 8);
        assert!(rows.iter().all(|r| r.privileged == Some(privileged)));
        let sr = rows.iter().map(|r| r.outcome.success).sum::<f32>() / 8.0;
        // The random agent succeeds about never; the explorer finds some goals.
        assert!(sr >= 0.25, "{}: frontier SR {sr}", run.display());
    }
    assert_eq!(
        std::fs::read(a.join("episodes.parquet")).unwrap(),
        std::fs::read(b.join("episodes.parquet")).unwrap()
    );
}

/// A SemanticNav checkpoint of an untrained network for a goal encoder of `goal_dim`.
fn checkpoint(path: &std::path::Path, goal_dim: i64) {
    use zson_agent::semnav::{SemNavConfig, SemNavNet, save_checkpoint};
    tch::manual_seed(1);
    let vs = tch::nn::VarStore::new(tch::Device::Cpu);
    let net = SemNavNet::new(&vs.root(), SemNavConfig::small(goal_dim, "concept")).unwrap();
    save_checkpoint(path, &net.config, &vs).unwrap();
}

#[test]
fn semnav_runs_from_a_checkpoint_and_refuses_one_that_does_not_fit() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.zsonckpt");
    checkpoint(&good, 1024);
    let mcap = dir.path().join("s.mcap");
    let rrd = dir.path().join("s.rrd");
    let o = Command::new(env!("CARGO_BIN_EXE_zson-eval"))
        .arg("--record")
        .arg(&rrd)
        .args([
            "--agent",
            "semnav",
            "--config",
            "A",
            "--episodes",
            "2",
            "--max-steps",
            "30",
        ])
        .arg("--checkpoint")
        .arg(&good)
        .args(["--goal-encoder", "concept"])
        .arg("--mcap")
        .arg(&mcap)
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let eps = zson_record::mcap::read_episodes(&mcap, Default::default()).unwrap();
    assert_eq!(eps[0].start.agent, "semnav");
    assert!(
        eps[0]
            .start
            .checkpoint
            .as_deref()
            .unwrap()
            .ends_with("good.zsonckpt")
    );
    // The policy's outputs are recorded with every action: a distribution over the four
    // actions that gives the action taken a chance, and a finite value.
    let mut acted = 0;
    for ep in &eps {
        for s in ep.steps.iter().skip(1) {
            let probs = s.action_probs.as_ref().expect("action probabilities");
            assert_eq!(probs.len(), 4);
            assert!(probs.iter().all(|p| (0.0..=1.0).contains(p)), "{probs:?}");
            assert!((probs.iter().sum::<f32>() - 1.0).abs() < 1e-4, "{probs:?}");
            let taken = s.action.expect("an action") as usize;
            assert!(
                probs[taken] > 0.0,
                "action {taken} had no chance: {probs:?}"
            );
            assert!(s.value.is_some_and(f32::is_finite));
            acted += 1;
        }
    }
    assert!(acted >= 2);
    // rerun's SDK reads the same distributions and values out of the .rrd, step by step.
    let rr = read_rrd_all(&rrd);
    for ep in &eps {
        let id = format!("{}/{}", ep.start.scene_id, ep.start.episode_id);
        let r = &rr["episodes"][id.as_str()];
        assert_eq!(r["steps"].as_array().unwrap().len(), ep.steps.len(), "{id}");
        for (k, s) in ep.steps.iter().enumerate() {
            match (&s.action_probs, s.value) {
                (Some(probs), Some(value)) => {
                    let got: Vec<f64> = r["action_probs"][k]
                        .as_array()
                        .unwrap_or_else(|| panic!("{id} step {k}: no action_probs in the .rrd"))
                        .iter()
                        .map(|v| v.as_f64().unwrap())
                        .collect();
                    assert_eq!(got.len(), 4);
                    for (g, p) in got.iter().zip(probs) {
                        assert!(
                            (g - f64::from(*p)).abs() < 1e-6,
                            "{id} step {k}: {got:?} vs {probs:?}"
                        );
                    }
                    let v = r["value"][k].as_f64().unwrap();
                    assert!(
                        (v - f64::from(value)).abs() < 1e-5,
                        "{id} step {k}: value {v} vs {value}"
                    );
                }
                _ => assert!(
                    r["action_probs"][k].is_null() && r["value"][k].is_null(),
                    "{id} step {k}"
                ),
            }
        }
    }

    let small = dir.path().join("small.zsonckpt");
    checkpoint(&small, 16);
    for (args, needle) in [
        (
            vec!["--agent", "semnav", "--checkpoint", small.to_str().unwrap()],
            "small.zsonckpt".to_string(),
        ),
        // A checkpoint runs only with the goal encoder it was trained with (this one's
        // predates recorded fingerprints: its encoder's name decides).
        (
            vec!["--agent", "semnav", "--checkpoint", good.to_str().unwrap()],
            "trained with the goal encoder concept (unrecorded), not zclip (sha256:".to_string(),
        ),
        (
            vec!["--agent", "frontier", "--goal-encoder", "none"],
            "--goal-encoder none: --agent frontier works with a goal encoder".to_string(),
        ),
        (
            vec!["--agent", "random", "--checkpoint", good.to_str().unwrap()],
            "only --agent semnav".to_string(),
        ),
        (
            vec!["--agent", "frontier", "--argmax"],
            "--argmax: only --agent semnav".to_string(),
        ),
    ] {
        let out = dir.path().join("bad");
        let o = Command::new(env!("CARGO_BIN_EXE_zson-eval"))
            .args(&args)
            .args(["--episodes", "1", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(&needle) && !err.contains("panicked"),
            "{args:?}: {err}"
        );
        assert!(!out.join("episodes.parquet").exists());
    }
}

#[test]
fn semnav_without_a_checkpoint_runs_the_shipped_one_greedily_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_zson-eval"))
        .args([
            "--agent",
            "semnav",
            "--argmax",
            "--episodes",
            "1",
            "--max-steps",
            "20",
        ])
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("summary.json")).unwrap()).unwrap();
    let ckpt = summary["checkpoint"].as_str().unwrap_or_default();
    assert!(ckpt.ends_with("checkpoints/semnav.zsck"), "{summary}");
    assert_eq!(summary["agent"], "semnav-argmax");
    let rows = read_table(&dir.path().join("episodes.parquet")).unwrap();
    assert_eq!(rows.len(), 1);
    // Greedy acting is named in the records, so its runs are never mixed with sampled ones.
    assert_eq!(rows[0].agent, "semnav-argmax");
    assert_eq!(rows[0].checkpoint.as_deref(), Some(ckpt));
}

/// The episodes the old follower failed (it picked actions from the path's direction alone and
/// pushed into the obstacle a corner hid, 434–489 times): ImageNav at configuration A
/// (synth/val/1 ep 4, synth/val/2 ep 0, synth/val/3 ep 2, synth/val/9 ep 1, synth/val/13 ep 2)
/// and ObjectNav at B (synth/val/8 ep 4), in the 100-episode runs that held them. The oracle,
/// planning with the body's own motion, succeeds in every one with next to no collisions.
#[test]
fn the_oracle_succeeds_where_the_old_follower_pushed_into_walls() {
    let dir = tempfile::tempdir().unwrap();
    for (task, config, failed) in [
        (
            "imagenav",
            "A",
            &[("1", "4"), ("2", "0"), ("3", "2"), ("9", "1"), ("13", "2")][..],
        ),
        ("objectnav", "B", &[("8", "4")][..]),
    ] {
        let out = dir.path().join(task);
        let o = Command::new(env!("CARGO_BIN_EXE_zson-eval"))
            .args([
                "--agent",
                "oracle",
                "--task",
                task,
                "--split",
                "val",
                "--episodes",
                "100",
            ])
            .args(["--config", config, "--seed", "0", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let rows = read_table(&out.join("episodes.parquet")).unwrap();
        assert_eq!(rows.len(), 100);
        for (house, episode) in failed {
            let scene = format!("synth/val/{house}");
            let r = rows
                .iter()
                .find(|r| r.scene_id == scene && r.episode_id == *episode)
                .unwrap_or_else(|| panic!("{task}: no episode {scene} ep {episode}"));
            assert_eq!(
                r.outcome.success, 1.0,
                "{task} {scene} ep {episode}: {:?}",
                r.outcome
            );
            assert!(
                r.outcome.collisions <= 1,
                "{task} {scene} ep {episode}: {:?}",
                r.outcome
            );
        }
        let failures: Vec<_> = rows.iter().filter(|r| r.outcome.success < 1.0).collect();
        assert!(failures.is_empty(), "{task}: {failures:?}");
        let collisions: u32 = rows.iter().map(|r| r.outcome.collisions).sum();
        assert!(
            collisions <= 100,
            "{task}: {collisions} collisions in 100 episodes"
        );
        let spl = rows.iter().map(|r| r.outcome.spl).sum::<f32>() / 100.0;
        assert!(spl >= 0.95, "{task}: SPL {spl}");
    }
}
