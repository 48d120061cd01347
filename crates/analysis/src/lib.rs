//! zson-analysis: polars over zson's recordings — metrics with intervals (and, to come, the
//! failure taxonomy, CLIP diagnostics, plots and triage reports).
//!
//! It reads files only (`episodes.parquet`, `.mcap`), never simulator state, so it works on any
//! recording in zson's schema.

pub mod compare;
pub mod failures;
pub mod load;
pub mod stats;
pub mod summary;
