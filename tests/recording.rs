//! End to end: zson-eval run as a user runs it, its three files checked with the formats' own
//! readers (rerun's CLI and Python SDK, Python's `mcap` with its protobuf decoder, `rerun mcap
//! convert`), against each other, across thread counts, shards, a SIGKILL and `--resume`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use serde_json::Value;
use zson_record::mcap::{ReadOptions, read_episodes};
use zson_record::schema::ImageData;
use zson_record::table::read_table;
use zson_record::tools::PythonEnv;

const EVAL: &str = env!("CARGO_BIN_EXE_zson-eval");
const ANALYZE: &str = env!("CARGO_BIN_EXE_zson-analyze");
const SCRIPTS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts");

mod common;
use common::text;

/// The files of one run.
struct Run {
    rrd: PathBuf,
    mcap: PathBuf,
    out: PathBuf,
}

impl Run {
    fn new(dir: &Path, name: &str) -> Self {
        Self {
            rrd: dir.join(format!("{name}.rrd")),
            mcap: dir.join(format!("{name}.mcap")),
            out: dir.join(name),
        }
    }

    fn args(&self, extra: &[&str]) -> Vec<String> {
        let mut a: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
        for (flag, p) in [
            ("--record", &self.rrd),
            ("--mcap", &self.mcap),
            ("--out", &self.out),
        ] {
            a.push(flag.into());
            a.push(p.display().to_string());
        }
        a
    }

    fn eval(&self, extra: &[&str]) -> Output {
        let o = Command::new(EVAL)
            .args(self.args(extra))
            .output()
            .expect("zson-eval runs");
        assert!(o.status.success(), "zson-eval {extra:?}: {}", text(&o));
        o
    }

    fn table(&self) -> PathBuf {
        self.out.join("episodes.parquet")
    }

    /// The table's files, by name, with their bytes: the file, or a run in progress's parts.
    fn table_files(&self) -> Vec<(PathBuf, Vec<u8>)> {
        let parts = zson_record::table::parts_dir(&self.table());
        let mut files: Vec<PathBuf> = std::fs::read_dir(&parts)
            .map(|d| d.map(|e| e.unwrap().path()).collect())
            .unwrap_or_default();
        files.push(self.table());
        files.sort();
        files
            .into_iter()
            .filter(|f| f.exists())
            .map(|f| {
                let b = std::fs::read(&f).unwrap();
                (f, b)
            })
            .collect()
    }

    fn bytes(&self) -> [Vec<u8>; 3] {
        [
            std::fs::read(&self.rrd).unwrap(),
            std::fs::read(&self.mcap).unwrap(),
            std::fs::read(self.table()).unwrap(),
        ]
    }
}

fn python(script: &str, args: &[&str]) -> Value {
    let env = PythonEnv::locate();
    let mut cmd = env.python().expect("the project's Python");
    cmd.arg(Path::new(SCRIPTS).join(script)).args(args);
    let (ok, out, err) = PythonEnv::run(cmd, "python").expect("python runs");
    assert!(ok, "{script} {args:?} failed:\n{err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("{script}: {e}: {out}"))
}

fn rerun(args: &[&str]) -> (bool, String) {
    let env = PythonEnv::locate();
    let mut cmd = env.rerun().expect("rerun CLI");
    cmd.args(args);
    let (ok, out, err) = PythonEnv::run(cmd, "rerun").expect("rerun runs");
    (ok, format!("{out}\n{err}"))
}

fn sha256_hex(bytes: &[u8]) -> String {
    // The image bytes are compared by hash with Python's hashlib: compute the same here.
    let env = PythonEnv::locate();
    let mut cmd = env.python().expect("python");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("b");
    std::fs::write(&p, bytes).unwrap();
    cmd.arg("-c")
        .arg("import hashlib,sys; print(hashlib.sha256(open(sys.argv[1],'rb').read()).hexdigest())")
        .arg(&p);
    let (ok, out, _) = PythonEnv::run(cmd, "python").unwrap();
    assert!(ok);
    out.trim().to_string()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-5 * (1.0 + a.abs())
}

/// The blueprint read back through rerun's SDK (scripts/check_blueprint.py) is whole: the
/// viewport's root exists, every container's children exist, and every view the run fills holds
/// data in each of the file's `episodes` recordings.
fn check_blueprint(rrd: &Path, episodes: usize) {
    let env = PythonEnv::locate();
    let mut cmd = env.python().expect("the project's Python");
    cmd.arg(Path::new(SCRIPTS).join("check_blueprint.py"))
        .arg(rrd);
    let (_, out, err) = PythonEnv::run(cmd, "python").expect("python runs");
    let v: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}\n{err}"));
    assert_eq!(v["root_ok"], true, "the viewport's root container: {v}");
    assert_eq!(
        v["missing"],
        serde_json::json!([]),
        "containers' children: {v}"
    );
    assert_eq!(v["unreachable"], serde_json::json!([]), "{v}");
    let views = v["views"].as_array().unwrap();
    assert_eq!(views.len(), 12);
    let with_data = |name: &str| {
        let view = views
            .iter()
            .find(|w| w["name"] == name)
            .unwrap_or_else(|| panic!("no view {name}"));
        view["recordings_with_data"].as_u64().unwrap_or_else(|| {
            view["recordings_with_data"]
                .as_array()
                .map_or(0, |a| a.len() as u64)
        })
    };
    for name in [
        "house (3D)",
        "metrics",
        "ego RGB",
        "top-down map",
        "actions",
        "reward terms",
        "goal",
        "goal embedding",
        "episode",
        "outcome",
    ] {
        assert_eq!(with_data(name), episodes as u64, "view {name}: {v}");
    }
}

