//! The `.rrd` file: episodes appended as recordings of one rerun stream, with the blueprint first
//! and, when asked for, rerun's footer of manifests at the end; and copying episodes from another
//! file (`--resume`).

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use re_log_encoding::{
    Compression, CrateVersion, Encodable, Encoder, EncodingOptions, MessageHeader, MessageKind,
    RawRrdManifest, RrdManifestBuilder, StreamFooter, StreamFooterEntry, ToTransport,
};
use rerun::log::LogMsg;
use rerun::{EntityPath, StoreId, StoreKind, TimePoint, Timeline};

use super::layout::blueprint_messages;
use super::log::episode_messages;
use super::transport::{ChunkLog, Message, chunk_transport, manifest, moved, store_info};
use crate::schema::EpisodeRecord;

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
    /// Rerun refused to build or encode.
    #[error("{path}: rerun: {message}")]
    Rerun {
        /// The file.
        path: PathBuf,
        /// What rerun said.
        message: String,
    },
}

/// Whether an `.rrd` ends with rerun's footer: one manifest a recording, listing each chunk's
/// place, entity, components and time range, so that a Rerun server or catalog can fetch chunks
/// without reading the stream. Rerun's encoder writes it and `rerun rrd verify` checks for it by
/// default, so zson writes it too; the viewer reads the stream and does not need it. Each
/// manifest carries the recording's whole schema uncompressed, about 37 KB an episode, so for
/// short episodes it is the largest part of the file and leaving it out (`--no-rrd-footer`)
/// makes files much smaller (`rerun rrd filter` on such a file writes one with a footer).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Footer {
    /// Rerun's footer, as its own encoder writes it.
    #[default]
    Written,
    /// No footer: the stream ends after its last message (`rerun rrd verify` then needs
    /// `--check-footers=false`).
    Omitted,
}

/// The footer being built: each store's manifest, encoded as soon as the store is complete, in
/// file order (rerun's own encoder keeps them in a hash map, written in a per-process random
/// order, and in memory until the end). An anonymous temporary file, so memory stays flat.
struct FooterFile {
    file: BufWriter<File>,
    /// Length and running checksum of `file`.
    len: u64,
    hash: xxhash_rust::xxh32::Xxh32,
}

/// Writes a run's episodes to one `.rrd` file.
pub struct RrdWriter {
    path: PathBuf,
    /// The file, its stream header written; messages arrive encoded (see [`EncodedStores`]).
    file: BufWriter<File>,
    application_id: &'static str,
    /// The footer so far, when the file has one.
    footer: Option<FooterFile>,
    /// Bytes written to the `.rrd` so far.
    written: u64,
}

/// Whole stores' messages encoded as the `.rrd` holds them, with (for a file with a footer) each
/// store's footer manifest, whose chunk offsets count from the start of these bytes. Encoding is most of the sink's work
/// and needs nothing of the file, so it runs on any thread ([`RrdEncoder`]); the writer only
/// appends the bytes and moves the offsets to where they landed.
#[derive(Debug)]
pub struct EncodedStores {
    bytes: Vec<u8>,
    manifests: Vec<RawRrdManifest>,
}

impl EncodedStores {
    /// Encodes `messages` (whole stores, each store's messages contiguous), with their manifests
    /// when `footer` is [`Footer::Written`].
    pub(super) fn new(messages: &[Message], footer: Footer) -> Result<Self, String> {
        let header = MessageHeader::ENCODED_SIZE_BYTES as u64;
        let mut bytes = Vec::new();
        let mut manifests = Vec::new();
        let mut open: Option<(StoreId, RrdManifestBuilder)> = None;
        for (m, chunk_batch) in messages {
            // LZ4, as the stream header's `PROTOBUF_COMPRESSED` declares.
            let transport = match (m, chunk_batch) {
                (LogMsg::ArrowMsg(store, msg), Some(batch)) => chunk_transport(store, msg, batch)?,
                _ => m
                    .to_transport(Compression::LZ4)
                    .map_err(|e| e.to_string())?,
            };
            // The bytes rerun's encoder writes for the message (its header, then the message).
            let start = bytes.len() as u64;
            transport
                .to_rrd_bytes(&mut bytes)
                .map_err(|e| e.to_string())?;
            let span = re_span::Span {
                start: start + header,
                len: bytes.len() as u64 - start - header,
            };
            if footer == Footer::Omitted {
                continue;
            }
            if let LogMsg::ArrowMsg(store, msg) = m {
                if open.as_ref().is_some_and(|(s, _)| s != store) {
                    manifests.extend(open.take().map(manifest).transpose()?);
                }
                let parsed;
                let batch = match chunk_batch {
                    Some(b) => b,
                    None => {
                        parsed = re_sorbet::ChunkBatch::try_from(&msg.batch)
                            .map_err(|e| e.to_string())?;
                        &parsed
                    }
                };
                let (_, builder) =
                    open.get_or_insert_with(|| (store.clone(), RrdManifestBuilder::default()));
                builder
                    .append(batch, span, transport.byte_size_uncompressed())
                    .map_err(|e| e.to_string())?;
            }
        }
        manifests.extend(open.map(manifest).transpose()?);
        Ok(Self { bytes, manifests })
    }

