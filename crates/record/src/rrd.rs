//! The rerun sink: one recording per episode, all in the one `.rrd` file of the run.
//!
//! Each episode is buffered and, when it ends, logged as its own recording (so its name can say how
//! it ended) and its messages appended to the file's one rerun stream with a flush: an interrupted
//! run keeps every episode completed before it. `finish` closes the stream with rerun's footer.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use rerun::external::re_log_encoding::{CrateVersion, Encoder, EncodingOptions};

use crate::schema::{EpisodeOutcome, EpisodeStart, ImageData, StepRecord};

/// Errors of the rerun sink.
#[derive(Debug, thiserror::Error)]
pub enum RrdError {
    /// The file could not be created or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Rerun refused to log or encode.
    #[error("rerun: {0}")]
    Rerun(String),
}

/// Writes a run's episodes to one `.rrd` file.
pub struct RrdWriter {
    path: PathBuf,
    encoder: Encoder<BufWriter<File>>,
    application_id: &'static str,
    current: Option<(EpisodeStart, Vec<StepRecord>)>,
}

fn rerr(e: impl std::fmt::Display) -> RrdError {
    RrdError::Rerun(e.to_string())
}

impl RrdWriter {
    /// Creates (truncates) the file.
    pub fn create(path: &Path, application_id: &'static str) -> Result<Self, RrdError> {
        let file = File::create(path).map_err(|source| RrdError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let encoder = Encoder::new_eager(
            CrateVersion::LOCAL,
            EncodingOptions::PROTOBUF_COMPRESSED,
            BufWriter::new(file),
        )
        .map_err(rerr)?;
        Ok(Self {
            path: path.to_path_buf(),
            encoder,
            application_id,
            current: None,
        })
    }

    /// Starts buffering an episode.
    pub fn begin(&mut self, start: EpisodeStart) {
        self.current = Some((start, Vec::new()));
    }

    /// Adds a step to the current episode.
    pub fn step(&mut self, step: StepRecord) {
        if let Some((_, steps)) = &mut self.current {
            steps.push(step);
        }
    }

    /// Ends the episode: encodes it as a recording and appends it to the file.
    pub fn end(&mut self, outcome: &EpisodeOutcome) -> Result<(), RrdError> {
        let Some((start, steps)) = self.current.take() else {
            return Ok(());
        };
        let name = format!(
            "{} · ep {} · {} · {} (spl {:.2})",
            start.scene_id, start.episode_id, start.goal, outcome.outcome, outcome.spl
        );
        let rec_id = format!(
            "{}/{}/{}",
            self.application_id, start.scene_id, start.episode_id
        );
        let (rec, storage) = rerun::RecordingStreamBuilder::new(self.application_id)
            .recording_id(rec_id)
            .recording_name(name)
            .enabled(true)
            .memory()
            .map_err(rerr)?;
        // Simulated time only: no wall-clock timeline.
        rec.set_log_time_enabled(false);
        log_episode(&rec, &start, &steps, outcome)?;
        let messages = storage.take();
        drop(rec);
        for m in &messages {
            self.encoder.append(m).map_err(rerr)?;
        }
        self.encoder.flush_blocking().map_err(rerr)
    }

    /// Closes the stream (rerun's end marker and footer) and flushes the file.
    pub fn finish(mut self) -> Result<(), RrdError> {
        self.encoder.finish().map_err(rerr)?;
        self.encoder.flush_blocking().map_err(|e| RrdError::Io {
            path: self.path.clone(),
            source: std::io::Error::other(e.to_string()),
        })
    }
}

fn image_archetype(img: &ImageData) -> Box<dyn rerun::AsComponents> {
    match img {
        ImageData::Jpeg { bytes, .. } | ImageData::Png { bytes, .. } => {
            Box::new(rerun::EncodedImage::from_file_contents(bytes.clone()))
        }
        ImageData::Rgb {
            width,
            height,
            pixels,
        } => Box::new(rerun::Image::from_rgb24(pixels.clone(), [*width, *height])),
    }
}

fn log_episode(
    rec: &rerun::RecordingStream,
    start: &EpisodeStart,
    steps: &[StepRecord],
    outcome: &EpisodeOutcome,
) -> Result<(), RrdError> {
    let info = serde_json::to_string_pretty(start).unwrap_or_default();
    rec.log_static(
        "episode/info",
        &rerun::TextDocument::new(info).with_media_type(rerun::MediaType::markdown()),
    )
    .map_err(rerr)?;
    rec.log_static(
        "episode/goal",
        &rerun::TextDocument::new(start.goal.clone()),
    )
    .map_err(rerr)?;
    if let Some(map) = &start.map {
        rec.log_static("map/image", image_archetype(map).as_ref())
            .map_err(rerr)?;
    }
    if !start.boxes.is_empty() {
        let centers: Vec<[f32; 3]> = start.boxes.iter().map(|b| b.center).collect();
        let halves: Vec<[f32; 3]> = start.boxes.iter().map(|b| b.half_size).collect();
        let quats: Vec<rerun::Quaternion> = start
            .boxes
            .iter()
            .map(|b| {
                let (s, c) = (b.yaw * 0.5).sin_cos();
                rerun::Quaternion::from_xyzw([0.0, s, 0.0, c])
            })
            .collect();
        let colors: Vec<rerun::Color> = start
            .boxes
            .iter()
            .map(|b| rerun::Color::from_rgb(b.color[0], b.color[1], b.color[2]))
            .collect();
        let labels: Vec<String> = start.boxes.iter().map(|b| b.label.clone()).collect();
        rec.log_static(
            "world/scene",
            &rerun::Boxes3D::from_centers_and_half_sizes(centers, halves)
                .with_quaternions(quats)
                .with_colors(colors)
                .with_labels(labels)
                .with_fill_mode(rerun::FillMode::Solid),
        )
        .map_err(rerr)?;
    }
    rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Y_UP())
        .map_err(rerr)?;
    let ppm = start.map_pixels_per_metre;
    let to_map = |p: [f32; 3]| {
        [
            (p[0] - start.map_origin[0]) * ppm,
            (p[2] - start.map_origin[1]) * ppm,
        ]
    };
    let mut trail: Vec<[f32; 2]> = Vec::new();
    let mut trail3: Vec<[f32; 3]> = Vec::new();
    if !start.shortest_path.is_empty() {
        let sp: Vec<[f32; 2]> = start.shortest_path.iter().map(|p| to_map(*p)).collect();
        rec.log_static(
            "map/shortest_path",
            &rerun::LineStrips2D::new([sp]).with_colors([rerun::Color::from_rgb(40, 160, 60)]),
        )
        .map_err(rerr)?;
    }
    let cam = &start.camera;
    for s in steps {
        rec.set_time_sequence("step", i64::from(s.step));
        let (x, z) = (s.position[0], s.position[2]);
        trail.push(to_map(s.position));
        trail3.push([x, 0.05, z]);
        rec.log(
            "world/agent",
            &rerun::Transform3D::from_translation_rotation(
                [x, cam.mount_height, z],
                rerun::Quaternion::from_xyzw(s.rotation),
            ),
        )
        .map_err(rerr)?;
        rec.log(
            "world/agent/camera",
            &rerun::Pinhole::from_focal_length_and_resolution(
                [cam.focal, cam.focal],
                [cam.width as f32, cam.height as f32],
            )
            .with_camera_xyz(rerun::components::ViewCoordinates::RUB)
            .with_image_plane_distance(0.3),
        )
        .map_err(rerr)?;
        if let Some(img) = &s.rgb {
            rec.log("world/agent/camera/rgb", image_archetype(img).as_ref())
                .map_err(rerr)?;
        }
        rec.log(
            "world/trajectory",
            &rerun::LineStrips3D::new([trail3.clone()])
                .with_colors([rerun::Color::from_rgb(220, 50, 50)]),
        )
        .map_err(rerr)?;
        rec.log(
            "map/trajectory",
            &rerun::LineStrips2D::new([trail.clone()])
                .with_colors([rerun::Color::from_rgb(220, 50, 50)]),
        )
        .map_err(rerr)?;
        rec.log(
            "map/agent",
            &rerun::Points2D::new([to_map(s.position)])
                .with_radii([4.0])
                .with_colors([rerun::Color::from_rgb(220, 50, 50)]),
        )
        .map_err(rerr)?;
        rec.log(
            "metrics/reward",
            &rerun::Scalars::single(f64::from(s.reward)),
        )
        .map_err(rerr)?;
        if s.distance_to_goal.is_finite() {
            rec.log(
                "metrics/distance_to_goal",
                &rerun::Scalars::single(f64::from(s.distance_to_goal)),
            )
            .map_err(rerr)?;
        }
        if let Some(v) = s.goal_visible {
            rec.log(
                "metrics/goal_visible",
                &rerun::Scalars::single(f64::from(v)),
            )
            .map_err(rerr)?;
        }
        if let Some(v) = s.goal_similarity {
            rec.log(
                "metrics/goal_similarity",
                &rerun::Scalars::single(f64::from(v)),
            )
            .map_err(rerr)?;
        }
        if let Some(name) = &s.action_name {
            let text = format!("{name}{}", if s.collided { " (collided)" } else { "" });
            rec.log("actions", &rerun::TextLog::new(text))
                .map_err(rerr)?;
        }
    }
    let summary = serde_json::to_string_pretty(outcome).unwrap_or_default();
    rec.log("episode/outcome", &rerun::TextDocument::new(summary))
        .map_err(rerr)?;
    rec.flush_blocking().map_err(rerr)?;
    Ok(())
}
