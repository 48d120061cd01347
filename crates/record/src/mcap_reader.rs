//! The MCAP reader: a recording back into [`EpisodeRecord`]s, one episode at a time.
//!
//! It reads the file front to back (no index needed), so it also reads files whose writer was
//! killed: every episode whose end message was written comes back, and [`McapEpisodes::truncated`]
//! says whether the file ended before its footer. It relies on the topics and JSON messages only, so a file
//! written by another producer in the same schema (for example Python's `mcap` package) reads too.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use ::mcap::records::{MessageHeader, Record};
use ::mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use foxglove::Decode;
use foxglove::messages as fg;

use crate::mcap_writer::{EpisodeMessage, McapError, topics};
use crate::schema::{EpisodeRecord, ImageData, StepRecord};

/// One message as stored: its channel's topic, header and payload.
#[derive(Debug, Clone)]
pub struct RawMessage {
    /// The channel's topic.
    pub topic: String,
    /// The message header (channel id, sequence, times).
    pub header: MessageHeader,
    /// The payload.
    pub data: Vec<u8>,
}

/// Streams the messages of a file in file order, stopping quietly at a torn tail.
pub struct RawMessages {
    path: PathBuf,
    file: File,
    reader: LinearReader,
    topics: BTreeMap<u16, String>,
    /// Topics to read (None: all).
    wanted: Option<std::collections::BTreeSet<String>>,
    /// Channels of unwanted topics.
    skip: std::collections::BTreeSet<u16>,
    truncated: bool,
    /// Bytes read from the file so far, and what cut the stream short (with where).
    read: u64,
    cut: Option<String>,
    footer: bool,
    done: bool,
}

impl RawMessages {
    /// Opens a file.
    pub fn open(path: &Path) -> Result<Self, McapError> {
        let file = File::open(path).map_err(|source| McapError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            // A killed writer leaves no footer and no end magic.
            reader: LinearReader::new_with_options(
                LinearReaderOptions::default().with_skip_end_magic(true),
            ),
            topics: BTreeMap::new(),
            wanted: None,
            skip: std::collections::BTreeSet::new(),
            truncated: false,
            read: 0,
            cut: None,
            footer: false,
            done: false,
        })
    }

    /// Reads only messages on these topics (set before the first message).
    pub fn only(&mut self, topics: &[&str]) {
        self.wanted = Some(topics.iter().map(|t| t.to_string()).collect());
    }

    /// Whether the file ended before its footer (its writer was killed or is still writing).
    pub fn truncated(&self) -> bool {
        self.truncated || !self.footer
    }

    /// What cut the stream short, and where (`None` for a complete file).
    pub fn cut(&self) -> Option<String> {
        self.cut.clone().or_else(|| {
            (self.done && !self.footer)
                .then(|| format!("the stream ended at byte {} without a footer", self.read))
        })
    }

    /// The next message, `None` at the end (or at a torn tail).
    pub fn next_message(&mut self) -> Result<Option<RawMessage>, McapError> {
        while !self.done {
            let event = match self.reader.next_event() {
                None => {
                    self.done = true;
                    return Ok(None);
                }
                Some(Err(e)) => {
                    // A bad record after good ones is a torn tail: stop there.
                    self.done = true;
                    self.truncated = true;
                    self.cut = Some(format!(
                        "a bad record within the first {} bytes: {e}",
                        self.read
                    ));
                    if self.topics.is_empty() {
                        return Err(McapError::Mcap {
                            path: self.path.clone(),
                            source: e,
                        });
                    }
                    return Ok(None);
                }
                Some(Ok(ev)) => ev,
            };
            match event {
                LinearReadEvent::ReadRequest(n) => {
                    let buf = self.reader.insert(n);
                    let got = self.file.read(buf).map_err(|source| McapError::Io {
                        path: self.path.clone(),
                        source,
                    })?;
                    self.reader.notify_read(got);
                    self.read += got as u64;
                    if got == 0 {
                        // End of file before the reader was satisfied: no footer.
                        self.done = true;
                        self.truncated = true;
                        self.cut = Some(format!(
                            "the file ends at byte {} without a footer",
                            self.read
                        ));
                        return Ok(None);
                    }
                }
                LinearReadEvent::Record { data, opcode } => {
                    // Messages on unwanted channels are skipped unparsed and uncopied (a
                    // message record starts with its channel id, u16 little-endian).
                    if opcode == ::mcap::records::op::MESSAGE
                        && data.len() >= 2
                        && self.skip.contains(&u16::from_le_bytes([data[0], data[1]]))
                    {
                        continue;
                    }
                    let record = match ::mcap::parse_record(opcode, data) {
                        Ok(r) => r,
                        Err(_) => {
                            self.done = true;
                            self.truncated = true;
                            return Ok(None);
                        }
                    };
                    match record {
                        Record::Channel(c) => {
                            if self.wanted.as_ref().is_some_and(|w| !w.contains(&c.topic)) {
                                self.skip.insert(c.id);
                            }
                            self.topics.insert(c.id, c.topic.clone());
                        }
                        Record::Message { header, data } => {
                            let topic =
                                self.topics
                                    .get(&header.channel_id)
                                    .cloned()
                                    .ok_or_else(|| McapError::Format {
                                        path: self.path.clone(),
                                        what: format!(
                                            "message on channel {} before the channel record",
                                            header.channel_id
                                        ),
                                    })?;
                            return Ok(Some(RawMessage {
                                topic,
                                header,
                                data: data.into_owned(),
                            }));
                        }
                        Record::Footer(_) => {
                            self.footer = true;
                            self.done = true;
                            return Ok(None);
                        }
                        _ => {}
                    }
                }
            }
        }
        Ok(None)
    }
}

