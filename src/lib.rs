//! zson: run, record and explain embodied navigation agents.
//!
//! This crate holds the command-line programs (src/bin/) and the evaluation loop ([`eval`]), the
//! one place where the simulator, the agents and the recorders meet.
//!
//! Two random-agent episodes, without files:
//!
//! ```
//! use zson::eval::{EvalOptions, run};
//! use zson_sim::config::AgentConfig;
//! use zson_sim::dataset::TaskKind;
//!
//! let opts = EvalOptions {
//!     agent: "random".into(),
//!     max_steps: 20,
//!     goal_encoder: None,
//!     ..EvalOptions::new(TaskKind::ObjectNav, AgentConfig::B, 2)
//! };
//! let results = run(&opts, |_| {})?;
//! assert_eq!(results.len(), 2);
//! assert!(results.iter().all(|r| r.outcome.num_steps <= 20));
//! # Ok::<(), anyhow::Error>(())
//! ```

pub mod analyze;
pub mod diagnostics;
pub mod eval;
pub mod report;
pub mod summary;
pub mod train;
pub mod train_clip;