/// Every reader agrees with the others on what the run did.
fn check_files(run: &Run, episodes: usize, depth: bool) {
    // The table.
    let rows = read_table(&run.table()).unwrap();
    assert_eq!(rows.len(), episodes);
    // rerun's own checker.
    let (ok, out) = rerun(&["rrd", "verify", run.rrd.to_str().unwrap()]);
    assert!(ok, "rerun rrd verify: {out}");
    // The Rust MCAP reader, with images.
    let eps = read_episodes(&run.mcap, ReadOptions { images: true }).unwrap();
    assert_eq!(eps.len(), episodes);
    for (e, r) in eps.iter().zip(&rows) {
        assert_eq!(
            (&e.start.scene_id, &e.start.episode_id),
            (&r.scene_id, &r.episode_id)
        );
        assert_eq!(e.outcome, r.outcome);
        assert_eq!(e.steps.len() as u32, r.outcome.num_steps + 1);
        assert!(
            e.steps
                .iter()
                .all(|s| matches!(s.rgb, Some(ImageData::Jpeg { .. })))
        );
        assert_eq!(e.steps.iter().all(|s| s.depth.is_some()), depth);
        // Its house, logged once for the episodes in a row that share it.
        assert!(
            !e.start.boxes.is_empty(),
            "episode {} has its house",
            e.start.episode_id
        );
        assert!(matches!(e.start.map, Some(ImageData::Png { .. })));
        // The default goal encoder's embedding and every step's goal similarity.
        assert_eq!(e.start.goal_encoder.as_deref(), Some("zclip"));
        assert_eq!(e.start.goal_embedding.as_ref().map(Vec::len), Some(1024));
        assert!(
            e.steps
                .iter()
                .all(|s| s.goal_similarity.is_some_and(|v| (-1.0..=1.0).contains(&v)))
        );
    }
    // Python's mcap reader with the protobuf decoder.
    let py = python("read_mcap.py", &[run.mcap.to_str().unwrap()]);
    assert_eq!(py["torn"], false);
    let steps: usize = eps.iter().map(|e| e.steps.len()).sum();
    let topics = &py["topics"];
    assert_eq!(topics["/episode"]["count"], 2 * episodes);
    assert_eq!(topics["/step"]["count"], steps);
    assert_eq!(topics["/camera/rgb"]["schema"], "foxglove.CompressedImage");
    assert_eq!(topics["/camera/rgb"]["count"], steps);
    assert_eq!(topics["/tf"]["schema"], "foxglove.FrameTransform");
    assert_eq!(topics["/scene"]["schema"], "foxglove.SceneUpdate");
    let houses = 1 + eps
        .windows(2)
        .filter(|w| w[0].start.scene_id != w[1].start.scene_id)
        .count();
    assert_eq!(topics["/scene"]["count"], houses, "one /scene a house");
    assert_eq!(topics["/map"]["count"], houses, "one /map a house");
    assert_eq!(topics["/camera/calibration"]["count"], episodes);
    if depth {
        assert_eq!(topics["/camera/depth"]["schema"], "foxglove.RawImage");
        assert_eq!(topics["/camera/depth"]["count"], steps);
    }
    // A channel for each topic the run records, and none for what it does not.
    let mut with_messages: Vec<&str> = topics
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    with_messages.sort_unstable();
    assert_eq!(py["channels"], serde_json::json!(with_messages));
    assert_eq!(topics.get("/camera/depth").is_some(), depth);
    assert!(topics.get("/camera/rgb_raw").is_none());
    let image_goals = eps.iter().any(|e| e.start.goal_image.is_some());
    assert_eq!(topics.get("/goal/image").is_some(), image_goals);
    // Habitat's Y-up world under a Z-up root: map = Rx(+90°) · world, so Habitat's up is map's z.
    let root = &py["tf_edges"]["map->world"];
    let h = std::f64::consts::FRAC_1_SQRT_2;
    for (got, want) in root[1].as_array().unwrap().iter().zip([h, 0.0, 0.0, h]) {
        assert!(
            close(got.as_f64().unwrap(), want),
            "map->world rotation {root}"
        );
    }
    assert!(py["tf_edges"]["agent->camera"].is_array());
    let py_steps = py["step"].as_array().unwrap();
    // Each /step names its episode by (scene_id, episode_id), as /episode does.
    let keys: Vec<(String, String)> = eps
        .iter()
        .flat_map(|e| {
            e.steps
                .iter()
                .map(|_| (e.start.scene_id.clone(), e.start.episode_id.clone()))
        })
        .collect();
    assert_eq!(py_steps.len(), keys.len());
    for (p, (scene, episode)) in py_steps.iter().zip(&keys) {
        assert_eq!(
            (p["scene_id"].as_str(), p["episode_id"].as_str()),
            (Some(scene.as_str()), Some(episode.as_str()))
        );
    }
    let all_steps: Vec<_> = eps.iter().flat_map(|e| &e.steps).collect();
    for (p, s) in py_steps.iter().zip(&all_steps) {
        assert_eq!(p["step"], s.step);
        assert!(close(p["reward"].as_f64().unwrap(), f64::from(s.reward)));
        assert!(close(
            p["position"][0].as_f64().unwrap(),
            f64::from(s.position[0])
        ));
    }
    let rgb: Vec<&Value> = py["images"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|i| i["topic"] == "/camera/rgb")
        .collect();
    let first_jpeg = match &all_steps[0].rgb {
        Some(ImageData::Jpeg { bytes, .. }) => bytes.clone(),
        _ => unreachable!(),
    };
    assert_eq!(rgb[0]["format"], "jpeg");
    assert_eq!(rgb[0]["sha256"], sha256_hex(&first_jpeg).as_str());
    // zstd chunks, each with the message indexes of its channels.
    let chunks = py["chunks"].as_array().unwrap();
    assert!(!chunks.is_empty());
    for c in chunks {
        assert_eq!(c["compression"], "zstd");
        assert!(c["indexed_channels"].as_u64().unwrap() > 0, "{c}");
    }
    // rerun's Python SDK, for a chosen episode (the last): images, poses and scalars.
    let chosen = eps.last().unwrap();
    let id = format!("{}/{}", chosen.start.scene_id, chosen.start.episode_id);
    let py = python("read_rrd.py", &[run.rrd.to_str().unwrap(), &id]);
    assert_eq!(py["blueprint_views"], 12, "the blueprint's views");
    check_blueprint(&run.rrd, episodes);
    let recs = py["recordings"].as_array().unwrap();
    assert_eq!(recs.len(), episodes);
    assert!(
        recs.iter().all(|r| r["application_id"] == "zson_eval"),
        "one application id: {recs:?}"
    );
    let name = recs.iter().find(|r| r["id"] == id.as_str()).unwrap()["name"]
        .as_str()
        .unwrap()
        .to_string();
    let told = [
        chosen.start.scene_id.clone(),
        format!("ep {}", chosen.start.episode_id),
        chosen.start.goal.clone(),
        chosen.outcome.outcome.unwrap().to_string(),
    ];
    assert!(
        told.iter().all(|t| name.contains(t.as_str())),
        "recording name {name} should tell {told:?}"
    );
    // No wall-clock timeline: the same run gives the same file.
    assert_eq!(py["timelines"], serde_json::json!(["step"]));
    assert_eq!(
        py["reward_term_names"],
        serde_json::json!(zson_record::schema::REWARD_TERMS)
    );
    let goal_image = match &chosen.start.goal_image {
        Some(ImageData::Jpeg { bytes, .. } | ImageData::Png { bytes, .. }) => {
            Value::from(sha256_hex(bytes))
        }
        _ => Value::Null,
    };
    assert_eq!(py["goal_image_sha256"], goal_image, "the goal image");
    let n = chosen.steps.len();
    assert_eq!(py["steps"].as_array().unwrap().len(), n);
    let mut rooms_checked = 0;
    for (k, s) in chosen.steps.iter().enumerate() {
        let t = &py["translations"][k];
        assert!(
            close(t[0].as_f64().unwrap(), f64::from(s.position[0])),
            "x at {k}"
        );
        assert!(
            close(t[2].as_f64().unwrap(), f64::from(s.position[2])),
            "z at {k}"
        );
        let q = &py["rotations"][k];
        assert!(
            close(q[1].as_f64().unwrap(), f64::from(s.rotation[1])),
            "q at {k}"
        );
        assert!(close(
            py["reward"][k].as_f64().unwrap(),
            f64::from(s.reward)
        ));
        if s.distance_to_goal.is_finite() {
            assert!(close(
                py["distance_to_goal"][k].as_f64().unwrap(),
                f64::from(s.distance_to_goal)
            ));
        }
        if let Some(ImageData::Jpeg { bytes, .. }) = &s.rgb {
            assert_eq!(py["rgb_sizes"][k], bytes.len(), "image size at {k}");
        }
        if let Some(sim) = s.goal_similarity {
            assert!(close(
                py["goal_similarity"][k].as_f64().unwrap(),
                f64::from(sim)
            ));
        }
        for (i, term) in s.reward_terms.iter().enumerate() {
            assert!(
                close(py["reward_terms"][k][i].as_f64().unwrap(), f64::from(*term)),
                "reward term {i} at {k}"
            );
        }
        // An image goal has a heading, so an angle to it.
        if chosen.start.goal_rotation.is_some() {
            assert!(close(
                py["angle_to_goal"][k].as_f64().unwrap(),
                f64::from(s.angle_to_goal)
            ));
        } else {
            assert!(py["angle_to_goal"][k].is_null());
        }
        // The action log: the action, whether it collided, and the room it led to.
        match &s.action_name {
            Some(action) => {
                let line = py["actions"][k].as_str().unwrap();
                assert!(line.starts_with(action.as_str()), "{line}");
                assert_eq!(line.contains("(collided)"), s.collided, "{line}");
                if let Some(room) = &s.room {
                    assert!(line.ends_with(&format!(" · {room}")), "{line}");
                    rooms_checked += 1;
                }
            }
            None => assert!(py["actions"][k].is_null()),
        }
    }
    // Most actions lead into a room (a doorway is in none), so the room part of the log was
    // checked, not skipped.
    assert!(rooms_checked * 2 >= n, "{rooms_checked} rooms of {n} steps");
    // zson's converter gives the MCAP back as the .rrd zson-eval wrote: the same recordings,
    // and for the chosen episode the same steps, poses, rewards, actions and frames.
    let conv_dir = tempfile::tempdir().unwrap();
    let converted = conv_dir.path().join("from_mcap.rrd");
    let o = Command::new(ANALYZE)
        .args([
            "rrd",
            run.mcap.to_str().unwrap(),
            "--out",
            converted.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "zson-analyze rrd: {}", text(&o));
    let back = python("read_rrd.py", &[converted.to_str().unwrap(), &id]);
    assert_eq!(back["recordings"], py["recordings"]);
    for field in [
        "steps",
        "timelines",
        "rgb_sizes",
        "rgb_sha256",
        "translations",
        "rotations",
        "reward",
        "distance_to_goal",
        "reward_terms",
        "actions",
        "goal_image_sha256",
        "blueprint_views",
    ] {
        assert_eq!(back[field], py[field], "{field} of the converted MCAP");
    }
    check_blueprint(&converted, episodes);
    // `rerun mcap convert` turns the MCAP into images and transforms.
    let dir = tempfile::tempdir().unwrap();
    let conv = dir.path().join("conv.rrd");
    let (ok, out) = rerun(&[
        "mcap",
        "convert",
        run.mcap.to_str().unwrap(),
        "-o",
        conv.to_str().unwrap(),
    ]);
    assert!(ok, "rerun mcap convert: {out}");
    let (ok, stats) = rerun(&["rrd", "stats", conv.to_str().unwrap()]);
    assert!(ok, "{stats}");
    for needle in ["/camera/rgb", "EncodedImage:blob", "/tf", "Transform3D"] {
        assert!(
            stats.contains(needle),
            "converted MCAP lacks {needle}:\n{stats}"
        );
    }
}

#[test]
fn configuration_a_imagenav_with_depth_records_three_files_that_agree() {
    let dir = tempfile::tempdir().unwrap();
    let run = Run::new(dir.path(), "a");
    let o = run.eval(&[
        "--task",
        "imagenav",
        "--config",
        "A",
        "--agent",
        "random",
        // 21 over the 20 val houses: two a house, so most houses are logged once for two
        // episodes (check_files counts them).
        "--episodes",
        "21",
        "--max-steps",
        "40",
        "--depth",
    ]);
    let t = text(&o);
    for needle in ["a.rrd", "a.mcap", "episodes.parquet", "rerun"] {
        assert!(
            t.contains(needle),
            "the run does not say where {needle} is:\n{t}"
        );
    }
    check_files(&run, 21, true);
}

#[test]
fn configuration_b_objectnav_oracle_records_three_files_that_agree() {
    let dir = tempfile::tempdir().unwrap();
    let run = Run::new(dir.path(), "b");
    run.eval(&["--episodes", "2", "--agent", "oracle"]);
    check_files(&run, 2, false);
    let rows = read_table(&run.table()).unwrap();
    assert!(
        rows.iter()
            .all(|r| r.outcome.success == 1.0 && r.config == "B")
    );
}

const SMALL: [&str; 8] = [
    "--config",
    "A",
    "--agent",
    "random",
    "--episodes",
    "12",
    "--max-steps",
    "50",
];

#[test]
fn thread_count_changes_no_byte_of_any_file() {
    let dir = tempfile::tempdir().unwrap();
    let one = Run::new(dir.path(), "one");
    let two = Run::new(dir.path(), "two");
    let three = Run::new(dir.path(), "three");
    one.eval(&[&SMALL[..], &["--threads", "1"]].concat());
    two.eval(&[&SMALL[..], &["--threads", "2"]].concat());
    three.eval(&[&SMALL[..], &["--threads", "3"]].concat());
    let (a, b, c) = (one.bytes(), two.bytes(), three.bytes());
    for (i, name) in ["rrd", "mcap", "parquet"].iter().enumerate() {
        assert!(
            a[i] == b[i] && b[i] == c[i],
            "{name} differs with the thread count"
        );
    }
}

#[test]
fn shards_partition_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let full = Run::new(dir.path(), "full");
    full.eval(&SMALL);
    let mut got = BTreeMap::new();
    for k in 0..3 {
        let part = Run::new(dir.path(), &format!("part{k}"));
        part.eval(&[&SMALL[..], &["--shard", &format!("{k}/3")]].concat());
        for r in read_table(&part.table()).unwrap() {
            assert!(
                got.insert(r.run_index, r).is_none(),
                "an episode in two shards"
            );
        }
    }
    let want: BTreeMap<_, _> = read_table(&full.table())
        .unwrap()
        .into_iter()
        .map(|r| (r.run_index, r))
        .collect();
    assert_eq!(got, want);
}

