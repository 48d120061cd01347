//! zson's messages decoded: the `/episode` and `/step` JSON, images, the scene's boxes and the map,
//! from single messages or whole chunks.

use std::collections::BTreeMap;

use ::mcap::records::{MessageHeader, Record};
use foxglove::Decode;
use foxglove::messages as fg;

use super::format::{EpisodeMessage, topics};
use super::raw::{Unit, decompress};
use crate::schema::{ImageData, StepRecord};

/// What to load besides the JSON records.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReadOptions {
    /// Attach RGB and depth images to the steps.
    pub images: bool,
}

/// One record of the file, decoded in file order.
pub(super) enum Item {
    Channel(u16, String),
    Message(Decoded),
    /// Consecutive steps decoded without error, with their log times: moved into the episode
    /// whole, as one chunk usually holds one episode.
    Steps(Vec<u64>, Vec<StepRecord>),
    /// A message on a channel defined in an earlier chunk of the same batch (or, outside chunks,
    /// in some chunk), decoded once the channels before it are known.
    Later(MessageHeader, Vec<u8>),
    /// A chunk that could not be read: what and where.
    Bad(String),
}

/// One message, decoded.
pub(super) struct Decoded {
    pub(super) topic: &'static str,
    pub(super) time: u64,
    pub(super) body: Result<Body, String>,
}

pub(super) enum Body {
    Episode(EpisodeMessage),
    Step(Box<StepRecord>),
    Image(ImageData),
    Scene(Vec<crate::schema::SceneBox>),
}

/// A message's topic, header and payload, borrowed.
pub(super) struct MessageRef<'a> {
    pub(super) topic: &'a str,
    pub(super) time: u64,
    pub(super) data: &'a [u8],
}

/// The topics an episode read needs.
pub(super) fn wanted_topics(options: ReadOptions) -> Vec<&'static str> {
    let mut wanted = vec![topics::EPISODE, topics::STEP, topics::SCENE];
    if options.images {
        wanted.extend([
            topics::RGB,
            topics::RGB_RAW,
            topics::DEPTH,
            topics::GOAL_IMAGE,
            topics::MAP,
        ]);
    }
    wanted
}

/// Decodes one unit of the stream: a chunk into its records, in order.
pub(super) fn decode_unit(
    unit: Unit,
    topics: &BTreeMap<u16, String>,
    wanted: &[&str],
    images: bool,
) -> Vec<Item> {
    match unit {
        Unit::Channel(id, topic) => vec![Item::Channel(id, topic)],
        Unit::Later(header, data) => vec![Item::Later(header, data)],
        Unit::Message(m) => {
            let mut out = Vec::new();
            if let Some(d) = decode(&m.topic, &m.header, &m.data, images) {
                push_decoded(&mut out, d);
            }
            out
        }
        Unit::Chunk { header, data, read } => {
            let mut out = Vec::new();
            let bad = |what: String| {
                Item::Bad(format!("a bad chunk within the first {read} bytes: {what}"))
            };
            let bytes = match decompress(&header, &data) {
                Ok(b) => b,
                Err(e) => return vec![bad(e)],
            };
            // Channels defined inside this chunk, on top of those known before the batch.
            let mut local: BTreeMap<u16, String> = BTreeMap::new();
            let mut pos = 0usize;
            while pos < bytes.len() {
                let Some(head) = bytes.get(pos..pos + 9) else {
                    out.push(bad(format!("a torn record at chunk byte {pos}")));
                    break;
                };
                let op = head[0];
                let len = u64::from_le_bytes([
                    head[1], head[2], head[3], head[4], head[5], head[6], head[7], head[8],
                ]);
                let Some(body) = usize::try_from(len)
                    .ok()
                    .and_then(|len| bytes.get(pos + 9..(pos + 9).checked_add(len)?))
                else {
                    out.push(bad(format!("a torn record at chunk byte {pos}")));
                    break;
                };
                pos += 9 + body.len();
                // Messages on unwanted channels are skipped unparsed (a message record starts
                // with its channel id, u16 little-endian).
                if op == ::mcap::records::op::MESSAGE && body.len() >= 2 {
                    let channel = u16::from_le_bytes([body[0], body[1]]);
                    let topic = local.get(&channel).or_else(|| topics.get(&channel));
                    if topic.is_some_and(|t| !wanted.contains(&t.as_str())) {
                        continue;
                    }
                }
                match ::mcap::parse_record(op, body) {
                    Ok(Record::Channel(c)) => {
                        local.insert(c.id, c.topic.clone());
                        out.push(Item::Channel(c.id, c.topic.clone()));
                    }
                    Ok(Record::Message { header, data }) => {
                        let topic = local
                            .get(&header.channel_id)
                            .or_else(|| topics.get(&header.channel_id));
                        match topic {
                            Some(t) => {
                                if let Some(mut d) = decode(t, &header, &data, images) {
                                    d.body = d.body.map_err(|e| {
                                        format!("{e} (in the chunk within the first {read} bytes)")
                                    });
                                    push_decoded(&mut out, d);
                                }
                            }
                            None => out.push(Item::Later(header, data.into_owned())),
                        }
                    }
                    Ok(_) => {}
                    Err(e) => {
                        out.push(bad(format!("a bad record at chunk byte {pos}: {e}")));
                        break;
                    }
                }
            }
            out
        }
    }
}

