//! zson-agent: navigation agents on tch (libtorch) — goal encoders, the SemanticNav policy, PPO
//! training and the baselines — behind one [`policy::Policy`] trait that the evaluation loop
//! drives. [`registry`] builds every agent and goal encoder by the name the programs take.
//!
//! The random agent for a few steps of an episode:
//!
//! ```
//! use std::sync::Arc;
//! use zson_agent::policy::{Body, GoalSpec};
//! use zson_agent::registry::{self, AgentParts};
//! use zson_sim::category::Category;
//! use zson_sim::config::AgentConfig;
//! use zson_sim::episodes::objectnav_episodes;
//! use zson_sim::generator::{SceneGenerator, Split};
//! use zson_sim::geometry::SceneGeometry;
//! use zson_sim::task::Env;
//!
//! let geo = Arc::new(SceneGeometry::new(SceneGenerator::new().split_scene(Split::Val, 0)?)?);
//! let mut env = Env::new(geo.clone(), AgentConfig::B, None);
//! let episode = objectnav_episodes(&geo, env.nav(), &Category::HM3D, 1, 0, 1.0).remove(0);
//! let parts = AgentParts::default(); // the random agent needs no encoder nor checkpoint

//! let mut agent = registry::agent("random", parts)?;
//! let mut obs = env.reset(&episode)?;
//! let text = episode.goal_text();
//! agent.reset(GoalSpec::Text(&text), &Body::of(&env), 7)?;
//! for _ in 0..5 {
//!     // Only a privileged agent (the oracle) is given the simulator.
//!     let decision = agent.act(&obs, &Body::of(&env), None)?;
//!     assert_eq!(decision.probs, Some([0.25; 4]));
//!     let step = env.step(decision.action)?;
//!     if step.done() {
//!         break;
//!     }
//!     obs = step.observation;
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod adam;
pub mod augment;
pub mod clip;
pub mod concept;
pub mod device;
pub mod encoder;
pub mod framed;
pub mod frontier;
pub mod goal_cache;
pub mod policy;
pub mod ppo;
pub mod registry;
mod segments;
pub mod semnav;
pub mod shown;
pub mod vecenv;
pub mod vocab;
pub mod zclip;

/// The types most programs need, at the crate root.
pub use encoder::{GoalEncoder, View};
pub use policy::{Body, Decision, GoalSpec, Policy, PolicyError};
pub use registry::{AGENTS, AgentParts, RegistryError};
