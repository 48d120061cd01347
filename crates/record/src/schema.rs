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
    /// Fewer bytes than `width × height` RGB pixels.
    #[error("{width}×{height}: {bytes} bytes is fewer than the image's RGB pixels")]
    TooFew {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// The bytes given.
        bytes: usize,
    },
    /// libjpeg-turbo refused.
    #[error("JPEG encoding: {0}")]
    Encode(#[from] turbojpeg::Error),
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
        if pixels.len() < width as usize * height as usize * 3 {
            return Err(JpegError::TooFew {
                width,
                height,
                bytes: pixels.len(),
            });
        }
        let quality = quality.clamp(1, 100);
        // 4:2:0 below quality 90, 4:4:4 from 90 (what zson's frames have always used).
        let subsamp = if quality < 90 {
            turbojpeg::Subsamp::Sub2x2
        } else {
            turbojpeg::Subsamp::None
        };
        let image = turbojpeg::Image {
            pixels,
            width: usize::from(w),
            pitch: usize::from(w) * 3,
            height: usize::from(h),
            format: turbojpeg::PixelFormat::RGB,
        };
        // One compressor a thread: making one allocates libjpeg's state.
        thread_local! {
            static COMPRESSOR: std::cell::RefCell<Option<turbojpeg::Compressor>> =
                const { std::cell::RefCell::new(None) };
        }
        let bytes = COMPRESSOR.with(|c| -> Result<Vec<u8>, JpegError> {
            let mut c = c.borrow_mut();
            let compressor = match c.as_mut() {
                Some(compressor) => compressor,
                None => c.insert(turbojpeg::Compressor::new()?),
            };
            compressor.set_quality(i32::from(quality));
            compressor.set_subsamp(subsamp);
            Ok(compressor.compress_to_vec(image)?)
        })?;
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
    /// The goal encoder ("zclip", "concept", "clip:PATH"), when the agent uses one.
    #[serde(default)]
    pub goal_encoder: Option<String>,
    /// Whether any of the agent's inputs came from ground truth (the oracle's map, the
    /// `concept` encoder's semantic labels); `None` where unknown (older recordings).
    #[serde(default)]
    pub privileged: Option<bool>,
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

/// How the `.rrd` shows a step field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shown {
    /// A time series at `metrics/<name>`, at every step where [`StepField::series`] gives a
    /// value: `rrd::log` logs it, the layout's metrics view shows it, `scripts/read_rrd.py` reads
    /// it back, with nothing written for the field itself.
    Series,
    /// As [`Shown::Series`], for image goals only (an object goal has no heading).
    ImageGoalSeries,
    /// Drawn by `rrd::log` its own way (poses, images, the action log, bar charts), at the entity
    /// `rrd::paths::DRAWN` names.
    Drawn,
}

/// A step field as every sink sees it, declared once with [`StepRecord`]'s field.
#[derive(Debug, Clone, Copy)]
pub struct StepField {
    /// The field's name: its JSON key, and for a series the last part of its entity.
    pub name: &'static str,
    /// The JSON schema of its value in the MCAP `/step` message (`None`: not in the JSON; images
    /// go on their own topics).
    pub json: Option<&'static str>,
    /// Whether every `/step` message has it.
    pub required: bool,
    /// How the `.rrd` shows it.
    pub shown: Shown,
    /// Its value at a step as a series point, for [`Shown::Series`] and
    /// [`Shown::ImageGoalSeries`] fields (`None` at a step without a finite value).
    pub series: Option<SeriesValue>,
}

/// A series field's value at a step (`None` where it has no finite value).
pub type SeriesValue = fn(&StepRecord) -> Option<f64>;

/// A step field's value as a point of a time series.
trait AsSeries {
    fn series(&self) -> Option<f64>;
}

impl AsSeries for f32 {
    fn series(&self) -> Option<f64> {
        self.is_finite().then_some(f64::from(*self))
    }
}

impl AsSeries for Option<f32> {
    fn series(&self) -> Option<f64> {
        self.as_ref().and_then(AsSeries::series)
    }
}

