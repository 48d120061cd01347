//! zson-analysis: polars over zson's recordings — metrics with intervals, the failure taxonomy,
//! CLIP diagnostics, plots and triage reports.
//!
//! It reads files only (`episodes.parquet`, `.mcap`), never simulator state, so it works on any
//! recording in zson's schema.
//!
//! A failed episode's mode, and a success rate's interval:
//!
//! ```
//! use zson_analysis::failures::{Mode, classify};
//! use zson_analysis::stats::bootstrap;
//!
//! // Eight steps towards a sofa seen from the first, 1.5 m short, then the step limit.
//! let mut episode = zson_record::fixture::episode("synth/val/0", 0, 8);
//! episode.outcome.success = 0.0;
//! let failure = classify(&episode).expect("it failed");
//! assert_eq!(failure.mode, Mode::NoStop);
//! assert!((failure.closest - 1.5).abs() < 1e-6);
//!
//! // One success in four: 25% in [0, 75%] (the binomial's 2.5th and 97.5th percentiles).
//! let sr = bootstrap(&[0.0, 0.0, 0.0, 1.0], 0);
//! assert_eq!((sr.mean, sr.lo, sr.hi), (0.25, 0.0, 0.75));
//! ```

pub mod clip;
pub mod compare;
pub mod failures;
pub mod habitat;
pub mod load;
pub mod openworld;
pub mod plot;
pub mod stats;
pub mod summary;
pub mod triage;
