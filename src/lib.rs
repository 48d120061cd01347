//! zson: run, record and explain embodied navigation agents.
//!
//! This crate holds the command-line programs (src/bin/) and the evaluation loop ([`eval`]), the
//! one place where the simulator, the agents and the recorders meet.

pub mod analyze;
pub mod diagnostics;
pub mod eval;
pub mod report;
pub mod summary;
pub mod train;