/// How many episodes `read_mcap.py` read to their end.
fn complete_episodes(py: &Value) -> usize {
    py["episode"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "end")
        .count()
}

#[test]
fn a_killed_run_keeps_its_episodes_and_resume_finishes_it_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "--config",
        "B",
        "--agent",
        "random",
        "--episodes",
        "40",
        "--max-steps",
        "200",
        "--threads",
        "2",
    ];
    let full = Run::new(dir.path(), "full");
    full.eval(&args);
    let part = Run::new(dir.path(), "part");
    let mut child = Command::new(EVAL)
        .args(part.args(&args))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once a few episodes are in the table, while it is writing more.
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let done = read_table(&part.table()).map(|r| r.len()).unwrap_or(0);
        if done >= 3 || Instant::now() > deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let rows = read_table(&part.table()).unwrap();
    let n = rows.len();
    assert!((3..40).contains(&n), "killed after {n} episodes");
    assert!(
        !part.table().exists() && zson_record::table::parts_dir(&part.table()).is_dir(),
        "a killed run's table is its dataset folder"
    );
    // Every completed episode is readable in all three files.
    let mcap = read_episodes(&part.mcap, ReadOptions { images: true }).unwrap();
    assert!(mcap.len() >= n);
    for (e, r) in mcap.iter().zip(&rows) {
        assert_eq!(e.outcome, r.outcome);
    }
    let ends = complete_episodes(&python("read_mcap.py", &[part.mcap.to_str().unwrap()]));
    assert!(ends >= n, "python read {ends} complete episodes of {n}");
    let last = &rows[n - 1];
    let id = format!("{}/{}", last.scene_id, last.episode_id);
    let py = python("read_rrd.py", &[part.rrd.to_str().unwrap(), &id]);
    assert_eq!(
        py["steps"].as_array().unwrap().len() as u32,
        last.outcome.num_steps + 1,
        "the last completed episode is whole in the killed .rrd"
    );
    // Resume: the final files are those of the run that was never interrupted.
    part.eval(&[&args[..], &["--resume"]].concat());
    let (a, b) = (full.bytes(), part.bytes());
    for (i, name) in ["rrd", "mcap", "parquet"].iter().enumerate() {
        assert!(
            a[i] == b[i],
            "{name} after --resume differs from the uninterrupted run"
        );
    }
    assert!(!part.rrd.with_extension("rrd.resume").exists());
}

