//! zson-record: the step and episode record schema shared by every sink, and the sinks that write
//! it: rerun `.rrd`, MCAP (Foxglove schemas) and the `episodes.parquet` table.
//!
//! It also knows where the project's Python tools live ([`tools`]), so that programs can say how to
//! open what they wrote and tests can check files with the formats' own readers.

pub mod mcap;
pub mod rrd;
pub mod schema;
pub mod table;
pub mod tools;

/// Test data: small, fully populated episodes (for this and other crates' tests).
#[doc(hidden)]
pub mod fixture;
