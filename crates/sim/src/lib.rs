//! zson-sim: a fast, deterministic indoor simulator for embodied navigation.
//!
//! Procedurally generated homes ([`generator`]) with typed rooms and furniture ([`category`]),
//! Habitat's action space and agent configurations ([`motion`], [`config`]), RGB / depth /
//! semantic sensors from an exact column renderer ([`render`]), geodesic distances on the
//! navigable area ([`nav`]), and the ImageNav and ObjectNav tasks with the ZSON paper's reward and
//! metrics ([`task`], [`metrics`]).
//!
//! Conventions follow Habitat: right-handed, +y up, heading 0 looks along −z; positions `[x, y, z]`
//! in metres; a floor point `[x, z]` is a [`geom::Vec2`] whose `y` holds z.
//!
//! An ObjectNav episode in a validation house, walked by the shortest-path oracle:
//!
//! ```
//! use std::sync::Arc;
//! use zson_sim::category::Category;
//! use zson_sim::episodes::objectnav_episodes;
//! use zson_sim::{AgentConfig, Env, Outcome, SceneGenerator, SceneGeometry, Split};
//!
//! let house = SceneGenerator::new().split_scene(Split::Val, 0)?;
//! let geo = Arc::new(SceneGeometry::new(house)?);
//! let mut env = Env::new(geo.clone(), AgentConfig::B, None);
//! let episode = objectnav_episodes(&geo, env.nav(), &Category::HM3D, 1, 0, 1.0).remove(0);
//! env.reset(&episode)?;
//! let last = loop {
//!     let step = env.step(env.oracle_action())?;
//!     if step.done() {
//!         break step;
//!     }
//! };
//! assert_eq!(last.outcome(), Some(Outcome::Success));
//! assert!(last.info.spl > 0.5);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

// The modules a program uses are public; the renderer's text, the furniture's shapes and the
// oracle's planner are the simulator's own.
pub mod category;
pub mod config;
pub mod dataset;
pub mod episodes;
mod font;
pub mod generator;
pub mod geom;
pub mod geometry;
pub mod load;
pub mod map;
pub mod material;
pub mod metrics;
pub mod motion;
pub mod nav;
mod oracle;
pub mod render;
pub mod reward;
pub mod rng;
pub mod room;
pub mod scene;
mod shapes;
pub mod task;

/// The types most programs need, at the crate root.
pub use config::AgentConfig;
pub use generator::{SceneGenerator, Split};
pub use geometry::SceneGeometry;
pub use metrics::Metric;
pub use motion::Action;
pub use task::{Env, Episode, Goal, Observation, Outcome, StepResult};