/// A writer killed while a chunk is open leaves the mcap writer's placeholder chunk header (its
/// length, sizes and CRC all ones) in the file. The kill above lands there only when its timing
/// falls inside a chunk; this makes that file on purpose and reads it with every reader.
#[test]
fn a_file_cut_inside_the_chunk_being_written_reads_back_in_rust_python_and_analyze() {
    let dir = tempfile::tempdir().unwrap();
    let run = Run::new(dir.path(), "run");
    run.eval(&["--config", "A", "--agent", "oracle", "--episodes", "3"]);
    let rows = read_table(&run.table()).unwrap();
    let mut bytes = std::fs::read(&run.mcap).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a finished file has a summary");
    let last = summary
        .chunk_indexes
        .iter()
        .max_by_key(|c| c.chunk_start_offset)
        .expect("chunks");
    let (at, len) = (last.chunk_start_offset as usize, last.chunk_length as usize);
    zson_record::fixture::unfinish_chunk(&mut bytes, at);
    let torn = dir.path().join("torn.mcap");
    std::fs::write(&torn, &bytes[..at + len / 2]).unwrap();
    let n = rows.len() - 1;

    let eps = read_episodes(&torn, ReadOptions { images: true }).unwrap();
    assert_eq!(eps.len(), n);
    for (e, r) in eps.iter().zip(&rows) {
        assert_eq!(e.outcome, r.outcome);
    }
    let py = python("read_mcap.py", &[torn.to_str().unwrap()]);
    assert_eq!(py["torn"], true, "{}", py["error"]);
    let ends = complete_episodes(&py);
    assert_eq!(ends, n, "python read {ends} complete episodes of {n}");
    let o = Command::new(ANALYZE)
        .args(["summary", torn.to_str().unwrap(), "--format", "json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("torn.mcap: cut short"), "{err}");
    let out: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(out["overall"]["success"]["n"], n, "{out}");
}

/// A finished run of `SMALL`, and a second one to cut back to an interrupted run's files, with
/// the second's table rows.
fn whole_and_cut(dir: &Path) -> (Run, Run, Vec<zson_record::table::EpisodeRow>) {
    let whole = Run::new(dir, "whole");
    whole.eval(&SMALL);
    let cut = Run::new(dir, "cut");
    cut.eval(&SMALL);
    let rows = read_table(&cut.table()).unwrap();
    (whole, cut, rows)
}

/// Where `--resume` keeps a recording while it copies it back.
fn aside(f: &Path) -> PathBuf {
    let mut a = f.as_os_str().to_owned();
    a.push(".resume");
    PathBuf::from(a)
}

#[test]
fn a_table_from_before_the_options_were_kept_still_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, cut, rows) = whole_and_cut(dir.path());
    // Five episodes done, in a table written as tables were before the run's options were
    // kept: no `zson:run`.
    zson_record::table::write_table(&cut.table(), &rows[..5]).unwrap();
    assert_eq!(zson_record::table::read_run(&cut.table()).unwrap(), None);
    cut.eval(&[&SMALL[..], &["--resume"]].concat());
    assert!(cut.bytes() == whole.bytes(), "the resumed files differ");
}

