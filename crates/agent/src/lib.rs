//! zson-agent: navigation agents on tch (libtorch) — goal encoders, the SemanticNav policy, PPO
//! training and the baselines — behind one `Policy` trait that the evaluation loop drives.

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
pub mod segments;
pub mod semnav;
pub mod vecenv;
