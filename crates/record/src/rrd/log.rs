//! What an episode logs: its entities, their components and times (the recording's content).

use rerun::{AsComponents, EntityPath, StoreId, TimePoint};

use super::paths;
use super::transport::{ChunkLog, Message, store_info};
use crate::schema::{
    EpisodeRecord, EpisodeStart, ImageData, REWARD_TERMS, STEP_FIELDS, SeriesValue, Shown,
};

/// The recording name: what the viewer's recording list shows.
pub fn recording_name(ep: &EpisodeRecord) -> String {
    format!(
        "{} · ep {} · {} · {} (spl {:.2}){}",
        ep.start.scene_id,
        ep.start.episode_id,
        ep.start.goal,
        ep.outcome.outcome.map_or("", zson_sim::task::Outcome::name),
        ep.outcome.spl,
        // The viewer's recording list says which runs read ground truth.
        if ep.start.privileged == Some(true) {
            " · privileged"
        } else {
            ""
        }
    )
}

/// The recording id of an episode: `<scene_id>/<episode_id>`.
pub fn recording_id(ep: &EpisodeRecord) -> String {
    format!("{}/{}", ep.start.scene_id, ep.start.episode_id)
}

pub(super) fn image_archetype(img: &ImageData) -> Box<dyn AsComponents> {
    match img {
        ImageData::Jpeg { bytes, .. } | ImageData::Png { bytes, .. } => {
            Box::new(rerun::EncodedImage::from_file_contents(bytes.clone()))
        }
        ImageData::Rgb {
            width,
            height,
            pixels,
        } => Box::new(rerun::Image::from_rgb24(pixels.clone(), [*width, *height])),
        ImageData::Depth {
            width,
            height,
            metres,
        } => {
            // Rerun reads 0 as "no depth"; nothing seen is infinite in zson.
            let bytes: Vec<u8> = metres
                .iter()
                .flat_map(|d| if d.is_finite() { *d } else { 0.0 }.to_le_bytes())
                .collect();
            Box::new(
                rerun::DepthImage::from_data_type_and_bytes(
                    bytes,
                    [*width, *height],
                    rerun::ChannelDatatype::F32,
                )
                .with_meter(1.0),
            )
        }
    }
}

pub(super) fn color(rgb: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(rgb[0], rgb[1], rgb[2])
}

pub(super) const TRAIL: [u8; 3] = [220, 50, 50];

pub(super) const SHORTEST: [u8; 3] = [40, 160, 60];

/// The episode's start as the `episode/info` document shows it: pretty JSON, with the goal
/// embedding's values left to `episode/goal_embedding` (one line per value would make the
/// document mostly numbers and its chunk the episode's largest).
pub(super) fn info_json(start: &EpisodeStart) -> serde_json::Result<String> {
    let mut v = serde_json::to_value(start)?;
    if let (Some(e), Some(obj)) = (&start.goal_embedding, v.as_object_mut()) {
        obj.insert(
            "goal_embedding".into(),
            format!("{} values, logged at episode/goal_embedding", e.len()).into(),
        );
    }
    serde_json::to_string_pretty(&v)
}

/// Where an episode's rows go: zson's own chunk builder (`ChunkLog`, what the `.rrd` sink
/// writes) or rerun's `RecordingStream` (its public SDK; see [`log_to_stream`]).
pub trait Rows {
    /// Logs `arch` at `entity`, at `time` on the step timeline (`None`: static).
    fn row(&mut self, entity: &str, time: Option<i64>, arch: &dyn AsComponents);
    /// Logs `arch` at `entity` at the time point `tp`.
    fn row_at(&mut self, entity: EntityPath, tp: TimePoint, arch: &dyn AsComponents);
}

impl Rows for ChunkLog {
    fn row(&mut self, entity: &str, time: Option<i64>, arch: &dyn AsComponents) {
        ChunkLog::row(self, entity, time, arch);
    }

    fn row_at(&mut self, entity: EntityPath, tp: TimePoint, arch: &dyn AsComponents) {
        ChunkLog::row_at(self, entity, tp, arch);
    }
}

/// Rerun's public SDK as a [`Rows`]: each row logged on the stream at its time.
struct StreamRows<'a> {
    rec: &'a rerun::RecordingStream,
    error: Option<String>,
}

impl Rows for StreamRows<'_> {
    fn row(&mut self, entity: &str, time: Option<i64>, arch: &dyn AsComponents) {
        let tp = match time {
            Some(t) => TimePoint::default().with(rerun::Timeline::new_sequence(paths::TIMELINE), t),
            None => TimePoint::default(),
        };
        self.row_at(EntityPath::from(entity), tp, arch);
    }

    fn row_at(&mut self, entity: EntityPath, tp: TimePoint, arch: &dyn AsComponents) {
        let logged = if tp.is_static() {
            self.rec.log_static(entity, arch)
        } else {
            for (timeline, cell) in tp.iter() {
                self.rec.set_time(*timeline, *cell);
            }
            self.rec.log(entity, arch)
        };
        if let Err(e) = logged {
            self.error.get_or_insert(e.to_string());
        }
    }
}