#[test]
fn a_resume_killed_while_copying_starts_again_from_the_copies() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, cut, rows) = whole_and_cut(dir.path());
    // What a resume killed while copying leaves: each recording moved aside to `.resume`, its
    // copy begun, and the table as it was (five episodes done).
    let options = zson_record::table::read_run(&whole.table())
        .unwrap()
        .unwrap();
    let mut w = zson_record::table::TableWriter::new(&cut.table()).with_run(options);
    w.start(rows[..5].to_vec()).unwrap();
    let table = cut.table_files();
    assert_eq!(table.len(), 1, "five rows are one part");
    for f in [&cut.rrd, &cut.mcap] {
        std::fs::rename(f, aside(f)).unwrap();
        let copied = std::fs::read(aside(f)).unwrap();
        std::fs::write(f, &copied[..copied.len() / 10]).unwrap();
    }
    // A resume that stops while copying (here: a copy holding too few episodes) leaves the
    // table as it found it, so that the next one starts from the copies again.
    let rrd_copy = std::fs::read(aside(&cut.rrd)).unwrap();
    std::fs::write(aside(&cut.rrd), &rrd_copy[..rrd_copy.len() / 20]).unwrap();
    let o = Command::new(EVAL)
        .args(cut.args(&[&SMALL[..], &["--resume"]].concat()))
        .output()
        .unwrap();
    assert!(!o.status.success(), "{}", text(&o));
    assert!(
        cut.table_files() == table,
        "the table changed: {}",
        text(&o)
    );
    std::fs::write(aside(&cut.rrd), &rrd_copy).unwrap();
    cut.eval(&[&SMALL[..], &["--resume"]].concat());
    assert!(cut.bytes() == whole.bytes(), "the resumed files differ");
    for f in [&cut.rrd, &cut.mcap] {
        assert!(!aside(f).exists(), "{} is left", aside(f).display());
    }
}

#[test]
fn a_damaged_table_is_refused_by_resume_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let run = Run::new(dir.path(), "r");
    run.eval(&SMALL);
    std::fs::write(run.table(), b"PAR1 not a table PAR1\n").unwrap();
    let o = Command::new(EVAL)
        .args(run.args(&[&SMALL[..], &["--resume"]].concat()))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let t = text(&o);
    let table = run.table().display().to_string();
    let error = t.lines().find(|l| l.starts_with("zson-eval: error:"));
    assert_eq!(
        error,
        Some(
            format!(
                "zson-eval: error: --resume: reading {table}: {table}: parquet: File out of \
                 specification: The file must end with PAR1"
            )
            .as_str()
        ),
        "{t}"
    );
    assert!(!t.contains("panicked"), "{t}");
}

