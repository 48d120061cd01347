//! `episodes.parquet`: one row per episode with its key, goal, agent and every metric under
//! Habitat's names — the hand-off to polars, Python and the notebooks.
//!
//! While a run goes, its table is a parquet dataset, `episodes.parts/`: part files of
//! [`PART_ROWS`] episodes each, in run order, the last rewritten (to a temporary file, then
//! renamed) after every episode, so a killed run keeps every completed episode and polars,
//! pyarrow and pandas read the folder as one table. When the run ends the parts are compacted
//! into `episodes.parquet` and removed. Every file is written by polars' `ParquetWriter`.
//!
//! - This module: [`EpisodeRow`], the columns, and the rows as a polars frame and back.
//! - [`mod@file`]: one parquet file, written atomically, and reading a table in either form.
//! - [`writer`]: [`TableWriter`], the dataset of a run in progress.

pub mod file;
pub mod writer;

pub use file::{
    RUN_KEY, parts_dir, read_run, read_table, read_table_and_run, table_exists, write_table,
};
pub use writer::{PART_ROWS, TableWriter};

use std::path::PathBuf;
use zson_sim::metrics::Metric;
use zson_sim::task::Outcome;

use polars::prelude::*;

use crate::schema::{EpisodeOutcome, EpisodeRecord};

/// One row of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRow {
    /// Position of the episode in the run (before sharding).
    pub run_index: u64,
    /// Scene id.
    pub scene_id: String,
    /// Episode id.
    pub episode_id: String,
    /// "objectnav" or "imagenav".
    pub task: String,
    /// The goal text.
    pub goal: String,
    /// The goal category (ObjectNav).
    pub goal_category: Option<String>,
    /// Agent name.
    pub agent: String,
    /// The agent's checkpoint.
    pub checkpoint: Option<String>,
    /// The goal encoder.
    pub goal_encoder: Option<String>,
    /// Whether any input came from ground truth (`None`: unknown).
    pub privileged: Option<bool>,
    /// Agent configuration.
    pub config: String,
    /// Run seed.
    pub seed: u64,
    /// Geodesic start-to-goal distance.
    pub geodesic_distance: f32,
    /// The outcome and metrics.
    pub outcome: EpisodeOutcome,
}

impl EpisodeRow {
    /// The row of a recorded episode.
    pub fn of(ep: &EpisodeRecord, run_index: u64) -> Self {
        let s = &ep.start;
        Self {
            run_index,
            scene_id: s.scene_id.clone(),
            episode_id: s.episode_id.clone(),
            task: s.task.clone(),
            goal: s.goal.clone(),
            goal_category: s.goal_category.clone(),
            agent: s.agent.clone(),
            checkpoint: s.checkpoint.clone(),
            goal_encoder: s.goal_encoder.clone(),
            privileged: s.privileged,
            config: s.config.clone(),
            seed: s.seed,
            geodesic_distance: s.geodesic_distance,
            outcome: ep.outcome.clone(),
        }
    }
}

