//! The main job's speed: the random and oracle agents at configuration A (ImageNav, 128×128), one or two threads,
//! without recording and recording to the `.rrd`, the `.mcap` and the table. Throughput is in
//! steps (observations recorded); episode setup (house, navigable area, as much of the goal's
//! distance field as the episode reads) is part of every episode, as in a real run, but building
//! the episode list is not. A second group times whole runs, the episode list included. The JPEG
//! of recorded frames is `benches/jpeg.rs`; the `.rrd`, MCAP and table writers are in
//! `crates/record/benches/`.
//!
//! `cargo bench --profile dev --bench eval`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use zson::eval::{self, EvalOptions};
use zson_sim::config::AgentConfig;
use zson_sim::dataset::TaskKind;

fn options(dir: &std::path::Path, agent: &str, record: bool, threads: usize) -> EvalOptions {
    EvalOptions {
        agent: agent.into(),
        threads,
        record: record.then(|| dir.join("bench.rrd")),
        mcap: record.then(|| dir.join("bench.mcap")),
        out: record.then(|| dir.to_path_buf()),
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

criterion_group!(benches, bench);
criterion_main!(benches);
