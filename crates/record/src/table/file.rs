//! One parquet file of rows, written atomically by polars' `ParquetWriter`, and reading a table
//! in either of its forms: the compacted file, or the dataset folder of a run in progress.

use std::fs::File;
use std::path::{Path, PathBuf};

use polars::prelude::*;

use super::{EpisodeRow, TableError, from_frame, to_frame};

/// The key of the file metadata that holds the options of the run that wrote the table.
pub const RUN_KEY: &str = "zson:run";

/// How a file of the table is compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Codec {
    /// Polars' default, zstd: the compacted table, written once.
    Table,
    /// LZ4: a part, rewritten after each of its episodes. A 32-row part takes 0.41 ms against
    /// zstd's 0.74 (`--bench table -- one_part`).
    Part,
}

/// Writes `rows` as one parquet file at `path`, with `run` (the run's options) in its metadata
/// under [`RUN_KEY`]: a temporary file beside it, then a rename, so that a reader (or a run
/// killed while writing) never sees half a file. The temporary file's name starts with a dot,
/// which pyarrow's and polars' dataset readers skip.
pub(crate) fn write_file(
    path: &Path,
    rows: &[EpisodeRow],
    run: Option<&str>,
    codec: Codec,
) -> Result<(), TableError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let mut df = to_frame(rows).map_err(TableError::polars(path))?;
    let file = File::create(&tmp).map_err(TableError::io(&tmp))?;
    let mut out = std::io::BufWriter::new(file);
    // One thread: the files are small, and the bytes must not depend on a thread count.
    let compression = match codec {
        Codec::Table => ParquetCompression::default(),
        Codec::Part => ParquetCompression::Lz4Raw,
    };
    ParquetWriter::new(&mut out)
        .set_parallel(false)
        .with_compression(compression)
        .with_key_value_metadata(
            run.map(|r| KeyValueMetadata::from_static(vec![(RUN_KEY.into(), r.into())])),
        )
        .finish(&mut df)
        .map_err(TableError::polars(&tmp))?;
    std::io::Write::flush(&mut out).map_err(TableError::io(&tmp))?;
    drop(out);
    std::fs::rename(&tmp, path).map_err(TableError::io(path))
}

/// Writes the table of `rows` as one file (no run options), atomically.
pub fn write_table(path: &Path, rows: &[EpisodeRow]) -> Result<(), TableError> {
    write_file(path, rows, None, Codec::Table)
}

/// The dataset folder of the run whose table is `table` (`episodes.parquet` →
/// `episodes.parts`).
pub fn parts_dir(table: &Path) -> PathBuf {
    table.with_extension("parts")
}

/// Whether a table is at `path`: the file, or the dataset folder of a run in progress.
pub fn table_exists(path: &Path) -> bool {
    path.is_file() || parts_dir(path).is_dir()
}

/// The options of the run that wrote the table at `path` ([`super::TableWriter::with_run`]);
/// `None` for a table written without them.
pub fn read_run(path: &Path) -> Result<Option<String>, TableError> {
    match source(path)? {
        Source::File(f) => run_of_file(&f),
        Source::Parts(parts) => parts.first().map_or(Ok(None), |first| run_of_file(first)),
    }
}

/// Reads a table: the file at `path`; the dataset folder `path` names; or, when the file is not
/// there (yet), its run's dataset folder ([`parts_dir`]).
pub fn read_table(path: &Path) -> Result<Vec<EpisodeRow>, TableError> {
    read_table_and_run(path).map(|(rows, _)| rows)
}

/// Reads a table and the run's options it keeps ([`read_table`] and [`read_run`] in one read).
pub fn read_table_and_run(path: &Path) -> Result<(Vec<EpisodeRow>, Option<String>), TableError> {
    match source(path)? {
        Source::File(f) => read_file(&f),
        Source::Parts(parts) => {
            let mut rows = Vec::new();
            let mut run = None;
            for (i, part) in parts.iter().enumerate() {
                let (r, this) = read_file(part)?;
                if i == 0 {
                    run = this;
                } else if this != run {
                    return Err(TableError::Parts {
                        path: part.clone(),
                        what: "its run's options differ from the first part's".into(),
                    });
                }
                rows.extend(r);
            }
            Ok((rows, run))
        }
    }
}

/// Where a table's rows are.
enum Source {
    /// One file.
    File(PathBuf),
    /// A dataset folder's part files, in order.
    Parts(Vec<PathBuf>),
}

/// Where the table `path` names is: the file, else the folder it names, else its run's folder.
fn source(path: &Path) -> Result<Source, TableError> {
    if path.is_file() {
        return Ok(Source::File(path.to_path_buf()));
    }
    let dir = if path.is_dir() {
        path.to_path_buf()
    } else {
        let dir = parts_dir(path);
        if !dir.is_dir() {
            // The error of the file asked for.
            return Err(TableError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!("no such table (nor a run in progress in {})", dir.display()),
                ),
            });
        }
        dir
    };
    let parts = part_files(&dir);
    // Part k holds the k-th block of rows: a gap would be episodes lost.
    for (k, (n, p)) in parts.iter().enumerate() {
        if *n != k {
            return Err(TableError::Parts {
                path: dir.clone(),
                what: format!(
                    "part {k} is missing (found {}): not a table of one run in order",
                    p.display()
                ),
            });
        }
    }
    Ok(Source::Parts(parts.into_iter().map(|(_, p)| p).collect()))
}

/// The part files in `dir` (`part-NNNNNN.parquet`), by number.
pub(crate) fn part_files(dir: &Path) -> Vec<(usize, PathBuf)> {
    let mut parts: Vec<(usize, PathBuf)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name();
            let n = name
                .to_str()?
                .strip_prefix("part-")?
                .strip_suffix(".parquet")?
                .parse()
                .ok()?;
            Some((n, e.path()))
        })
        .collect();
    parts.sort();
    parts
}

fn run_of_file(path: &Path) -> Result<Option<String>, TableError> {
    let file = File::open(path).map_err(TableError::io(path))?;
    run_of(&mut ParquetReader::new(file)).map_err(TableError::polars(path))
}

/// The run's options in a file's metadata, if it has them.
fn run_of(reader: &mut ParquetReader<File>) -> PolarsResult<Option<String>> {
    Ok(reader
        .get_metadata()?
        .key_value_metadata()
        .iter()
        .flatten()
        .find(|kv| kv.key == RUN_KEY)
        .and_then(|kv| kv.value.clone()))
}

fn read_file(path: &Path) -> Result<(Vec<EpisodeRow>, Option<String>), TableError> {
    let file = File::open(path).map_err(TableError::io(path))?;
    let mut reader = ParquetReader::new(file);
    let run = run_of(&mut reader).map_err(TableError::polars(path))?;
    let df = reader.finish().map_err(TableError::polars(path))?;
    Ok((from_frame(&df).map_err(TableError::polars(path))?, run))
}
