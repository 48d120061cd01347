//! The failure taxonomy on real ImageNav runs: the recorded goal-view overlap splits the
//! failures of the random agent and of the shipped semnav into their modes, where every one used
//! to be a misidentification.

use std::collections::BTreeSet;

mod common;
use common::{run, text};

const EVAL: &str = env!("CARGO_BIN_EXE_zson-eval");
const ANALYZE: &str = env!("CARGO_BIN_EXE_zson-analyze");

/// The failure modes `zson-analyze failures --format json` gives an ImageNav run of `agent`.
fn modes(dir: &std::path::Path, agent: &str, config: &str, episodes: &str) -> Vec<String> {
    let mcap = dir.join(format!("{agent}.mcap"));
    let out = dir.join(agent);
    let o = run(
        EVAL,
        &[
            "--agent",
            agent,
            "--task",
            "imagenav",
            "--config",
            config,
            "--episodes",
            episodes,
            "--mcap",
            mcap.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    // The steps of an ImageNav run record how much of the goal view's objects they show,
    // except in episodes whose goal view shows no object (bare walls and floor).
    let eps = zson_record::mcap::read_episodes(&mcap, Default::default()).unwrap();
    let judged = eps
        .iter()
        .filter(|e| e.steps.iter().all(|s| s.goal_visible.is_some()))
        .count();
    assert!(
        4 * judged >= 3 * eps.len(),
        "{judged} of {} episodes",
        eps.len()
    );
    let o = run(
        ANALYZE,
        &["failures", mcap.to_str().unwrap(), "--format", "json"],
    );
    assert!(o.status.success(), "{}", text(&o));
    let failures: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    failures
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["mode"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn imagenav_failures_of_real_runs_split_into_their_modes() {
    let dir = tempfile::tempdir().unwrap();
    for (agent, config, episodes, at_least) in [("random", "A", "100", 2), ("semnav", "B", "20", 3)]
    {
        let modes = modes(dir.path(), agent, config, episodes);
        let distinct: BTreeSet<&str> = modes.iter().map(String::as_str).collect();
        assert!(
            distinct.len() >= at_least,
            "{agent}: {distinct:?} from {} failures",
            modes.len()
        );
        assert!(
            modes.iter().filter(|m| *m == "misidentification").count() < modes.len(),
            "{agent}: every failure a misidentification"
        );
    }
}
