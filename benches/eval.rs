//! The main job's speed: the random and oracle agents at configuration A (ImageNav, 128×128), one or two threads,
//! without recording and recording to the `.rrd`, the `.mcap` and the table. Throughput is in
//! steps (observations recorded); episode setup (house, navigable area, as much of the goal's
//! distance field as the episode reads) is part of every episode, as in a real run, but building
//! the episode list is not. A second group times whole runs, the episode list included. The JPEG
//! of recorded frames is `benches/jpeg.rs`; the `.rrd`, MCAP and table writers are in
//! `crates/record/benches/`.
//!
//! A third group is the README's main job at its scale for the recording-cost target: the oracle
//! on 200 ObjectNav episodes at configuration B (640×480) on two threads, unrecorded and
//! recording all three files, beside what a recorded step adds, measured in the same run on one
//! core: the renderer's frame with only the semantic pixels the unrecorded run needs, with RGB
//! too (what a recorded run renders), with depth too (the renderer's ceiling), and the JPEG of an
//! RGB frame.
//!
//! `cargo bench --profile dev --bench eval` (`-- main_job` for the third group alone)

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use zson::eval::{self, EvalOptions};
use zson_record::schema::ImageData;
use zson_sim::config::AgentConfig;
use zson_sim::dataset::{TaskKind, load_scene};
use zson_sim::generator::SceneGenerator;
use zson_sim::geom::Vec2;
use zson_sim::geometry::SceneGeometry;
use zson_sim::render::{Frame, Outputs, Renderer};

fn options(dir: &std::path::Path, agent: &str, record: bool, threads: usize) -> EvalOptions {
    EvalOptions {
        agent: agent.into(),
        threads,
        record: record.then(|| dir.join("bench.rrd")),
        mcap: record.then(|| dir.join("bench.mcap")),
        out: record.then(|| dir.to_path_buf()),
        // The figures measure the simulator and the sinks, as they did before zclip became the
        // default: concept's similarity costs next to nothing, zclip's a network pass a step.
        goal_encoder: Some("concept".into()),
        ..EvalOptions::new(TaskKind::ImageNav, AgentConfig::A, 40)
    }
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let mut g = c.benchmark_group("eval_random_config_a");
    g.sample_size(10);
    // The random agent stops after four steps on average, so its episodes are mostly setup;
    // the oracle's (about 58 steps) show the per-step cost of recording.
    // Both cores of the 2-core machine: the files are the same for any thread count.
    for (agent, name, record, threads) in [
        ("random", "random/no_recording", false, 1),
        ("random", "random/rrd_mcap_parquet", true, 1),
        ("random", "random/rrd_mcap_parquet_2_threads", true, 2),
        ("oracle", "oracle/no_recording", false, 1),
        ("oracle", "oracle/rrd_mcap_parquet", true, 1),
        ("oracle", "oracle/rrd_mcap_parquet_2_threads", true, 2),
    ] {
        let opts = options(dir.path(), agent, record, threads);
        let plan = eval::plan(&opts).expect("the plan");
        let results = eval::run_planned(&opts, &plan, |_| {}).expect("a run");
        let steps: u64 = results
            .iter()
            .map(|r| u64::from(r.outcome.num_steps) + 1)
            .sum();
        if record && threads == 1 {
            let bytes: u64 = ["bench.rrd", "bench.mcap", "episodes.parquet"]
                .iter()
                .map(|f| std::fs::metadata(dir.path().join(f)).map_or(0, |m| m.len()))
                .sum();
            eprintln!(
                "{agent}: {} episodes, {steps} steps; files {:.1} KB/step in all",
                results.len(),
                bytes as f64 / 1000.0 / steps as f64
            );
        }
        g.throughput(Throughput::Elements(steps));
        g.bench_function(name, |b| {
            b.iter(|| eval::run_planned(&opts, &plan, |_| {}).expect("a run"))
        });
    }
    g.finish();

    // What `zson-eval` does from its start: generating the episode list (on the run's threads)
    // and running it, 100 episodes (five a house), recording both formats on two threads.
    let mut g = c.benchmark_group("eval_whole_run_config_a");
    g.sample_size(10);
    let mut opts = options(dir.path(), "random", true, 2);
    opts.episodes = 100;
    let steps: u64 = eval::run(&opts, |_| {})
        .expect("a run")
        .iter()
        .map(|r| u64::from(r.outcome.num_steps) + 1)
        .sum();
    eprintln!("whole run: 100 episodes, {steps} steps");
    g.throughput(Throughput::Elements(steps));
    g.bench_function("random/plan_and_run_rrd_mcap_parquet_2_threads", |b| {
        b.iter(|| eval::run(&opts, |_| {}).expect("a run"))
    });
    g.finish();
}

