//! The files a run writes: the `.rrd`, the MCAP and the episode table, in episode order.

use super::options::{APPLICATION_ID, EvalOptions};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use zson_record::mcap::McapWriter;
use zson_record::rrd::{EncodedStores, RrdEncoder, RrdWriter};
use zson_record::schema::{EpisodeOutcome, EpisodeRecord};
use zson_record::sink::EpisodeSink;
use zson_record::table::{EpisodeRow, TableWriter};

/// The files of a run, written in episode order.
pub struct Sinks {
    rrd: Option<RrdWriter>,
    mcap: Option<McapWriter>,
    table: Option<TableWriter>,
}

/// Makes the file `path` (given to `flag`) with `create`, its folder first, noting it in `made`:
/// a new file before it is written, so that one made partly is noted too; one that was there once
/// its writer has replaced it (a writer that could not open it has not touched it).
pub(super) fn make_file<W, E>(
    path: &Path,
    flag: &str,
    made: &mut Vec<PathBuf>,
    create: impl FnOnce(&Path) -> Result<W, E>,
) -> Result<W>
where
    E: std::error::Error + Send + Sync + 'static,
{
    create_parent(path, flag)?;
    let existed = path.exists();
    if !existed {
        made.push(path.to_path_buf());
    }
    let w = create(path).with_context(|| format!("{flag} {}", path.display()))?;
    if existed {
        made.push(path.to_path_buf());
    }
    Ok(w)
}

pub(super) fn create_parent(path: &Path, flag: &str) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{flag} {}: cannot create its folder", path.display()))?;
    }
    Ok(())
}

impl Sinks {
    /// Creates every file the options name (truncating them; a table left by an earlier run is
    /// removed). When one cannot be made, those made before it are removed, and a new one it
    /// made partly: a run that never started leaves no recording behind.
    pub fn create(opts: &EvalOptions) -> Result<Self> {
        Self::create_keeping(opts, false)
    }

    /// As [`Self::create`], but the table stays as it is until [`Self::set_rows`] replaces it:
    /// `--resume` copies the recordings back first, and a resume killed while copying must
    /// find the table again.
    pub fn reopen(opts: &EvalOptions) -> Result<Self> {
        Self::create_keeping(opts, true)
    }

    pub(super) fn create_keeping(opts: &EvalOptions, keep_table: bool) -> Result<Self> {
        let mut made: Vec<PathBuf> = Vec::new();
        let sinks = Self::create_each(opts, keep_table, &mut made);
        if sinks.is_err() {
            for p in &made {
                // Best effort: the error that stopped the run is the one to report.
                let _ = std::fs::remove_file(p);
            }
        }
        sinks
    }

    /// [`Self::create`]'s work, noting in `made` each file it made.
    pub(super) fn create_each(
        opts: &EvalOptions,
        keep_table: bool,
        made: &mut Vec<PathBuf>,
    ) -> Result<Self> {
        let rrd = opts
            .record
            .as_deref()
            .map(|p| {
                make_file(p, "--record", made, |p| {
                    RrdWriter::create(p, APPLICATION_ID, opts.rrd_footer)
                })
            })
            .transpose()?;
        let mcap = opts
            .mcap
            .as_deref()
            .map(|p| make_file(p, "--mcap", made, McapWriter::create))
            .transpose()?;
        let table = match opts.table_path() {
            Some(p) => {
                create_parent(&p, "--out")?;
                let mut w = TableWriter::new(&p).with_run(opts.run_options_text());
                // A stale table from an earlier run would look like this run's: starting
                // replaces it with this run's (empty) parts.
                if !keep_table {
                    w.start(Vec::new())
                        .with_context(|| format!("--out: {}", p.display()))?;
                }
                Some(w)
            }
            None => None,
        };
        Ok(Self { rrd, mcap, table })
    }

    /// The rrd writer (for resuming).
    pub fn rrd_mut(&mut self) -> Option<&mut RrdWriter> {
        self.rrd.as_mut()
    }

    /// The MCAP writer (for resuming).
    pub fn mcap_mut(&mut self) -> Option<&mut McapWriter> {
        self.mcap.as_mut()
    }

    /// Starts the table with the rows of the completed episodes (for resuming).
    pub fn set_rows(&mut self, rows: Vec<EpisodeRow>) -> Result<()> {
        if let Some(w) = &mut self.table {
            w.start(rows)
                .with_context(|| format!("--resume: {}", w.parts().display()))?;
        }
        Ok(())
    }

    /// What encodes episodes for these files on the workers' threads.
    pub fn encoder(&self) -> EpisodeEncoder {
        EpisodeEncoder {
            rrd: self.rrd.as_ref().map(RrdWriter::encoder),
        }
    }

    /// Writes one episode, with its encoding from [`Sinks::encoder`], to every file:
    /// recordings first, the table last, so that the table never lists an episode the
    /// recordings lack.
    pub fn write_encoded(
        &mut self,
        ep: &EpisodeRecord,
        encoded: EncodedEpisode,
        run_index: usize,
    ) -> Result<()> {
        if let (Some(w), Some(e)) = (&mut self.rrd, encoded.rrd) {
            w.append_encoded(e)?;
        }
        // The .rrd takes the encoding made on the worker; the others go through EpisodeSink.
        let rest: [Option<&mut dyn EpisodeSink>; 2] = [
            self.mcap.as_mut().map(|w| w as &mut dyn EpisodeSink),
            self.table.as_mut().map(|w| w as &mut dyn EpisodeSink),
        ];
        for w in rest.into_iter().flatten() {
            w.write_episode(ep, run_index as u64)?;
        }
        Ok(())
    }

    /// Closes the files (footers and indexes).
    pub fn finish(self) -> Result<()> {
        let all: [Option<Box<dyn EpisodeSink>>; 3] = [
            self.rrd.map(|w| Box::new(w) as Box<dyn EpisodeSink>),
            self.mcap.map(|w| Box::new(w) as Box<dyn EpisodeSink>),
            self.table.map(|w| Box::new(w) as Box<dyn EpisodeSink>),
        ];
        for w in all.into_iter().flatten() {
            w.finish()?;
        }
        Ok(())
    }
}

/// Encodes episodes for a run's files on any thread: the `.rrd`'s messages, most of its
/// writer's work, so that the one thread that writes in episode order is not the bottleneck.
#[derive(Debug, Clone)]
pub struct EpisodeEncoder {
    rrd: Option<RrdEncoder>,
}

/// An episode encoded by [`EpisodeEncoder`].
#[derive(Debug)]
pub struct EncodedEpisode {
    rrd: Option<EncodedStores>,
}

impl EpisodeEncoder {
    /// Encodes episode `ep`, the run's `run_index`-th.
    pub fn encode(&self, ep: &EpisodeRecord, run_index: usize) -> Result<EncodedEpisode> {
        Ok(EncodedEpisode {
            rrd: self
                .rrd
                .as_ref()
                .map(|r| r.episode(ep, run_index as u64))
                .transpose()?,
        })
    }
}

/// One finished episode, as the progress callback and the summary see it.
#[derive(Debug, Clone)]
pub struct EpisodeResult {
    /// Position in the run.
    pub run_index: usize,
    /// Its goal category (for grouping).
    pub category: String,
    /// Its evaluation seed.
    pub seed: u64,
    /// Its outcome.
    pub outcome: EpisodeOutcome,
}

/// The sinks of a run and the episodes already done (when resuming).
pub struct RunSinks {
    /// The files.
    pub inner: Sinks,
    /// Episodes completed by an earlier, interrupted run.
    pub done: Vec<EpisodeResult>,
}
