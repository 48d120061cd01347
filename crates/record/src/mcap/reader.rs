//! The MCAP reader: a recording back into [`EpisodeRecord`]s, one episode at a time.
//!
//! It reads the file front to back (no index needed), so it also reads files whose writer was
//! killed: every episode whose end message was written comes back, and [`McapEpisodes::truncated`]
//! says whether the file ended before its footer. It relies on the topics and JSON messages only, so a file
//! written by another producer in the same schema (for example Python's `mcap` package) reads too.
//!
//! A house's `/scene` and `/map` hold until the next ones: an episode without its own takes those
//! last logged for its scene id (zson's writer logs them once for consecutive episodes of a
//! house; a producer that logs them with every episode reads the same).

use std::collections::{BTreeMap, VecDeque};
use std::path::Path;

use super::decode::{Body, Decoded, Item, ReadOptions, attach, decode, decode_unit, wanted_topics};
use super::format::{EpisodeMessage, McapError, topics};
use super::raw::{RawMessages, Unit, read_units};
use crate::schema::{EpisodeRecord, ImageData, StepRecord};

/// Streams the episodes of a file.
///
/// Chunks are read whole and decompressed and decoded (JSON, images, scene) on rayon's threads,
/// a few at a time, then assembled into episodes in file order: the episodes, and the first
/// error, are those of a message-by-message read, whatever the thread count.
pub struct McapEpisodes {
    raw: RawMessages,
    options: ReadOptions,
    /// Topics of the channels seen so far.
    topics: BTreeMap<u16, String>,
    current: Option<(EpisodeRecordBuilder, BTreeMap<u64, usize>)>,
    pending: BTreeMap<u64, Vec<(&'static str, ImageData)>>,
    /// Decoded records not yet assembled, in file order.
    ready: VecDeque<Item>,
    /// A chunk that could not be read, and where: reading stopped there.
    bad_chunk: Option<String>,
    /// The units read while the previous ones were decoding.
    ahead: Option<Result<Vec<Unit>, McapError>>,
    /// Episodes returned so far.
    complete: usize,
    /// The topics read (see [`wanted_topics`]).
    wanted: Vec<&'static str>,
    /// The house last logged, for the episodes after it in the same house.
    house: House,
}

/// A house's boxes and map as last logged on `/scene` and `/map`.
#[derive(Default)]
pub(super) struct House {
    scene_id: String,
    boxes: Vec<crate::schema::SceneBox>,
    map: Option<ImageData>,
}

impl House {
    /// The house of `scene_id`, forgetting another's.
    fn of(&mut self, scene_id: &str) -> &mut Self {
        if self.scene_id != scene_id {
            *self = House {
                scene_id: scene_id.to_string(),
                ..House::default()
            };
        }
        self
    }
}

pub(super) struct EpisodeRecordBuilder {
    start: crate::schema::EpisodeStart,
    steps: Vec<StepRecord>,
}

impl McapEpisodes {
    /// Opens a file.
    pub fn open(path: &Path, options: ReadOptions) -> Result<Self, McapError> {
        let mut raw = RawMessages::open_with(path, true)?;
        let wanted = wanted_topics(options);
        raw.only(&wanted);
        Ok(Self {
            raw,
            options,
            topics: BTreeMap::new(),
            current: None,
            pending: BTreeMap::new(),
            ready: VecDeque::new(),
            bad_chunk: None,
            ahead: None,
            complete: 0,
            wanted,
            house: House::default(),
        })
    }

    /// Whether the file ended before its footer (a killed writer); call after the last episode.
    pub fn truncated(&self) -> bool {
        self.raw.truncated() || self.current.is_some() || self.bad_chunk.is_some()
    }

