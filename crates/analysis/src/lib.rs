//! zson-analysis: polars over zson's recordings — metrics with intervals, the failure taxonomy,
//! CLIP diagnostics, plots and triage reports.
//!
//! The crate is laid down with the workspace so that its dependencies (polars, plotters) build once
//! with everything else; its modules arrive with `zson-analyze`.