/// Declares [`StepRecord`] and [`STEP_FIELDS`] from one list. Each field: its doc and serde
/// attributes, `name: Type`, its JSON schema (a string) or `none`, `required` or `optional`, and
/// how the `.rrd` shows it (`series`, `image_goal_series` or `drawn`).
macro_rules! step_fields {
    (@json none) => { None };
    (@json $schema:literal) => { Some($schema) };
    (@required required) => { true };
    (@required optional) => { false };
    (@shown series) => { Shown::Series };
    (@shown image_goal_series) => { Shown::ImageGoalSeries };
    (@shown drawn) => { Shown::Drawn };
    (@series drawn, $name:ident) => { None };
    (@series $shown:ident, $name:ident) => {
        Some(|s: &StepRecord| AsSeries::series(&s.$name))
    };
    ($($(#[$attr:meta])* $name:ident: $ty:ty, $json:tt, $required:ident, $shown:ident;)*) => {
        /// One step. Its fields are declared with [`STEP_FIELDS`], from which the MCAP `/step`
        /// schema and the `.rrd`'s series follow.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct StepRecord {
            $($(#[$attr])* pub $name: $ty,)*
        }

        /// Every field of [`StepRecord`], in order.
        pub const STEP_FIELDS: &[StepField] = &[$(StepField {
            name: stringify!($name),
            json: step_fields!(@json $json),
            required: step_fields!(@required $required),
            shown: step_fields!(@shown $shown),
            series: step_fields!(@series $shown, $name),
        },)*];
    };
}

step_fields! {
    /// Episode id.
    episode_id: String, r#"{"type": "string"}"#, required, drawn;
    /// Step number: 0 is the observation after reset, k the state after the k-th action.
    step: u32, r#"{"type": "integer"}"#, required, drawn;
    /// Position `[x, y, z]`.
    position: [f32; 3],
    r#"{"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}"#,
    required, drawn;
    /// Rotation `[x, y, z, w]`.
    rotation: [f32; 4],
    r#"{"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4}"#,
    required, drawn;
    /// Action taken to reach this step (None at step 0).
    action: Option<u8>,
    r#"{"type": ["integer", "null"], "description": "0 STOP, 1 MOVE_FORWARD, 2 TURN_LEFT, 3 TURN_RIGHT"}"#,
    optional, drawn;
    /// Action name.
    #[serde(default)]
    action_name: Option<String>, r#"{"type": ["string", "null"]}"#, optional, drawn;
    /// Reward received for that action.
    reward: f32, r#"{"type": "number"}"#, required, series;
    /// Reward terms, in the order of [`REWARD_TERMS`].
    #[serde(default)]
    reward_terms: [f32; 5],
    r#"{"type": "array", "items": {"type": "number"}, "description": "success, angle_success, progress, angle_progress, slack"}"#,
    optional, drawn;
    /// Geodesic distance to goal.
    #[serde(deserialize_with = "infinite_if_null")]
    distance_to_goal: f32, r#"{"type": ["number", "null"]}"#, required, series;
    /// Angle to goal heading (ImageNav), radians.
    #[serde(default)]
    angle_to_goal: f32, r#"{"type": "number"}"#, optional, image_goal_series;
    /// The action hit an obstacle.
    #[serde(default)]
    collided: bool, r#"{"type": "boolean"}"#, optional, drawn;
    /// How much of the goal the view shows: ObjectNav, the fraction of the image showing a goal
    /// instance; ImageNav, the share of the goal view's objects in sight
    /// (`zson_sim::task::image_goal_overlap`).
    #[serde(default)]
    goal_visible: Option<f32>, r#"{"type": ["number", "null"]}"#, optional, series;
    /// The room the agent is in.
    #[serde(default)]
    room: Option<String>, r#"{"type": ["string", "null"]}"#, optional, drawn;
    /// Goal–observation similarity from the goal encoder.
    #[serde(default)]
    goal_similarity: Option<f32>, r#"{"type": ["number", "null"]}"#, optional, series;
    /// Policy action probabilities.
    #[serde(default)]
    action_probs: Option<[f32; 4]>,
    r#"{"type": ["array", "null"], "items": {"type": "number"}}"#, optional, drawn;
    /// Policy value estimate.
    #[serde(default)]
    value: Option<f32>, r#"{"type": ["number", "null"]}"#, optional, series;
    /// The ego RGB image.
    #[serde(skip)]
    rgb: Option<ImageData>, none, optional, drawn;
    /// The depth image, when recorded.
    #[serde(skip)]
    depth: Option<ImageData>, none, optional, drawn;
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
pub const REWARD_TERMS: [&str; 5] = zson_sim::reward::RewardTerms::NAMES;

/// A metric's value as its outcome field's type (exact for values that came from that type).
trait FromMetric {
    fn from_metric(v: f64) -> Self;
}

impl FromMetric for f32 {
    fn from_metric(v: f64) -> Self {
        v as f32
    }
}

impl FromMetric for u32 {
    fn from_metric(v: f64) -> Self {
        // Saturating: a missing value (NaN) reads as 0.
        v as u32
    }
}

/// Declares [`EpisodeOutcome`] with a field for each metric of `zson_sim::with_metrics!`.
macro_rules! episode_outcome {
    ($($(#[$doc:meta])* $variant:ident, $field:ident: $ty:ty, $name:literal, $label:literal,
       $kind:ident, $json:literal, [$(#[$serde:meta])*];)*) => {
        /// How an episode ended, with its metrics under Habitat's names (one field a
        /// [`Metric`], in [`Metric::ALL`]'s order).
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct EpisodeOutcome {
            /// Scene id.
            pub scene_id: String,
            /// Episode id.
            pub episode_id: String,
            $($(#[$doc])* #[serde(rename = $name)] $(#[$serde])* pub $field: $ty,)*
            /// How it ended; `None` where a producer did not say (written as `"success"`,
            /// `"stopped_outside"` or `"step_limit"`).
            #[serde(default)]
            pub outcome: Option<Outcome>,
        }

        impl EpisodeOutcome {
            /// The outcome of episode `episode_id` of `scene_id` with every metric 0 and no
            /// outcome, for readers to fill in.
            pub fn zeroed(scene_id: String, episode_id: String) -> Self {
                Self {
                    scene_id,
                    episode_id,
                    $($field: FromMetric::from_metric(0.0),)*
                    outcome: None,
                }
            }

            /// The value of `metric` (exact for every field: f32 and u32 both fit an f64).
            pub fn metric(&self, metric: Metric) -> f64 {
                match metric {
                    $(Metric::$variant => f64::from(self.$field),)*
                }
            }

            /// Sets `metric` to `v`, as its field's type (a count saturates; NaN is 0).
            pub fn set_metric(&mut self, metric: Metric, v: f64) {
                match metric {
                    $(Metric::$variant => self.$field = FromMetric::from_metric(v),)*
                }
            }
        }
    };
}

zson_sim::with_metrics!(episode_outcome);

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

    /// A JPEG of a smooth 64×48 gradient decodes (with `image`'s decoder, not libjpeg-turbo)
    /// close to it, with 4:2:0 chroma below quality 90 and 4:4:4 from 90.
    #[test]
    fn a_jpeg_decodes_back_close_to_its_pixels() {
        let (w, h) = (64u32, 48u32);
        let pixels: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                let (x, y) = (i % w, i / w);
                [(x * 4) as u8, (y * 5) as u8, 128]
            })
            .collect();
        for (quality, sampling) in [(85u8, 0x22u8), (90, 0x11)] {
            let Ok(ImageData::Jpeg { bytes, .. }) =
                ImageData::jpeg_from_rgb(w, h, &pixels, quality)
            else {
                panic!("a JPEG");
            };
            let back = image::load_from_memory(&bytes).unwrap().to_rgb8();
            assert_eq!(back.dimensions(), (w, h));
            let err: f64 = back
                .as_raw()
                .iter()
                .zip(&pixels)
                .map(|(a, b)| f64::from((i16::from(*a) - i16::from(*b)).unsigned_abs()))
                .sum::<f64>()
                / pixels.len() as f64;
            assert!(err < 2.0, "quality {quality}: mean error {err}");
            // The luma component's sampling factors in the frame header (SOF0, 0xFFC0).
            let sof = bytes.windows(2).position(|b| b == [0xFF, 0xC0]).unwrap();
            assert_eq!(bytes[sof + 11], sampling, "quality {quality}");
        }
        let e = ImageData::jpeg_from_rgb(w, h, &pixels[..10], 85).unwrap_err();
        assert!(e.to_string().contains("10 bytes is fewer"), "{e}");
    }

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
