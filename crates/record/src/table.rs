//! `episodes.parquet`: one row per episode with its key, goal, agent and every metric under
//! Habitat's names — the hand-off to polars, Python and the notebooks.
//!
//! Parquet files cannot be appended to, so the table is rewritten (to a temporary file, then
//! renamed) after every episode: a killed run leaves the table of every completed episode. Rows
//! go in row groups of [`ROW_GROUP_ROWS`]. A full group is encoded and LZ4-compressed once, one
//! page a column, and kept; so is every full page of [`PAGE_ROWS`] rows of the last, open group.
//! A rewrite encodes the rows after the last kept page and writes the kept pages' compressed
//! bytes again.

use std::fs::File;
use std::path::{Path, PathBuf};
use zson_sim::metrics::Metric;
use zson_sim::task::Outcome;

use polars::prelude::*;

use polars_parquet::parquet::CowBuffer;
use polars_parquet::parquet::metadata::SchemaDescriptor;
use polars_parquet::parquet::page::{CompressedDataPage, CompressedPage, DataPage, Page};
use polars_parquet::write::CompressionOptions;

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
}

/// The table's columns, in order.
pub const COLUMNS: [&str; 22] = [
    "run_index",
    "scene_id",
    "episode_id",
    "task",
    "goal",
    "goal_category",
    "agent",
    "checkpoint",
    "goal_encoder",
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

/// Writes the table of `rows` atomically: a temporary file beside `path`, then a rename.
pub fn write_table(path: &Path, rows: &[EpisodeRow]) -> Result<(), TableError> {
    TableWriter::new(path, rows.to_vec())?.write()
}

/// Rows of each row group of the table.
pub const ROW_GROUP_ROWS: usize = 1024;

/// Rows of each kept page of the open row group, so that a rewrite after every episode encodes
/// fewer than this many rows, however long the run (but for the rewrite that fills a group,
/// which encodes the group). Encoding a row costs about 1.7 µs and writing a kept page about
/// 1.5 µs whatever its size, for each of the 22 columns' pages together: when only full groups
/// were kept, re-encoding the open group's 512 rows on average was most of a rewrite, and pages
/// of 64 rows in every group made a 10,000-row rewrite three times slower.
pub const PAGE_ROWS: usize = 128;

/// The encoded pages of some rows: a list for each column, in the table's column order.
type GroupPages = Vec<Vec<DataPage>>;

/// The codec of every page. Every rewrite writes the kept pages again, and their repetitive
/// plain-encoded columns shrink about four times: compressing a page once costs less than
/// writing its plain bytes on every rewrite (and freeing them with the previous file). The last,
/// unkept page uses it too, since a column chunk's pages share one codec.
const KEPT_CODEC: CompressionOptions = CompressionOptions::Lz4Raw;

/// A kept page, compressed once; its bytes are shared, not copied, by every rewrite.
#[derive(Clone)]
struct KeptPage {
    header: polars_parquet::parquet::page::DataPageHeader,
    bytes: polars_buffer::Buffer<u8>,
    uncompressed: usize,
    descriptor: polars_parquet::parquet::metadata::Descriptor,
    rows: usize,
}

impl KeptPage {
    fn compress(page: &DataPage) -> PolarsResult<Self> {
        let mut bytes = Vec::new();
        polars_parquet::parquet::compression::compress(KEPT_CODEC, page.buffer(), &mut bytes)?;
        Ok(Self {
            header: page.header().clone(),
            bytes: bytes.into(),
            uncompressed: page.buffer().len(),
            descriptor: page.descriptor.clone(),
            rows: page.num_rows().unwrap_or(0),
        })
    }

    fn page(&self) -> CompressedPage {
        CompressedPage::Data(CompressedDataPage::new(
            self.header.clone(),
            CowBuffer::Borrowed(self.bytes.clone()),
            KEPT_CODEC.into(),
            self.uncompressed,
            self.descriptor.clone(),
            self.rows,
        ))
    }
}

/// The table of a run being written: the encoded pages of its full groups and of the open
/// group's full pages, and the open group's rows (a full group's rows are not needed again).
///
/// The file's bytes depend only on the rows (groups of [`ROW_GROUP_ROWS`], one page a column,
/// then the rest in pages of [`PAGE_ROWS`] and the rows after them) and the run's options
/// ([`Self::with_run`]), so a resumed run, which starts a writer with the rows it found and the
/// same options, ends with the same file.
pub struct TableWriter {
    path: PathBuf,
    /// The rows of the open (last) group.
    rows: Vec<EpisodeRow>,
    /// Rows a row group ([`ROW_GROUP_ROWS`]; fewer in tests).
    group: usize,
    /// Rows a page ([`PAGE_ROWS`]; fewer in tests).
    page: usize,
    /// The full row groups' pages: for each group, each column's.
    sealed: Vec<Vec<Vec<KeptPage>>>,
    /// The open group's full pages, each column's, and how many of its rows they hold.
    open: Vec<Vec<KeptPage>>,
    kept_rows: usize,
    /// The table's arrow schema and its parquet form, the same for every rewrite.
    schema: ArrowSchema,
    parquet: SchemaDescriptor,
    /// The run's options, kept in the file's metadata under [`RUN_KEY`] (see [`Self::with_run`]).
    run: Option<String>,
}

/// The key of the file metadata that holds the options of the run that wrote the table.
pub const RUN_KEY: &str = "zson:run";

impl TableWriter {
    /// A writer of the table at `path` that holds `rows` already (nothing is written yet).
    pub fn new(path: &Path, rows: Vec<EpisodeRow>) -> Result<Self, TableError> {
        Self::with_layout(path, rows, ROW_GROUP_ROWS, PAGE_ROWS)
    }

    /// [`Self::new`] with row groups of `group` rows and pages of `page`.
    fn with_layout(
        path: &Path,
        rows: Vec<EpisodeRow>,
        group: usize,
        page: usize,
    ) -> Result<Self, TableError> {
        let pe = |source| TableError::Polars {
            path: path.to_path_buf(),
            source,
        };
        let schema = to_frame(&[])
            .map_err(pe)?
            .schema()
            .to_arrow(CompatLevel::newest());
        let parquet = polars_parquet::write::to_parquet_schema(&schema).map_err(pe)?;
        let columns = parquet.fields().len();
        let mut w = Self {
            path: path.to_path_buf(),
            rows,
            group: group.max(1),
            page: page.max(1),
            sealed: Vec::new(),
            open: vec![Vec::new(); columns],
            kept_rows: 0,
            schema,
            parquet,
            run: None,
        };
        w.keep()?;
        // A resumed run's rows of full groups are gone; their room goes too.
        w.rows.shrink_to_fit();
        Ok(w)
    }

    /// The writer with `run`, the options of the run that writes the table, kept in the file's
    /// metadata under [`RUN_KEY`] (read back by [`read_run`]), so that a resumed run can be
    /// refused when its options differ.
    pub fn with_run(mut self, run: impl Into<String>) -> Self {
        self.run = Some(run.into());
        self
    }

    /// The run's options it writes, if any (see [`Self::with_run`]).
    pub fn run(&self) -> Option<&str> {
        self.run.as_deref()
    }

    /// The file it writes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The number of rows so far.
    pub fn len(&self) -> usize {
        self.sealed.len() * self.group + self.rows.len()
    }

    /// Whether the table has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Adds a row and rewrites the file.
    pub fn push(&mut self, row: EpisodeRow) -> Result<(), TableError> {
        self.rows.push(row);
        self.keep()?;
        self.write()
    }

    /// Encodes and keeps every full page of the open group not yet kept, and each group, whole,
    /// once it is full (its rows are then dropped).
    fn keep(&mut self) -> Result<(), TableError> {
        let path = self.path.clone();
        let pe = |source| TableError::Polars {
            path: path.clone(),
            source,
        };
        loop {
            let from = self.kept_rows;
            let to = (from + self.page).min(self.group);
            if self.rows.len() < to {
                return Ok(());
            }
            if to == self.group {
                // One page a column (polars cuts pages at 1 MB, far above a group's column),
                // since every rewrite writes each kept page again.
                let group = &self.rows[..self.group];
                self.sealed
                    .push(encode_pages(group, &self.parquet).map_err(pe)?);
                self.rows.drain(..self.group);
                self.open.iter_mut().for_each(Vec::clear);
                self.kept_rows = 0;
            } else {
                let pages = encode_pages(&self.rows[from..to], &self.parquet).map_err(pe)?;
                for (kept, column) in self.open.iter_mut().zip(pages) {
                    kept.extend(column);
                }
                self.kept_rows = to;
            }
        }
    }

    /// Writes the file: a temporary file beside it, then a rename, so that a reader (or a run
    /// killed while writing) never sees half a table.
    pub fn write(&self) -> Result<(), TableError> {
        let path = &self.path;
        let pe = |source| TableError::Polars {
            path: path.to_path_buf(),
            source,
        };
        let tmp = path.with_extension("parquet.tmp");
        let io = |source| TableError::Io {
            path: tmp.clone(),
            source,
        };
        // An empty table has one empty row group, as polars writes it; a table that ends on a
        // full group has no empty one after it. (No rows give no pages.)
        let tail = (!self.rows.is_empty() || self.sealed.is_empty())
            .then(|| encode_pages(&self.rows[self.kept_rows..], &self.parquet))
            .transpose()
            .map_err(pe)?;
        let last = tail
            .as_deref()
            .map(|tail| (self.rows.len(), self.open.as_slice(), tail));
        let mut file = std::io::BufWriter::new(File::create(&tmp).map_err(io)?);
        write_parquet(
            &mut file,
            self.schema.clone(),
            self.group,
            &self.sealed,
            last,
            self.run.as_deref(),
        )
        .map_err(pe)?;
        std::io::Write::flush(&mut file).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(|source| TableError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// The write options of the table's pages: plain encodings, min/max statistics, no compression
/// (each page is compressed apart, [`KEPT_CODEC`]). The table is rewritten after every episode,
/// and polars' own writer tries a dictionary for every column first (a cardinality sketch each),
/// which cost more than writing the few hundred bytes a row.
fn write_options() -> polars_parquet::write::WriteOptions {
    use polars_parquet::write::{CompressionOptions, Version, WriteOptions};
    WriteOptions {
        statistics: StatisticsOptions {
            distinct_count: false,
            ..Default::default()
        },
        version: Version::V1,
        compression: CompressionOptions::Uncompressed,
        data_page_size: None,
    }
}

/// The pages of `rows` (each column's, in the table's order), encoded and compressed to keep.
fn encode_pages(
    rows: &[EpisodeRow],
    parquet: &SchemaDescriptor,
) -> PolarsResult<Vec<Vec<KeptPage>>> {
    encode_group(rows, parquet)?
        .iter()
        .map(|column| column.iter().map(KeptPage::compress).collect())
        .collect()
}

/// The encoded pages of `rows` as one row group of the table whose parquet schema is `parquet`.
fn encode_group(rows: &[EpisodeRow], parquet: &SchemaDescriptor) -> PolarsResult<GroupPages> {
    use polars_parquet::write::{Encoding, array_to_columns};
    let mut df = to_frame(rows)?;
    // One record batch: the frame's columns must share their chunking.
    df.rechunk_mut();
    let options = write_options();
    let mut batches = df.iter_chunks(CompatLevel::newest(), false);
    let Some(batch) = batches.next() else {
        return Ok(vec![Vec::new(); parquet.fields().len()]);
    };
    let mut group = Vec::with_capacity(batch.arrays().len());
    for (array, field) in batch.into_arrays().into_iter().zip(parquet.fields()) {
        // One leaf a column: the table has no nested columns.
        for leaf in array_to_columns(array, field.clone(), options, &[Encoding::Plain])? {
            let pages = leaf
                .map(|page| match page? {
                    Page::Data(page) => Ok(page),
                    Page::Dict(_) => Err(
                        polars_err!(ComputeError: "a dictionary page in a plain-encoded column"),
                    ),
                })
                .collect::<PolarsResult<Vec<DataPage>>>()?;
            group.push(pages);
        }
    }
    Ok(group)
}

/// A column chunk's kept pages, then the pages after them, as the writer takes them (one at a
/// time, by reference).
struct KeptPages<'a> {
    pages: std::iter::Chain<std::slice::Iter<'a, KeptPage>, std::slice::Iter<'a, KeptPage>>,
    current: Option<CompressedPage>,
}

impl polars_parquet::write::FallibleStreamingIterator for KeptPages<'_> {
    type Item = CompressedPage;
    type Error = PolarsError;

    fn advance(&mut self) -> Result<(), PolarsError> {
        self.current = self.pages.next().map(KeptPage::page);
        Ok(())
    }

    fn get(&self) -> Option<&CompressedPage> {
        self.current.as_ref()
    }
}

/// Some rows' kept pages: a list for each column, in the table's column order.
type ColumnPages = [Vec<KeptPage>];

/// Writes a parquet file of schema `schema`: the kept row groups (`group` rows each), then
/// `last` (row count, each column's kept pages and each column's pages after them), if any;
/// `run` goes in the file's metadata under [`RUN_KEY`].
fn write_parquet(
    out: &mut impl std::io::Write,
    schema: ArrowSchema,
    group: usize,
    kept: &[Vec<Vec<KeptPage>>],
    last: Option<(usize, &ColumnPages, &ColumnPages)>,
    run: Option<&str>,
) -> PolarsResult<()> {
    use polars_parquet::write::{
        DynIter, DynStreamingIterator, FileWriter, KeyValue, schema_to_metadata_key,
    };
    // Without a run, what polars writes by default: the arrow schema alone.
    let metadata = run.map(|run| {
        vec![
            schema_to_metadata_key(&schema),
            KeyValue {
                key: RUN_KEY.to_string(),
                value: Some(run.to_string()),
            },
        ]
    });
    let mut writer = FileWriter::try_new(out, schema, write_options())?;
    let none: &ColumnPages = &[];
    let groups = kept.iter().map(|pages| (group, pages.as_slice(), none));
    for (rows, pages, tail) in groups.chain(last) {
        let columns = DynIter::new(pages.iter().enumerate().map(move |(i, column)| {
            let rest = tail.get(i).map_or(&[][..], Vec::as_slice);
            Ok(DynStreamingIterator::new(KeptPages {
                pages: column.iter().chain(rest),
                current: None,
            }))
        }));
        writer.write(rows as u64, columns)?;
    }
    writer.end(metadata)?;
    Ok(())
}

/// The options of the run that wrote the table at `path` ([`TableWriter::with_run`]); `None`
/// for a table written without them.
pub fn read_run(path: &Path) -> Result<Option<String>, TableError> {
    let mut file = File::open(path).map_err(|source| TableError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let metadata =
        polars_parquet::read::read_metadata(&mut file).map_err(|source| TableError::Polars {
            path: path.to_path_buf(),
            source,
        })?;
    Ok(run_of(&metadata))
}

/// The run's options in a table's file metadata, if it has them.
fn run_of(metadata: &polars_parquet::parquet::metadata::FileMetadata) -> Option<String> {
    metadata
        .key_value_metadata()
        .iter()
        .flatten()
        .find(|kv| kv.key == RUN_KEY)
        .and_then(|kv| kv.value.clone())
}

/// Reads a table written by [`write_table`].
pub fn read_table(path: &Path) -> Result<Vec<EpisodeRow>, TableError> {
    read_table_and_run(path).map(|(rows, _)| rows)
}

/// Reads a table and the run's options it keeps ([`read_table`] and [`read_run`] in one read of
/// its metadata).
pub fn read_table_and_run(path: &Path) -> Result<(Vec<EpisodeRow>, Option<String>), TableError> {
    let pe = |source| TableError::Polars {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(|source| TableError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = ParquetReader::new(file);
    let run = run_of(reader.get_metadata().map_err(pe)?);
    let df = reader.finish().map_err(pe)?;
    Ok((from_frame(&df).map_err(pe)?, run))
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
    let seed = u64s("seed")?;
    let geo = f32s("geodesic_distance")?;
    let (success, angle_success, spl, soft_spl) = (
        f32s("success")?,
        f32s("angle_success")?,
        f32s("spl")?,
        f32s("soft_spl")?,
    );
    let (dist, angle) = (f32s("distance_to_goal")?, f32s("angle_to_goal")?);
    let (collisions, steps, path) = (
        u64s("collisions.count")?,
        u64s("num_steps")?,
        f32s("path_length")?,
    );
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
            config: get(&config, i),
            seed: seed[i],
            geodesic_distance: geo[i],
            outcome: EpisodeOutcome {
                scene_id: get(&scene, i),
                episode_id: get(&episode, i),
                success: success[i],
                angle_success: angle_success[i],
                spl: spl[i],
                soft_spl: soft_spl[i],
                distance_to_goal: dist[i],
                angle_to_goal: angle[i],
                collisions: collisions[i] as u32,
                num_steps: steps[i] as u32,
                path_length: path[i],
                outcome: outcome[i],
            },
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_outcome_is_refused_naming_the_file_and_the_value() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("odd.parquet");
        let mut df = to_frame(&[EpisodeRow::of(&crate::fixture::episode("s", 1, 3), 0)]).unwrap();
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
        assert_eq!(&COLUMNS[12..21], names.as_slice());
        let df = to_frame(&[EpisodeRow::of(&crate::fixture::episode("s", 1, 3), 0)]).unwrap();
        let cols: Vec<&str> = df.get_column_names().iter().map(|c| c.as_str()).collect();
        assert_eq!(cols, COLUMNS);
    }
    use crate::fixture;

    #[test]
    fn rows_come_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.parquet");
        let mut a = fixture::episode("s/0", 0, 3);
        a.outcome.distance_to_goal = f32::INFINITY;
        let b = fixture::episode("s/1", 5, 2);
        let rows = vec![EpisodeRow::of(&a, 0), EpisodeRow::of(&b, 9)];
        write_table(&path, &rows).unwrap();
        assert!(!path.with_extension("parquet.tmp").exists());
        let back = read_table(&path).unwrap();
        assert_eq!(back, rows);
        let df = to_frame(&rows).unwrap();
        let names: Vec<String> = df
            .get_column_names()
            .iter()
            .map(|n| n.to_string())
            .collect();
        assert_eq!(names, COLUMNS);
    }

    #[test]
    fn a_missing_table_names_the_file() {
        let e = read_table(Path::new("/nonexistent/episodes.parquet")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/episodes.parquet"));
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

    /// The rows of each page of each row group of the table at `path` (its first column's).
    fn page_rows(path: &Path) -> Vec<Vec<usize>> {
        let meta = ParquetReader::new(File::open(path).unwrap())
            .get_metadata()
            .unwrap()
            .clone();
        let bytes = std::fs::read(path).unwrap();
        meta.row_groups
            .iter()
            .map(|g| {
                let c = &g.parquet_columns()[0];
                let r = c.byte_range();
                let chunk = bytes[r.start as usize..r.end as usize].to_vec();
                polars_parquet::parquet::read::PageReader::new(
                    std::io::Cursor::new(chunk.into()),
                    c,
                    Vec::new(),
                    usize::MAX,
                )
                .map(|p| match p.unwrap() {
                    CompressedPage::Data(p) => p.num_values(),
                    CompressedPage::Dict(_) => panic!("a dictionary page"),
                })
                .collect()
            })
            .collect()
    }

    #[test]
    fn the_run_s_options_are_kept_in_the_file_metadata() {
        let dir = tempfile::tempdir().unwrap();
        let (with, without) = (
            dir.path().join("with.parquet"),
            dir.path().join("w.parquet"),
        );
        let run = r#"{"max-steps":500,"seed":7}"#;
        let mut w = TableWriter::new(&with, Vec::new()).unwrap().with_run(run);
        let all = rows(3);
        for r in &all {
            w.push(r.clone()).unwrap();
        }
        assert_eq!(read_run(&with).unwrap().as_deref(), Some(run));
        assert_eq!(read_table(&with).unwrap(), all);
        // A resumed writer, started with the rows found, writes the same file.
        let again = dir.path().join("again.parquet");
        TableWriter::new(&again, all[..2].to_vec())
            .unwrap()
            .with_run(run)
            .push(all[2].clone())
            .unwrap();
        assert_eq!(
            std::fs::read(&again).unwrap(),
            std::fs::read(&with).unwrap()
        );
        // Without a run, the metadata polars writes by default, and none read back.
        write_table(&without, &all).unwrap();
        assert_eq!(read_run(&without).unwrap(), None);
        assert_eq!(read_table(&without).unwrap(), all);
        let meta = |p: &Path| {
            ParquetReader::new(File::open(p).unwrap())
                .get_metadata()
                .unwrap()
                .key_value_metadata()
                .clone()
                .unwrap_or_default()
        };
        let keys = |p: &Path| meta(p).into_iter().map(|kv| kv.key).collect::<Vec<_>>();
        assert_eq!(keys(&without), ["ARROW:schema"]);
        assert_eq!(keys(&with), ["ARROW:schema", RUN_KEY]);
    }

    #[test]
    fn a_table_written_row_by_row_is_the_table_written_at_once() {
        let dir = tempfile::tempdir().unwrap();
        // Small groups, so that a few dozen rows make several, with pages that divide them, pages
        // that do not (a group's last rows, fewer than a page, are kept only with the whole
        // group), a page as large as the group, a larger one, and pages of one row.
        for (group, page) in [(16, 5), (16, 6), (16, 4), (16, 16), (4, 8), (16, 1)] {
            // Two full groups, then several kept pages and a few rows more where there is room.
            let n = 2 * group + (2 * page + 2).min(group - 1);
            let all = rows(n);
            let path = dir.path().join(format!("rows_{group}_{page}.parquet"));
            let mut w = TableWriter::with_layout(&path, Vec::new(), group, page).unwrap();
            w.write().unwrap();
            // A writer started with the rows so far, as a resumed run starts one; it is pushed
            // the next row with the first writer.
            let mut resumed: Option<TableWriter> = None;
            for k in 0..=n {
                let at = |what: &str| format!("{group}/{page}, after {k} rows: {what}");
                if k > 0 {
                    w.push(all[k - 1].clone()).unwrap();
                    let r = resumed.as_mut().unwrap();
                    r.push(all[k - 1].clone()).unwrap();
                    assert!(
                        std::fs::read(r.path()).unwrap() == std::fs::read(&path).unwrap(),
                        "{}",
                        at("a writer started one row before gives the same bytes")
                    );
                }
                assert_eq!(w.len(), k);
                // Every rewrite is a whole table of the rows so far.
                assert_eq!(read_table(&path).unwrap(), &all[..k], "{}", at("rows"));
                let fresh = dir.path().join(format!("fresh_{}.parquet", k % 2));
                let f = TableWriter::with_layout(&fresh, all[..k].to_vec(), group, page).unwrap();
                f.write().unwrap();
                assert!(
                    std::fs::read(&fresh).unwrap() == std::fs::read(&path).unwrap(),
                    "{}",
                    at("a writer started with these rows gives the same bytes")
                );
                resumed = Some(f);
                if k == 0 {
                    continue;
                }
                // Full groups are one page; the open group is its full pages and the rest; a
                // table ending on a full group has no empty group after it.
                let mut want = vec![vec![group]; k / group];
                let open = k % group;
                if open > 0 {
                    let mut pages = vec![page; if page < group { open / page } else { 0 }];
                    let rest = open - pages.len() * page;
                    if rest > 0 {
                        pages.push(rest);
                    }
                    want.push(pages);
                }
                assert_eq!(page_rows(&path), want, "{}", at("pages"));
            }
        }
        // Kept groups make a file of several row groups, which polars reads as one table.
        let df = ParquetReader::new(File::open(dir.path().join("rows_16_5.parquet")).unwrap())
            .finish()
            .unwrap();
        assert_eq!(df.height(), 2 * 16 + 12);
    }

    #[test]
    fn an_empty_table_reads_back_empty() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.parquet");
        write_table(&path, &[]).unwrap();
        assert!(read_table(&path).unwrap().is_empty());
    }
}
