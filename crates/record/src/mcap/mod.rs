//! The MCAP sink and reader (Foxglove's schemas for images, calibration, transforms and the
//! scene; JSON with JSON schemas for `/episode` and `/step`; zstd chunks with indexes):
//! [`mod@format`] (what a file holds), [`writer`], [`reader`] (episodes back, assembled from `raw`
//! records front to back and their `decode`d messages) and [`copy`] (whole episodes from one file
//! into a writer, for `--resume`).

pub mod copy;
mod decode;
pub mod format;
mod raw;
pub mod reader;
pub mod writer;

pub use copy::copy_episodes;
pub use decode::ReadOptions;
pub use format::{
    EPISODE_GAP_NS, EpisodeMessage, HOUSE_ENTITY, McapError, STEP_NS, episode_schema, frames,
    step_schema, topics,
};
pub use raw::{RawMessage, RawMessages};
pub use reader::{McapEpisodes, read_episodes};
pub use writer::McapWriter;
