//! [`TableWriter`]: a run's table while the run goes, a dataset folder of part files, compacted
//! into one file at the end.

use std::path::{Path, PathBuf};

use super::file::{Codec, part_files, parts_dir, write_file};
use super::{EpisodeRow, TableError, read_table};

/// Rows of each part file of a run in progress. A part is rewritten after each of its episodes,
/// so a row costs a rewrite of at most this many rows; fewer rows would mean more files.
pub const PART_ROWS: usize = 64;

/// The `k`-th part file of `dir`.
fn part_path(dir: &Path, k: usize) -> PathBuf {
    dir.join(format!("part-{k:06}.parquet"))
}

/// The table of a run being written.
///
/// While the run goes, the rows are in [`parts_dir`]: part `k` holds rows `k·PART_ROWS` up to
/// [`PART_ROWS`] more, and the last part is rewritten (atomically) after each episode, so the
/// folder always holds every completed episode and nothing else, and polars, pyarrow and
/// pandas read it as one table. [`Self::finish`] compacts the parts into the table file and
/// removes the folder. Every file's bytes depend only on its rows and the run's options, so a
/// resumed run, which starts a writer with the rows it found, ends with the same file.
pub struct TableWriter {
    path: PathBuf,
    parts: PathBuf,
    /// Rows in each part ([`PART_ROWS`]; fewer in tests).
    part_rows: usize,
    /// The rows of the last, open part.
    open: Vec<EpisodeRow>,
    /// Full parts written.
    full: usize,
    /// The run's options, kept in each file's metadata under [`super::RUN_KEY`].
    run: Option<String>,
}

impl TableWriter {
    /// A writer of the table at `path`. Nothing on disk changes until [`Self::start`].
    pub fn new(path: &Path) -> Self {
        Self::with_part_rows(path, PART_ROWS)
    }

    /// [`Self::new`] with parts of `rows` rows.
    pub fn with_part_rows(path: &Path, rows: usize) -> Self {
        Self {
            path: path.to_path_buf(),
            parts: parts_dir(path),
            part_rows: rows.max(1),
            open: Vec::new(),
            full: 0,
            run: None,
        }
    }

    /// The writer with `run`, the options of the run that writes the table, kept in every file's
    /// metadata under [`super::RUN_KEY`] (read back by [`super::read_run`]), so that a resumed
    /// run can be refused when its options differ.
    pub fn with_run(mut self, run: impl Into<String>) -> Self {
        self.run = Some(run.into());
        self
    }

    /// The run's options it writes, if any (see [`Self::with_run`]).
    pub fn run(&self) -> Option<&str> {
        self.run.as_deref()
    }

    /// The table file it ends with.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The dataset folder it writes while the run goes.
    pub fn parts(&self) -> &Path {
        &self.parts
    }

    /// The number of rows so far.
    pub fn len(&self) -> usize {
        self.full * self.part_rows + self.open.len()
    }

    /// Whether the table has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Starts the table with `rows` (none for a new run, the completed ones when resuming):
    /// writes their parts, then removes any other part and a table file left by an earlier run.
    /// A resume killed here finds its rows again, in the parts or in the file.
    pub fn start(&mut self, rows: Vec<EpisodeRow>) -> Result<(), TableError> {
        std::fs::create_dir_all(&self.parts).map_err(TableError::io(&self.parts))?;
        self.full = 0;
        self.open.clear();
        let mut k = 0;
        for chunk in rows.chunks(self.part_rows) {
            write_file(
                &part_path(&self.parts, k),
                chunk,
                self.run.as_deref(),
                Codec::Part,
            )?;
            k += 1;
        }
        for (n, p) in part_files(&self.parts) {
            if n >= k {
                std::fs::remove_file(&p).map_err(TableError::io(&p))?;
            }
        }
        match std::fs::remove_file(&self.path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(TableError::io(&self.path)(e)),
        }
        self.full = rows.len() / self.part_rows;
        self.open = rows[self.full * self.part_rows..].to_vec();
        Ok(())
    }

    /// Adds a row: rewrites the open part with it.
    pub fn push(&mut self, row: EpisodeRow) -> Result<(), TableError> {
        self.open.push(row);
        write_file(
            &part_path(&self.parts, self.full),
            &self.open,
            self.run.as_deref(),
            Codec::Part,
        )?;
        if self.open.len() == self.part_rows {
            self.full += 1;
            self.open.clear();
        }
        Ok(())
    }

    /// Compacts the parts into the table file (atomically), then removes the folder. A run
    /// killed in between leaves both, with the same rows; readers take the file.
    pub fn finish(self) -> Result<(), TableError> {
        let rows = if self.parts.is_dir() {
            read_table(&self.parts)?
        } else {
            Vec::new()
        };
        if rows.len() != self.len() {
            return Err(TableError::Parts {
                path: self.parts.clone(),
                what: format!(
                    "holds {} rows where the run wrote {}: changed while the run went",
                    rows.len(),
                    self.len()
                ),
            });
        }
        write_file(&self.path, &rows, self.run.as_deref(), Codec::Table)?;
        match std::fs::remove_dir_all(&self.parts) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(TableError::io(&self.parts)(e)),
        }
    }
}
