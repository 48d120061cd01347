//! zson-analysis: polars over zson's recordings — metrics with intervals, the failure taxonomy,
//! CLIP diagnostics, plots and triage reports.
//!
//! It reads files only (`episodes.parquet`, `.mcap`), never simulator state, so it works on any
//! recording in zson's schema.

pub mod clip;
pub mod compare;
pub mod failures;
pub mod habitat;
pub mod load;
pub mod plot;
pub mod stats;
pub mod summary;
pub mod triage;
