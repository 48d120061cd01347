//! The MCAP format zson writes and reads: topics, frames, simulated times, the JSON messages of
//! `/episode` and `/step` with their schemas, and each topic's encoding.

use foxglove::Encode;
use foxglove::messages as fg;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

use crate::schema::{EpisodeOutcome, EpisodeStart, STEP_FIELDS};
use zson_sim::metrics::Metric;

/// Simulated time of one step, nanoseconds.
pub const STEP_NS: u64 = 100_000_000;
/// Simulated pause between episodes, nanoseconds.
pub const EPISODE_GAP_NS: u64 = 1_000_000_000;

/// The topics. A channel is declared when its first message is written, so a file holds only the
/// channels its run records, numbered 1, 2, ... in the order they were first used.
pub mod topics {
    /// Episode start and end (JSON).
    pub const EPISODE: &str = "/episode";
    /// Every step (JSON).
    pub const STEP: &str = "/step";
    /// Ego RGB, JPEG or PNG (foxglove.CompressedImage).
    pub const RGB: &str = "/camera/rgb";
    /// Ego RGB, raw `rgb8` (foxglove.RawImage), when raw images are recorded.
    pub const RGB_RAW: &str = "/camera/rgb_raw";
    /// Depth in metres, `32FC1` (foxglove.RawImage).
    pub const DEPTH: &str = "/camera/depth";
    /// Camera intrinsics (foxglove.CameraCalibration), at each episode's start.
    pub const CALIBRATION: &str = "/camera/calibration";
    /// map → world (at each episode's start), world → agent (every step), agent → camera
    /// (foxglove.FrameTransform).
    pub const TF: &str = "/tf";
    /// Walls and objects as boxes with labels (foxglove.SceneUpdate), when the house changes.
    pub const SCENE: &str = "/scene";
    /// The top-down map (foxglove.CompressedImage), when the house changes.
    pub const MAP: &str = "/map";
    /// ImageNav goal image (foxglove.CompressedImage), at each episode's start.
    pub const GOAL_IMAGE: &str = "/goal/image";
}

/// The id of the scene entity every `/scene` message replaces (one house is shown at a time).
pub const HOUSE_ENTITY: &str = "house";

/// Frame ids used by the transforms and images.
pub mod frames {
    /// The root: Z up (as Foxglove's 3D panel and ROS expect), the parent of [`WORLD`]:
    /// `map` x = Habitat x, `map` y = −Habitat z, `map` z = Habitat y.
    pub const MAP: &str = "map";
    /// The house, in Habitat's frame (+y up).
    pub const WORLD: &str = "world";
    /// The agent's base (Habitat frame: +y up, looking along -z).
    pub const AGENT: &str = "agent";
    /// The camera's optical frame (+z forward, +x right, +y down, as Foxglove expects).
    pub const CAMERA: &str = "camera";
}

/// A `/episode` message: the start (with the episode's metadata) or the end (with the outcome).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum EpisodeMessage {
    /// The episode begins.
    Start(Box<EpisodeStart>),
    /// The episode ended.
    End(EpisodeOutcome),
}

/// JSON schema of `/episode`: the start's fields, then each [`Metric`] under its name with its
/// value's schema, then the outcome.
pub fn episode_schema() -> &'static str {
    static SCHEMA: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
        let metrics: String = Metric::ALL
            .iter()
            .map(|m| format!("    \"{}\": {},\n", m.name(), m.json_schema()))
            .collect();
        format!(
            "{EPISODE_SCHEMA_HEAD}\n{metrics}{}",
            r#"    "outcome": {"enum": ["success", "stopped_outside", "step_limit"]}
  }
}"#
        )
    });
    &SCHEMA
}

