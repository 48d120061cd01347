//! The MCAP sink: Foxglove's protobuf schemas for images, calibration, transforms and the scene,
//! JSON channels (with JSON schemas) for `/episode` and `/step`; zstd chunks with indexes.
//!
//! Log times are simulated: step `k` of an episode is at the episode's start plus
//! `k ×` [`STEP_NS`], and each episode starts [`EPISODE_GAP_NS`] after the previous one ended, so
//! times grow from 0 across the run and the same run gives the same bytes. Each episode ends its
//! chunk and flushes, so a killed run keeps every completed episode.
//!
//! The house (`/scene`, `/map`) is logged when it changes, at the start of the first of each run
//! of consecutive episodes in one house: it is the same for all of them, and logged per episode it
//! was most of a short episode's bytes. Foxglove keeps a scene entity until it is replaced and
//! shows the latest image before the cursor, so every episode still shows its house; the reader
//! ([`super::reader`]) gives every episode its house's boxes and map.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use foxglove::Encode;
use foxglove::messages as fg;
use serde::Serialize;

use super::format::{
    EPISODE_GAP_NS, EpisodeMessage, HOUSE_ENTITY, McapError, STEP_NS, channel_schema, frames,
    topics,
};
use crate::schema::{EpisodeRecord, EpisodeStart, ImageData};

/// A `/step` message: the step, keyed by its episode's `(scene_id, episode_id)` (episode ids
/// repeat across houses, so a step joins its episode by both).
#[derive(Serialize)]
struct StepMessage<'a> {
    scene_id: &'a str,
    #[serde(flatten)]
    step: &'a crate::schema::StepRecord,
}

/// Writes a run's episodes to one `.mcap` file.
pub struct McapWriter {
    path: PathBuf,
    writer: ::mcap::Writer<BufWriter<File>>,
    /// The channels declared so far, by topic.
    channels: BTreeMap<String, u16>,
    /// Log time of the next episode's start.
    clock: u64,
    sequence: u32,
    /// The scene id of the house last logged on `/scene` and `/map`.
    house: Option<String>,
}