/// Errors of the table.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// The file could not be written or renamed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Polars refused.
    #[error("{path}: {source}")]
    Polars {
        /// The file.
        path: PathBuf,
        /// The error.
        source: PolarsError,
    },
    /// A dataset folder whose part files are not those of one run in order.
    #[error("{path}: {what}")]
    Parts {
        /// The folder.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

impl TableError {
    /// An I/O error of `path`.
    pub(crate) fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A polars error of `path`.
    pub(crate) fn polars(path: &std::path::Path) -> impl FnOnce(PolarsError) -> Self + '_ {
        move |source| Self::Polars {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// The table's columns, in order.
pub const COLUMNS: [&str; 23] = [
    "run_index",
    "scene_id",
    "episode_id",
    "task",
    "goal",
    "goal_category",
    "agent",
    "checkpoint",
    "goal_encoder",
    "privileged",
    "config",
    "seed",
    "geodesic_distance",
    "success",
    "angle_success",
    "spl",
    "soft_spl",
    "distance_to_goal",
    "angle_to_goal",
    "collisions.count",
    "num_steps",
    "path_length",
    "outcome",
];

/// The rows as a polars frame with [`COLUMNS`].
pub fn to_frame(rows: &[EpisodeRow]) -> PolarsResult<DataFrame> {
    let s = |f: fn(&EpisodeRow) -> String| rows.iter().map(f).collect::<Vec<_>>();
    let o = |f: fn(&EpisodeRow) -> Option<String>| rows.iter().map(f).collect::<Vec<_>>();
    let cols = [
        Column::new(
            "run_index".into(),
            rows.iter().map(|r| r.run_index).collect::<Vec<_>>(),
        ),
        Column::new("scene_id".into(), s(|r| r.scene_id.clone())),
        Column::new("episode_id".into(), s(|r| r.episode_id.clone())),
        Column::new("task".into(), s(|r| r.task.clone())),
        Column::new("goal".into(), s(|r| r.goal.clone())),
        Column::new("goal_category".into(), o(|r| r.goal_category.clone())),
        Column::new("agent".into(), s(|r| r.agent.clone())),
        Column::new("checkpoint".into(), o(|r| r.checkpoint.clone())),
        Column::new("goal_encoder".into(), o(|r| r.goal_encoder.clone())),
        Column::new(
            "privileged".into(),
            rows.iter().map(|r| r.privileged).collect::<Vec<_>>(),
        ),
        Column::new("config".into(), s(|r| r.config.clone())),
        Column::new(
            "seed".into(),
            rows.iter().map(|r| r.seed).collect::<Vec<_>>(),
        ),
        Column::new(
            "geodesic_distance".into(),
            rows.iter().map(|r| r.geodesic_distance).collect::<Vec<_>>(),
        ),
    ];
    // The metrics, one column each in Metric::ALL's order: counts as u32, the rest as f32.
    let metrics = Metric::ALL.map(|m| {
        let name = m.name().into();
        if m.is_count() {
            let v: Vec<u32> = rows.iter().map(|r| r.outcome.metric(m) as u32).collect();
            Column::new(name, v)
        } else {
            let v: Vec<f32> = rows.iter().map(|r| r.outcome.metric(m) as f32).collect();
            Column::new(name, v)
        }
    });
    let outcome = [Column::new(
        "outcome".into(),
        rows.iter()
            .map(|r| r.outcome.outcome.map(Outcome::name))
            .collect::<Vec<_>>(),
    )];
    let all: Vec<Column> = cols.into_iter().chain(metrics).chain(outcome).collect();
    DataFrame::new_infer_height(all)
}

/// The rows of a frame with the table's columns.
pub fn from_frame(df: &DataFrame) -> PolarsResult<Vec<EpisodeRow>> {
    let text = |name: &str| -> PolarsResult<Vec<Option<String>>> {
        Ok(df
            .column(name)?
            .str()?
            .iter()
            .map(|v| v.map(str::to_string))
            .collect())
    };
    let f32s = |name: &str| -> PolarsResult<Vec<f32>> {
        Ok(df
            .column(name)?
            .cast(&DataType::Float32)?
            .f32()?
            .iter()
            .map(|v| v.unwrap_or(f32::NAN))
            .collect())
    };
    let u64s = |name: &str| -> PolarsResult<Vec<u64>> {
        Ok(df
            .column(name)?
            .cast(&DataType::UInt64)?
            .u64()?
            .iter()
            .map(|v| v.unwrap_or(0))
            .collect())
    };
    let run_index = u64s("run_index")?;
    let (scene, episode, task, goal) = (
        text("scene_id")?,
        text("episode_id")?,
        text("task")?,
        text("goal")?,
    );
    let (category, agent, checkpoint, encoder, config) = (
        text("goal_category")?,
        text("agent")?,
        text("checkpoint")?,
        text("goal_encoder")?,
        text("config")?,
    );
    // Tables written before the column was added read as unknown.
    let privileged: Vec<Option<bool>> = match df.column("privileged") {
        Ok(c) => c.bool()?.iter().collect(),
        Err(_) => vec![None; df.height()],
    };
    let seed = u64s("seed")?;
    let geo = f32s("geodesic_distance")?;
    // Each metric's column, read as f64 (exact for its f32 or u32 values; a null is NaN).
    let metrics = Metric::ALL
        .iter()
        .map(|m| -> PolarsResult<Vec<f64>> {
            Ok(df
                .column(m.name())?
                .cast(&DataType::Float64)?
                .f64()?
                .iter()
                .map(|v| v.unwrap_or(f64::NAN))
                .collect())
        })
        .collect::<PolarsResult<Vec<_>>>()?;
    let outcome = text("outcome")?
        .into_iter()
        .map(|o| match o.as_deref() {
            None | Some("") => Ok(None),
            Some(name) => Outcome::from_name(name).map(Some).ok_or_else(|| {
                PolarsError::ComputeError(
                    format!(
                        "column outcome: {name:?} is not an outcome (expected success, \
                         stopped_outside or step_limit)"
                    )
                    .into(),
                )
            }),
        })
        .collect::<PolarsResult<Vec<Option<Outcome>>>>()?;
    let get = |v: &[Option<String>], i: usize| v[i].clone().unwrap_or_default();
    Ok((0..df.height())
        .map(|i| EpisodeRow {
            run_index: run_index[i],
            scene_id: get(&scene, i),
            episode_id: get(&episode, i),
            task: get(&task, i),
            goal: get(&goal, i),
            goal_category: category[i].clone(),
            agent: get(&agent, i),
            checkpoint: checkpoint[i].clone(),
            goal_encoder: encoder[i].clone(),
            privileged: privileged[i],
            config: get(&config, i),
            seed: seed[i],
            geodesic_distance: geo[i],
            outcome: {
                let mut o = EpisodeOutcome::zeroed(get(&scene, i), get(&episode, i));
                o.outcome = outcome[i];
                for (m, values) in Metric::ALL.iter().zip(&metrics) {
                    o.set_metric(*m, values[i]);
                }
                o
            },
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixture;
    use std::fs::File;
    use std::path::Path;

    #[test]
    fn an_unknown_outcome_is_refused_naming_the_file_and_the_value() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("odd.parquet");
        let mut df = to_frame(&[EpisodeRow::of(&fixture::episode("s", 1, 3), 0)]).unwrap();
        df.with_column(Column::new("outcome".into(), ["gave_up"]))
            .unwrap();
        ParquetWriter::new(File::create(&path).unwrap())
            .finish(&mut df)
            .unwrap();
        let e = read_table(&path).unwrap_err().to_string();
        assert!(
            e.contains("odd.parquet") && e.contains("\"gave_up\" is not an outcome"),
            "{e}"
        );
    }

    #[test]
    fn the_metric_columns_are_the_metrics_in_order() {
        let names: Vec<&str> = Metric::ALL.iter().map(|m| m.name()).collect();
        assert_eq!(&COLUMNS[13..22], names.as_slice());
        let df = to_frame(&[EpisodeRow::of(&fixture::episode("s", 1, 3), 0)]).unwrap();
        let cols: Vec<&str> = df.get_column_names().iter().map(|c| c.as_str()).collect();
        assert_eq!(cols, COLUMNS);
    }

    #[test]
    fn rows_come_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.parquet");
        let mut a = fixture::episode("s/0", 0, 3);
        a.outcome.distance_to_goal = f32::INFINITY;
        let b = fixture::episode("s/1", 5, 2);
        let rows = vec![EpisodeRow::of(&a, 0), EpisodeRow::of(&b, 9)];
        write_table(&path, &rows).unwrap();
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["episodes.parquet"], "no temporary file is left");
        assert_eq!(read_table(&path).unwrap(), rows);
    }

    #[test]
    fn a_missing_table_names_the_file_and_the_folder_looked_in() {
        let e = read_table(Path::new("/nonexistent/episodes.parquet"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("/nonexistent/episodes.parquet: no such table")
                && e.contains("/nonexistent/episodes.parts"),
            "{e}"
        );
    }

    fn rows(n: usize) -> Vec<EpisodeRow> {
        (0..n)
            .map(|i| {
                let mut ep = fixture::episode(
                    &format!("synth/val/{}", i % 7),
                    i as u32,
                    (1 + i % 5) as u32,
                );
                ep.outcome.spl = i as f32 / n as f32;
                EpisodeRow::of(&ep, i as u64)
            })
            .collect()
    }

    /// The key-value metadata keys of the parquet file at `p`.
    fn keys(p: &Path) -> Vec<String> {
        ParquetReader::new(File::open(p).unwrap())
            .get_metadata()
            .unwrap()
            .key_value_metadata()
            .clone()
            .unwrap_or_default()
            .into_iter()
            .map(|kv| kv.key)
            .collect()
    }

    /// The files of `dir`, by name, with their bytes.
    fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                let name = e.file_name().to_string_lossy().to_string();
                (name, std::fs::read(e.path()).unwrap())
            })
            .collect();
        v.sort();
        v
    }

    #[test]
    fn the_run_s_options_are_kept_in_every_file_s_metadata() {
        let dir = tempfile::tempdir().unwrap();
        let (with, without) = (
            dir.path().join("with.parquet"),
            dir.path().join("w.parquet"),
        );
        let run = r#"{"max-steps":500,"seed":7}"#;
        let mut w = TableWriter::with_part_rows(&with, 2).with_run(run);
        w.start(Vec::new()).unwrap();
        let all = rows(3);
        for r in &all {
            w.push(r.clone()).unwrap();
        }
        // In progress: the parts hold the options, and the table reads from them.
        for (name, _) in files(w.parts()) {
            assert_eq!(
                keys(&w.parts().join(&name)),
                ["ARROW:schema", RUN_KEY],
                "{name}"
            );
        }
        assert_eq!(read_run(&with).unwrap().as_deref(), Some(run));
        assert_eq!(
            read_table_and_run(&with).unwrap(),
            (all.clone(), Some(run.into()))
        );
        w.finish().unwrap();
        assert_eq!(read_run(&with).unwrap().as_deref(), Some(run));
        assert_eq!(read_table(&with).unwrap(), all);
        assert_eq!(keys(&with), ["ARROW:schema", RUN_KEY]);
        // Without a run, the metadata polars writes by default, and none read back.
        write_table(&without, &all).unwrap();
        assert_eq!(read_run(&without).unwrap(), None);
        assert_eq!(keys(&without), ["ARROW:schema"]);
    }

    #[test]
    fn a_table_written_row_by_row_is_the_table_written_at_once() {
        let dir = tempfile::tempdir().unwrap();
        let run = r#"{"seed":3}"#;
        for part in [1, 3, 4] {
            let n = 3 * part + 2;
            let all = rows(n);
            let path = dir.path().join(format!("rows_{part}.parquet"));
            let mut w = TableWriter::with_part_rows(&path, part).with_run(run);
            w.start(Vec::new()).unwrap();
            for k in 1..=n {
                let at = |what: &str| format!("parts of {part}, after {k} rows: {what}");
                w.push(all[k - 1].clone()).unwrap();
                assert_eq!(w.len(), k);
                assert!(!path.exists(), "{}", at("no table file while the run goes"));
                // Every part is full but the last, and the folder reads as the rows so far.
                let got = files(w.parts());
                let sizes: Vec<usize> = got
                    .iter()
                    .map(|(name, _)| read_table(&w.parts().join(name)).unwrap().len())
                    .collect();
                let mut want = vec![part; k / part];
                if k % part > 0 {
                    want.push(k % part);
                }
                assert_eq!(sizes, want, "{}", at("rows of each part"));
                assert_eq!(read_table(&path).unwrap(), &all[..k], "{}", at("rows"));
                // A writer started with the rows so far, as a resumed run starts one, leaves the
                // same parts.
                let again = dir.path().join(format!("again_{part}_{k}.parquet"));
                let mut r = TableWriter::with_part_rows(&again, part).with_run(run);
                r.start(all[..k].to_vec()).unwrap();
                assert!(
                    files(r.parts()) == got,
                    "{}",
                    at("a started writer's parts")
                );
                if k < n {
                    // ... and, pushed the rest, the same table file.
                    for row in &all[k..] {
                        r.push(row.clone()).unwrap();
                    }
                    r.finish().unwrap();
                    let whole = dir.path().join(format!("whole_{part}.parquet"));
                    file::write_file(&whole, &all, Some(run), file::Codec::Table).unwrap();
                    assert!(
                        std::fs::read(&again).unwrap() == std::fs::read(&whole).unwrap(),
                        "{}",
                        at("a resumed writer's table")
                    );
                    assert!(!parts_dir(&again).exists(), "{}", at("parts removed"));
                }
            }
            w.finish().unwrap();
            assert_eq!(read_table(&path).unwrap(), all);
            assert!(!parts_dir(&path).exists());
        }
    }

    #[test]
    fn starting_replaces_a_finished_table_and_stale_parts() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.parquet");
        let all = rows(5);
        write_table(&path, &all).unwrap();
        // Parts of an earlier, longer run.
        let mut old = TableWriter::with_part_rows(&path, 1);
        old.start(all.clone()).unwrap();
        assert!(
            !path.exists(),
            "the finished file is gone once the parts hold the rows"
        );
        let mut w = TableWriter::with_part_rows(&path, 1);
        w.start(all[..2].to_vec()).unwrap();
        assert_eq!(files(w.parts()).len(), 2);
        assert_eq!(read_table(&path).unwrap(), &all[..2]);
    }

    #[test]
    fn a_finish_killed_before_the_parts_went_reads_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.parquet");
        let all = rows(4);
        let mut w = TableWriter::with_part_rows(&path, 3);
        w.start(all.clone()).unwrap();
        // The compacted file, with the parts still there, and one more row in them that the
        // file lacks: the file is what the finished run wrote, so it is read.
        write_table(&path, &all[..3]).unwrap();
        assert!(table_exists(&path));
        assert_eq!(read_table(&path).unwrap(), &all[..3]);
        assert_eq!(read_table(w.parts()).unwrap(), all);
    }

    #[test]
    fn a_missing_part_is_refused_naming_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.parquet");
        let mut w = TableWriter::with_part_rows(&path, 1);
        w.start(rows(3)).unwrap();
        std::fs::remove_file(w.parts().join("part-000001.parquet")).unwrap();
        let e = read_table(&path).unwrap_err().to_string();
        assert!(
            e.contains("episodes.parts: part 1 is missing (found")
                && e.contains("part-000002.parquet"),
            "{e}"
        );
    }

    #[test]
    fn an_empty_run_ends_with_an_empty_table() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.parquet");
        let mut w = TableWriter::new(&path);
        w.start(Vec::new()).unwrap();
        assert!(table_exists(&path));
        assert!(read_table(&path).unwrap().is_empty());
        w.finish().unwrap();
        assert!(read_table(&path).unwrap().is_empty());
        assert_eq!(to_frame(&[]).unwrap().width(), COLUMNS.len());
    }
}
