//! Rewriting `episodes.parquet`, which a run does after every episode: the rewrite that adds a
//! row to a table of N rows (kept pages copied, the rows after them encoded), against writing the
//! N rows from scratch (every row encoded, as each rewrite did before row groups were kept), and
//! the 2,000 rewrites of a 2,000-episode run.
//!
//! Against them, polars' public writer: the whole table rewritten by `ParquetWriter` after every
//! episode, and a dataset of part files (a JSON line per episode in an append-only log, a part
//! file by `ParquetWriter` every 64 episodes, compacted into one file at the end).
//!
//! `cargo bench --workspace --profile dev --bench table`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use polars::prelude::{ParquetReader, ParquetWriter, SerReader};
use std::io::Write;
use zson_record::fixture;
use zson_record::table::{EpisodeRow, TableWriter, to_frame, write_table};

/// polars' own writer: `rows` as one parquet file.
fn polars_write(path: &std::path::Path, rows: &[EpisodeRow]) {
    let mut df = to_frame(rows).expect("a frame");
    let f = std::fs::File::create(path).expect("a file");
    ParquetWriter::new(f)
        .finish(&mut df)
        .expect("a parquet file");
}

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
    let mut g = c.benchmark_group("table_rewrite");
    g.sample_size(20);
    for n in [1_000usize, 10_000] {
        let all = rows(n);
        g.bench_with_input(BenchmarkId::new("add_a_row", n), &all, |b, all| {
            let mut w = TableWriter::new(&path, all[..n - 1].to_vec()).expect("a table");
            w.push(all[n - 1].clone()).expect("a rewrite");
            // The same rewrite again: the writer now holds all n rows.
            b.iter(|| w.write().expect("a rewrite"))
        });
        g.bench_with_input(BenchmarkId::new("every_row_encoded", n), &all, |b, all| {
            b.iter(|| write_table(&path, all).expect("a table"))
        });
    }
    // What a run's table costs in all: 2,000 episodes, a rewrite after each.
    let all = rows(2_000);
    g.sample_size(10);
    g.bench_function("a_run_of_2000_rows", |b| {
        b.iter(|| {
            let mut w = TableWriter::new(&path, Vec::new()).expect("a table");
            for r in &all {
                w.push(r.clone()).expect("a rewrite");
            }
        })
    });
    g.bench_function("a_run_of_2000_rows_polars_rewrite", |b| {
        b.iter(|| {
            for k in 1..=all.len() {
                polars_write(&path, &all[..k]);
            }
        })
    });
    let parts = dir.path().join("parts");
    g.bench_function("a_run_of_2000_rows_polars_parts", |b| {
        b.iter(|| {
            std::fs::create_dir_all(&parts).expect("a folder");
            let mut log = std::fs::File::create(parts.join("rows.jsonl")).expect("a log");
            let mut files = Vec::new();
            for (k, r) in all.iter().enumerate() {
                // The row in the append-only log until its part is written.
                let line = serde_json::json!({
                    "run_index": r.run_index, "scene_id": r.scene_id, "episode_id": r.episode_id,
                    "outcome": r.outcome,
                });
                writeln!(log, "{line}").expect("a line");
                log.flush().expect("flushed");
                if (k + 1) % 64 == 0 || k + 1 == all.len() {
                    let p = parts.join(format!("part-{:05}.parquet", files.len()));
                    polars_write(&p, &all[k + 1 - ((k % 64) + 1)..=k]);
                    files.push(p);
                }
            }
            // Compaction: every part into the one table.
            let read = |p: &std::path::PathBuf| {
                ParquetReader::new(std::fs::File::open(p).expect("a part"))
                    .finish()
                    .expect("a frame")
            };
            let mut df = read(&files[0]);
            for p in &files[1..] {
                df.vstack_mut(&read(p)).expect("stacked");
            }
            let f = std::fs::File::create(&path).expect("a file");
            ParquetWriter::new(f).finish(&mut df).expect("the table");
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
