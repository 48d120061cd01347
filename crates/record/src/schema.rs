//! The record schema: what zson writes for every episode and every step. One definition, used by
//! every sink (rerun, MCAP, parquet) and by analysis.

use serde::{Deserialize, Serialize};
use zson_sim::metrics::Metric;
use zson_sim::task::Outcome;

/// Why a frame could not be encoded as JPEG.
#[derive(Debug, thiserror::Error)]
pub enum JpegError {
    /// JPEG sides are 16-bit.
    #[error("{width}×{height}: a JPEG is at most 65535 pixels a side")]
    TooLarge {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// The encoder refused.
    #[error("JPEG encoding: {0}")]
    Encode(#[from] jpeg_encoder::EncodingError),
}

/// An image carried by a record.
#[derive(Debug, Clone, PartialEq)]
pub enum ImageData {
    /// Encoded JPEG bytes.
    Jpeg {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// The JPEG file contents.
        bytes: Vec<u8>,
    },
    /// Raw RGB, 3 bytes a pixel, row-major.
    Rgb {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// The pixels.
        pixels: Vec<u8>,
    },
    /// Depth in metres, one `f32` a pixel, row-major (infinite where nothing is seen).
    Depth {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// The depths.
        metres: Vec<f32>,
    },
    /// PNG file contents (maps).
    Png {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// The PNG file contents.
        bytes: Vec<u8>,
    },
}

impl ImageData {
    /// Encodes RGB pixels (3 bytes a pixel, row-major) as a JPEG of `quality` (1–100).
    pub fn jpeg_from_rgb(
        width: u32,
        height: u32,
        pixels: &[u8],
        quality: u8,
    ) -> Result<ImageData, JpegError> {
        let too_large = || JpegError::TooLarge { width, height };
        let w = u16::try_from(width).map_err(|_| too_large())?;
        let h = u16::try_from(height).map_err(|_| too_large())?;
        let mut bytes = Vec::with_capacity(pixels.len() / 8);
        jpeg_encoder::Encoder::new(&mut bytes, quality.clamp(1, 100)).encode(
            pixels,
            w,
            h,
            jpeg_encoder::ColorType::Rgb,
        )?;
        Ok(ImageData::Jpeg {
            width,
            height,
            bytes,
        })
    }

    /// Width and height in pixels.
    pub fn size(&self) -> [u32; 2] {
        match self {
            ImageData::Jpeg { width, height, .. }
            | ImageData::Rgb { width, height, .. }
            | ImageData::Depth { width, height, .. }
            | ImageData::Png { width, height, .. } => [*width, *height],
        }
    }
}

/// A labelled box of the scene for 3-D views: centre, half sizes, yaw about +y.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneBox {
    /// Label ("wall", or the category).
    pub label: String,
    /// Centre `[x, y, z]`.
    pub center: [f32; 3],
    /// Half sizes `[x, y, z]` in the box's frame.
    pub half_size: [f32; 3],
    /// Rotation about +y, radians.
    pub yaw: f32,
    /// Colour.
    pub color: [u8; 3],
}

/// What is known at the start of an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStart {
    /// Scene id.
    pub scene_id: String,
    /// Episode id.
    pub episode_id: String,
    /// "objectnav" or "imagenav".
    #[serde(default)]
    pub task: String,
    /// The goal text (ObjectNav) or description (ImageNav).
    pub goal: String,
    /// The goal category, for ObjectNav.
    #[serde(default)]
    pub goal_category: Option<String>,
    /// The room a room-qualified object goal names ("kitchen" in "kitchen sink").
    #[serde(default)]
    pub goal_room: Option<String>,
    /// Agent name.
    #[serde(default)]
    pub agent: String,
    /// The policy checkpoint, when the agent has one.
    #[serde(default)]
    pub checkpoint: Option<String>,
    /// The goal encoder ("concept", "clip:PATH"), when the agent uses one.
    #[serde(default)]
    pub goal_encoder: Option<String>,
    /// Agent configuration ("A", "B").
    #[serde(default)]
    pub config: String,
    /// Run seed.
    #[serde(default)]
    pub seed: u64,
    /// Start position `[x, y, z]`.
    pub start_position: [f32; 3],
    /// Start rotation `[x, y, z, w]`.
    #[serde(default)]
    pub start_rotation: [f32; 4],
    /// Geodesic start-to-goal distance.
    #[serde(default)]
    pub geodesic_distance: f32,
    /// ImageNav: the goal position `[x, y, z]`.
    #[serde(default)]
    pub goal_position: Option<[f32; 3]>,
    /// ImageNav: the goal rotation `[x, y, z, w]`.
    #[serde(default)]
    pub goal_rotation: Option<[f32; 4]>,
    /// ImageNav: the goal image (the view from the goal pose).
    #[serde(skip)]
    pub goal_image: Option<ImageData>,
    /// Camera intrinsics (fx, fy, cx, cy) and resolution.
    #[serde(default)]
    pub camera: CameraInfo,
    /// The shortest path's waypoints `[x, y, z]`.
    #[serde(default)]
    pub shortest_path: Vec<[f32; 3]>,
    /// The goal embedding, when an encoder made one.
    #[serde(default)]
    pub goal_embedding: Option<Vec<f32>>,
    /// Scene boxes for 3-D views (walls, objects).
    #[serde(skip)]
    pub boxes: Vec<SceneBox>,
    /// Top-down map picture.
    #[serde(skip)]
    pub map: Option<ImageData>,
    /// Map pixel of world `[x, z]`: `px = (x - origin_x) * ppm`.
    #[serde(default)]
    pub map_origin: [f32; 2],
    /// Map pixels per metre.
    #[serde(default)]
    pub map_pixels_per_metre: f32,
}

