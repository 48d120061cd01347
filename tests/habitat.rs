//! habitat-lab's own loaders read zson-gen's datasets, and zson-analyze reads ZSON's own
//! `eval_metrics.json` as ZSON's trainer writes it.
//!
//! habitat-lab 0.3 comes from PyPI (scripts/habitat-requirements.txt). habitat-sim is not on
//! PyPI and habitat-lab's package import pulls it in, so the scripts put import-only stand-ins
//! for its compiled modules (scripts/habitat_stubs: habitat_sim, magnum, ...) on the path. The
//! dataset and episode classes used here are pure Python and never call the simulator.

use std::path::{Path, PathBuf};

use serde_json::Value;
use zson_record::tools::PythonEnv;
use zson_sim::dataset::Dataset;
use zson_sim::generator::SceneGenerator;
use zson_sim::task::Goal;

mod common;
use common::{run, text};

const GEN: &str = env!("CARGO_BIN_EXE_zson-gen");
const EVAL: &str = env!("CARGO_BIN_EXE_zson-eval");
const ANALYZE: &str = env!("CARGO_BIN_EXE_zson-analyze");

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scripts")
        .join(name)
}

/// Runs a project script with the project's Python; its standard output.
fn python(name: &str, args: &[&str]) -> String {
    let env = PythonEnv::locate();
    let mut cmd = env.python().expect("the project's Python");
    cmd.arg(script(name)).args(args);
    let (ok, out, err) = PythonEnv::run(cmd, "python").expect("python runs");
    assert!(ok, "{name} {args:?} failed:\n{err}");
    out
}

/// habitat-lab's view of a dataset: (direct loader, make_dataset), each a list of episodes.
fn habitat_reads(task: &str, file: &Path, scenes_dir: &str) -> (Vec<Value>, Vec<Value>) {
    let out = python(
        "read_habitat_dataset.py",
        &[task, file.to_str().unwrap(), "--scenes-dir", scenes_dir],
    );
    let v: Value = serde_json::from_str(&out).expect("JSON from read_habitat_dataset.py");
    let episodes = |loader: &str| {
        v["loaders"][loader]["episodes"]
            .as_array()
            .unwrap_or_else(|| panic!("{loader}: no episodes in {v}"))
            .clone()
    };
    let (direct, made) = (episodes("from_json"), episodes("make_dataset"));
    (direct, made)
}

fn generate(args: &[&str]) {
    let o = run(GEN, args);
    assert!(o.status.success(), "zson-gen {args:?}: {}", text(&o));
}

#[test]
fn habitat_lab_reads_zson_gen_objectnav_with_open_world_goals() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("objectnav_val.json.gz");
    let scenes = dir.path().join("scenes");
    generate(&[
        "objectnav",
        "--split",
        "val",
        "--per-scene",
        "2",
        "--open-world",
        "1",
        "--out",
        data.to_str().unwrap(),
        "--scenes-dir",
        scenes.to_str().unwrap(),
    ]);
    let ours = Dataset::load(&data, &SceneGenerator::new(), Some(&scenes)).unwrap();
    let scenes_dir = scenes.to_str().unwrap();
    let (direct, made) = habitat_reads("objectnav", &data, scenes_dir);
    assert_eq!(direct.len(), ours.episodes.len());
    assert_eq!(direct, made, "make_dataset reads what the class reads");
    let mut qualified = 0;
    for (i, (h, z)) in direct.iter().zip(&ours.episodes).enumerate() {
        // habitat renumbers episodes by file order; zson's ids are that order already.
        assert_eq!(h["episode_id"], Value::from(i.to_string()));
        assert_eq!(z.episode_id, i.to_string());
        // scene_id is the scene's file under the scenes folder, and the file is there.
        let file = format!("{scenes_dir}/{}.scene.json", z.scene_id);
        assert_eq!(h["scene_id"], Value::from(file.clone()));
        assert!(Path::new(&file).is_file(), "{file}");
        let Goal::Object(g) = &z.goal else {
            panic!("an ObjectNav episode")
        };
        assert_eq!(h["object_category"], g.category.name());
        // habitat's goals: every object of the category in the house, each with view points
        // that carry an iou; zson's goal objects are among them.
        let listed: Vec<[f64; 3]> = h["goal_positions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| {
                let p = p.as_array().unwrap();
                [0, 1, 2].map(|k| p[k].as_f64().unwrap())
            })
            .collect();
        for inst in &g.instances {
            assert!(
                listed
                    .iter()
                    .any(|p| (p[0] - f64::from(inst.position[0])).abs() < 1e-4
                        && (p[2] - f64::from(inst.position[1])).abs() < 1e-4),
                "episode {i}: goal object {} not among habitat's goals",
                inst.object
            );
        }
        assert!(
            h["goal_view_points"]
                .as_array()
                .unwrap()
                .iter()
                .any(|n| n.as_u64() > Some(0))
        );
        let ious = h["goal_view_point_ious"].as_array().unwrap();
        assert!(
            ious.iter()
                .flat_map(|v| v.as_array().unwrap())
                .all(Value::is_null)
        );
        // zson's extras ride in habitat's free `info`.
        let extra = &h["info"]["zson"];
        assert_eq!(extra["goal_text"], g.text.as_str());
        if g.room.is_some() || g.with.is_some() {
            qualified += 1;
            assert!(g.instances.len() <= listed.len());
        }
        assert!(h["info"]["geodesic_distance"].as_f64().unwrap() > 0.0);
    }
    assert!(
        qualified > 0,
        "the file holds room-qualified or compound goals"
    );
    // zson-eval runs the file, reading its houses from the scenes folder.
    let out = dir.path().join("run");
    let o = run(
        EVAL,
        &[
            "--dataset",
            data.to_str().unwrap(),
            "--scenes-dir",
            scenes_dir,
            "--episodes",
            "3",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let rows = zson_record::table::read_table(&out.join("episodes.parquet")).unwrap();
    let ids: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (r.scene_id.as_str(), r.episode_id.as_str()))
        .collect();
    let want: Vec<(&str, &str)> = ours.episodes[..3]
        .iter()
        .map(|e| (e.scene_id.as_str(), e.episode_id.as_str()))
        .collect();
    assert_eq!(ids, want);
}

