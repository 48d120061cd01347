//! Every entity path of a zson recording, in one table (the logging, the layout and the tests
//! refer to them here).

/// The sequence timeline every step is logged on.
pub const TIMELINE: &str = "step";

/// Ego RGB image.
pub const RGB: &str = "world/agent/camera/rgb";
/// Ego depth image.
pub const DEPTH: &str = "world/agent/camera/depth";
/// The agent's pose.
pub const AGENT: &str = "world/agent";
/// The agent's camera (pinhole).
pub const CAMERA: &str = "world/agent/camera";
/// The reward's terms, one series each (named by [`crate::schema::REWARD_TERMS`]).
pub const REWARD_TERMS: &str = "reward_terms";
/// The action log.
pub const ACTIONS: &str = "actions";
/// The 3D world (Habitat's frame, +y up): the root of the 3D view.
pub const WORLD: &str = "world";
/// Walls and objects as labelled boxes.
pub const SCENE: &str = "world/scene";
/// The geodesic shortest path from the start, in 3D.
pub const WORLD_SHORTEST_PATH: &str = "world/shortest_path";
/// The goal (ImageNav: its pose; ObjectNav: the goal objects).
pub const WORLD_GOAL: &str = "world/goal";
/// The agent's path so far, in 3D.
pub const WORLD_TRAJECTORY: &str = "world/trajectory";
/// The top-down map: the root of the map view.
pub const MAP: &str = "map";
/// The map image.
pub const MAP_IMAGE: &str = "map/image";
/// The shortest path on the map.
pub const MAP_SHORTEST_PATH: &str = "map/shortest_path";
/// The agent's path on the map.
pub const MAP_TRAJECTORY: &str = "map/trajectory";
/// The agent on the map.
pub const MAP_AGENT: &str = "map/agent";
/// The time series: the root of the metrics view.
pub const METRICS: &str = "metrics";
/// The episode's static facts: the root of the episode views.
pub const EPISODE: &str = "episode";
/// The episode's metadata (JSON).
pub const EPISODE_INFO: &str = "episode/info";
/// The goal as text.
pub const EPISODE_GOAL: &str = "episode/goal";
/// The ImageNav goal image.
pub const GOAL_IMAGE: &str = "episode/goal_image";
/// The goal embedding, as a bar chart.
pub const GOAL_EMBEDDING: &str = "episode/goal_embedding";
/// The outcome (JSON), at the last step.
pub const OUTCOME: &str = "episode/outcome";
/// The policy's action probabilities, a bar chart a step.
pub const ACTION_PROBS: &str = "policy/action_probs";

/// The entity of a series step field ([`crate::schema::Shown::Series`]): `metrics/<name>`.
pub fn series(name: &str) -> String {
    format!("{METRICS}/{name}")
}

/// Where each drawn step field ([`crate::schema::Shown::Drawn`]) is logged: the field's name, and
/// its entity (the step itself is the [`TIMELINE`]). A test checks that these are exactly the
/// drawn fields and that logging an episode writes each entity.
pub const DRAWN: [(&str, &str); 12] = [
    ("episode_id", "(the recording's id)"),
    ("step", TIMELINE),
    ("position", AGENT),
    ("rotation", AGENT),
    ("action", ACTIONS),
    ("action_name", ACTIONS),
    ("reward_terms", REWARD_TERMS),
    ("collided", ACTIONS),
    ("room", ACTIONS),
    ("action_probs", ACTION_PROBS),
    ("rgb", RGB),
    ("depth", DEPTH),
];