/// Appends a decoded message, a step to the run of steps before it.
pub(super) fn push_decoded(out: &mut Vec<Item>, d: Decoded) {
    match d.body {
        Ok(Body::Step(step)) => match out.last_mut() {
            Some(Item::Steps(times, steps)) => {
                times.push(d.time);
                steps.push(*step);
            }
            _ => out.push(Item::Steps(vec![d.time], vec![*step])),
        },
        body => out.push(Item::Message(Decoded { body, ..d })),
    }
}

/// Decodes one message of a topic an episode read uses (its JSON, image or scene), with an
/// error that names it; `None` for other topics.
pub(super) fn decode(
    topic: &str,
    header: &MessageHeader,
    data: &[u8],
    images: bool,
) -> Option<Decoded> {
    let t = header.log_time;
    let m = MessageRef {
        topic,
        time: t,
        data,
    };
    // The topic as its constant, so that decoded messages carry no string of their own.
    let topic = [
        topics::EPISODE,
        topics::STEP,
        topics::SCENE,
        topics::RGB,
        topics::RGB_RAW,
        topics::DEPTH,
        topics::GOAL_IMAGE,
        topics::MAP,
    ]
    .into_iter()
    .find(|t| *t == topic)?;
    let body = match topic {
        topics::EPISODE => serde_json::from_slice(data)
            .map(Body::Episode)
            .map_err(|e| format!("/episode message at log time {t}: {e}")),
        topics::STEP => serde_json::from_slice(data)
            .map(Body::Step)
            .map_err(|e| format!("/step message at log time {t}: {e}")),
        topics::RGB | topics::RGB_RAW | topics::DEPTH | topics::GOAL_IMAGE | topics::MAP
            if images =>
        {
            decode_image(&m).map(Body::Image)
        }
        topics::SCENE => decode_scene(&m).map(Body::Scene),
        _ => return None,
    };
    Some(Decoded {
        topic,
        time: t,
        body,
    })
}

pub(super) fn attach(step: &mut StepRecord, topic: &str, img: ImageData) {
    if topic == topics::DEPTH {
        step.depth = Some(img);
    } else {
        step.rgb = Some(img);
    }
}

/// The scene's labelled boxes from `/scene` (as the writer writes them: walls translucent
/// and unlabelled, each other cube followed in order by its label).
pub(super) fn decode_scene(m: &MessageRef<'_>) -> Result<Vec<crate::schema::SceneBox>, String> {
    let u = fg::SceneUpdate::decode(m.data)
        .map_err(|e| format!("{} at log time {}: {e}", m.topic, m.time))?;
    let mut out = Vec::new();
    for ent in &u.entities {
        let mut labels = ent.texts.iter().map(|t| t.text.clone());
        for c in &ent.cubes {
            let color = c.color.unwrap_or_default();
            let label = if color.a < 0.99 {
                "wall".to_string()
            } else {
                labels.next().unwrap_or_default()
            };
            let pose = c.pose.unwrap_or_default();
            let p = pose.position.unwrap_or_default();
            let q = pose.orientation.unwrap_or_default();
            let s = c.size.unwrap_or_default();
            let byte = |v: f64| (v * 255.0).round().clamp(0.0, 255.0) as u8;
            out.push(crate::schema::SceneBox {
                label,
                center: [p.x as f32, p.y as f32, p.z as f32],
                half_size: [(s.x / 2.0) as f32, (s.y / 2.0) as f32, (s.z / 2.0) as f32],
                yaw: (2.0 * q.y.atan2(q.w)) as f32,
                color: [byte(color.r), byte(color.g), byte(color.b)],
            });
        }
    }
    Ok(out)
}

pub(super) fn decode_image(m: &MessageRef<'_>) -> Result<ImageData, String> {
    let at = |e: &dyn std::fmt::Display| format!("{} at log time {}: {e}", m.topic, m.time);
    match m.topic {
        topics::RGB | topics::MAP | topics::GOAL_IMAGE => {
            let img = fg::CompressedImage::decode(m.data).map_err(|e| at(&e))?;
            let bytes = img.data.to_vec();
            let size = image::ImageReader::new(std::io::Cursor::new(&bytes))
                .with_guessed_format()
                .map_err(|e| at(&e))?
                .into_dimensions()
                .map_err(|e| at(&e))?;
            Ok(match img.format.as_str() {
                "png" => ImageData::Png {
                    width: size.0,
                    height: size.1,
                    bytes,
                },
                _ => ImageData::Jpeg {
                    width: size.0,
                    height: size.1,
                    bytes,
                },
            })
        }
        _ => {
            let img = fg::RawImage::decode(m.data).map_err(|e| at(&e))?;
            match img.encoding.as_str() {
                "rgb8" => Ok(ImageData::Rgb {
                    width: img.width,
                    height: img.height,
                    pixels: img.data.to_vec(),
                }),
                "32FC1" => Ok(ImageData::Depth {
                    width: img.width,
                    height: img.height,
                    metres: img
                        .data
                        .chunks_exact(4)
                        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                        .collect(),
                }),
                other => Err(at(&format!("unsupported raw image encoding {other:?}"))),
            }
        }
    }
}
