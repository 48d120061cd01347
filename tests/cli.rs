//! End to end: the programs run as a user runs them, and their files open in their own readers.

use std::path::Path;

use zson_record::tools::PythonEnv;

mod common;
use common::{run, text};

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

/// `scripts/rrd_content.py`'s lines for `path` without the file's name: each recording's digest
/// of rows as rerun's Python SDK reads them, its row count and its id.
fn rrd_content(path: &Path) -> Vec<String> {
    let env = PythonEnv::locate();
    let mut cmd = env.python().expect("python");
    cmd.arg(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scripts/rrd_content.py"
    ))
    .arg(path);
    let (ok, out, err) = PythonEnv::run(cmd, "python").expect("python runs");
    assert!(ok, "rrd_content.py {}: {err}", path.display());
    out.lines()
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            format!("{} {} {}", w[0], w[1], w[3])
        })
        .collect()
}

/// `--no-rrd-footer` leaves out rerun's footer and nothing else: the SDK reads the same rows,
/// the file is smaller by the manifests, and `rerun rrd verify` accepts it once told not to
/// look for footers (and, by default, says what is missing).
#[test]
fn an_rrd_without_footer_holds_the_same_content() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, extra: &[&str]| {
        let rrd = dir.path().join(name);
        let mut args = vec![
            "--task",
            "imagenav",
            "--config",
            "A",
            "--agent",
            "random",
            "--episodes",
            "4",
            "--record",
            rrd.to_str().unwrap(),
            "--out",
            dir.path().to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = run(EVAL, &args);
        assert!(o.status.success(), "{}", text(&o));
        rrd
    };
    let full = write("full.rrd", &[]);
    let bare = write("bare.rrd", &["--no-rrd-footer"]);
    let (full_len, bare_len) = (
        std::fs::metadata(&full).unwrap().len(),
        std::fs::metadata(&bare).unwrap().len(),
    );
    // Five manifests (the blueprint's and four episodes'), each over 30 KB.
    assert!(
        full_len > bare_len + 4 * 30_000,
        "{full_len} against {bare_len}"
    );
    let content = rrd_content(&full);
    assert_eq!(content.len(), 4, "{content:?}");
    assert_eq!(rrd_content(&bare), content);
    verify_rrd(&full);
    let env = PythonEnv::locate();
    let verify = |extra: &[&str]| {
        let mut cmd = env.rerun().expect("rerun CLI");
        cmd.args(["rrd", "verify"]).args(extra).arg(&bare);
        PythonEnv::run(cmd, "rerun").expect("rerun runs")
    };
    let (ok, out, err) = verify(&[]);
    assert!(!ok && err.contains("Missing RRD footer"), "{out}\n{err}");
    let (ok, out, err) = verify(&["--check-footers=false"]);
    assert!(ok, "{out}\n{err}");
}