/// What to load besides the JSON records.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReadOptions {
    /// Attach RGB and depth images to the steps.
    pub images: bool,
}

/// Streams the episodes of a file.
pub struct McapEpisodes {
    raw: RawMessages,
    options: ReadOptions,
    current: Option<(EpisodeRecordBuilder, BTreeMap<u64, usize>)>,
    pending: BTreeMap<u64, Vec<(String, ImageData)>>,
}

struct EpisodeRecordBuilder {
    start: crate::schema::EpisodeStart,
    steps: Vec<StepRecord>,
}

impl McapEpisodes {
    /// Opens a file.
    pub fn open(path: &Path, options: ReadOptions) -> Result<Self, McapError> {
        let mut raw = RawMessages::open(path)?;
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
        raw.only(&wanted);
        Ok(Self {
            raw,
            options,
            current: None,
            pending: BTreeMap::new(),
        })
    }

    /// Whether the file ended before its footer (a killed writer); call after the last episode.
    pub fn truncated(&self) -> bool {
        self.raw.truncated() || self.current.is_some()
    }

    /// What cut the file short and where, for a report; `None` for a complete file.
    pub fn cut(&self) -> Option<String> {
        let dropped = self.current.as_ref().map(|(b, _)| {
            format!(
                "episode {} was incomplete and is left out",
                b.start.episode_id
            )
        });
        match (self.raw.cut(), dropped) {
            (Some(c), Some(d)) => Some(format!("{c}; {d}")),
            (c, d) => c.or(d),
        }
    }

    fn format(&self, what: String) -> McapError {
        McapError::Format {
            path: self.raw.path.clone(),
            what,
        }
    }

