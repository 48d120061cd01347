//! JPEG of recorded frames, zson's encoder against Pillow's libjpeg-turbo on the same frames in
//! the same run: the views from the goal poses of a 20-episode val ImageNav plan, rendered as a
//! run renders them, at configuration A (128×128) and B (640×480). Quality 85 (zson's
//! `--jpeg-quality` default, 4:2:0) and 90 (4:4:4 and 4:2:0). Pillow runs in the project's Python
//! (`scripts/jpeg_pillow.py`, timed inside Python: `frombytes` and `save` to memory a frame).
//!
//! `cargo bench --workspace --profile dev --bench jpeg`

use std::path::Path;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use zson::eval::{self, EvalOptions};
use zson_agent::encoder::goal_view;
use zson_record::schema::ImageData;
use zson_record::tools::PythonEnv;
use zson_sim::config::AgentConfig;
use zson_sim::dataset::{TaskKind, load_scene};
use zson_sim::generator::SceneGenerator;
use zson_sim::geometry::SceneGeometry;
use zson_sim::render::Frame;
use zson_sim::task::Goal;

/// The goal views of a 20-episode val ImageNav plan at `config`.
fn frames(config: AgentConfig) -> Vec<Frame> {
    let opts = EvalOptions {
        agent: "random".into(),
        goal_encoder: None,
        ..EvalOptions::new(TaskKind::ImageNav, config, 20)
    };
    let generator = SceneGenerator::new();
    eval::plan(&opts)
        .expect("the plan")
        .iter()
        .map(|p| {
            let scene = load_scene(&p.episode.scene_id, None, &generator).expect("a val house");
            let geo = SceneGeometry::new(scene).expect("its geometry");
            let Goal::Image { position, heading } = p.episode.goal else {
                panic!("ImageNav episodes have image goals");
            };
            goal_view(&geo, &config.camera, position, heading)
        })
        .collect()
}

/// Pillow's time for `iters` passes over the frames in `raw` (scripts/jpeg_pillow.py).
fn pillow(raw: &Path, f: &Frame, quality: u8, subsampling: u8, iters: u64) -> Duration {
    let env = PythonEnv::locate();
    let mut cmd = env.python().expect("the project's Python");
    cmd.arg(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scripts/jpeg_pillow.py"
    ))
    .arg(raw)
    .args([f.width, f.height].map(|v| v.to_string()))
    .args([quality, subsampling].map(|v| v.to_string()))
    .arg(iters.to_string());
    let (ok, out, err) = PythonEnv::run(cmd, "python").expect("python runs");
    assert!(ok, "jpeg_pillow.py: {err}");
    let ns: u64 = out
        .split_whitespace()
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("jpeg_pillow.py printed {out:?}"));
    Duration::from_nanos(ns)
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    for (name, config) in [
        ("config_a_128x128", AgentConfig::A),
        ("config_b_640x480", AgentConfig::B),
    ] {
        let frames = frames(config);
        let raw = dir.path().join(format!("{name}.rgb"));
        let bytes: Vec<u8> = frames.iter().flat_map(|f| f.rgb.iter().copied()).collect();
        std::fs::write(&raw, bytes).expect("the frames");
        let mut g = c.benchmark_group(format!("jpeg_{name}"));
        g.throughput(Throughput::Elements(frames.len() as u64));
        for quality in [85u8, 90] {
            g.bench_function(BenchmarkId::new("zson", quality), |b| {
                b.iter(|| {
                    for f in &frames {
                        let jpeg = ImageData::jpeg_from_rgb(
                            f.width as u32,
                            f.height as u32,
                            &f.rgb,
                            quality,
                        );
                        std::hint::black_box(jpeg.expect("a JPEG"));
                    }
                })
            });
        }
        // Pillow at the subsampling zson's encoder uses for each quality (4:2:0 below 90, 4:4:4 at
        // 90), and at its own default, 4:2:0, for 90.
        for (label, quality, subsampling) in
            [("85_420", 85, 2), ("90_444", 90, 0), ("90_420", 90, 2)]
        {
            g.bench_function(BenchmarkId::new("pillow", label), |b| {
                b.iter_custom(|iters| pillow(&raw, &frames[0], quality, subsampling, iters))
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
