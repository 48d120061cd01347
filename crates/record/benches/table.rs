//! The episode table of a run: a whole run of 2,000 episodes (each row pushed, rewriting its part
//! file, then the parts compacted into `episodes.parquet`) for parts of 16, 64 ([`PART_ROWS`])
//! and 256 rows; against it, polars' writer rewriting the whole table after every episode, the
//! simplest public path. Then one part file of 32 rows under each of the writer's options, where
//! a push's time goes.
//!
//! `cargo bench --workspace --profile dev --bench table`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use polars::prelude::{ParquetCompression, ParquetWriter, StatisticsOptions};
use zson_record::fixture;
use zson_record::table::{EpisodeRow, PART_ROWS, TableWriter, to_frame};

fn rows(n: usize) -> Vec<EpisodeRow> {
    // One recorded episode's row, varied: the rows are what matters, not the steps.
    let ep = fixture::episode("synth/val/0", 0, 3);
    (0..n)
        .map(|i| {
            let mut row = EpisodeRow::of(&ep, i as u64);
            row.scene_id = format!("synth/val/{}", i % 20);
            row.episode_id = i.to_string();
            row.outcome.spl = (i % 97) as f32 / 97.0;
            row
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let path = dir.path().join("episodes.parquet");
    let mut g = c.benchmark_group("table");
    g.sample_size(20);
    let all = rows(2_000);
    g.sample_size(10);
    for part in [16usize, PART_ROWS, 256] {
        g.bench_with_input(
            BenchmarkId::new("a_run_of_2000_rows", part),
            &all,
            |b, all| {
                b.iter(|| {
                    let mut w = TableWriter::with_part_rows(&path, part);
                    w.start(Vec::new()).expect("a table");
                    for r in all {
                        w.push(r.clone()).expect("a push");
                    }
                    w.finish().expect("the table");
                })
            },
        );
    }
    g.bench_function("a_run_of_2000_rows_polars_rewrite", |b| {
        b.iter(|| {
            for k in 1..=all.len() {
                let mut df = to_frame(&all[..k]).expect("a frame");
                let f = std::fs::File::create(&path).expect("a file");
                ParquetWriter::new(f)
                    .finish(&mut df)
                    .expect("a parquet file");
            }
        })
    });
    // One part of 32 rows by polars' writer under each option: what a push costs is here.
    let part = rows(32);
    type Out = std::io::BufWriter<std::fs::File>;
    type Options = fn(ParquetWriter<Out>) -> ParquetWriter<Out>;
    let options: [(&str, Options); 4] = [
        ("zstd", |w| w),
        ("lz4", |w| w.with_compression(ParquetCompression::Lz4Raw)),
        ("uncompressed", |w| {
            w.with_compression(ParquetCompression::Uncompressed)
        }),
        ("uncompressed_no_statistics", |w| {
            w.with_compression(ParquetCompression::Uncompressed)
                .with_statistics(StatisticsOptions::empty())
        }),
    ];
    g.sample_size(30);
    for (name, opt) in options {
        g.bench_function(BenchmarkId::new("one_part_of_32_rows", name), |b| {
            b.iter(|| {
                let mut df = to_frame(&part).expect("a frame");
                let f = std::fs::File::create(&path).expect("a file");
                opt(ParquetWriter::new(std::io::BufWriter::new(f)).set_parallel(false))
                    .finish(&mut df)
                    .expect("a part");
            })
        });
    }
    g.bench_function("one_part_of_32_rows_frame_only", |b| {
        b.iter(|| to_frame(&part).expect("a frame"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
