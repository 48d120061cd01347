//! zson-analyze's speed targets: the summary with intervals over 1,000,000 episode rows, the
//! failure taxonomy over 10 million step rows, and reading steps from an MCAP file.
//!
//! `cargo bench --workspace --profile dev --bench analysis`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use zson_analysis::failures::classify;
use zson_analysis::stats::Resampling;
use zson_analysis::summary::summarize;
use zson_record::fixture;
use zson_record::mcap::McapWriter;
use zson_record::mcap::{McapEpisodes, ReadOptions};
use zson_record::schema::EpisodeRecord;
use zson_record::table::{EpisodeRow, to_frame};

/// Episode `n` with `steps` steps on a seeded random walk in a 10 m square, no images.
fn walk(n: u32, steps: u32) -> EpisodeRecord {
    let mut ep = fixture::episode("synth/val/0", n, 1);
    let proto = ep.steps[0].clone();
    let mut s = u64::from(n).wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let (mut x, mut z, mut d) = (5.0f32, 5.0f32, 8.0f32);
    ep.steps = (0..steps)
        .map(|k| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let a = (s % 4) as u8;
            let (dx, dz) =
                [(0.25, 0.0), (-0.25, 0.0), (0.0, 0.25), (0.0, -0.25)][(s >> 8) as usize % 4];
            x = (x + dx).clamp(0.0, 10.0);
            z = (z + dz).clamp(0.0, 10.0);
            d = (d + if s & 1 == 0 { 0.1 } else { -0.1 }).max(0.0);
            let mut st = proto.clone();
            st.step = k + 1;
            st.action = Some(a);
            st.position = [x, 0.0, z];
            st.distance_to_goal = d;
            st.collided = s % 7 == 0;
            st.goal_visible = Some(if s % 11 == 0 { 0.05 } else { 0.0 });
            st.rgb = None;
            st.depth = None;
            st
        })
        .collect();
    ep.outcome.success = 0.0;
    ep.outcome.outcome = Some(zson_sim::task::Outcome::StepLimit);
    ep
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("analysis");
    g.sample_size(10);

    // Each benchmark builds its data inside its closure, which criterion calls only when the
    // benchmark is selected (`-- mcap` runs the MCAP one alone).
    g.throughput(Throughput::Elements(1_000_000));
    g.bench_function("summary_1m_episode_rows", |b| {
        let base = EpisodeRow::of(&fixture::episode("synth/val/0", 0, 1), 0);
        let cats = ["chair", "bed", "plant", "toilet", "tv_monitor", "sofa"];
        let rows: Vec<EpisodeRow> = (0..1_000_000u64)
            .map(|i| {
                let mut r = base.clone();
                r.episode_id = i.to_string();
                r.goal_category = Some(cats[(i % 6) as usize].into());
                r.outcome.success = f32::from(u8::from(i % 3 == 0));
                r.outcome.spl = (i % 100) as f32 / 100.0 * r.outcome.success;
                r.geodesic_distance = 1.0 + (i % 90) as f32 / 10.0;
                r
            })
            .collect();
        let df = to_frame(&rows).expect("frame");
        drop(rows);
        b.iter(|| summarize(&df, Some("goal_category"), 0, Resampling::default()).expect("summary"))
    });

    // 10 million step rows: 20,000 episodes of 500 steps.
    g.throughput(Throughput::Elements(10_000_000));
    g.bench_function("taxonomy_10m_step_rows", |b| {
        let eps: Vec<EpisodeRecord> = (0..20_000).map(|n| walk(n, 500)).collect();
        b.iter(|| eps.iter().filter_map(classify).count())
    });

    // Reading 100,000 steps (200 episodes) from an MCAP file.
    g.throughput(Throughput::Elements(100_000));
    g.bench_function("mcap_read_100k_steps", |b| {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("steps.mcap");
        let mut w = McapWriter::create(&path).expect("mcap");
        for n in 0..200 {
            w.write(&walk(n, 500)).expect("write");
        }
        w.finish().expect("finish");
        b.iter(|| {
            let mut r = McapEpisodes::open(&path, ReadOptions { images: false }).expect("open");
            let mut n = 0usize;
            while let Some(ep) = r.next_episode().expect("episode") {
                n += ep.steps.len();
            }
            n
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