    /// The next complete episode, `None` when there are no more.
    pub fn next_episode(&mut self) -> Result<Option<EpisodeRecord>, McapError> {
        while let Some(m) = self.raw.next_message()? {
            let t = m.header.log_time;
            match m.topic.as_str() {
                topics::EPISODE => {
                    let msg: EpisodeMessage = serde_json::from_slice(&m.data).map_err(|e| {
                        self.format(format!("/episode message at log time {t}: {e}"))
                    })?;
                    match msg {
                        EpisodeMessage::Start(start) => {
                            self.pending.clear();
                            self.current = Some((
                                EpisodeRecordBuilder {
                                    start: *start,
                                    steps: Vec::new(),
                                },
                                BTreeMap::new(),
                            ));
                        }
                        EpisodeMessage::End(outcome) => {
                            let Some((b, _)) = self.current.take() else {
                                return Err(self.format(format!(
                                    "/episode end of {} without a start",
                                    outcome.episode_id
                                )));
                            };
                            return Ok(Some(EpisodeRecord {
                                start: b.start,
                                steps: b.steps,
                                outcome,
                            }));
                        }
                    }
                }
                topics::STEP => {
                    let mut step: StepRecord = serde_json::from_slice(&m.data)
                        .map_err(|e| self.format(format!("/step message at log time {t}: {e}")))?;
                    let Some((b, by_time)) = self.current.as_mut() else {
                        return Err(self.format(format!(
                            "/step of episode {} outside an episode",
                            step.episode_id
                        )));
                    };
                    for (topic, img) in self.pending.remove(&t).unwrap_or_default() {
                        attach(&mut step, &topic, img);
                    }
                    // Images find their step by log time; without images nothing asks.
                    if self.options.images {
                        by_time.insert(t, b.steps.len());
                    }
                    b.steps.push(step);
                }
                topics::RGB | topics::RGB_RAW | topics::DEPTH if self.options.images => {
                    let img = decode_image(&m).map_err(|e| self.format(e))?;
                    if let Some((b, by_time)) = self.current.as_mut() {
                        match by_time.get(&t) {
                            Some(&i) => attach(&mut b.steps[i], &m.topic, img),
                            None => self.pending.entry(t).or_default().push((m.topic, img)),
                        }
                    }
                }
                topics::SCENE => {
                    let boxes = decode_scene(&m).map_err(|e| self.format(e))?;
                    if let Some((b, _)) = self.current.as_mut() {
                        b.start.boxes = boxes;
                    }
                }
                topics::GOAL_IMAGE | topics::MAP if self.options.images => {
                    let img = decode_image(&m).map_err(|e| self.format(e))?;
                    if let Some((b, _)) = self.current.as_mut() {
                        if m.topic == topics::MAP {
                            b.start.map = Some(img);
                        } else {
                            b.start.goal_image = Some(img);
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(None)
    }
}

impl Iterator for McapEpisodes {
    type Item = Result<EpisodeRecord, McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_episode().transpose()
    }
}

fn attach(step: &mut StepRecord, topic: &str, img: ImageData) {
    if topic == topics::DEPTH {
        step.depth = Some(img);
    } else {
        step.rgb = Some(img);
    }
}

/// The scene's labelled boxes from `/scene` (as `mcap_writer` writes them: walls translucent
/// and unlabelled, each other cube followed in order by its label).
fn decode_scene(m: &RawMessage) -> Result<Vec<crate::schema::SceneBox>, String> {
    let u = fg::SceneUpdate::decode(m.data.as_slice())
        .map_err(|e| format!("{} at log time {}: {e}", m.topic, m.header.log_time))?;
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

fn decode_image(m: &RawMessage) -> Result<ImageData, String> {
    let at =
        |e: &dyn std::fmt::Display| format!("{} at log time {}: {e}", m.topic, m.header.log_time);
    match m.topic.as_str() {
        topics::RGB | topics::MAP | topics::GOAL_IMAGE => {
            let img = fg::CompressedImage::decode(m.data.as_slice()).map_err(|e| at(&e))?;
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
            let img = fg::RawImage::decode(m.data.as_slice()).map_err(|e| at(&e))?;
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

/// Reads every complete episode of a file (see [`McapEpisodes`] to stream them instead).
pub fn read_episodes(path: &Path, options: ReadOptions) -> Result<Vec<EpisodeRecord>, McapError> {
    McapEpisodes::open(path, options)?.collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixture;
    use crate::mcap_writer::{McapWriter, copy_episodes};

    fn write(path: &Path, eps: &[EpisodeRecord]) {
        let mut w = McapWriter::create(path).unwrap();
        for e in eps {
            w.write(e).unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn episodes_come_back_as_written_with_images() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        let eps = vec![fixture::episode("s/0", 0, 5), fixture::episode("s/1", 3, 2)];
        write(&path, &eps);
        let back = read_episodes(&path, ReadOptions { images: true }).unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in eps.iter().zip(&back) {
            // Boxes travel as a SceneUpdate, not in the JSON: their yaw comes back through a
            // quaternion (to rounding); the rest is exact.
            assert_eq!(a.start.boxes.len(), b.start.boxes.len());
            assert!(!a.start.boxes.is_empty());
            for (x, y) in a.start.boxes.iter().zip(&b.start.boxes) {
                assert_eq!(
                    (&x.label, x.center, x.half_size, x.color),
                    (&y.label, y.center, y.half_size, y.color)
                );
                assert!((x.yaw - y.yaw).abs() < 1e-5, "yaw {} vs {}", x.yaw, y.yaw);
            }
            let mut want = a.clone();
            want.start.boxes = b.start.boxes.clone();
            assert_eq!(b, &want);
        }
        let mut r = McapEpisodes::open(&path, ReadOptions::default()).unwrap();
        let plain: Vec<_> = r.by_ref().collect::<Result<_, _>>().unwrap();
        assert!(!r.truncated(), "a finished file has its footer");
        assert!(plain[0].steps.iter().all(|s| s.rgb.is_none()));
        assert_eq!(plain[0].steps.len(), 6);
    }

    #[test]
    fn a_torn_file_gives_back_every_complete_episode() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        let eps: Vec<_> = (0..3).map(|i| fixture::episode("s/0", i, 4)).collect();
        let mut w = McapWriter::create(&path).unwrap();
        w.write(&eps[0]).unwrap();
        w.write(&eps[1]).unwrap();
        // Each episode is flushed to the file when written: this is what a kill now leaves.
        let prefix = std::fs::metadata(&path).unwrap().len() as usize;
        w.write(&eps[2]).unwrap();
        let third = std::fs::metadata(&path).unwrap().len() as usize;
        w.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        for (cut, want) in [
            (prefix, 2),
            (prefix + 1, 2),
            ((prefix + third) / 2, 2),
            (third, 3),
            (bytes.len() - 30, 3),
        ] {
            let torn = dir.path().join("torn.mcap");
            std::fs::write(&torn, &bytes[..cut]).unwrap();
            let mut r = McapEpisodes::open(&torn, ReadOptions { images: true }).unwrap();
            let got: Vec<_> = r.by_ref().collect::<Result<_, _>>().unwrap();
            assert_eq!(got.len(), want, "cut at {cut} of {}", bytes.len());
            assert_eq!(got[1], {
                let mut e = eps[1].clone();
                e.start.boxes = got[1].start.boxes.clone();
                e
            });
            assert!(r.truncated(), "cut at {cut}: no footer");
            // The report says where the file stops.
            let why = r.cut().expect("a cut file says why");
            assert!(
                why.contains("byte") && why.contains(&cut.to_string())
                    || why.contains("bad record"),
                "{why}"
            );
        }
        let mut whole = McapEpisodes::open(&path, ReadOptions::default()).unwrap();
        while whole.next_episode().unwrap().is_some() {}
        assert_eq!(whole.cut(), None);
    }

    #[test]
    fn copying_episodes_gives_the_same_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let eps: Vec<_> = (0..3).map(|i| fixture::episode("s/0", i, 30)).collect();
        let full = dir.path().join("full.mcap");
        write(&full, &eps);
        let copy = dir.path().join("copy.mcap");
        let mut w = McapWriter::create(&copy).unwrap();
        let keys = copy_episodes(&full, &mut w, 2).unwrap();
        assert_eq!(
            keys,
            vec![("s/0".into(), "0".into()), ("s/0".into(), "1".into())]
        );
        w.write(&eps[2]).unwrap();
        w.finish().unwrap();
        assert_eq!(std::fs::read(&full).unwrap(), std::fs::read(&copy).unwrap());
    }

    #[test]
    fn not_an_mcap_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.mcap");
        std::fs::write(&path, b"hello, this is not an mcap file at all").unwrap();
        let e = read_episodes(&path, ReadOptions::default()).unwrap_err();
        assert!(e.to_string().contains("x.mcap"), "{e}");
    }
}
