//! MCAP records as they come: messages, channels and chunks read front to back with no index
//! (so a file whose writer was killed reads up to its torn tail), and chunk decompression.

use std::borrow::Cow;
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use ::mcap::records::{ChunkHeader, MessageHeader, Record};
use ::mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::format::McapError;

/// The longest record read, 4 GiB as in Python's `mcap` reader. A writer killed inside a chunk
/// leaves the chunk's placeholder length, `u64::MAX`, in the file; without a bound the mcap crate's
/// length arithmetic overflows on it (a panic) instead of reporting a bad record.
pub(super) const RECORD_LIMIT: usize = 4 << 30;

/// The most bytes read from the file at once, so that a torn or corrupt length that asks for more
/// than the file holds grows the buffer only by what is really there.
pub(super) const READ_PIECE: usize = 1 << 20;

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
    pub(super) path: PathBuf,
    pub(super) file: File,
    pub(super) reader: LinearReader,
    pub(super) topics: BTreeMap<u16, String>,
    /// Topics to read (None: all).
    pub(super) wanted: Option<std::collections::BTreeSet<String>>,
    /// Channels of unwanted topics.
    pub(super) skip: std::collections::BTreeSet<u16>,
    pub(super) truncated: bool,
    /// Bytes read from the file so far, and what cut the stream short (with where).
    pub(super) read: u64,
    pub(super) cut: Option<String>,
    /// Records read whole so far (in chunk mode the channels are inside the chunks, so this and
    /// not the channels seen tells a torn tail from a file that is bad from the start).
    pub(super) records: u64,
    pub(super) footer: bool,
    pub(super) done: bool,
    /// Chunk mode (see [`Unit`]).
    pub(super) chunks: bool,
}

/// What the stream yields in chunk mode: a message outside any chunk, a channel, or a whole chunk
/// still compressed.
pub(super) enum Unit {
    Message(RawMessage),
    /// A message outside chunks whose channel this stream has not seen: it may have been
    /// defined inside a chunk, which only the chunk's decoder reads.
    Later(MessageHeader, Vec<u8>),
    Channel(u16, String),
    Chunk {
        header: ChunkHeader,
        data: Vec<u8>,
        /// Bytes read from the file when the chunk was complete, to say where a bad one was.
        read: u64,
    },
}

impl RawMessages {
    /// Opens a file.
    pub fn open(path: &Path) -> Result<Self, McapError> {
        Self::open_with(path, false)
    }

    /// Opens a file; with `chunks`, chunks come out whole (see [`Unit`]) instead of as messages.
    pub(super) fn open_with(path: &Path, chunks: bool) -> Result<Self, McapError> {
        let file = File::open(path).map_err(|source| McapError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            // A killed writer leaves no footer and no end magic.
            reader: LinearReader::new_with_options(
                LinearReaderOptions::default()
                    .with_skip_end_magic(true)
                    .with_emit_chunks(chunks)
                    .with_record_length_limit(RECORD_LIMIT),
            ),
            topics: BTreeMap::new(),
            wanted: None,
            skip: std::collections::BTreeSet::new(),
            truncated: false,
            read: 0,
            cut: None,
            records: 0,
            footer: false,
            done: false,
            chunks,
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
        // Opened without chunk mode, the stream holds messages and channels only.
        while let Some(unit) = self.next_unit()? {
            if let Unit::Message(m) = unit {
                return Ok(Some(m));
            }
        }
        Ok(None)
    }

    /// The next message, channel or (in chunk mode) chunk; `None` at the end or a torn tail.
    pub(super) fn next_unit(&mut self) -> Result<Option<Unit>, McapError> {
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
                    if self.records == 0 {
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
                    let buf = self.reader.insert(n.min(READ_PIECE));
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
                    self.records += 1;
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
                            return Ok(Some(Unit::Channel(c.id, c.topic.clone())));
                        }
                        Record::Chunk { header, data } => {
                            return Ok(Some(Unit::Chunk {
                                header,
                                data: data.into_owned(),
                                read: self.read,
                            }));
                        }
                        Record::Message { header, data } => {
                            if self.chunks && !self.topics.contains_key(&header.channel_id) {
                                return Ok(Some(Unit::Later(header, data.into_owned())));
                            }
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
                            return Ok(Some(Unit::Message(RawMessage {
                                topic,
                                header,
                                data: data.into_owned(),
                            })));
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

/// Chunks decoded together: enough to keep both cores busy, few enough to stream.
pub(super) const CHUNKS_PER_BATCH: usize = 8;

/// A chunk's declared uncompressed size beyond which it is refused rather than allocated.
pub(super) const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// The next few chunks (and any loose records between them), in file order.
pub(super) fn read_units(raw: &mut RawMessages) -> Result<Vec<Unit>, McapError> {
    let mut units = Vec::new();
    let mut chunks = 0;
    while chunks < CHUNKS_PER_BATCH {
        let Some(unit) = raw.next_unit()? else {
            break;
        };
        chunks += usize::from(matches!(unit, Unit::Chunk { .. }));
        units.push(unit);
    }
    Ok(units)
}

/// A chunk's records, uncompressed.
pub(super) fn decompress<'a>(
    header: &ChunkHeader,
    data: &'a [u8],
) -> Result<Cow<'a, [u8]>, String> {
    if header.uncompressed_size > MAX_CHUNK_BYTES {
        return Err(format!(
            "it claims {} bytes uncompressed, more than the {MAX_CHUNK_BYTES} allowed",
            header.uncompressed_size
        ));
    }
    let size = header.uncompressed_size as usize;
    let bytes: Vec<u8> = match header.compression.as_str() {
        "" => return Ok(Cow::Borrowed(data)),
        "zstd" => {
            thread_local! {
                // One context per thread: making one per chunk costs as much as a small chunk.
                static ZSTD: RefCell<Option<zstd::bulk::Decompressor<'static>>> =
                    const { RefCell::new(None) };
            }
            ZSTD.with_borrow_mut(|d| {
                let d = match d {
                    Some(d) => d,
                    None => {
                        d.insert(zstd::bulk::Decompressor::new().map_err(|e| format!("zstd: {e}"))?)
                    }
                };
                d.decompress(data, size).map_err(|e| format!("zstd: {e}"))
            })?
        }
        "lz4" => {
            let mut out = Vec::with_capacity(size);
            lz4::Decoder::new(data)
                .and_then(|mut d| d.read_to_end(&mut out))
                .map_err(|e| format!("lz4: {e}"))?;
            out
        }
        other => return Err(format!("unsupported compression {other:?}")),
    };
    if bytes.len() != size {
        return Err(format!(
            "{} bytes uncompressed where its header says {size}",
            bytes.len()
        ));
    }
    Ok(Cow::Owned(bytes))
}