/// Logs episode `ep` on `rec` through rerun's public SDK, with the same entities, components and
/// times as the `.rrd` sink writes (a test reads both back through rerun's Python SDK and
/// compares them; the sinks benchmark times the two).
pub fn log_to_stream(rec: &rerun::RecordingStream, ep: &EpisodeRecord) -> Result<(), StreamError> {
    // No wall-clock timeline: the recording's times are its steps.
    rec.set_log_time_enabled(false);
    let mut rows = StreamRows { rec, error: None };
    log_episode(&mut rows, ep).map_err(StreamError)?;
    rows.error.map_or(Ok(()), |e| Err(StreamError(e)))
}

/// Sends episode `ep` on `rec` through rerun's public SDK as whole chunks: zson builds them
/// ([`rerun::log::Chunk`], as the `.rrd` sink does) and the stream encodes and writes them
/// (`RecordingStream::send_chunk`). The cheapest public path; the sinks benchmark times it.
pub fn send_chunks_to_stream(
    rec: &rerun::RecordingStream,
    ep: &EpisodeRecord,
) -> Result<(), StreamError> {
    for (message, _) in episode_messages("zson", ep, 0).map_err(StreamError)? {
        if let rerun::log::LogMsg::ArrowMsg(_, arrow) = message {
            let chunk = rerun::log::Chunk::from_arrow_msg(&arrow)
                .map_err(|e| StreamError(e.to_string()))?;
            rec.send_chunk(chunk);
        }
    }
    Ok(())
}

/// What rerun's SDK (or an episode's JSON) refused while an episode was logged on a stream.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("rerun: {0}")]
pub struct StreamError(pub String);

/// All messages of one episode's recording.
pub(super) fn episode_messages(
    application_id: &'static str,
    ep: &EpisodeRecord,
    ordinal: u64,
) -> Result<Vec<Message>, String> {
    let store = StoreId::recording(application_id, recording_id(ep));
    let mut log = ChunkLog::new(store.clone(), ordinal);
    log_episode(&mut log, ep)?;
    let mut messages = vec![(store_info(&store), None)];
    messages.extend(log.finish()?);
    Ok(messages)
}