#[test]
fn resume_refuses_another_runs_files() {
    let dir = tempfile::tempdir().unwrap();
    let run = Run::new(dir.path(), "r");
    run.eval(&SMALL);
    let files = [&run.rrd, &run.mcap, &run.table()];
    let before: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
    // Options that change the episodes, and options that change only what the files hold:
    // each is named, with its value then and now.
    assert_eq!(SMALL[6..], ["--max-steps", "50"]);
    for (extra, told) in [
        (
            &["--max-steps", "50", "--seed", "5"][..],
            &["--seed 0 then, 5 now"][..],
        ),
        (
            &[
                "--max-steps",
                "30",
                "--goal-encoder",
                "none",
                "--jpeg-quality",
                "50",
            ][..],
            &[
                "--max-steps 50 then, 30 now",
                "--goal-encoder zclip then, none now",
                "--jpeg-quality 85 then, 50 now",
            ][..],
        ),
    ] {
        let o = Command::new(EVAL)
            .args(run.args(&[&SMALL[..6], extra, &["--resume"]].concat()))
            .output()
            .unwrap();
        assert!(!o.status.success());
        let t = text(&o);
        assert!(
            t.contains("episodes.parquet") && t.contains("other options"),
            "{t}"
        );
        for needle in told {
            assert!(t.contains(needle), "{extra:?}: {t}");
        }
        assert!(!t.contains("panicked"));
        let after: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(f).unwrap()).collect();
        assert!(
            after == before,
            "{extra:?}: a refused resume changed the files"
        );
    }
}

#[test]
fn bad_recording_flags_fail_before_any_episode() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    for (args, needle) in [
        (vec!["--mcap", "x.rrd"], "--mcap x.rrd"),
        (vec!["--mcap", "/proc/zson/x.mcap"], "/proc/zson/x.mcap"),
        (vec!["--shard", "3/3"], "--shard 3/3"),
        (vec!["--shard", "a/b"], "--shard a/b"),
        (vec!["--threads", "0"], "--threads 0"),
        (vec!["--goal-encoder", "clip9"], "--goal-encoder clip9"),
    ] {
        let mut a = args.clone();
        a.extend(["--out", out, "--episodes", "1"]);
        let o = Command::new(EVAL).args(&a).output().unwrap();
        assert!(!o.status.success(), "{args:?} should fail");
        let t = text(&o);
        assert!(
            t.contains(needle) && !t.contains("panicked"),
            "{args:?}: {t}"
        );
        assert!(
            !dir.path().join("episodes.parquet").exists(),
            "{args:?} left a table"
        );
    }
}

#[test]
fn raw_rgb_is_recorded_as_raw_images_in_both_formats() {
    let dir = tempfile::tempdir().unwrap();
    let run = Run::new(dir.path(), "raw");
    run.eval(&[
        "--config",
        "A",
        "--agent",
        "random",
        "--episodes",
        "1",
        "--max-steps",
        "10",
        "--raw-rgb",
    ]);
    let (ok, out) = rerun(&["rrd", "verify", run.rrd.to_str().unwrap()]);
    assert!(ok, "{out}");
    let eps = read_episodes(&run.mcap, ReadOptions { images: true }).unwrap();
    for s in &eps[0].steps {
        match &s.rgb {
            Some(ImageData::Rgb {
                width,
                height,
                pixels,
            }) => assert_eq!(pixels.len() as u32, width * height * 3),
            other => panic!("expected raw RGB, got {other:?}"),
        }
    }
    let py = python("read_mcap.py", &[run.mcap.to_str().unwrap()]);
    assert_eq!(
        py["topics"]["/camera/rgb_raw"]["schema"],
        "foxglove.RawImage"
    );
    let img = py["images"]
        .as_array()
        .unwrap()
        .iter()
        .find(|i| i["topic"] == "/camera/rgb_raw")
        .unwrap()
        .clone();
    assert_eq!(img["format"], "rgb8");
    assert_eq!(img["bytes"], 128 * 128 * 3);
}

/// A run's table in progress, a dataset folder of several part files, reads back in Python's
/// polars, pyarrow and pandas, which researchers read it with, as one table of the rows pushed;
/// so does the file it is compacted into.
#[test]
fn a_table_in_progress_and_finished_reads_back_in_python() {
    use zson_record::fixture;
    use zson_record::table::{EpisodeRow, PART_ROWS, TableWriter, parts_dir};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("episodes.parquet");
    let ep = fixture::episode("synth/val/0", 0, 3);
    let n = 3 * PART_ROWS + 17;
    let rows: Vec<EpisodeRow> = (0..n)
        .map(|i| {
            let mut r = EpisodeRow::of(&ep, i as u64);
            r.scene_id = format!("synth/val/{}", i % 20);
            r.episode_id = i.to_string();
            r.outcome.scene_id = r.scene_id.clone();
            r.outcome.episode_id = r.episode_id.clone();
            r.outcome.spl = (i % 97) as f32 / 97.0;
            r
        })
        .collect();
    let mut w = TableWriter::new(&path).with_run("{}");
    w.start(Vec::new()).unwrap();
    for r in &rows {
        w.push(r.clone()).unwrap();
    }
    let read = |p: &Path| -> Value {
        let env = PythonEnv::locate();
        let mut cmd = env.python().expect("the project's Python");
        cmd.arg("-c")
            .arg(concat!(
                "import json, sys, pathlib, polars as pl, pyarrow.parquet as pq, pandas as pd\n",
                "p = pathlib.Path(sys.argv[1])\n",
                "t = pq.read_table(p)\n",
                "d = pl.read_parquet(p / '*.parquet' if p.is_dir() else p)\n",
                "f = pd.read_parquet(p)\n",
                "print(json.dumps({'files': len(list(p.glob('*'))) if p.is_dir() else 1,\n",
                "  'arrow_rows': t.num_rows, 'polars_rows': d.height, 'pandas_rows': len(f),\n",
                "  'episode_ids': d['episode_id'].to_list(),\n",
                "  'arrow_scenes': t.column('scene_id').to_pylist(),\n",
                "  'pandas_ids': [int(i) for i in f['run_index']],\n",
                "  'spl_sum': float(d['spl'].sum()), 'arrow_spl_sum': float(sum(t.column('spl').to_pylist())),\n",
                "  'pandas_spl_sum': float(f['spl'].sum())}))\n",
            ))
            .arg(p);
        let (ok, out, err) = PythonEnv::run(cmd, "python").expect("python runs");
        assert!(ok, "python could not read {}:\n{err}", p.display());
        serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"))
    };
    let check = |py: &Value, files: usize| {
        assert_eq!(py["files"], files, "{py}");
        for key in ["arrow_rows", "polars_rows", "pandas_rows"] {
            assert_eq!(py[key], n, "{key}");
        }
        let ids: Vec<String> = rows.iter().map(|r| r.episode_id.clone()).collect();
        assert_eq!(py["episode_ids"], serde_json::json!(ids));
        let scenes: Vec<String> = rows.iter().map(|r| r.scene_id.clone()).collect();
        assert_eq!(py["arrow_scenes"], serde_json::json!(scenes));
        assert_eq!(
            py["pandas_ids"],
            serde_json::json!((0..n).collect::<Vec<_>>())
        );
        let spl: f64 = rows.iter().map(|r| f64::from(r.outcome.spl)).sum();
        for key in ["spl_sum", "arrow_spl_sum", "pandas_spl_sum"] {
            assert!(
                close(py[key].as_f64().unwrap(), spl),
                "{key} {} vs {spl}",
                py[key]
            );
        }
    };
    check(&read(&parts_dir(&path)), 4);
    w.finish().unwrap();
    assert!(!parts_dir(&path).exists());
    check(&read(&path), 1);
    assert!(
        read_table(&path).unwrap() == rows,
        "the Rust reader gives the rows back"
    );
}