impl EpisodeStart {
    /// The goal category, or the task for goals without one (ImageNav): how tables group
    /// episodes.
    pub fn category_or_task(&self) -> String {
        self.goal_category
            .clone()
            .unwrap_or_else(|| self.task.clone())
    }
}

/// A pinhole camera.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Focal length, pixels.
    pub focal: f32,
    /// Camera height above the floor, metres.
    pub mount_height: f32,
}

/// One step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Episode id.
    pub episode_id: String,
    /// Step number: 0 is the observation after reset, k the state after the k-th action.
    pub step: u32,
    /// Position `[x, y, z]`.
    pub position: [f32; 3],
    /// Rotation `[x, y, z, w]`.
    pub rotation: [f32; 4],
    /// Action taken to reach this step (None at step 0).
    pub action: Option<u8>,
    /// Action name.
    #[serde(default)]
    pub action_name: Option<String>,
    /// Reward received for that action.
    pub reward: f32,
    /// Reward terms, in the order of [`REWARD_TERMS`].
    #[serde(default)]
    pub reward_terms: [f32; 5],
    /// Geodesic distance to goal.
    #[serde(deserialize_with = "infinite_if_null")]
    pub distance_to_goal: f32,
    /// Angle to goal heading (ImageNav), radians.
    #[serde(default)]
    pub angle_to_goal: f32,
    /// The action hit an obstacle.
    #[serde(default)]
    pub collided: bool,
    /// Fraction of the image showing the goal.
    #[serde(default)]
    pub goal_visible: Option<f32>,
    /// The room the agent is in.
    #[serde(default)]
    pub room: Option<String>,
    /// Goal–observation similarity from the goal encoder.
    #[serde(default)]
    pub goal_similarity: Option<f32>,
    /// Policy action probabilities.
    #[serde(default)]
    pub action_probs: Option<[f32; 4]>,
    /// Policy value estimate.
    #[serde(default)]
    pub value: Option<f32>,
    /// The ego RGB image.
    #[serde(skip)]
    pub rgb: Option<ImageData>,
    /// The depth image, when recorded.
    #[serde(skip)]
    pub depth: Option<ImageData>,
}

/// JSON has no infinity: serde writes an unreachable goal's infinite distance as `null`, and
/// this reads it back.
fn infinite_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::INFINITY))
}