/// The README's main job (`./zson eval --record … --mcap …`) over 200 episodes, and the parts of
/// a recorded step, in one run.
fn main_job(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let job = |record: bool| EvalOptions {
        threads: 2,
        record: record.then(|| dir.path().join("main.rrd")),
        mcap: record.then(|| dir.path().join("main.mcap")),
        out: record.then(|| dir.path().to_path_buf()),
        // As in `options`: the simulator and the sinks, not the goal encoder.
        goal_encoder: Some("concept".into()),
        ..EvalOptions::new(TaskKind::ObjectNav, AgentConfig::B, 200)
    };
    let plan = eval::plan(&job(false)).expect("the plan");
    let mut g = c.benchmark_group("main_job_config_b");
    g.sample_size(10);
    for (name, record) in [
        ("oracle_200_episodes/no_recording", false),
        ("oracle_200_episodes/rrd_mcap_parquet", true),
    ] {
        let opts = job(record);
        let steps: u64 = eval::run_planned(&opts, &plan, |_| {})
            .expect("a run")
            .iter()
            .map(|r| u64::from(r.outcome.num_steps) + 1)
            .sum();
        eprintln!("{name}: {} episodes, {steps} steps", plan.len());
        g.throughput(Throughput::Elements(steps));
        g.bench_function(name, |b| {
            b.iter(|| eval::run_planned(&opts, &plan, |_| {}).expect("a run"))
        });
    }
    // One frame from each of the first 20 episodes' starts, as the run renders them.
    let generator = SceneGenerator::new();
    let starts: Vec<(SceneGeometry, Vec2, f32)> = plan
        .iter()
        .take(20)
        .map(|p| {
            let scene = load_scene(&p.episode.scene_id, None, &generator).expect("a val house");
            let geo = SceneGeometry::new(scene).expect("its geometry");
            let start = Vec2::from(p.episode.start_position);
            (geo, start, p.episode.start_heading)
        })
        .collect();
    let cam = AgentConfig::B.camera;
    let semantic = Outputs {
        rgb: false,
        depth: false,
        semantic: true,
    };
    let rgb_semantic = Outputs {
        rgb: true,
        ..semantic
    };
    g.throughput(Throughput::Elements(starts.len() as u64));
    for (name, outputs) in [
        ("render_semantic", semantic),
        ("render_rgb_semantic", rgb_semantic),
        ("render_rgb_depth_semantic", Outputs::ALL),
    ] {
        let mut r = Renderer::new();
        let mut f = Frame::default();
        g.bench_function(name, |b| {
            b.iter(|| {
                for (geo, p, h) in &starts {
                    r.render(geo, &cam, *p, *h, outputs, &mut f);
                    black_box(&f.semantic);
                }
            })
        });
    }
    let mut r = Renderer::new();
    let frames: Vec<Frame> = starts
        .iter()
        .map(|(geo, p, h)| {
            let mut f = Frame::default();
            r.render(geo, &cam, *p, *h, Outputs::RGB, &mut f);
            f
        })
        .collect();
    g.bench_function("jpeg_rgb_q85", |b| {
        b.iter(|| {
            for f in &frames {
                let q = eval::DEFAULT_JPEG_QUALITY;
                let (w, h) = (f.width as u32, f.height as u32);
                black_box(ImageData::jpeg_from_rgb(w, h, &f.rgb, q).expect("a JPEG"));
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench, main_job);
criterion_main!(benches);