/// Every `/step` and `/episode` field as Python's `mcap` reader decodes it, against the values
/// the simulator gives when the episode is played again from its start with the recorded actions
/// (an independent path: no zson reader or writer in between).
#[test]
fn python_reads_every_step_field_the_simulator_produced() {
    use zson::eval::{EvalOptions, plan};
    use zson_sim::config::AgentConfig;
    use zson_sim::dataset::TaskKind;
    use zson_sim::generator::SceneGenerator;
    use zson_sim::geometry::SceneGeometry;
    use zson_sim::motion::Action;
    use zson_sim::render::Outputs;
    use zson_sim::task::Env;

    let dir = tempfile::tempdir().unwrap();
    let run = Run::new(dir.path(), "replay");
    // The random agent's short episodes, some of which collide.
    run.eval(&[
        "--episodes",
        "20",
        "--agent",
        "random",
        "--config",
        "B",
        "--max-steps",
        "60",
    ]);
    let py = python("read_mcap.py", &[run.mcap.to_str().unwrap()]);
    // The same episodes as rerun's SDK reads them from the .rrd.
    let rrd = python("read_rrd.py", &[run.rrd.to_str().unwrap(), "--all"]);
    let steps = py["step"].as_array().unwrap();
    let starts: Vec<&Value> = py["episode"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "start")
        .collect();
    let ends: Vec<&Value> = py["episode"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "end")
        .collect();
    let opts = EvalOptions {
        agent: "random".into(),
        max_steps: 60,
        jpeg_quality: 90,
        goal_encoder: None,
        ..EvalOptions::new(TaskKind::ObjectNav, AgentConfig::B, 20)
    };
    let planned = plan(&opts).unwrap();
    assert_eq!((planned.len(), starts.len(), ends.len()), (20, 20, 20));
    let near = |v: &Value, x: f32, what: &str| {
        let got = v.as_f64().unwrap_or_else(|| panic!("{what}: {v}"));
        assert!(
            close(got, f64::from(x)),
            "{what}: Python {got}, simulator {x}"
        );
    };
    let (mut collided, mut rooms, mut visible) = (0, 0, 0);
    let mut at = 0;
    for ((p, start), end) in planned.iter().zip(&starts).zip(&ends) {
        let ep = &p.episode;
        assert_eq!(start["scene_id"], ep.scene_id.as_str());
        assert_eq!(start["episode_id"], ep.episode_id.as_str());
        near(
            &start["geodesic_distance"],
            ep.geodesic_distance,
            "geodesic_distance",
        );
        let scene = SceneGenerator::new()
            .from_scene_id(&ep.scene_id)
            .unwrap()
            .unwrap();
        let geo = std::sync::Arc::new(SceneGeometry::new(scene).unwrap());
        let outputs = Outputs {
            rgb: false,
            depth: false,
            semantic: true,
        };
        let mut env = Env::new(geo, AgentConfig::B, Some(outputs));
        env.max_steps = 60;
        let obs = env.reset(ep).unwrap();
        let rr = &rrd["episodes"][format!("{}/{}", ep.scene_id, ep.episode_id)];
        assert!(
            rr.is_object(),
            "no recording for {} ep {}",
            ep.scene_id,
            ep.episode_id
        );
        let mut row = 0usize; // the .rrd's row for the step (its steps are sorted, from 0)
        assert_eq!(rr["steps"][0], 0);
        // The agent's entity is where its camera is: at the camera's height above its position.
        let mount = AgentConfig::B.camera.mount_height;
        let at_camera = |p: [f32; 3]| [p[0], p[1] + mount, p[2]];
        for k in 0..3 {
            near(
                &rr["translations"][0][k],
                at_camera(obs.position)[k],
                "rrd position at reset",
            );
        }
        let first = &steps[at];
        assert_eq!(first["step"], 0);
        assert!(first["action"].is_null() && first["action_name"].is_null());
        for k in 0..3 {
            near(&first["position"][k], obs.position[k], "position at reset");
            near(
                &start["start_position"][k],
                obs.position[k],
                "start_position",
            );
        }
        at += 1;
        loop {
            let s = &steps[at];
            let key = format!("{} ep {} step {}", ep.scene_id, ep.episode_id, s["step"]);
            assert_eq!(s["scene_id"], ep.scene_id.as_str(), "{key}");
            assert_eq!(s["episode_id"], ep.episode_id.as_str(), "{key}");
            let action = Action::from_id(s["action"].as_u64().unwrap() as u8).unwrap();
            assert_eq!(s["action_name"], action.name(), "{key}");
            let r = env.step(action).unwrap();
            assert_eq!(s["step"], r.info.num_steps, "{key}");
            for k in 0..3 {
                near(
                    &s["position"][k],
                    r.observation.position[k],
                    &format!("{key} position"),
                );
            }
            for k in 0..4 {
                near(
                    &s["rotation"][k],
                    r.observation.rotation[k],
                    &format!("{key} rotation"),
                );
            }
            near(&s["reward"], r.reward, &format!("{key} reward"));
            // The terms by name, in the order recordings list them (written out here, not
            // taken from the simulator's own order).
            let t = &r.info.reward_terms;
            let terms = [
                t.success,
                t.angle_success,
                t.progress,
                t.angle_progress,
                t.slack,
            ];
            for (i, x) in terms.into_iter().enumerate() {
                near(&s["reward_terms"][i], x, &format!("{key} reward term {i}"));
            }
            near(
                &s["distance_to_goal"],
                r.info.distance_to_goal,
                &format!("{key} distance"),
            );
            near(
                &s["angle_to_goal"],
                r.info.angle_to_goal,
                &format!("{key} angle"),
            );
            assert_eq!(s["collided"], r.info.collided, "{key}");
            assert_eq!(s["room"].as_str(), r.info.room.map(|x| x.name()), "{key}");
            match r.info.goal_visible {
                Some(g) => near(&s["goal_visible"], g, &format!("{key} goal_visible")),
                None => assert!(s["goal_visible"].is_null(), "{key}"),
            }
            // The goal's share of the view, counted here from the semantic pixels and the goal's
            // instances (the simulator counts with its own lookup table).
            if let zson_sim::task::Goal::Object(g) = &ep.goal {
                let ids: Vec<u16> = g
                    .object_ids()
                    .map(|i| env.geometry().object_semantic_id(i as usize))
                    .collect();
                let sem = &r.observation.frame.semantic;
                let n = sem.iter().filter(|id| ids.contains(id)).count();
                near(
                    &s["goal_visible"],
                    n as f32 / sem.len() as f32,
                    &format!("{key} goal_visible counted"),
                );
            }
            // rerun's SDK on the .rrd: the same step, read from its own entities.
            row += 1;
            assert_eq!(rr["steps"][row], r.info.num_steps, "{key} rrd step");
            for k in 0..3 {
                near(
                    &rr["translations"][row][k],
                    at_camera(r.observation.position)[k],
                    &format!("{key} rrd position"),
                );
            }
            for k in 0..4 {
                near(
                    &rr["rotations"][row][k],
                    r.observation.rotation[k],
                    &format!("{key} rrd rotation"),
                );
            }
            near(&rr["reward"][row], r.reward, &format!("{key} rrd reward"));
            for (i, x) in terms.into_iter().enumerate() {
                near(
                    &rr["reward_terms"][row][i],
                    x,
                    &format!("{key} rrd reward term {i}"),
                );
            }
            if r.info.distance_to_goal.is_finite() {
                near(
                    &rr["distance_to_goal"][row],
                    r.info.distance_to_goal,
                    &format!("{key} rrd distance"),
                );
            }
            match r.info.goal_visible {
                Some(g) => near(
                    &rr["goal_visible"][row],
                    g,
                    &format!("{key} rrd goal_visible"),
                ),
                None => assert!(rr["goal_visible"][row].is_null(), "{key}"),
            }
            // The action log line: the action, "(collided)" when it did, the room it led to.
            let line = rr["actions"][row]
                .as_str()
                .unwrap_or_else(|| panic!("{key}: no action logged"));
            let want = format!(
                "{}{}{}",
                action.name(),
                if r.info.collided { " (collided)" } else { "" },
                r.info
                    .room
                    .map_or(String::new(), |x| format!(" · {}", x.name()))
            );
            assert_eq!(line, want, "{key} rrd action log");
            // The random agent draws each of the four actions with probability 1/4, and has no
            // value estimate.
            assert_eq!(
                rr["action_probs"][row],
                serde_json::json!([0.25, 0.25, 0.25, 0.25]),
                "{key}"
            );
            assert!(rr["value"][row].is_null(), "{key}");
            collided += usize::from(r.info.collided);
            rooms += usize::from(r.info.room.is_some());
            visible += usize::from(r.info.goal_visible.is_some_and(|g| g > 0.0));
            at += 1;
            if r.done() {
                for (field, x) in [
                    ("success", r.info.success as u8 as f32),
                    ("spl", r.info.spl),
                    ("soft_spl", r.info.soft_spl),
                    ("path_length", r.info.path_length),
                ] {
                    near(&end[field], x, &format!("{key} end {field}"));
                }
                assert_eq!(end["num_steps"], r.info.num_steps);
                assert_eq!(end["collisions.count"], r.info.collisions);
                assert_eq!(
                    rr["steps"].as_array().unwrap().len(),
                    row + 1,
                    "{key}: rrd rows"
                );
                break;
            }
        }
    }
    assert_eq!(at, steps.len(), "every /step message was an episode's");
    // The fields were exercised, not only equal when empty.
    assert!(
        collided > 0 && rooms > 0 && visible > 0,
        "{collided} collisions, {rooms} rooms, {visible} steps seeing the goal"
    );
}