/// The `/episode` schema up to its metrics.
const EPISODE_SCHEMA_HEAD: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "zson.Episode",
  "description": "Episode start (event=start: metadata) or end (event=end: outcome and metrics under Habitat's names)",
  "type": "object",
  "required": ["event", "scene_id", "episode_id"],
  "properties": {
    "event": {"enum": ["start", "end"]},
    "scene_id": {"type": "string"},
    "episode_id": {"type": "string"},
    "task": {"type": "string"},
    "goal": {"type": "string"},
    "goal_category": {"type": ["string", "null"]},
    "goal_room": {"type": ["string", "null"]},
    "agent": {"type": "string"},
    "checkpoint": {"type": ["string", "null"]},
    "goal_encoder": {"type": ["string", "null"]},
    "privileged": {"type": ["boolean", "null"]},
    "config": {"type": "string"},
    "seed": {"type": "integer"},
    "start_position": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
    "start_rotation": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4},
    "geodesic_distance": {"type": "number"},
    "goal_position": {"type": ["array", "null"], "items": {"type": "number"}},
    "goal_rotation": {"type": ["array", "null"], "items": {"type": "number"}},
    "camera": {"type": "object", "properties": {"width": {"type": "integer"}, "height": {"type": "integer"}, "focal": {"type": "number"}, "mount_height": {"type": "number"}}},
    "shortest_path": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
    "goal_embedding": {"type": ["array", "null"], "items": {"type": "number"}},
    "map_origin": {"type": "array", "items": {"type": "number"}},
    "map_pixels_per_metre": {"type": "number"},"#;

/// JSON schema of `/step`: the scene id, which keys the step's episode with `episode_id`, then
/// every [`STEP_FIELDS`] field the JSON carries, in order.
pub fn step_schema() -> &'static str {
    static SCHEMA: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
        let fields = STEP_FIELDS
            .iter()
            .filter_map(|f| f.json.map(|json| (f.name, json, f.required)));
        let required: Vec<String> = std::iter::once("scene_id")
            .chain(fields.clone().filter(|f| f.2).map(|f| f.0))
            .map(|name| format!("\"{name}\""))
            .collect();
        let properties: Vec<String> = std::iter::once((
            "scene_id",
            r#"{"type": "string", "description": "with episode_id, the key of the step's episode"}"#,
        ))
        .chain(fields.map(|f| (f.0, f.1)))
        .map(|(name, json)| format!("    \"{name}\": {json}"))
        .collect();
        format!(
            r#"{{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "zson.Step",
  "description": "One step: step 0 is the observation after reset, step k the state after the k-th action",
  "type": "object",
  "required": [{}],
  "properties": {{
{}
  }}
}}"#,
            required.join(", "),
            properties.join(",\n")
        )
    });
    &SCHEMA
}

/// Errors of the MCAP sink and reader.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The file could not be opened, created or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The MCAP library refused.
    #[error("{path}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The error.
        source: ::mcap::McapError,
    },
    /// A message does not follow the schema.
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

/// How a topic's messages are encoded: JSON with zson's schema, or one of Foxglove's protobuf
/// schemas.
pub(super) fn channel_schema(topic: &str) -> Option<(String, String, Vec<u8>, &'static str)> {
    let json = |name: &str, schema: &str| {
        Some((
            name.to_string(),
            "jsonschema".to_string(),
            schema.as_bytes().to_vec(),
            "json",
        ))
    };
    let proto = |schema: Option<foxglove::Schema>| {
        schema.map(|s| (s.name, s.encoding, s.data.into_owned(), "protobuf"))
    };
    match topic {
        topics::EPISODE => json("zson.Episode", episode_schema()),
        topics::STEP => json("zson.Step", step_schema()),
        topics::RGB | topics::MAP | topics::GOAL_IMAGE => proto(fg::CompressedImage::get_schema()),
        topics::RGB_RAW | topics::DEPTH => proto(fg::RawImage::get_schema()),
        topics::CALIBRATION => proto(fg::CameraCalibration::get_schema()),
        topics::TF => proto(fg::FrameTransform::get_schema()),
        topics::SCENE => proto(fg::SceneUpdate::get_schema()),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_step_schema_has_every_step_field_and_no_other() {
        // The /step message is the StepRecord's JSON (images go on their own topics) with the
        // scene id: a field added to StepRecord without the schema, or the other way, fails here.
        let schema: serde_json::Value = serde_json::from_str(step_schema()).unwrap();
        let declared: std::collections::BTreeSet<String> = schema["properties"]
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        let mut written: std::collections::BTreeSet<String> =
            crate::fixture::step_json_fields().into_iter().collect();
        written.insert("scene_id".into());
        assert_eq!(declared, written);
        for r in schema["required"].as_array().unwrap() {
            assert!(declared.contains(r.as_str().unwrap()), "{r}");
        }
    }

    #[test]
    fn the_episode_schema_names_every_metric() {
        let schema: serde_json::Value = serde_json::from_str(episode_schema()).unwrap();
        let text = schema.to_string();
        for m in Metric::ALL {
            assert!(
                text.contains(&format!("\"{}\"", m.name())),
                "{m} not in the schema"
            );
        }
    }
}