/// A chart's values as scripts/read_plot.py reads them back out of its SVG.
fn read_plot(svg: &Path) -> serde_json::Value {
    let env = PythonEnv::locate();
    let mut cmd = env.python().expect("python");
    cmd.arg(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/read_plot.py"))
        .arg(svg);
    let (ok, out, err) = PythonEnv::run(cmd, "python").expect("python runs");
    assert!(ok, "read_plot.py {}: {err}", svg.display());
    serde_json::from_str(&out).unwrap()
}

/// `zson-eval --seeds 3` runs the same episodes under seeds 0, 1 and 2: the seed-0 part is the
/// plain run's, and `summary --seeds` gives each seed's means and their mean ± std.
fn seeds_run(dir: &Path) {
    let (plain, three) = (dir.join("plain"), dir.join("three"));
    for (out, seeds) in [(&plain, "1"), (&three, "3")] {
        let o = run(
            EVAL,
            &[
                "--agent",
                "random",
                "--episodes",
                "4",
                "--seeds",
                seeds,
                "--out",
                out.to_str().unwrap(),
            ],
        );
        assert!(o.status.success(), "{}", text(&o));
        if seeds == "3" {
            assert!(
                text(&o).contains("over 3 seeds (mean ± std): SR "),
                "{}",
                text(&o)
            );
        }
    }
    let (p, t) = (
        zson_record::table::read_table(&plain.join("episodes.parquet")).unwrap(),
        zson_record::table::read_table(&three.join("episodes.parquet")).unwrap(),
    );
    assert_eq!(t.len(), 12);
    for (k, seed) in [0u64, 1, 2].into_iter().enumerate() {
        let part = &t[4 * k..4 * k + 4];
        for (a, b) in p.iter().zip(part) {
            assert_eq!(b.seed, seed);
            assert_eq!(b.scene_id, a.scene_id, "the same episodes");
            let id = if seed == 0 {
                a.episode_id.clone()
            } else {
                format!("{}-s{seed}", a.episode_id)
            };
            assert_eq!(b.episode_id, id);
            if seed == 0 {
                assert_eq!(b.outcome, a.outcome, "seed 0 is the plain run");
            }
        }
    }
    let table = three.join("episodes.parquet");
    let o = run(
        env!("CARGO_BIN_EXE_zson-analyze"),
        &[
            "summary",
            table.to_str().unwrap(),
            "--seeds",
            "--format",
            "json",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["seeds"]["seeds"], serde_json::json!([0, 1, 2]));
    let steps = &v["seeds"]["metrics"]["num_steps"];
    let per: Vec<f64> = (0..3)
        .map(|k| {
            t[4 * k..4 * k + 4]
                .iter()
                .map(|r| f64::from(r.outcome.num_steps))
                .sum::<f64>()
                / 4.0
        })
        .collect();
    let mean = per.iter().sum::<f64>() / 3.0;
    let std = (per.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
    assert!(
        (steps["mean"].as_f64().unwrap() - mean).abs() < 1e-9,
        "{steps}"
    );
    assert!(
        (steps["std"].as_f64().unwrap() - std).abs() < 1e-9,
        "{steps}"
    );
    assert_eq!(v["intervals"], "cluster");
}

/// Every file of a run in `out` says whether its inputs were privileged: the table's column, the
/// MCAP's `/episode` messages, and the `.rrd`'s episode/info document and recording names (read
/// by rerun's SDK).
fn assert_privileged(out: &Path, mcap: &Path, rrd: &Path, privileged: bool) {
    let rows = zson_record::table::read_table(&out.join("episodes.parquet")).unwrap();
    assert!(
        rows.iter().all(|r| r.privileged == Some(privileged)),
        "{rows:?}"
    );
    let eps = zson_record::mcap::read_episodes(mcap, Default::default()).unwrap();
    assert!(eps.iter().all(|e| e.start.privileged == Some(privileged)));
    let all = common::read_rrd_all(rrd);
    let episodes = all["episodes"].as_object().unwrap();
    assert_eq!(episodes.len(), rows.len());
    for (id, e) in episodes {
        assert_eq!(e["info"]["privileged"], privileged, "{id}");
    }
    for r in all["recordings"].as_array().unwrap() {
        let name = r["name"].as_str().unwrap();
        assert_eq!(name.ends_with(" · privileged"), privileged, "{name}");
    }
}

#[test]
fn oracle_objectnav_run_records_and_succeeds() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("demo.rrd");
    let mcap = dir.path().join("demo.mcap");
    let o = run(
        EVAL,
        &[
            "--episodes",
            "3",
            "--agent",
            "oracle",
            "--record",
            rrd.to_str().unwrap(),
            "--mcap",
            mcap.to_str().unwrap(),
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
    // The run says its inputs were privileged, and why.
    assert_eq!(
        summary["privileged"],
        serde_json::json!(["the oracle plans on the simulator's map"])
    );
    assert!(t.contains("inputs: PRIVILEGED: the oracle"), "{t}");
    assert_privileged(dir.path(), &mcap, &rrd, true);
    assert_eq!(
        summary["overall"]["success"], 1.0,
        "the oracle always succeeds: {summary}"
    );
    assert!(summary["overall"]["spl"].as_f64().unwrap() > 0.8);
    verify_rrd(&rrd);
    // Judged without the simulator's distance field: each episode ends with STOP beside an
    // instance of its goal category (within the 1 m view-point radius and the 0.1 m success
    // distance of the box's footprint, taken here as its bounding circle), having walked at
    // least the straight line from where it started.
    let eps = zson_record::mcap::read_episodes(&mcap, Default::default()).unwrap();
    assert_eq!(eps.len(), 3);
    for ep in &eps {
        let last = ep.steps.last().unwrap();
        assert_eq!(
            last.action_name.as_deref(),
            Some("STOP"),
            "{}",
            ep.start.episode_id
        );
        let cat = ep.start.goal_category.as_deref().unwrap();
        let (x, z) = (last.position[0], last.position[2]);
        let nearest = ep
            .start
            .boxes
            .iter()
            .filter(|b| b.label == cat)
            .map(|b| {
                let reach = b.half_size[0].hypot(b.half_size[2]);
                (b.center[0] - x).hypot(b.center[2] - z) - reach
            })
            .fold(f32::INFINITY, f32::min);
        assert!(
            nearest <= 1.1,
            "ep {} stopped {nearest:.2} m from any {cat}",
            ep.start.episode_id
        );
        let s = ep.start.start_position;
        let straight = (s[0] - x).hypot(s[2] - z);
        assert!(
            ep.outcome.path_length >= straight - 1e-3,
            "ep {}",
            ep.start.episode_id
        );
        assert!(ep.outcome.path_length >= ep.start.geodesic_distance - 0.1 - 1e-3);
    }
}

#[test]
fn random_agent_at_configuration_a_imagenav() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("a.rrd");
    let mcap = dir.path().join("a.mcap");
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
            "--mcap",
            mcap.to_str().unwrap(),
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
    assert_eq!(summary["episodes"], 2);
    assert_eq!(
        summary["privileged"],
        serde_json::json!([]),
        "a random agent's inputs"
    );
    assert_eq!(summary["goal_encoder"], "zclip");
    assert_privileged(dir.path(), &mcap, &rrd, false);
    verify_rrd(&rrd);
    // The table holds the two episodes, each within the step limit, and the summary's success
    // rate is their mean.
    let rows = zson_record::table::read_table(&dir.path().join("episodes.parquet")).unwrap();
    assert_eq!(rows.len(), 2);
    assert!(
        rows.iter()
            .all(|r| r.outcome.num_steps <= 40 && r.task == "imagenav"),
        "{rows:?}"
    );
    let sr = rows
        .iter()
        .map(|r| f64::from(r.outcome.success))
        .sum::<f64>()
        / 2.0;
    assert!(
        (summary["overall"]["success"].as_f64().unwrap() - sr).abs() < 1e-9,
        "{summary}"
    );
    // Its charts: ImageNav's episodes (no goal category) are drawn under their task, at the
    // table's success rate, and every failure is in the failure-mode chart.
    let plots = dir.path().join("plots");
    let o = run(
        env!("CARGO_BIN_EXE_zson-analyze"),
        &[
            "plot",
            dir.path().join("episodes.parquet").to_str().unwrap(),
            mcap.to_str().unwrap(),
            "--out",
            plots.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let v = read_plot(&plots.join("sr_by_category.svg"));
    // The table and the MCAP are two runs of the same episodes: the first run's bars.
    let bars: Vec<(&str, f64)> = v["bars"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|b| b["fill"] == "#1F77B4")
        .map(|b| (b["group"].as_str().unwrap(), b["top"].as_f64().unwrap()))
        .collect();
    assert_eq!(bars.len(), 1, "{bars:?}");
    assert_eq!(bars[0].0, "imagenav");
    assert!((bars[0].1 - sr).abs() < 0.005, "{bars:?} vs {sr}");
    let v = read_plot(&plots.join("failure_modes.svg"));
    let failed: f64 = v["bars"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| {
            assert_eq!(b["group"], "imagenav");
            b["top"].as_f64().unwrap() - b["bottom"].as_f64().unwrap()
        })
        .sum();
    assert_eq!(
        failed.round(),
        2.0 - sr * 2.0,
        "one layer part per failed episode"
    );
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
        (vec!["--seeds", "0"], "--seeds 0"),
        (
            vec!["--frontier-label-margin", "0.1"],
            "--frontier-label-margin: only --agent frontier",
        ),
        (
            vec!["--agent", "frontier", "--frontier-threshold", "7"],
            "--frontier-threshold 7",
        ),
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

/// Whether `dir` takes no new file, whatever its permission bits say.
fn takes_no_files(dir: &Path) -> bool {
    std::fs::File::create(dir.join("zson-probe")).is_err()
}

#[test]
fn a_folder_that_takes_no_files_is_refused_before_any_file_is_made() {
    // sysfs folders have write bits but refuse every new file, for root too.
    let sys = Path::new("/sys/kernel");
    assert!(
        sys.is_dir() && takes_no_files(sys),
        "this test needs Linux's /sys/kernel"
    );
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("r.rrd");
    std::fs::write(&rrd, b"an earlier recording").unwrap();
    let out = dir.path().join("out");
    let unwritable = sys.join("r.mcap");
    let cases: [(Vec<&str>, &str); 3] = [
        (
            vec![
                "--mcap",
                unwritable.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            "--mcap /sys/kernel/r.mcap: cannot write in the folder /sys/kernel",
        ),
        (
            vec!["--out", "/sys/kernel"],
            "--out /sys/kernel: cannot write",
        ),
        (
            vec!["--out", "/sys/kernel/zson/out"],
            "--out /sys/kernel/zson/out: cannot write in the folder /sys/kernel",
        ),
    ];
    for (args, needle) in cases {
        let mut a = vec!["--episodes", "1", "--record", rrd.to_str().unwrap()];
        a.extend(args.iter().copied());
        let o = run(EVAL, &a);
        let t = text(&o);
        assert!(!o.status.success(), "{args:?} should fail: {t}");
        assert!(
            t.contains(needle) && !t.contains("panicked"),
            "{args:?}: {t}"
        );
        // The cause is said once.
        assert_eq!(t.matches("Permission denied").count(), 1, "{t}");
        assert_eq!(
            std::fs::read(&rrd).unwrap(),
            b"an earlier recording",
            "{args:?} touched --record"
        );
        // Nothing made: the folder holds the earlier recording alone.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["r.rrd"], "{args:?}");
    }
}

#[test]
fn without_a_terminal_progress_lines_say_the_pace_and_time_left() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(
        EVAL,
        &[
            "--episodes",
            "3",
            "--config",
            "A",
            "--out",
            dir.path().to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    // The oracle moves in every episode, so each line's pace counts the steps so far.
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("zson-eval: ") && l.contains(" episodes "))
        .collect();
    assert_eq!(lines.len(), 3, "{err}");
    for (k, line) in lines.iter().enumerate() {
        assert!(
            line.starts_with(&format!("zson-eval: {}/3 episodes  SR ", k + 1)),
            "{line}"
        );
        let pace: f64 = line
            .split("  ")
            .find_map(|part| part.strip_suffix(" steps/s"))
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no steps/s in {line}"));
        assert!(pace > 0.0, "{line}");
        assert!(line.ends_with(" left)"), "{line}");
    }
}

#[test]
fn jpeg_quality_sets_the_recorded_frames_quality() {
    let dir = tempfile::tempdir().unwrap();
    let frames = |quality: &str| {
        let mcap = dir.path().join(format!("q{quality}.mcap"));
        let o = run(
            EVAL,
            &[
                "--episodes",
                "1",
                "--config",
                "A",
                "--jpeg-quality",
                quality,
                "--mcap",
                mcap.to_str().unwrap(),
                "--out",
                dir.path().join(quality).to_str().unwrap(),
            ],
        );
        assert!(o.status.success(), "{}", text(&o));
        let eps = zson_record::mcap::read_episodes(
            &mcap,
            zson_record::mcap::ReadOptions { images: true },
        )
        .unwrap();
        eps[0]
            .steps
            .iter()
            .map(|s| match &s.rgb {
                Some(zson_record::schema::ImageData::Jpeg { bytes, .. }) => bytes.len(),
                other => panic!("expected a JPEG frame, got {other:?}"),
            })
            .collect::<Vec<_>>()
    };
    let (low, high) = (frames("10"), frames("95"));
    assert_eq!(low.len(), high.len(), "the same episode");
    let (low, high): (usize, usize) = (low.iter().sum(), high.iter().sum());
    assert!(
        3 * low < high,
        "quality 10: {low} bytes of frames, 95: {high}"
    );
    let o = run(
        EVAL,
        &["--jpeg-quality", "0", "--out", dir.path().to_str().unwrap()],
    );
    assert!(
        !o.status.success() && text(&o).contains("--jpeg-quality 0"),
        "{}",
        text(&o)
    );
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
    let scene = zson_sim::load::scene(&json).unwrap();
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
    // Intervals resample houses by default; --intervals episode resamples episodes (this run's
    // four episodes are in four houses, so both spread alike, from other draws).
    assert_eq!(got["intervals"], "cluster");
    let o = run(
        analyze,
        &[
            "summary",
            table.to_str().unwrap(),
            "--intervals",
            "episode",
            "--format",
            "json",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let ep: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(ep["intervals"], "episode");
    assert_eq!(ep["overall"]["spl"]["mean"], e["mean"]);
    let o = run(analyze, &["summary", table.to_str().unwrap()]);
    assert!(
        text(&o).contains("95% intervals: bootstrap over houses (scene_id)"),
        "{}",
        text(&o)
    );
    seeds_run(dir.path());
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
    // The run against the random agent's on the same episodes: pairs, wins, losses and the mean
    // SPL difference as the two tables give them episode by episode.
    let random = dir.path().join("random");
    let random_mcap = random.join("random.mcap");
    let o = run(
        EVAL,
        &[
            "--episodes",
            "4",
            "--agent",
            "random",
            "--out",
            random.to_str().unwrap(),
            "--mcap",
            random_mcap.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let random_table = random.join("episodes.parquet");
    let o = run(
        analyze,
        &[
            "compare",
            random_table.to_str().unwrap(),
            table.to_str().unwrap(),
            "--format",
            "json",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let (ra, rb) = (
        zson_record::table::read_table(&random_table).unwrap(),
        zson_record::table::read_table(&table).unwrap(),
    );
    let mut pairs = Vec::new();
    for x in &ra {
        let y = rb
            .iter()
            .find(|y| (&y.scene_id, &y.episode_id) == (&x.scene_id, &x.episode_id))
            .expect("the same episodes");
        pairs.push((x.outcome.clone(), y.outcome.clone()));
    }
    let won = pairs
        .iter()
        .filter(|(x, y)| y.success > 0.5 && x.success <= 0.5)
        .count();
    let lost = pairs
        .iter()
        .filter(|(x, y)| x.success > 0.5 && y.success <= 0.5)
        .count();
    let spl = pairs
        .iter()
        .map(|(x, y)| f64::from(y.spl) - f64::from(x.spl))
        .sum::<f64>()
        / 4.0;
    assert_eq!(
        (c["paired"].as_u64(), c["won"].as_u64(), c["lost"].as_u64()),
        (Some(4), Some(won as u64), Some(lost as u64))
    );
    let got = c["metrics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["metric"] == "spl")
        .unwrap()["diff"]["mean"]
        .as_f64()
        .unwrap();
    assert!(
        (got - spl).abs() < 1e-6,
        "compare's SPL difference {got}, the tables' {spl}"
    );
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
    // CLIP diagnostics: the alignment (two houses' objects) and each episode's similarity.
    let o = run(
        analyze,
        &[
            "clip",
            mcap.to_str().unwrap(),
            "--houses",
            "2",
            "--format",
            "json",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let a = &c["alignment"];
    let n = a["categories"].as_array().unwrap().len();
    assert!(n >= 5, "{n} categories");
    // Matched is the mean of the matrix's diagonal.
    let diag: f64 = (0..n)
        .map(|i| a["matrix"][i][i].as_f64().unwrap())
        .sum::<f64>()
        / n as f64;
    assert!((diag - a["matched"].as_f64().unwrap()).abs() < 1e-5);
    assert!(a["matched"].as_f64().unwrap() > a["unmatched"].as_f64().unwrap());
    assert_eq!(c["encoder"], "zclip", "the default encoder");
    // The views' own ceiling: how often their category is the most visible one.
    let v = &c["most_visible"];
    let (top1, top5) = (v["top1"].as_f64().unwrap(), v["top5"].as_f64().unwrap());
    assert!(v["views"].as_u64().unwrap() > 0);
    assert!(0.0 < top1 && top1 <= top5 && top5 <= 1.0, "{v}");
    // With prompt ensembling the same views meet other text embeddings.
    let o = run(
        analyze,
        &[
            "clip",
            "--houses",
            "2",
            "--prompts",
            "ensemble",
            "--format",
            "json",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(e["alignment"]["categories"], a["categories"]);
    assert_ne!(e["alignment"]["matched"], a["matched"]);
    let eps = c["episodes"].as_array().unwrap();
    assert_eq!(eps.len(), 4, "every episode records its similarity");
    for e in eps {
        let series: Vec<f64> = e["series"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let max = series.iter().copied().fold(f64::MIN, f64::max);
        assert!((max - e["max"].as_f64().unwrap()).abs() < 1e-6);
    }
    // Plots: PNG and SVG of each chart.
    let plots = dir.path().join("plots");
    let o = run(
        analyze,
        &[
            "plot",
            table.to_str().unwrap(),
            mcap.to_str().unwrap(),
            "--out",
            plots.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    for chart in [
        "sr_by_category",
        "spl_by_category",
        "sr_by_distance",
        "spl_by_distance",
        "success_by_difficulty",
        "episode_length",
        "failure_modes",
        "similarity_heatmap",
    ] {
        let png = image::open(plots.join(format!("{chart}.png"))).unwrap();
        assert!(png.width() > 100, "{chart}.png");
        let svg = std::fs::read_to_string(plots.join(format!("{chart}.svg"))).unwrap();
        assert!(svg.contains("<svg"), "{chart}.svg");
    }
    // What the charts draw, read back out of the SVGs (scripts/read_plot.py), against the
    // episode table: each category's success rate, the episode count, the failures.
    let read_plot = |chart: &str| read_plot(&plots.join(format!("{chart}.svg")));
    let mut by_cat: std::collections::BTreeMap<String, (f64, f64)> = Default::default();
    for r in &rb {
        let e = by_cat.entry(r.goal_category.clone().unwrap()).or_default();
        e.0 += f64::from(r.outcome.success);
        e.1 += 1.0;
    }
    let v = read_plot("sr_by_category");
    let bars: Vec<(String, f64)> = v["bars"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|b| b["fill"] == "#1F77B4")
        .map(|b| {
            (
                b["group"].as_str().unwrap().to_string(),
                b["top"].as_f64().unwrap(),
            )
        })
        .collect();
    // A rate of 0 draws a bar of no height, which is still a rectangle.
    assert_eq!(bars.len(), by_cat.len(), "{bars:?} vs {by_cat:?}");
    for ((cat, top), (want_cat, (k, n))) in bars.iter().zip(&by_cat) {
        assert_eq!(cat, want_cat);
        assert!(
            (top - k / n).abs() < 0.005,
            "{cat}: drawn {top}, table {}",
            k / n
        );
    }
    let v = read_plot("episode_length");
    let counted: f64 = v["bars"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|b| b["fill"] == "#1F77B4")
        .map(|b| b["top"].as_f64().unwrap().round())
        .sum();
    assert_eq!(counted, 4.0, "the histogram counts every episode once");
    let v = read_plot("failure_modes");
    let stacked_top = v["bars"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["top"].as_f64().unwrap())
        .fold(0.0, f64::max);
    let failed_b = rb.iter().filter(|r| r.outcome.success < 0.5).count();
    assert!(
        failed_b == 0 || (stacked_top.round() as usize) <= failed_b,
        "{stacked_top} of {failed_b}"
    );
    let total: f64 = v["bars"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["top"].as_f64().unwrap() - b["bottom"].as_f64().unwrap())
        .sum();
    assert_eq!(
        total.round() as usize,
        failed_b,
        "one layer part per failed episode"
    );
    // Triage of the random run, whose failures the table counts: one section a failed episode,
    // each with a recording that rerun accepts.
    let failed = ra.iter().filter(|r| r.outcome.success < 0.5).count();
    assert!(failed > 0, "the random run fails some episodes");
    let tri = dir.path().join("triage");
    let o = run(
        analyze,
        &[
            "triage",
            random_mcap.to_str().unwrap(),
            "--out",
            tri.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(tri.join("triage.md")).unwrap();
    assert_eq!(md.matches("\n### ").count(), failed, "{md}");
    assert!(
        md.contains(&format!("{failed} of 4 episodes failed")),
        "{md}"
    );
    let html = std::fs::read_to_string(tri.join("triage.html")).unwrap();
    assert_eq!(html.matches("<div class=\"ep\">").count(), failed);
    let rrds: Vec<_> = std::fs::read_dir(tri.join("episodes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(rrds.len(), failed, "one .rrd a failed episode");
    for rrd in &rrds {
        assert!(md.contains(&format!("rerun {}", rrd.display())), "{md}");
        verify_rrd(rrd);
    }
    // A cut file: what is intact is read, the cut is reported with the file and where.
    let bytes = std::fs::read(&mcap).unwrap();
    let torn = dir.path().join("torn.mcap");
    std::fs::write(&torn, &bytes[..bytes.len() * 3 / 4]).unwrap();
    let o = run(analyze, &["failures", torn.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("torn.mcap: cut short") && t.contains("byte"),
        "{t}"
    );
    assert!(!t.contains("panicked"), "{t}");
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
            vec!["summary", table.to_str().unwrap(), "--intervals", "pairs"],
            "--intervals pairs",
        ),
        (
            vec!["summary", table.to_str().unwrap(), "--format", "xml"],
            "--format xml",
        ),
        (vec!["clip", "--config", "C"], "--config C"),
        (vec!["clip", "--prompts", "fancy"], "--prompts fancy"),
        (
            vec!["clip", "--goal-encoder", "clip:/no/such.pt"],
            "/no/such.pt",
        ),
        (vec!["triage", table.to_str().unwrap()], "expected an .mcap"),
        (vec!["plot", "/nonexistent/r.mcap"], "/nonexistent/r.mcap"),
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

#[test]
fn eval_takes_a_built_in_dataset_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let o = run(
        EVAL,
        &["--dataset", "imagenav-val", "--episodes", "2", "--out", out],
    );
    assert!(o.status.success(), "{}", text(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(
        (s["task"].as_str(), s["split"].as_str()),
        (Some("imagenav"), Some("val"))
    );
    assert_eq!(
        s["config"].as_str(),
        Some("A"),
        "ImageNav defaults to configuration A"
    );
    let o = run(EVAL, &["--dataset", "pointnav-val", "--out", out]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--dataset pointnav-val") && text(&o).contains("imagenav-val"));
}