/// Writer options that make the bytes depend only on the messages: one compression thread
/// (zstd's multi-threaded output depends on the thread count) and the default chunk size.
fn write_options() -> ::mcap::WriteOptions {
    ::mcap::WriteOptions::new()
        .compression(Some(::mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .library("zson-record")
}

impl McapWriter {
    /// Creates (truncates) the file; channels are declared as their first messages come.
    pub fn create(path: &Path) -> Result<Self, McapError> {
        let io = |source| McapError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::create(path).map_err(io)?;
        let mk = |source| McapError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        let writer = write_options().create(BufWriter::new(file)).map_err(mk)?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            channels: BTreeMap::new(),
            clock: 0,
            sequence: 0,
            house: None,
        })
    }

    fn mcap_err(&self, source: ::mcap::McapError) -> McapError {
        McapError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    /// The id of `topic`'s channel, declared (with its schema) on first use.
    fn channel(&mut self, topic: &str) -> Result<u16, McapError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let (name, encoding, schema, message_encoding) =
            channel_schema(topic).ok_or_else(|| McapError::Format {
                path: self.path.clone(),
                what: format!("no schema for topic {topic}"),
            })?;
        let id = self
            .writer
            .add_schema(&name, &encoding, &schema)
            .and_then(|s| {
                self.writer
                    .add_channel(s, topic, message_encoding, &BTreeMap::new())
            })
            .map_err(|e| self.mcap_err(e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    fn put(&mut self, topic: &str, time: u64, data: &[u8]) -> Result<(), McapError> {
        let channel = self.channel(topic)?;
        let header = ::mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time,
            publish_time: time,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| self.mcap_err(e))
    }

    fn put_proto(&mut self, topic: &str, time: u64, msg: &impl Encode) -> Result<(), McapError> {
        let mut buf = Vec::with_capacity(msg.encoded_len().unwrap_or(64));
        msg.encode(&mut buf).map_err(|e| McapError::Format {
            path: self.path.clone(),
            what: format!("encoding a protobuf message: {e}"),
        })?;
        self.put(topic, time, &buf)
    }

    fn put_json(
        &mut self,
        topic: &str,
        time: u64,
        value: &impl Serialize,
    ) -> Result<(), McapError> {
        let text = serde_json::to_vec(value).map_err(|e| McapError::Format {
            path: self.path.clone(),
            what: format!("encoding JSON: {e}"),
        })?;
        self.put(topic, time, &text)
    }

    /// Appends one episode, ends its chunk and flushes the file.
    pub fn write(&mut self, ep: &EpisodeRecord) -> Result<(), McapError> {
        let t0 = self.clock;
        let start = &ep.start;
        let ts = |t: u64| Some(timestamp(t));
        self.put_json(
            topics::EPISODE,
            t0,
            &EpisodeMessage::Start(Box::new(start.clone())),
        )?;
        let cam = &start.camera;
        let (w, h, f) = (
            f64::from(cam.width),
            f64::from(cam.height),
            f64::from(cam.focal),
        );
        let (cx, cy) = (w / 2.0, h / 2.0);
        self.put_proto(
            topics::CALIBRATION,
            t0,
            &fg::CameraCalibration {
                timestamp: ts(t0),
                frame_id: frames::CAMERA.into(),
                width: cam.width,
                height: cam.height,
                distortion_model: "plumb_bob".into(),
                d: vec![0.0; 5],
                k: vec![f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0],
                r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                p: vec![f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            },
        )?;
        // Habitat's Y-up world hangs under a Z-up root, a quarter turn about x (y -> z).
        let half = std::f64::consts::FRAC_1_SQRT_2;
        self.put_proto(
            topics::TF,
            t0,
            &fg::FrameTransform {
                timestamp: ts(t0),
                parent_frame_id: frames::MAP.into(),
                child_frame_id: frames::WORLD.into(),
                translation: Some(vec3([0.0; 3])),
                rotation: Some(fg::Quaternion {
                    x: half,
                    y: 0.0,
                    z: 0.0,
                    w: half,
                }),
            },
        )?;
        // The camera is fixed on the agent: Habitat's camera looks along -z with +y up; the
        // optical frame looks along +z with +y down, a half turn about x.
        self.put_proto(
            topics::TF,
            t0,
            &fg::FrameTransform {
                timestamp: ts(t0),
                parent_frame_id: frames::AGENT.into(),
                child_frame_id: frames::CAMERA.into(),
                translation: Some(vec3([0.0, cam.mount_height, 0.0])),
                rotation: Some(fg::Quaternion {
                    x: 1.0,
                    y: 0.0,
                    z: 0.0,
                    w: 0.0,
                }),
            },
        )?;
        if self.house.as_deref() != Some(start.scene_id.as_str()) {
            self.put_proto(topics::SCENE, t0, &scene_update(start, t0))?;
            if let Some(img) = &start.map {
                self.put_image(topics::MAP, topics::MAP, t0, img, frames::WORLD)?;
            }
            self.house = Some(start.scene_id.clone());
        }
        if let Some(img) = &start.goal_image {
            self.put_image(
                topics::GOAL_IMAGE,
                topics::GOAL_IMAGE,
                t0,
                img,
                frames::CAMERA,
            )?;
        }
        let mut t = t0;
        for s in &ep.steps {
            t = t0 + u64::from(s.step) * STEP_NS;
            self.put_proto(
                topics::TF,
                t,
                &fg::FrameTransform {
                    timestamp: ts(t),
                    parent_frame_id: frames::WORLD.into(),
                    child_frame_id: frames::AGENT.into(),
                    translation: Some(vec3(s.position)),
                    rotation: Some(fg::Quaternion {
                        x: f64::from(s.rotation[0]),
                        y: f64::from(s.rotation[1]),
                        z: f64::from(s.rotation[2]),
                        w: f64::from(s.rotation[3]),
                    }),
                },
            )?;
            if let Some(img) = &s.rgb {
                self.put_image(topics::RGB, topics::RGB_RAW, t, img, frames::CAMERA)?;
            }
            if let Some(img) = &s.depth {
                self.put_image(topics::DEPTH, topics::DEPTH, t, img, frames::CAMERA)?;
            }
            let step = StepMessage {
                scene_id: &start.scene_id,
                step: s,
            };
            self.put_json(topics::STEP, t, &step)?;
        }
        self.put_json(topics::EPISODE, t, &EpisodeMessage::End(ep.outcome.clone()))?;
        self.clock = t + EPISODE_GAP_NS;
        self.writer.flush().map_err(|e| self.mcap_err(e))
    }

    /// An image on `compressed` (JPEG, PNG) or `raw` (RGB, depth).
    fn put_image(
        &mut self,
        compressed: &str,
        raw: &str,
        t: u64,
        img: &ImageData,
        frame: &str,
    ) -> Result<(), McapError> {
        let timestamp = Some(timestamp(t));
        match img {
            ImageData::Jpeg { bytes, .. } | ImageData::Png { bytes, .. } => {
                let format = if matches!(img, ImageData::Jpeg { .. }) {
                    "jpeg"
                } else {
                    "png"
                };
                self.put_proto(
                    compressed,
                    t,
                    &fg::CompressedImage {
                        timestamp,
                        frame_id: frame.into(),
                        data: bytes.clone().into(),
                        format: format.into(),
                    },
                )
            }
            ImageData::Rgb {
                width,
                height,
                pixels,
            } => self.put_raw(raw, t, frame, [*width, *height], "rgb8", 3, pixels.clone()),
            ImageData::Depth {
                width,
                height,
                metres,
            } => {
                let data = metres.iter().flat_map(|d| d.to_le_bytes()).collect();
                self.put_raw(raw, t, frame, [*width, *height], "32FC1", 4, data)
            }
        }
    }

    /// A foxglove.RawImage of `bytes_per_pixel`-byte pixels, row-major.
    #[allow(clippy::too_many_arguments)]
    fn put_raw(
        &mut self,
        topic: &str,
        t: u64,
        frame: &str,
        [width, height]: [u32; 2],
        encoding: &str,
        bytes_per_pixel: u32,
        data: Vec<u8>,
    ) -> Result<(), McapError> {
        self.put_proto(
            topic,
            t,
            &fg::RawImage {
                timestamp: Some(timestamp(t)),
                frame_id: frame.into(),
                width,
                height,
                encoding: encoding.into(),
                step: width * bytes_per_pixel,
                data: data.into(),
            },
        )
    }

    /// Copies a message of a file this writer made earlier, unchanged (for `--resume`). Its
    /// channel is declared here when the copy first needs it, as it was when the message was
    /// first written, so the copy has the same channel ids and bytes.
    pub fn copy(
        &mut self,
        topic: &str,
        header: &::mcap::records::MessageHeader,
        data: &[u8],
    ) -> Result<(), McapError> {
        let header = ::mcap::records::MessageHeader {
            channel_id: self.channel(topic)?,
            ..*header
        };
        self.sequence = header.sequence.wrapping_add(1);
        self.clock = header.log_time + EPISODE_GAP_NS;
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| self.mcap_err(e))
    }

    /// Records that the house last logged is `scene_id`'s, as when its episodes were written
    /// here (copied episodes carry their house's messages).
    pub(super) fn set_house(&mut self, scene_id: &str) {
        self.house = Some(scene_id.to_string());
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Ends the chunk in progress and flushes (after copied episodes).
    pub fn flush(&mut self) -> Result<(), McapError> {
        self.writer.flush().map_err(|e| self.mcap_err(e))
    }

    /// Writes the summary (indexes, statistics) and the footer.
    pub fn finish(mut self) -> Result<(), McapError> {
        self.writer.finish().map_err(|e| self.mcap_err(e))?;
        Ok(())
    }
}

fn timestamp(t: u64) -> fg::Timestamp {
    fg::Timestamp::new((t / 1_000_000_000) as u32, (t % 1_000_000_000) as u32)
}

fn vec3(p: [f32; 3]) -> fg::Vector3 {
    fg::Vector3 {
        x: f64::from(p[0]),
        y: f64::from(p[1]),
        z: f64::from(p[2]),
    }
}

/// Walls and objects as cubes with their labels, in the world frame.
fn scene_update(start: &EpisodeStart, t: u64) -> fg::SceneUpdate {
    let mut cubes = Vec::with_capacity(start.boxes.len());
    let mut texts = Vec::new();
    for b in &start.boxes {
        let (s, c) = (b.yaw * 0.5).sin_cos();
        let pose = fg::Pose {
            position: Some(vec3(b.center)),
            orientation: Some(fg::Quaternion {
                x: 0.0,
                y: f64::from(s),
                z: 0.0,
                w: f64::from(c),
            }),
        };
        let color = fg::Color {
            r: f64::from(b.color[0]) / 255.0,
            g: f64::from(b.color[1]) / 255.0,
            b: f64::from(b.color[2]) / 255.0,
            a: if b.label == "wall" { 0.6 } else { 1.0 },
        };
        if b.label != "wall" {
            texts.push(fg::TextPrimitive {
                pose: Some(fg::Pose {
                    position: Some(vec3([
                        b.center[0],
                        b.center[1] + b.half_size[1] + 0.1,
                        b.center[2],
                    ])),
                    orientation: None,
                }),
                billboard: true,
                font_size: 14.0,
                scale_invariant: true,
                color: Some(fg::Color {
                    r: 1.0,
                    g: 1.0,
                    b: 1.0,
                    a: 1.0,
                }),
                text: b.label.clone(),
            });
        }
        cubes.push(fg::CubePrimitive {
            pose: Some(pose),
            size: Some(vec3([
                b.half_size[0] * 2.0,
                b.half_size[1] * 2.0,
                b.half_size[2] * 2.0,
            ])),
            color: Some(color),
        });
    }
    fg::SceneUpdate {
        deletions: Vec::new(),
        entities: vec![fg::SceneEntity {
            timestamp: Some(timestamp(t)),
            frame_id: frames::WORLD.into(),
            id: HOUSE_ENTITY.into(),
            lifetime: None,
            frame_locked: false,
            metadata: Vec::new(),
            cubes,
            texts,
            ..Default::default()
        }],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixture;
    use crate::mcap::{episode_schema, step_schema};

    fn keys(v: &serde_json::Value) -> Vec<String> {
        v.as_object().unwrap().keys().cloned().collect()
    }

    #[test]
    fn json_schemas_name_every_field_written() {
        let ep = fixture::episode("s/0", 0, 2);
        let step_schema: serde_json::Value = serde_json::from_str(step_schema()).unwrap();
        let props = &step_schema["properties"];
        let step = StepMessage {
            scene_id: &ep.start.scene_id,
            step: &ep.steps[1],
        };
        let step = serde_json::to_value(&step).unwrap();
        for k in step_schema["required"].as_array().unwrap() {
            assert!(step.get(k.as_str().unwrap()).is_some(), "/step lacks {k}");
        }
        for k in keys(&step) {
            assert!(
                props.get(&k).is_some(),
                "/step field {k} missing from its schema"
            );
        }
        let ep_schema: serde_json::Value = serde_json::from_str(episode_schema()).unwrap();
        let props = &ep_schema["properties"];
        for msg in [
            EpisodeMessage::Start(Box::new(ep.start.clone())),
            EpisodeMessage::End(ep.outcome.clone()),
        ] {
            for k in keys(&serde_json::to_value(&msg).unwrap()) {
                assert!(
                    props.get(&k).is_some(),
                    "/episode field {k} missing from its schema"
                );
            }
        }
    }

    #[test]
    fn log_times_grow_from_zero_across_episodes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let mut w = McapWriter::create(&path).unwrap();
        w.write(&fixture::episode("s/0", 0, 3)).unwrap();
        w.write(&fixture::episode("s/0", 1, 2)).unwrap();
        w.finish().unwrap();
        let mut raw = super::super::raw::RawMessages::open(&path).unwrap();
        let mut steps = Vec::new();
        let mut last = 0;
        while let Some(m) = raw.next_message().unwrap() {
            assert!(m.header.log_time >= last, "times go back at {}", m.topic);
            last = m.header.log_time;
            if m.topic == topics::STEP {
                steps.push(m.header.log_time);
            }
        }
        let s = STEP_NS;
        let second = 3 * s + EPISODE_GAP_NS;
        assert_eq!(
            steps,
            vec![0, s, 2 * s, 3 * s, second, second + s, second + 2 * s]
        );
    }

    #[test]
    fn the_same_episodes_give_the_same_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let mut files = Vec::new();
        for i in 0..2 {
            let path = dir.path().join(format!("{i}.mcap"));
            let mut w = McapWriter::create(&path).unwrap();
            w.write(&fixture::episode("s/0", 0, 40)).unwrap();
            w.finish().unwrap();
            files.push(std::fs::read(&path).unwrap());
        }
        assert_eq!(files[0], files[1]);
    }

    #[test]
    fn an_unwritable_path_names_the_file() {
        let e = McapWriter::create(Path::new("/nonexistent-dir/x.mcap"))
            .err()
            .unwrap();
        assert!(e.to_string().contains("/nonexistent-dir/x.mcap"), "{e}");
    }
}