#[test]
fn habitat_lab_reads_zson_gen_imagenav_as_pointnav() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("imagenav_val.json.gz");
    generate(&[
        "imagenav",
        "--split",
        "val",
        "--per-scene",
        "1",
        "--out",
        data.to_str().unwrap(),
    ]);
    let ours = Dataset::load(&data, &SceneGenerator::new(), None).unwrap();
    let (direct, made) = habitat_reads("imagenav", &data, "data/scene_datasets");
    assert_eq!(direct, made);
    assert_eq!(direct.len(), ours.episodes.len());
    for (i, (h, z)) in direct.iter().zip(&ours.episodes).enumerate() {
        assert_eq!(h["episode_id"], Value::from(i.to_string()));
        assert_eq!(
            h["scene_id"],
            Value::from(format!("data/scene_datasets/{}.scene.json", z.scene_id))
        );
        let Goal::Image { position, .. } = &z.goal else {
            panic!("an ImageNav episode")
        };
        assert_eq!(h["num_goals"], 1);
        let p = &h["goal_positions"][0];
        assert!((p[0].as_f64().unwrap() - f64::from(position[0])).abs() < 1e-4);
        assert!((p[2].as_f64().unwrap() - f64::from(position[1])).abs() < 1e-4);
        assert_eq!(
            h["info"]["zson"]["goal_rotation"].as_array().unwrap().len(),
            4
        );
    }
}

/// The committed fixture is what the script that replays ZSON's writer makes.
#[test]
fn zsons_eval_metrics_fixture_is_the_writers_output_and_reads_back() {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("crates/analysis/tests/fixtures/zson_eval_metrics.json");
    let dir = tempfile::tempdir().unwrap();
    let made = dir.path().join("eval_metrics.json");
    let expect = dir.path().join("expect.json");
    python(
        "make_zson_eval_metrics.py",
        &[made.to_str().unwrap(), "--expect", expect.to_str().unwrap()],
    );
    assert_eq!(
        std::fs::read(&made).unwrap(),
        std::fs::read(&fixture).unwrap(),
        "the fixture is scripts/make_zson_eval_metrics.py's output"
    );
    let text_ = std::fs::read_to_string(&made).unwrap();
    assert!(text_.contains("Infinity") && text_.contains("NaN"));
    let expect: Value = serde_json::from_str(&std::fs::read_to_string(&expect).unwrap()).unwrap();
    let o = run(
        ANALYZE,
        &[
            "summary",
            made.to_str().unwrap(),
            "--by",
            "scene_id",
            "--format",
            "json",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("collisions.count: in no entry"), "{stderr}");
    let rows = zson_analysis::load::load_file(&made, None).unwrap().rows;
    for (r, e) in rows.iter().zip(expect.as_array().unwrap()) {
        assert_eq!(r.episode_id, e["episode_id"].as_str().unwrap());
        assert_eq!(u64::from(r.outcome.num_steps), e["steps"].as_u64().unwrap());
        let walked = e["path_length_3d"].as_f64().unwrap();
        assert!((f64::from(r.outcome.path_length) - walked).abs() < 1e-5);
        assert_eq!(f64::from(r.outcome.success), e["success"].as_f64().unwrap());
    }
}
