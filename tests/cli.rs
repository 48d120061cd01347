//! End to end: the programs run as a user runs them, and their files open in their own readers.

use std::path::Path;
use std::process::{Command, Output};

use zson_record::tools::PythonEnv;

fn run(bin: &str, args: &[&str]) -> Output {
    Command::new(bin)
        .args(args)
        .output()
        .expect("the binary runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

const EVAL: &str = env!("CARGO_BIN_EXE_zson-eval");
const GEN: &str = env!("CARGO_BIN_EXE_zson-gen");

#[test]
fn eval_help_lists_its_options() {
    let o = run(EVAL, &["--help"]);
    assert!(o.status.success());
    let t = text(&o);
    for opt in [
        "--record",
        "--agent",
        "--episodes",
        "--split",
        "--config",
        "--seed",
        "--dataset",
        "--task",
        "--max-steps",
        "--out",
    ] {
        assert!(t.contains(opt), "--help lacks {opt}:\n{t}");
    }
}

fn verify_rrd(path: &Path) {
    let env = PythonEnv::locate();
    let mut cmd = env.rerun().expect("rerun CLI");
    cmd.args(["rrd", "verify"]).arg(path);
    let (ok, out, err) = PythonEnv::run(cmd, "rerun").expect("rerun runs");
    assert!(
        ok,
        "rerun rrd verify refused {}:\n{out}\n{err}",
        path.display()
    );
}

#[test]
fn oracle_objectnav_run_records_and_succeeds() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("demo.rrd");
    let o = run(
        EVAL,
        &[
            "--episodes",
            "3",
            "--agent",
            "oracle",
            "--record",
            rrd.to_str().unwrap(),
            "--out",
            dir.path().to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("overall") && t.contains("SPL"), "{t}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["episodes"], 3);
    assert_eq!(
        summary["overall"]["success"], 1.0,
        "the oracle always succeeds: {summary}"
    );
    assert!(summary["overall"]["spl"].as_f64().unwrap() > 0.8);
    verify_rrd(&rrd);
}

#[test]
fn random_agent_at_configuration_a_imagenav() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("a.rrd");
    let o = run(
        EVAL,
        &[
            "--task",
            "imagenav",
            "--config",
            "A",
            "--episodes",
            "2",
            "--agent",
            "random",
            "--max-steps",
            "40",
            "--record",
            rrd.to_str().unwrap(),
            "--out",
            dir.path().to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["config"], "A");
    assert_eq!(summary["task"], "imagenav");
    verify_rrd(&rrd);
}

#[test]
fn bad_flags_fail_clearly_before_any_episode() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    for (args, needle) in [
        (vec!["--agent", "nope"], "--agent nope"),
        (vec!["--split", "dev"], "--split dev"),
        (vec!["--config", "C"], "--config C"),
        (vec!["--task", "pointnav"], "--task pointnav"),
        (vec!["--record", "out.mcap"], "--record out.mcap"),
        (
            vec!["--dataset", "/nonexistent/x.json.gz"],
            "--dataset /nonexistent/x.json.gz",
        ),
        (vec!["--episodes", "0"], "--episodes 0"),
    ] {
        let mut a = args.clone();
        a.extend(["--out", out]);
        let o = run(EVAL, &a);
        assert!(!o.status.success(), "{args:?} should fail");
        let t = text(&o);
        assert!(
            t.contains(needle) && !t.contains("panicked"),
            "{args:?}: {t}"
        );
    }
    // An unwritable recording path: refused, and no summary left behind.
    let o = run(
        EVAL,
        &[
            "--episodes",
            "1",
            "--record",
            "/proc/zson/x.rrd",
            "--out",
            out,
        ],
    );
    assert!(!o.status.success());
    assert!(text(&o).contains("/proc/zson/x.rrd"), "{}", text(&o));
    assert!(!dir.path().join("summary.json").exists());
}

#[test]
fn gen_writes_a_dataset_that_eval_runs_and_a_scene_with_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("val.json.gz");
    let o = run(
        GEN,
        &[
            "objectnav",
            "--split",
            "val",
            "--per-scene",
            "1",
            "--seed",
            "3",
            "--out",
            data.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = run(
        EVAL,
        &[
            "--dataset",
            data.to_str().unwrap(),
            "--episodes",
            "2",
            "--out",
            dir.path().to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("val.json.gz"));

    let (json, png, rgb) = (
        dir.path().join("s.json"),
        dir.path().join("map.png"),
        dir.path().join("ego.png"),
    );
    let o = run(
        GEN,
        &[
            "scene",
            "--split",
            "val",
            "--index",
            "4",
            "--json",
            json.to_str().unwrap(),
            "--png",
            png.to_str().unwrap(),
            "--rgb",
            rgb.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let scene = zson_sim::scene::Scene::load(&json).unwrap();
    assert_eq!(scene.id, "synth/val/4");
    for p in [&png, &rgb] {
        assert!(image::open(p).is_ok(), "{} is a picture", p.display());
    }
    let o = run(GEN, &["scene", "--split", "val", "--index", "20"]);
    assert!(!o.status.success() && text(&o).contains("--index 20"));
}

#[test]
fn analyze_summarises_an_eval_run_with_intervals() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let mcap = dir.path().join("r.mcap");
    let o = run(
        EVAL,
        &[
            "--episodes",
            "4",
            "--agent",
            "frontier",
            "--out",
            out,
            "--mcap",
            mcap.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let table = dir.path().join("episodes.parquet");
    let analyze = env!("CARGO_BIN_EXE_zson-analyze");
    let o = run(
        analyze,
        &["summary", table.to_str().unwrap(), "--format", "json"],
    );
    assert!(o.status.success(), "{}", text(&o));
    let got: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    let (a, b) = (
        got["overall"]["success"]["mean"].as_f64().unwrap(),
        summary["overall"]["success"].as_f64().unwrap(),
    );
    assert!((a - b).abs() < 1e-6, "analyze {a} vs eval {b}");
    let e = &got["overall"]["spl"];
    assert!(e["lo"].as_f64().unwrap() <= e["mean"].as_f64().unwrap());
    // The MCAP gives the same episodes; a parquet and an MCAP together are two runs.
    let o = run(
        analyze,
        &[
            "summary",
            table.to_str().unwrap(),
            mcap.to_str().unwrap(),
            "--by",
            "run",
            "--format",
            "csv",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let csv = String::from_utf8_lossy(&o.stdout);
    assert!(
        csv.contains(",success,4,") && csv.contains("r,success,4,"),
        "{csv}"
    );
    // A run compared with its own MCAP: every episode paired, nothing won or lost.
    let o = run(
        analyze,
        &[
            "compare",
            table.to_str().unwrap(),
            mcap.to_str().unwrap(),
            "--format",
            "json",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (c["paired"].as_u64(), c["won"].as_u64(), c["lost"].as_u64()),
        (Some(4), Some(0), Some(0))
    );
    assert_eq!(c["metrics"][1]["diff"]["mean"], 0.0);
    // The failure taxonomy over the MCAP's steps.
    let o = run(
        analyze,
        &["failures", mcap.to_str().unwrap(), "--format", "json"],
    );
    assert!(o.status.success(), "{}", text(&o));
    let f: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let failed = (4.0 * (1.0 - b)).round() as usize;
    assert_eq!(
        f.as_array().unwrap().len(),
        failed,
        "one entry per failed episode"
    );
    let o = run(analyze, &["failures", mcap.to_str().unwrap()]);
    assert!(
        text(&o).contains(&format!("{failed} failed of 4")),
        "{}",
        text(&o)
    );
    // Bad input names the flag or the file.
    for (args, needle) in [
        (
            vec!["summary", "/nonexistent/e.parquet"],
            "/nonexistent/e.parquet",
        ),
        (
            vec!["summary", table.to_str().unwrap(), "--by", "colour"],
            "--by colour",
        ),
        (
            vec!["summary", table.to_str().unwrap(), "--format", "xml"],
            "--format xml",
        ),
    ] {
        let o = run(analyze, &args);
        assert!(!o.status.success());
        assert!(
            text(&o).contains(needle) && !text(&o).contains("panicked"),
            "{args:?}: {}",
            text(&o)
        );
    }
}
