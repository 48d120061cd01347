//! What the three writers have in common: a file that takes whole episodes in run order and is
//! closed at the end. Episodes are written when they end (their outcome names the recording, and
//! a crash loses at most the one in flight), so a sink takes an episode, not its steps one by
//! one.

use std::path::Path;

use crate::mcap::{McapError, McapWriter};
use crate::rrd::{RrdError, RrdWriter};
use crate::schema::EpisodeRecord;
use crate::table::{EpisodeRow, TableError, TableWriter};

/// A sink's error: its writer's.
#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    /// The `.rrd` writer's.
    #[error(transparent)]
    Rrd(#[from] RrdError),
    /// The MCAP writer's.
    #[error(transparent)]
    Mcap(#[from] McapError),
    /// The table writer's.
    #[error(transparent)]
    Table(#[from] TableError),
}

/// A file of a run that takes whole episodes.
pub trait EpisodeSink {
    /// The file.
    fn path(&self) -> &Path;
    /// Writes `ep`, the run's `run_index`-th episode; when this returns, the episode is in the
    /// file for any reader, even if the run is killed next.
    fn write_episode(&mut self, ep: &EpisodeRecord, run_index: u64) -> Result<(), SinkError>;
    /// Closes the file (footers and indexes).
    fn finish(self: Box<Self>) -> Result<(), SinkError>;
}

impl EpisodeSink for RrdWriter {
    fn path(&self) -> &Path {
        RrdWriter::path(self)
    }

    fn write_episode(&mut self, ep: &EpisodeRecord, run_index: u64) -> Result<(), SinkError> {
        Ok(self.write(ep, run_index)?)
    }

    fn finish(self: Box<Self>) -> Result<(), SinkError> {
        Ok(RrdWriter::finish(*self)?)
    }
}

impl EpisodeSink for McapWriter {
    fn path(&self) -> &Path {
        McapWriter::path(self)
    }

    fn write_episode(&mut self, ep: &EpisodeRecord, _run_index: u64) -> Result<(), SinkError> {
        Ok(self.write(ep)?)
    }

    fn finish(self: Box<Self>) -> Result<(), SinkError> {
        Ok(McapWriter::finish(*self)?)
    }
}

impl EpisodeSink for TableWriter {
    fn path(&self) -> &Path {
        TableWriter::path(self)
    }

    fn write_episode(&mut self, ep: &EpisodeRecord, run_index: u64) -> Result<(), SinkError> {
        Ok(self.push(EpisodeRow::of(ep, run_index))?)
    }

    /// Compacts the run's parts into the table file.
    fn finish(self: Box<Self>) -> Result<(), SinkError> {
        Ok(TableWriter::finish(*self)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rrd::Footer;

    #[test]
    fn every_writer_takes_episodes_through_the_trait() {
        let dir = tempfile::tempdir().unwrap();
        let sinks: Vec<Box<dyn EpisodeSink>> = vec![
            Box::new(
                RrdWriter::create(&dir.path().join("r.rrd"), "zson_test", Footer::Written).unwrap(),
            ),
            Box::new(McapWriter::create(&dir.path().join("r.mcap")).unwrap()),
            Box::new({
                let mut w = TableWriter::new(&dir.path().join("r.parquet"));
                w.start(Vec::new()).unwrap();
                w
            }),
        ];
        let eps: Vec<EpisodeRecord> = (0..2)
            .map(|i| crate::fixture::episode("synth/val/0", i, 3))
            .collect();
        for mut s in sinks {
            for (i, ep) in eps.iter().enumerate() {
                s.write_episode(ep, i as u64).unwrap();
            }
            let path = s.path().to_path_buf();
            s.finish().unwrap();
            assert!(path.metadata().unwrap().len() > 0, "{}", path.display());
        }
        let back = crate::mcap::read_episodes(&dir.path().join("r.mcap"), Default::default());
        assert_eq!(back.unwrap().len(), 2);
        let rows = crate::table::read_table(&dir.path().join("r.parquet")).unwrap();
        assert_eq!(rows.iter().map(|r| r.run_index).collect::<Vec<_>>(), [0, 1]);
    }
}
