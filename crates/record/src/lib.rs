//! zson-record: the step and episode record schema shared by every sink, and the sinks that write
//! it: rerun `.rrd`, MCAP (Foxglove schemas) and the `episodes.parquet` table.
//!
//! It also knows where the project's Python tools live ([`tools`]), so that programs can say how to
//! open what they wrote and tests can check files with the formats' own readers.
//!
//! An episode to MCAP and back:
//!
//! ```
//! use zson_record::{McapWriter, read_episodes};
//!
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("run.mcap");
//! let episode = zson_record::fixture::episode("synth/val/0", 0, 5);
//! let mut mcap = McapWriter::create(&path)?;
//! mcap.write(&episode)?;
//! mcap.finish()?;
//! let back = read_episodes(&path, Default::default())?;
//! assert_eq!(back.len(), 1);
//! assert_eq!(back[0].steps.len(), episode.steps.len());
//! assert_eq!(back[0].outcome, episode.outcome);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod mcap;
pub mod rrd;
pub mod schema;
pub mod sink;
pub mod table;
pub mod tools;

/// Test data: small, fully populated episodes (for this and other crates' tests).
#[doc(hidden)]
pub mod fixture;

/// The types most programs need, at the crate root.
pub use mcap::{McapWriter, read_episodes};
pub use rrd::RrdWriter;
pub use schema::{EpisodeOutcome, EpisodeRecord, EpisodeStart, StepRecord};
pub use sink::EpisodeSink;
pub use table::{EpisodeRow, TableWriter, read_table};
