//! Loading runs: any number of `episodes.parquet`, `.mcap` and ZSON's
//! `eval_metrics.json` files into one polars table of episodes, each row tagged with its run.

use std::path::{Path, PathBuf};

use polars::prelude::*;
use zson_record::mcap::{McapEpisodes, ReadOptions};
use zson_record::table::{self, EpisodeRow};

/// Errors of loading.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// A file zson-analyze does not read.
    #[error(
        "{0}: expected an episodes.parquet table (or the episodes.parts folder of a run in progress), an .mcap recording or ZSON's eval_metrics.json"
    )]
    Kind(PathBuf),
    /// ZSON's `eval_metrics.json` could not be read.
    #[error(transparent)]
    Habitat(#[from] crate::habitat::HabitatError),
    /// The table could not be read.
    #[error(transparent)]
    Table(#[from] table::TableError),
    /// The recording could not be read.
    #[error(transparent)]
    Mcap(#[from] zson_record::mcap::McapError),
    /// Polars refused.
    #[error("polars: {0}")]
    Polars(#[from] PolarsError),
}

/// One file's episodes.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The run label: the one given, else the file's folder or name.
    pub run: String,
    /// The episodes, in file order.
    pub rows: Vec<EpisodeRow>,
    /// For a recording cut short (its writer was killed): what cut it and where. Its complete
    /// episodes are in `rows`.
    pub cut: Option<String>,
    /// What the file could not give its rows, field by field (ZSON's `eval_metrics.json`
    /// lacks some of zson's columns), with what the rows hold instead.
    pub missing: Vec<String>,
}

/// The episodes of one file, with the run label: `label`, else the file's folder and name.
pub fn load_file(path: &Path, label: Option<&str>) -> Result<Loaded, LoadError> {
    let run = label.map(str::to_string).unwrap_or_else(|| {
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
        match path
            .parent()
            .and_then(|p| p.file_name())
            .and_then(|s| s.to_str())
        {
            Some(dir) if stem == "episodes" || stem == "eval_metrics" => dir.to_string(),
            _ => stem.to_string(),
        }
    });
    let mut cut = None;
    let mut missing = Vec::new();
    let rows = match path.extension().and_then(|e| e.to_str()) {
        // A run in progress: its dataset folder, or its table's path before the table is there.
        Some("parquet" | "parts") => table::read_table(path)?,
        Some("mcap") => {
            let mut eps = McapEpisodes::open(path, ReadOptions::default())?;
            let mut rows = Vec::new();
            while let Some(e) = eps.next_episode()? {
                rows.push(EpisodeRow::of(&e, rows.len() as u64));
            }
            cut = eps.cut_short();
            rows
        }
        Some("json") => {
            let h = crate::habitat::load_eval_metrics(path)?;
            missing = h.missing;
            h.rows
        }
        _ => return Err(LoadError::Kind(path.to_path_buf())),
    };
    Ok(Loaded {
        run,
        rows,
        cut,
        missing,
    })
}

/// All files as one table: zson-record's episode columns plus `run`.
pub fn episodes(files: &[(String, Vec<EpisodeRow>)]) -> Result<DataFrame, LoadError> {
    let mut frames = Vec::new();
    for (run, rows) in files {
        let mut df = table::to_frame(rows)?;
        let n = df.height();
        df.with_column(Column::new("run".into(), vec![run.as_str(); n]))?;
        frames.push(df.lazy());
    }
    if frames.is_empty() {
        return Ok(table::to_frame(&[])?);
    }
    Ok(concat(frames, UnionArgs::default())?.collect()?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use zson_record::fixture;
    use zson_record::table::TableWriter;

    #[test]
    fn a_run_in_progress_loads_from_its_folder_or_its_table_s_path() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("myrun");
        std::fs::create_dir(&run).unwrap();
        let path = run.join("episodes.parquet");
        let mut w = TableWriter::new(&path);
        w.start(Vec::new()).unwrap();
        let rows: Vec<EpisodeRow> = (0..3)
            .map(|i| EpisodeRow::of(&fixture::episode("synth/val/0", i, 2), u64::from(i)))
            .collect();
        for r in &rows {
            w.push(r.clone()).unwrap();
        }
        for p in [path.clone(), w.parts().to_path_buf()] {
            let l = load_file(&p, None).unwrap();
            assert_eq!(
                (l.run.as_str(), &l.rows),
                ("myrun", &rows),
                "{}",
                p.display()
            );
        }
        let e = load_file(&run.join("nothing.parts"), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("nothing.parts"), "{e}");
        let e = load_file(&run.join("notes.txt"), None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("notes.txt: expected an episodes.parquet table"),
            "{e}"
        );
    }
}
