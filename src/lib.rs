//! zson: run, record and explain embodied navigation agents.
//!
//! This crate holds the command-line programs (src/bin/) and the evaluation loop ([`eval`]), the
//! one place where the simulator, the agents and the recorders meet.
//!
//! Two random-agent episodes, without files:
//!
//! ```
//! use zson::eval::{EvalOptions, run};
//! use zson_sim::category::Category;
//! use zson_sim::config::AgentConfig;
//! use zson_sim::dataset::TaskKind;
//! use zson_sim::generator::Split;
//!
//! let opts = EvalOptions {
//!     agent: "random".into(),
//!     episodes: 2,
//!     max_steps: 20,
//!     task: TaskKind::ObjectNav,
//!     config: AgentConfig::B,
//!     split: Split::Val,
//!     categories: Category::HM3D.to_vec(),
//!     seed: 0,
//!     threads: 1,
//! #   dataset: None, scenes_dir: None, shard: None, resume: false, record: None, mcap: None,
//! #   out: None, jpeg_quality: 90, raw_rgb: false, depth: false, goal_encoder: None,
//! #   checkpoint: None, argmax: false,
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
