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

pub mod category;
pub mod config;
pub mod dataset;
pub mod episodes;
pub mod font;
pub mod generator;
pub mod geom;
pub mod geometry;
pub mod load;
pub mod map;
pub mod material;
pub mod metrics;
pub mod motion;
pub mod nav;
pub mod oracle;
pub mod render;
pub mod reward;
pub mod rng;
pub mod room;
pub mod scene;
pub mod shapes;
pub mod task;
