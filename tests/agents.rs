//! The baselines as zson-eval runs them: the CoW-style frontier explorer finds object goals
//! zero-shot on the validation houses, the same way whatever the thread count.

use std::process::Command;

use zson_record::table::read_table;

fn eval(out: &std::path::Path, extra: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_zson-eval"))
        .args(["--agent", "frontier", "--episodes", "8", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn frontier_finds_object_goals_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    eval(&a, &["--threads", "1"]);
    eval(&b, &["--threads", "2"]);
    let rows = read_table(&a.join("episodes.parquet")).unwrap();
    assert_eq!(rows.len(), 8);
    let sr = rows.iter().map(|r| r.outcome.success).sum::<f32>() / 8.0;
    // The random agent succeeds about never; the explorer finds some goals.
    assert!(sr >= 0.25, "frontier SR {sr}");
    assert_eq!(
        std::fs::read(a.join("episodes.parquet")).unwrap(),
        std::fs::read(b.join("episodes.parquet")).unwrap()
    );
}
