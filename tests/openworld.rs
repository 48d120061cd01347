//! The open-world study end to end: `zson-gen --open-world` writes each qualified episode with
//! its control, `zson-eval` runs them, and `zson-analyze openworld` sets the two against each
//! other from the recorded rooms.

mod common;
use common::{run, text};

#[test]
fn openworld_sets_qualified_goals_against_their_controls_from_a_real_run() {
    let dir = tempfile::tempdir().unwrap();
    let (data, mcap) = (dir.path().join("ow.json.gz"), dir.path().join("ow.mcap"));
    let o = run(
        env!("CARGO_BIN_EXE_zson-gen"),
        &[
            "objectnav",
            "--per-scene",
            "1",
            "--open-world",
            "2",
            "--out",
            data.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = run(
        env!("CARGO_BIN_EXE_zson-eval"),
        &[
            "--dataset",
            data.to_str().unwrap(),
            "--agent",
            "random",
            "--episodes",
            "30",
            "--mcap",
            mcap.to_str().unwrap(),
            "--out",
            dir.path().join("out").to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = run(
        env!("CARGO_BIN_EXE_zson-analyze"),
        &["openworld", mcap.to_str().unwrap(), "--format", "json"],
    );
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let goals = v["goals"].as_array().unwrap();
    assert!(!goals.is_empty());
    // A qualified episode is followed by its control, unless the bare category stands within
    // a metre of the start.
    let controls: u64 = goals.iter().map(|g| g["controls"].as_u64().unwrap()).sum();
    assert!(controls > 0);
    for g in goals {
        assert!(g["controls"].as_u64() <= g["episodes"].as_u64(), "{g}");
        let name = g["goal"].as_str().unwrap();
        assert!(name.contains(' '), "a qualified goal: {name}");
    }
    // Each episode's STOP room is its last recorded room when it stopped, and among its visits.
    let eps = zson_record::mcap::read_episodes(&mcap, Default::default()).unwrap();
    let visits = v["episodes"].as_array().unwrap();
    assert_eq!(visits.len(), eps.len());
    for (e, vis) in eps.iter().zip(visits) {
        let last = e.steps.last().and_then(|s| s.room.clone());
        let stopped = e.steps.last().and_then(|s| s.action_name.as_deref()) == Some("STOP");
        let stop_room = vis["stop_room"].as_str().map(str::to_string);
        assert_eq!(stop_room, if stopped { last } else { None }, "{vis}");
        if let Some(r) = &stop_room {
            assert!(
                vis["rooms"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|x| x == r.as_str())
            );
        }
    }
    let o = run(
        env!("CARGO_BIN_EXE_zson-analyze"),
        &["openworld", mcap.to_str().unwrap()],
    );
    assert!(text(&o).contains("stop in room"), "{}", text(&o));
}

/// `zson-eval --rollouts 3` runs each episode three times from the same start (other seeds), and
/// `zson-analyze rollouts` draws each episode's three trajectories on its map in their colours.
#[test]
fn rollouts_of_one_start_are_drawn_together() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, pics) = (dir.path().join("r.mcap"), dir.path().join("pics"));
    let o = run(
        env!("CARGO_BIN_EXE_zson-eval"),
        &[
            "--agent",
            "semnav",
            "--episodes",
            "2",
            "--rollouts",
            "3",
            "--max-steps",
            "60",
            "--mcap",
            mcap.to_str().unwrap(),
            "--out",
            dir.path().join("out").to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = run(
        env!("CARGO_BIN_EXE_zson-analyze"),
        &[
            "rollouts",
            mcap.to_str().unwrap(),
            "--out",
            pics.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let said = text(&o);
    let eps = zson_record::mcap::read_episodes(&mcap, Default::default()).unwrap();
    assert_eq!(eps.len(), 6);
    for ep in &eps[..2] {
        let name = format!(
            "{}_ep{}.png",
            ep.start.scene_id.replace('/', "_"),
            ep.start.episode_id
        );
        let img = image::open(pics.join(&name)).unwrap().to_rgb8();
        assert!(said.contains(&name) && said.contains("seed 2"), "{said}");
        // semnav samples its actions, so the rollouts part (a later one may cover an earlier
        // where they coincide): at least two trajectory colours are on the picture.
        let drawn = zson_analysis::triage::ROLLOUT_COLOURS[..3]
            .iter()
            .filter(|c| img.pixels().any(|p| p.0 == **c))
            .count();
        assert!(drawn >= 2, "{name}: {drawn} trajectory colours");
    }
    let o = run(
        env!("CARGO_BIN_EXE_zson-analyze"),
        &[
            "rollouts",
            mcap.to_str()
                .unwrap()
                .replace("r.mcap", "none.mcap")
                .as_str(),
            "--out",
            "x",
        ],
    );
    assert!(
        !o.status.success() && text(&o).contains("none.mcap"),
        "{}",
        text(&o)
    );
}