fn infinite() -> f32 {
    f32::INFINITY
}

/// Names of [`StepRecord::reward_terms`], in order.
pub const REWARD_TERMS: [&str; 5] = [
    "success",
    "angle_success",
    "progress",
    "angle_progress",
    "slack",
];

/// How an episode ended, with its metrics under Habitat's names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeOutcome {
    /// Scene id.
    pub scene_id: String,
    /// Episode id.
    pub episode_id: String,
    /// 1.0 for success.
    pub success: f32,
    /// ImageNav: 1.0 when the heading was also within the goal's angle (0 for ObjectNav).
    #[serde(default)]
    pub angle_success: f32,
    /// SPL.
    pub spl: f32,
    /// SoftSPL.
    #[serde(default)]
    pub soft_spl: f32,
    /// Final geodesic distance to goal.
    #[serde(default = "infinite", deserialize_with = "infinite_if_null")]
    pub distance_to_goal: f32,
    /// Final angle to the goal heading (ImageNav), radians.
    #[serde(default)]
    pub angle_to_goal: f32,
    /// Collisions.
    #[serde(rename = "collisions.count")]
    #[serde(default)]
    pub collisions: u32,
    /// Number of actions.
    #[serde(default)]
    pub num_steps: u32,
    /// Walked path length, metres.
    #[serde(default)]
    pub path_length: f32,
    /// How it ended; `None` where a producer did not say (written as `"success"`,
    /// `"stopped_outside"` or `"step_limit"`).
    #[serde(default)]
    pub outcome: Option<Outcome>,
}

impl EpisodeOutcome {
    /// The value of `metric` (exact for every field: f32 and u32 both fit an f64).
    pub fn metric(&self, metric: Metric) -> f64 {
        match metric {
            Metric::Success => f64::from(self.success),
            Metric::AngleSuccess => f64::from(self.angle_success),
            Metric::Spl => f64::from(self.spl),
            Metric::SoftSpl => f64::from(self.soft_spl),
            Metric::DistanceToGoal => f64::from(self.distance_to_goal),
            Metric::AngleToGoal => f64::from(self.angle_to_goal),
            Metric::Collisions => f64::from(self.collisions),
            Metric::NumSteps => f64::from(self.num_steps),
            Metric::PathLength => f64::from(self.path_length),
        }
    }
}

/// One whole episode: what every sink writes and every reader returns.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRecord {
    /// The start.
    pub start: EpisodeStart,
    /// The steps, from step 0 (after reset).
    pub steps: Vec<StepRecord>,
    /// The end.
    pub outcome: EpisodeOutcome,
}

impl EpisodeRecord {
    /// The episode key `(scene_id, episode_id)`.
    pub fn key(&self) -> (&str, &str) {
        (&self.start.scene_id, &self.start.episode_id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_metric_is_an_outcome_field_under_its_name() {
        // The file names (serde's) are Metric's, and metric() reads the field of that name.
        let o = crate::fixture::episode("s", 1, 3).outcome;
        let json = serde_json::to_value(&o).unwrap();
        for m in Metric::ALL {
            let v = json[m.name()].as_f64();
            assert_eq!(v, Some(o.metric(m)), "{m}: {json}");
        }
    }

    #[test]
    fn an_unreachable_goal_round_trips_through_json() {
        let o: EpisodeOutcome = serde_json::from_str(
            r#"{"scene_id": "s", "episode_id": "1", "success": 0.0, "spl": 0.0, "distance_to_goal": null}"#,
        )
        .unwrap();
        assert!(o.distance_to_goal.is_infinite());
        let back: EpisodeOutcome =
            serde_json::from_str(&serde_json::to_string(&o).unwrap()).unwrap();
        assert_eq!(back, o);
        let minimal: EpisodeOutcome = serde_json::from_str(
            r#"{"scene_id": "s", "episode_id": "1", "success": 1.0, "spl": 0.5}"#,
        )
        .unwrap();
        assert!(
            minimal.distance_to_goal.is_infinite(),
            "unknown distance reads as infinite"
        );
    }
}