    /// What cut the file short and where, for a report; `None` for a complete file.
    pub fn cut(&self) -> Option<String> {
        let dropped = self.current.as_ref().map(|(b, _)| {
            format!(
                "episode {} was incomplete and is left out",
                b.start.episode_id
            )
        });
        match (self.bad_chunk.clone().or_else(|| self.raw.cut()), dropped) {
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

    /// After the last episode: for a file cut short, what cut it and where (`None` for a whole
    /// file).
    pub fn cut_short(&self) -> Option<String> {
        self.truncated()
            .then(|| self.cut().unwrap_or_else(|| "no footer".into()))
    }

    /// The next complete episode, `None` when there are no more.
    pub fn next_episode(&mut self) -> Result<Option<EpisodeRecord>, McapError> {
        loop {
            while let Some(item) = self.ready.pop_front() {
                let decoded = match item {
                    Item::Channel(id, topic) => {
                        self.topics.insert(id, topic);
                        continue;
                    }
                    Item::Message(d) => d,
                    Item::Steps(times, steps) => {
                        self.add_steps(times, steps)?;
                        continue;
                    }
                    Item::Later(header, data) => {
                        let Some(topic) = self.topics.get(&header.channel_id).cloned() else {
                            return Err(self.format(format!(
                                "message on channel {} before the channel record",
                                header.channel_id
                            )));
                        };
                        let Some(d) = decode(&topic, &header, &data, self.options.images) else {
                            continue;
                        };
                        d
                    }
                    Item::Bad(what) => {
                        // What follows a bad chunk is not read: the file is cut there.
                        self.bad_chunk = Some(what);
                        self.ready.clear();
                        return Ok(None);
                    }
                };
                // After good episodes, a message that does not decode is damage: the file is cut
                // there. Before any, it is more likely a file in another schema: an error.
                if let (Err(e), true) = (&decoded.body, self.complete > 0) {
                    self.bad_chunk = Some(format!("a message that does not decode: {e}"));
                    self.ready.clear();
                    return Ok(None);
                }
                if let Some(ep) = self.assemble(decoded)? {
                    self.complete += 1;
                    return Ok(Some(ep));
                }
            }
            if self.bad_chunk.is_some() {
                return Ok(None);
            }
            let units = match self.ahead.take() {
                Some(units) => units?,
                None => read_units(&mut self.raw)?,
            };
            if units.is_empty() {
                return Ok(None);
            }
            let (topics, wanted, images) = (&self.topics, &self.wanted, self.options.images);
            let raw = &mut self.raw;
            // Decode these while the next ones are read (their error, if any, comes after them).
            let (decoded, ahead) = rayon::join(
                || {
                    use rayon::prelude::*;
                    units
                        .into_par_iter()
                        .map(|u| decode_unit(u, topics, wanted, images))
                        .collect::<Vec<_>>()
                },
                || read_units(raw),
            );
            self.ahead = Some(ahead);
            self.ready.extend(decoded.into_iter().flatten());
        }
    }

    /// Feeds one decoded message to the episode being built; the episode once its end arrives.
    fn assemble(&mut self, d: Decoded) -> Result<Option<EpisodeRecord>, McapError> {
        let (t, topic) = (d.time, d.topic);
        match d.body.map_err(|e| self.format(e))? {
            Body::Episode(EpisodeMessage::Start(mut start)) => {
                self.pending.clear();
                let house = self.house.of(&start.scene_id);
                start.boxes = house.boxes.clone();
                start.map = house.map.clone();
                self.current = Some((
                    EpisodeRecordBuilder {
                        start: *start,
                        steps: Vec::new(),
                    },
                    BTreeMap::new(),
                ));
            }
            Body::Episode(EpisodeMessage::End(outcome)) => {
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
            Body::Step(step) => self.add_steps(vec![t], vec![*step])?,
            Body::Image(img) => {
                if let Some((b, by_time)) = self.current.as_mut() {
                    match topic {
                        topics::MAP => {
                            self.house.of(&b.start.scene_id).map = Some(img.clone());
                            b.start.map = Some(img);
                        }
                        topics::GOAL_IMAGE => b.start.goal_image = Some(img),
                        _ => match by_time.get(&t) {
                            Some(&i) => attach(&mut b.steps[i], topic, img),
                            None => self.pending.entry(t).or_default().push((topic, img)),
                        },
                    }
                }
            }
            Body::Scene(boxes) => {
                if let Some((b, _)) = self.current.as_mut() {
                    self.house.of(&b.start.scene_id).boxes = boxes.clone();
                    b.start.boxes = boxes;
                }
            }
        }
        Ok(None)
    }

    /// Appends steps (logged at `times`) to the episode being built, with their images.
    fn add_steps(&mut self, times: Vec<u64>, mut steps: Vec<StepRecord>) -> Result<(), McapError> {
        let Some((b, by_time)) = self.current.as_mut() else {
            let id = steps.first().map_or("", |s| s.episode_id.as_str());
            return Err(self.format(format!("/step of episode {id} outside an episode")));
        };
        if !self.options.images && b.steps.is_empty() {
            b.steps = steps;
            return Ok(());
        }
        for (k, (t, step)) in times.into_iter().zip(steps.iter_mut()).enumerate() {
            for (topic, img) in self.pending.remove(&t).unwrap_or_default() {
                attach(step, topic, img);
            }
            // Images find their step by log time; without images nothing asks.
            if self.options.images {
                by_time.insert(t, b.steps.len() + k);
            }
        }
        b.steps.append(&mut steps);
        Ok(())
    }
}

impl Iterator for McapEpisodes {
    type Item = Result<EpisodeRecord, McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_episode().transpose()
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
    use crate::mcap::raw::CHUNKS_PER_BATCH;
    use crate::mcap::{McapWriter, copy_episodes};
    use ::mcap::records::MessageHeader;
    use std::fs::File;
    use std::path::PathBuf;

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

    /// Three episodes written to `dir/a.mcap`, with the file's length after the second and after
    /// the third (each episode is flushed when written: what a kill between episodes leaves).
    fn three_episodes(dir: &Path) -> (PathBuf, Vec<EpisodeRecord>, usize, usize) {
        let path = dir.join("a.mcap");
        let eps: Vec<_> = (0..3).map(|i| fixture::episode("s/0", i, 4)).collect();
        let mut w = McapWriter::create(&path).unwrap();
        w.write(&eps[0]).unwrap();
        w.write(&eps[1]).unwrap();
        let prefix = std::fs::metadata(&path).unwrap().len() as usize;
        w.write(&eps[2]).unwrap();
        let third = std::fs::metadata(&path).unwrap().len() as usize;
        w.finish().unwrap();
        (path, eps, prefix, third)
    }

    #[test]
    fn a_torn_file_gives_back_every_complete_episode() {
        let dir = tempfile::tempdir().unwrap();
        let (path, eps, prefix, third) = three_episodes(dir.path());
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
    fn a_writer_killed_inside_a_chunk_leaves_every_complete_episode_readable() {
        let dir = tempfile::tempdir().unwrap();
        let (path, eps, prefix, _) = three_episodes(dir.path());
        let mut bytes = std::fs::read(&path).unwrap();
        // The third episode's chunk begins where the second episode's flush ended.
        let len = u64::from_le_bytes(bytes[prefix + 1..prefix + 9].try_into().unwrap()) as usize;
        let end = prefix + 9 + len;
        let data = fixture::unfinish_chunk(&mut bytes, prefix);
        // A kill can fall between any two writes: every cut in the header, a spread over the data.
        let cuts: Vec<usize> = (prefix + 1..data)
            .chain((0..=40).map(|k| data + k * (end - data) / 40))
            .collect();
        let torn = dir.path().join("torn.mcap");
        for cut in cuts {
            std::fs::write(&torn, &bytes[..cut]).unwrap();
            let mut r = McapEpisodes::open(
                &torn,
                ReadOptions {
                    images: cut % 2 == 0,
                },
            )
            .unwrap();
            let got: Vec<_> = r.by_ref().collect::<Result<_, _>>().unwrap();
            assert_eq!(
                got.len(),
                2,
                "cut at {cut} inside the chunk at {prefix}..{end}"
            );
            assert_eq!(got[1].outcome, eps[1].outcome);
            assert!(r.truncated(), "cut at {cut}");
            assert!(r.cut().is_some(), "cut at {cut}: the report says where");
            // Message by message (chunks decompressed by the mcap crate) it stops there too.
            let mut m = RawMessages::open(&torn).unwrap();
            let mut ends = 0;
            while let Some(msg) = m.next_message().unwrap() {
                if msg.topic == topics::EPISODE {
                    let e: EpisodeMessage = serde_json::from_slice(&msg.data).unwrap();
                    ends += usize::from(matches!(e, EpisodeMessage::End(_)));
                }
            }
            assert_eq!(ends, 2, "cut at {cut}");
            assert!(m.truncated(), "cut at {cut}");
        }
        // What `--resume` does with it: copy the complete episodes, write the rest.
        let copy = dir.path().join("copy.mcap");
        let mut w = McapWriter::create(&copy).unwrap();
        assert_eq!(copy_episodes(&torn, &mut w, 3).unwrap().len(), 2);
        w.write(&eps[2]).unwrap();
        w.finish().unwrap();
        assert_eq!(std::fs::read(&copy).unwrap(), std::fs::read(&path).unwrap());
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

    /// Episode `n` in house `h` (`s/<h>`), whose boxes and map are the house's own.
    fn in_house(h: u32, n: u32) -> EpisodeRecord {
        let mut ep = fixture::episode(&format!("s/{h}"), n, 3);
        ep.start.boxes[0].label = format!("sofa of house {h}");
        ep.start.boxes[0].center[0] = h as f32;
        ep.start.map = Some(fixture::map(10 + h, 8, [200, 200, h as u8]));
        ep
    }

    #[test]
    fn a_house_is_logged_once_for_consecutive_episodes_and_every_episode_gets_it_back() {
        let dir = tempfile::tempdir().unwrap();
        let houses = [0, 0, 1, 1, 1, 0];
        let eps: Vec<_> = houses
            .iter()
            .enumerate()
            .map(|(i, &h)| in_house(h, i as u32))
            .collect();
        let full = dir.path().join("full.mcap");
        write(&full, &eps);
        let mut raw = RawMessages::open(&full).unwrap();
        let (mut scenes, mut maps) = (0, 0);
        while let Some(m) = raw.next_message().unwrap() {
            scenes += usize::from(m.topic == topics::SCENE);
            maps += usize::from(m.topic == topics::MAP);
        }
        assert_eq!(
            (scenes, maps),
            (3, 3),
            "one /scene and /map per change of house"
        );
        for options in [ReadOptions { images: true }, ReadOptions::default()] {
            let back = read_episodes(&full, options).unwrap();
            assert_eq!(back.len(), eps.len());
            for (a, b) in eps.iter().zip(&back) {
                assert_eq!(b.start.boxes.len(), 1);
                assert_eq!(b.start.boxes[0].label, a.start.boxes[0].label);
                assert_eq!(b.start.boxes[0].center, a.start.boxes[0].center);
                let want_map = if options.images {
                    a.start.map.as_ref()
                } else {
                    None
                };
                assert_eq!(
                    b.start.map.as_ref(),
                    want_map,
                    "episode {}",
                    a.start.episode_id
                );
            }
        }
        // --resume after any number of episodes: the copy knows the house it ended in.
        let whole = std::fs::read(&full).unwrap();
        for k in 1..eps.len() {
            let copy = dir.path().join(format!("copy{k}.mcap"));
            let mut w = McapWriter::create(&copy).unwrap();
            assert_eq!(copy_episodes(&full, &mut w, k).unwrap().len(), k);
            for e in &eps[k..] {
                w.write(e).unwrap();
            }
            w.finish().unwrap();
            assert!(
                std::fs::read(&copy).unwrap() == whole,
                "resumed after {k} episodes"
            );
        }
    }

    #[test]
    fn not_an_mcap_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.mcap");
        std::fs::write(&path, b"hello, this is not an mcap file at all").unwrap();
        let e = read_episodes(&path, ReadOptions::default()).unwrap_err();
        assert!(e.to_string().contains("x.mcap"), "{e}");
    }

    /// `from`'s messages written again with other writer options (channels without schemas:
    /// the reader goes by topic).
    fn rewrite(from: &Path, to: &Path, options: ::mcap::WriteOptions) {
        let mut raw = RawMessages::open(from).unwrap();
        let file = std::io::BufWriter::new(File::create(to).unwrap());
        let mut w = options.create(file).unwrap();
        let mut channels = BTreeMap::new();
        while let Some(m) = raw.next_message().unwrap() {
            let id = *channels.entry(m.topic.clone()).or_insert_with(|| {
                w.add_channel(0, &m.topic, "json", &BTreeMap::new())
                    .unwrap()
            });
            let header = MessageHeader {
                channel_id: id,
                ..m.header
            };
            w.write_to_known_channel(&header, &m.data).unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn many_chunks_uncompressed_lz4_and_unchunked_files_read_the_same() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        // More episodes (one chunk each) than a batch holds, so batches follow one another.
        let eps: Vec<_> = (0..2 * CHUNKS_PER_BATCH as u32 + 3)
            .map(|i| fixture::episode("s/0", i, 1 + i % 7))
            .collect();
        write(&path, &eps);
        let want = read_episodes(&path, ReadOptions { images: true }).unwrap();
        assert_eq!(want.len(), eps.len());
        for (got, written) in want.iter().zip(&eps) {
            assert_eq!(got.steps.len(), written.steps.len());
            assert_eq!(got.steps[0].rgb, written.steps[0].rgb, "images come back");
        }
        for (name, options) in [
            ("plain", ::mcap::WriteOptions::new().compression(None)),
            (
                "lz4",
                ::mcap::WriteOptions::new()
                    .compression(Some(::mcap::Compression::Lz4))
                    .chunk_size(Some(4096)),
            ),
            ("unchunked", ::mcap::WriteOptions::new().use_chunks(false)),
        ] {
            let other = dir.path().join(format!("{name}.mcap"));
            rewrite(&path, &other, options);
            for images in [true, false] {
                let got = read_episodes(&other, ReadOptions { images }).unwrap();
                let want = read_episodes(&path, ReadOptions { images }).unwrap();
                assert!(got == want, "{name}, images {images}");
            }
        }
    }

    #[test]
    fn episodes_are_the_same_whatever_the_thread_count() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        let eps: Vec<_> = (0..3 * CHUNKS_PER_BATCH as u32)
            .map(|i| fixture::episode("s/0", i, 2 + i % 5))
            .collect();
        write(&path, &eps);
        let read_on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| read_episodes(&path, ReadOptions { images: true }).unwrap())
        };
        let one = read_on(1);
        assert_eq!(one.len(), eps.len());
        for threads in [2, 5] {
            assert!(read_on(threads) == one, "{threads} threads");
        }
    }

    #[test]
    fn messages_outside_chunks_on_channels_defined_in_one_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        let eps = [fixture::episode("s/0", 0, 3), fixture::episode("s/0", 1, 4)];
        let mut w = McapWriter::create(&path).unwrap();
        w.write(&eps[0]).unwrap();
        let first = std::fs::metadata(&path).unwrap().len() as usize;
        w.write(&eps[1]).unwrap();
        w.finish().unwrap();
        // The first episode's chunk (which defines the channels), then the second episode's
        // messages as loose records, as another producer might write them.
        let mut bytes = std::fs::read(&path).unwrap()[..first].to_vec();
        let mut raw = RawMessages::open(&path).unwrap();
        let mut ends = 0;
        while let Some(m) = raw.next_message().unwrap() {
            if ends >= 1 {
                let mut body = Vec::new();
                body.extend(m.header.channel_id.to_le_bytes());
                body.extend(m.header.sequence.to_le_bytes());
                body.extend(m.header.log_time.to_le_bytes());
                body.extend(m.header.publish_time.to_le_bytes());
                body.extend(&m.data);
                bytes.push(::mcap::records::op::MESSAGE);
                bytes.extend((body.len() as u64).to_le_bytes());
                bytes.extend(body);
            }
            if m.topic == topics::EPISODE && m.data.windows(5).any(|w| w == b"\"end\"") {
                ends += 1;
            }
        }
        let mixed = dir.path().join("mixed.mcap");
        std::fs::write(&mixed, &bytes).unwrap();
        let want = read_episodes(&path, ReadOptions { images: true }).unwrap();
        let got = read_episodes(&mixed, ReadOptions { images: true }).unwrap();
        assert_eq!(got.len(), 2);
        assert!(got == want);
    }

    #[test]
    fn a_corrupt_chunk_keeps_the_episodes_before_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        let eps: Vec<_> = (0..3).map(|i| fixture::episode("s/0", i, 6)).collect();
        let mut w = McapWriter::create(&path).unwrap();
        w.write(&eps[0]).unwrap();
        let first = std::fs::metadata(&path).unwrap().len() as usize;
        w.write(&eps[1]).unwrap();
        let second = std::fs::metadata(&path).unwrap().len() as usize;
        w.write(&eps[2]).unwrap();
        w.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        // The second chunk starts where the first episode's bytes end; its zstd frame follows a
        // 53-byte record head (opcode, length, times, sizes, CRC, "zstd", compressed size).
        let frame = first + 53;
        for (at, compressed_stream_broken) in [(frame, true), ((first + second) / 2, false)] {
            let mut bytes = bytes.clone();
            for b in &mut bytes[at..at + 16] {
                *b ^= 0x5a;
            }
            let bad = dir.path().join("bad.mcap");
            std::fs::write(&bad, &bytes).unwrap();
            let mut r = McapEpisodes::open(&bad, ReadOptions { images: true }).unwrap();
            let one = r
                .next_episode()
                .unwrap()
                .expect("the first episode is intact");
            assert_eq!(one.steps, eps[0].steps);
            match r.next_episode() {
                // The file is cut there, saying where: a broken compressed stream, or scrambled
                // literals that still decompress, to records that are torn or do not decode.
                Ok(None) => {
                    assert!(r.truncated());
                    let why = r.cut().unwrap();
                    let chunk = why.contains("a bad chunk within the first");
                    let message = why.contains("a message that does not decode");
                    assert!(why.contains("bytes") && (chunk || message), "{why}");
                    assert!(chunk || !compressed_stream_broken, "{why}");
                }
                other => panic!("scrambled at byte {at}: {:?}", other.map(|e| e.is_some())),
            }
        }
    }

    #[test]
    fn a_step_in_another_schema_is_an_error_naming_the_message() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("other.mcap");
        let file = std::io::BufWriter::new(File::create(&path).unwrap());
        let mut w = ::mcap::WriteOptions::new().create(file).unwrap();
        let episode = w
            .add_channel(0, topics::EPISODE, "json", &BTreeMap::new())
            .unwrap();
        let step = w
            .add_channel(0, topics::STEP, "json", &BTreeMap::new())
            .unwrap();
        let start = EpisodeMessage::Start(Box::new(fixture::episode("s/0", 0, 1).start));
        let header = |channel_id, log_time| MessageHeader {
            channel_id,
            sequence: 0,
            log_time,
            publish_time: log_time,
        };
        w.write_to_known_channel(&header(episode, 0), &serde_json::to_vec(&start).unwrap())
            .unwrap();
        w.write_to_known_channel(&header(step, 7), br#"{"step": 0}"#)
            .unwrap();
        w.finish().unwrap();
        drop(w);
        let e = read_episodes(&path, ReadOptions::default()).unwrap_err();
        let said = e.to_string();
        assert!(
            said.contains("other.mcap") && said.contains("/step message at log time 7"),
            "{said}"
        );
    }
}