/// Logs every row of episode `ep` on `log`.
fn log_episode(log: &mut dyn Rows, ep: &EpisodeRecord) -> Result<(), String> {
    let start = &ep.start;
    log.row_at(
        EntityPath::properties(),
        TimePoint::default(),
        &rerun::RecordingInfo::new().with_name(recording_name(ep)),
    );
    let info = info_json(start).map_err(|e| e.to_string())?;
    log.row(
        paths::EPISODE_INFO,
        None,
        &rerun::TextDocument::new(format!("```json\n{info}\n```"))
            .with_media_type(rerun::MediaType::markdown()),
    );
    log.row(
        paths::EPISODE_GOAL,
        None,
        &rerun::TextDocument::new(start.goal.clone()),
    );
    if let Some(img) = &start.goal_image {
        log.row(paths::GOAL_IMAGE, None, image_archetype(img).as_ref());
    }
    if let Some(e) = &start.goal_embedding {
        log.row(
            paths::GOAL_EMBEDDING,
            None,
            &rerun::BarChart::new(e.clone()),
        );
    }
    if let Some(map) = &start.map {
        log.row(paths::MAP_IMAGE, None, image_archetype(map).as_ref());
    }
    log.row(
        paths::WORLD,
        None,
        &rerun::ViewCoordinates::RIGHT_HAND_Y_UP(),
    );
    if !start.boxes.is_empty() {
        let b = &start.boxes;
        log.row(
            paths::SCENE,
            None,
            &rerun::Boxes3D::from_centers_and_half_sizes(
                b.iter().map(|b| b.center),
                b.iter().map(|b| b.half_size),
            )
            .with_quaternions(b.iter().map(|b| {
                let (s, c) = (b.yaw * 0.5).sin_cos();
                rerun::Quaternion::from_xyzw([0.0, s, 0.0, c])
            }))
            .with_colors(b.iter().map(|b| color(b.color)))
            .with_labels(b.iter().map(|b| b.label.clone()))
            .with_fill_mode(rerun::FillMode::Solid),
        );
    }
    let ppm = start.map_pixels_per_metre;
    let to_map = |p: [f32; 3]| {
        [
            (p[0] - start.map_origin[0]) * ppm,
            (p[2] - start.map_origin[1]) * ppm,
        ]
    };
    if !start.shortest_path.is_empty() {
        let sp = &start.shortest_path;
        log.row(
            paths::MAP_SHORTEST_PATH,
            None,
            &rerun::LineStrips2D::new([sp.iter().map(|p| to_map(*p)).collect::<Vec<_>>()])
                .with_colors([color(SHORTEST)]),
        );
        log.row(
            paths::WORLD_SHORTEST_PATH,
            None,
            &rerun::LineStrips3D::new([sp.iter().map(|p| [p[0], 0.03, p[2]]).collect::<Vec<_>>()])
                .with_colors([color(SHORTEST)]),
        );
    }
    if let Some(g) = start.goal_position {
        log.row(
            paths::WORLD_GOAL,
            None,
            &rerun::Points3D::new([[g[0], 0.05, g[2]]])
                .with_radii([0.15])
                .with_colors([color(SHORTEST)]),
        );
    }
    let cam = &start.camera;
    log.row(
        paths::CAMERA,
        None,
        &rerun::Pinhole::from_focal_length_and_resolution(
            [cam.focal, cam.focal],
            [cam.width as f32, cam.height as f32],
        )
        .with_camera_xyz(rerun::components::ViewCoordinates::RUB)
        .with_image_plane_distance(0.3),
    );
    log.row(
        paths::REWARD_TERMS,
        None,
        &rerun::SeriesLines::new().with_names(REWARD_TERMS),
    );
    // Only an image goal has a heading (ObjectNav's angle is always 0).
    let has_heading = start.goal_rotation.is_some();
    let series: Vec<(String, SeriesValue, Shown)> = STEP_FIELDS
        .iter()
        .filter_map(|f| f.series.map(|get| (paths::series(f.name), get, f.shown)))
        .collect();
    let mut prev: Option<[f32; 3]> = None;
    for s in &ep.steps {
        let t = Some(i64::from(s.step));
        let (x, z) = (s.position[0], s.position[2]);
        log.row(
            paths::AGENT,
            t,
            &rerun::Transform3D::from_translation_rotation(
                [x, cam.mount_height, z],
                rerun::Quaternion::from_xyzw(s.rotation),
            ),
        );
        if let Some(img) = &s.rgb {
            log.row(paths::RGB, t, image_archetype(img).as_ref());
        }
        if let Some(img) = &s.depth {
            log.row(paths::DEPTH, t, image_archetype(img).as_ref());
        }
        // One segment a step: the blueprint shows all steps up to the cursor, so the viewer
        // draws the trail without the file repeating it.
        let p = prev.unwrap_or(s.position);
        log.row(
            paths::WORLD_TRAJECTORY,
            t,
            &rerun::LineStrips3D::new([[[p[0], 0.05, p[2]], [x, 0.05, z]]])
                .with_colors([color(TRAIL)]),
        );
        log.row(
            paths::MAP_TRAJECTORY,
            t,
            &rerun::LineStrips2D::new([[to_map(p), to_map(s.position)]])
                .with_colors([color(TRAIL)]),
        );
        prev = Some(s.position);
        log.row(
            paths::MAP_AGENT,
            t,
            &rerun::Points2D::new([to_map(s.position)])
                .with_radii([4.0])
                .with_colors([color(TRAIL)]),
        );
        // The series fields, each at `metrics/<name>` (the step-field declaration says which).
        for (entity, get, shown) in &series {
            if *shown == Shown::ImageGoalSeries && !has_heading {
                continue;
            }
            if let Some(v) = get(s) {
                log.row(entity, t, &rerun::Scalars::single(v));
            }
        }
        log.row(
            paths::REWARD_TERMS,
            t,
            &rerun::Scalars::new(s.reward_terms.map(f64::from)),
        );
        if let Some(p) = s.action_probs {
            log.row(paths::ACTION_PROBS, t, &rerun::BarChart::new(p.to_vec()));
        }
        if let Some(name) = &s.action_name {
            // The room the agent is in after the action: where a wrong turn took it.
            let text = format!(
                "{name}{}{}",
                if s.collided { " (collided)" } else { "" },
                s.room.as_ref().map_or(String::new(), |r| format!(" · {r}"))
            );
            log.row(paths::ACTIONS, t, &rerun::TextLog::new(text));
        }
    }
    let outcome = serde_json::to_string_pretty(&ep.outcome).map_err(|e| e.to_string())?;
    let last = ep.steps.last().map(|s| i64::from(s.step));
    log.row(
        paths::OUTCOME,
        Some(last.unwrap_or(0)),
        &rerun::TextDocument::new(format!("```json\n{outcome}\n```"))
            .with_media_type(rerun::MediaType::markdown()),
    );
    Ok(())
}