    /// True when nothing was encoded.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }
}

/// Encodes episodes for an [`RrdWriter`] on any thread (its errors name the writer's file).
#[derive(Debug, Clone)]
pub struct RrdEncoder {
    path: PathBuf,
    application_id: &'static str,
    footer: Footer,
}

impl RrdEncoder {
    /// One episode as its own recording; `ordinal` is its position in the run (ids derive from
    /// it, so it must be the same whenever the same episode is written).
    pub fn episode(&self, ep: &EpisodeRecord, ordinal: u64) -> Result<EncodedStores, RrdError> {
        episode_messages(self.application_id, ep, ordinal)
            .and_then(|m| EncodedStores::new(&m, self.footer))
            .map_err(|message| RrdError::Rerun {
                path: self.path.clone(),
                message,
            })
    }
}

impl RrdWriter {
    /// Creates (truncates) the file and writes the application's default blueprint.
    pub fn create(
        path: &Path,
        application_id: &'static str,
        footer: Footer,
    ) -> Result<Self, RrdError> {
        let mut w = Self::create_bare(path, application_id, footer)?;
        let blueprint = blueprint_messages(application_id).map_err(|m| w.rerun(m))?;
        w.append(&blueprint)?;
        Ok(w)
    }

    /// Creates (truncates) the file without a blueprint (for recordings other than episodes,
    /// such as training curves, which rerun's default layout shows well).
    pub fn create_bare(
        path: &Path,
        application_id: &'static str,
        footer: Footer,
    ) -> Result<Self, RrdError> {
        let file = File::create(path).map_err(|source| RrdError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        // Rerun's encoder writes the stream header; the messages are encoded on their own.
        let stream_header = Encoder::new_eager(
            CrateVersion::LOCAL,
            EncodingOptions::PROTOBUF_COMPRESSED,
            Vec::new(),
        )
        .and_then(|e| e.into_inner())
        .map_err(|e| RrdError::Rerun {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut file = BufWriter::new(file);
        file.write_all(&stream_header)
            .map_err(|source| RrdError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let footer = match footer {
            Footer::Omitted => None,
            Footer::Written => Some(FooterFile {
                file: BufWriter::new(tempfile::tempfile_in(dir).map_err(|source| {
                    RrdError::Io {
                        path: path.to_path_buf(),
                        source,
                    }
                })?),
                len: 0,
                hash: xxhash_rust::xxh32::Xxh32::new(StreamFooter::CRC_SEED),
            }),
        };
        let w = Self {
            path: path.to_path_buf(),
            file,
            application_id,
            footer,
            written: stream_header.len() as u64,
        };
        Ok(w)
    }

    /// Appends a recording of scalar time series: `columns` (name, values) against `steps` on
    /// the sequence timeline `timeline`, each series at entity `curves/<name>`. `ordinal` gives
    /// the ids, as in [`RrdWriter::write`].
    pub fn write_series(
        &mut self,
        recording: &str,
        ordinal: u64,
        timeline: &'static str,
        steps: &[i64],
        columns: &[(&str, Vec<f64>)],
    ) -> Result<(), RrdError> {
        let store = StoreId::recording(self.application_id, recording);
        let mut log = ChunkLog::new(store.clone(), ordinal);
        log.row_at(
            EntityPath::properties(),
            TimePoint::default(),
            &rerun::RecordingInfo::new().with_name(recording),
        );
        for (name, values) in columns {
            let entity = EntityPath::from(format!("curves/{name}"));
            for (&t, &v) in steps.iter().zip(values) {
                let tp = TimePoint::default().with(Timeline::new_sequence(timeline), t);
                log.row_at(entity.clone(), tp, &rerun::Scalars::single(v));
            }
        }
        let mut messages = vec![(store_info(&store), None)];
        messages.extend(log.finish().map_err(|m| self.rerun(m))?);
        self.append(&messages)
    }

    pub(super) fn rerun(&self, message: impl std::fmt::Display) -> RrdError {
        RrdError::Rerun {
            path: self.path.clone(),
            message: message.to_string(),
        }
    }

    pub(super) fn append(&mut self, messages: &[Message]) -> Result<(), RrdError> {
        let encoded =
            EncodedStores::new(messages, self.footer_kind()).map_err(|m| self.rerun(m))?;
        self.append_encoded(encoded)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the file gets a footer.
    pub fn footer_kind(&self) -> Footer {
        match self.footer {
            Some(_) => Footer::Written,
            None => Footer::Omitted,
        }
    }

    /// The encoder of this writer's episodes, for other threads.
    pub fn encoder(&self) -> RrdEncoder {
        RrdEncoder {
            path: self.path.clone(),
            application_id: self.application_id,
            footer: self.footer_kind(),
        }
    }

    /// Appends stores encoded by [`RrdEncoder`] (or `EncodedStores::new`), their manifests to
    /// the footer, and flushes the file.
    pub fn append_encoded(&mut self, encoded: EncodedStores) -> Result<(), RrdError> {
        use re_protos::external::prost::Message as _;
        let io = |path: &Path, source| RrdError::Io {
            path: path.to_path_buf(),
            source,
        };
        self.file
            .write_all(&encoded.bytes)
            .map_err(|e| io(&self.path, e))?;
        let base = self.written;
        self.written += encoded.bytes.len() as u64;
        if let Some(footer) = &mut self.footer {
            for m in encoded.manifests {
                let rerun = |e: &dyn std::fmt::Display| RrdError::Rerun {
                    path: self.path.clone(),
                    message: e.to_string(),
                };
                let m = moved(m, base).map_err(|e| rerun(&e))?;
                let proto = m.to_transport(()).map_err(|e| rerun(&e))?;
                // A footer with one manifest encodes as that manifest's entry of the repeated
                // field: the entries of all stores, one after the other, are the footer with all.
                let bytes = re_protos::log_msg::v1alpha1::RrdFooter {
                    manifests: vec![proto],
                }
                .encode_to_vec();
                footer.hash.update(&bytes);
                footer.len += bytes.len() as u64;
                footer
                    .file
                    .write_all(&bytes)
                    .map_err(|e| io(&self.path, e))?;
            }
        }
        self.file.flush().map_err(|e| io(&self.path, e))
    }

    /// Appends one episode as its own recording; `ordinal` is its position in the run (ids derive
    /// from it, so it must be the same whenever the same episode is written).
    pub fn write(&mut self, ep: &EpisodeRecord, ordinal: u64) -> Result<(), RrdError> {
        let encoded = self.encoder().episode(ep, ordinal)?;
        self.append_encoded(encoded)
    }

    /// Closes the stream, with rerun's end marker and footer (the manifests that let readers
    /// find each recording's chunks without a scan) when the file has one, and flushes the file.
    pub fn finish(self) -> Result<(), RrdError> {
        let path = self.path.clone();
        let Some(footer) = self.footer else {
            let mut file = self.file;
            return file.flush().map_err(|source| RrdError::Io { path, source });
        };
        let io = |source| RrdError::Io {
            path: path.clone(),
            source,
        };
        let err = |m: &dyn std::fmt::Display| RrdError::Rerun {
            path: path.clone(),
            message: m.to_string(),
        };
        // The same three parts rerun's encoder writes: an End message holding the footer, then
        // the stream footer that points at it and checks it.
        let mut out = Vec::new();
        MessageHeader {
            kind: MessageKind::End,
            len: footer.len,
        }
        .to_rrd_bytes(&mut out)
        .map_err(|e| err(&e))?;
        let footer_offset = self.written + out.len() as u64;
        let mut file = self.file;
        file.write_all(&out).map_err(io)?;
        let mut manifests = footer.file.into_inner().map_err(|e| io(e.into_error()))?;
        manifests.seek(SeekFrom::Start(0)).map_err(io)?;
        let copied = std::io::copy(&mut manifests, &mut file).map_err(io)?;
        if copied != footer.len {
            return Err(err(&"the footer's temporary file came back short"));
        }
        let mut tail = Vec::new();
        StreamFooter {
            fourcc: re_log_encoding::RRD_FOURCC,
            identifier: StreamFooter::RRD_IDENTIFIER,
            entries: vec![StreamFooterEntry {
                rrd_footer_byte_span_from_start_excluding_header: re_span::Span {
                    start: footer_offset,
                    len: footer.len,
                },
                crc_excluding_header: footer.hash.digest(),
            }],
        }
        .to_rrd_bytes(&mut tail)
        .map_err(|e| err(&e))?;
        file.write_all(&tail)
            .and_then(|()| file.flush())
            .map_err(io)
    }
}

/// Copies the first `n` episodes of an `.rrd` this writer made into `to` (for `--resume`),
/// unchanged, and returns their recording ids in order. Stops quietly at a torn tail.
pub fn copy_episodes(from: &Path, to: &mut RrdWriter, n: usize) -> Result<Vec<String>, RrdError> {
    use rerun::external::re_log_encoding::DecoderApp;
    let file = File::open(from).map_err(|source| RrdError::Io {
        path: from.to_path_buf(),
        source,
    })?;
    let mut ids: Vec<String> = Vec::new();
    let mut batch: Vec<Message> = Vec::new();
    for msg in DecoderApp::decode_lazy(std::io::BufReader::with_capacity(1 << 20, file)) {
        // A torn tail ends the copy: the episode it belonged to is not complete.
        let Ok(msg) = msg else { break };
        let store = msg.store_id();
        if store.kind() != StoreKind::Recording {
            continue; // the blueprint: the new file has its own
        }
        let rec = store.recording_id().as_str().to_string();
        if ids.last() != Some(&rec) {
            if !batch.is_empty() {
                to.append(&batch)?;
                batch.clear();
            }
            if ids.len() == n {
                break;
            }
            ids.push(rec);
        }
        batch.push((msg, None));
    }
    // The last episode is complete only if the file went on past it; `n` completed episodes
    // (from the table) guarantee that for all of them.
    if !batch.is_empty() && ids.len() <= n {
        to.append(&batch)?;
    }
    Ok(ids)
}
