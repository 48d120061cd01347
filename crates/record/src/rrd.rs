//! The rerun sink: one recording per episode, all in the one `.rrd` file of the run, with a
//! default blueprint for the application.
//!
//! Rerun's `RecordingStream` stamps rows and chunks with clock-based ids and batches on timers, so
//! the same run would give different bytes. This writer builds the chunks itself (one per entity,
//! at most [`ROWS_PER_CHUNK`] rows) with ids derived from the episode's position in the run, and
//! appends them to the file's one rerun stream, flushing after every episode: the same run gives
//! the same file, and an interrupted run keeps every episode completed before it.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use re_log_encoding::{
    Compression, CrateVersion, Encodable, Encoder, EncodingOptions, MessageHeader, MessageKind,
    RawRrdManifest, RrdManifestBuilder, StreamFooter, StreamFooterEntry, ToTransport,
};
use rerun::external::re_log_types::external::re_tuid::Tuid;
use rerun::external::re_log_types::{
    BlueprintActivationCommand, SetStoreInfo, StoreInfo, StoreSource,
};
use rerun::external::re_sdk_types::blueprint::archetypes as bp;
use rerun::external::re_sdk_types::blueprint::components as bpc;
use rerun::log::{Chunk, ChunkId, LogMsg, RowId};
use rerun::{AsComponents, EntityPath, StoreId, StoreKind, TimePoint, Timeline};

use crate::schema::{EpisodeRecord, EpisodeStart, ImageData, REWARD_TERMS};

/// Rows in one chunk at most (images make rows large; the viewer streams chunks).
pub const ROWS_PER_CHUNK: usize = 64;

/// The sequence timeline every step is logged on.
pub const TIMELINE: &str = "step";

/// Entity paths of the recording (the blueprint and the tests refer to them).
pub mod paths {
    /// Ego RGB image.
    pub const RGB: &str = "world/agent/camera/rgb";
    /// Ego depth image.
    pub const DEPTH: &str = "world/agent/camera/depth";
    /// The agent's pose.
    pub const AGENT: &str = "world/agent";
    /// The agent's camera (pinhole).
    pub const CAMERA: &str = "world/agent/camera";
    /// Reward a step.
    pub const REWARD: &str = "metrics/reward";
    /// Geodesic distance to the goal.
    pub const DISTANCE: &str = "metrics/distance_to_goal";
    /// Goal visible fraction.
    pub const GOAL_VISIBLE: &str = "metrics/goal_visible";
    /// Goal–observation similarity.
    pub const SIMILARITY: &str = "metrics/goal_similarity";
    /// The policy's value estimate.
    pub const VALUE: &str = "metrics/value";
    /// Angle to the goal's heading (ImageNav), radians.
    pub const ANGLE: &str = "metrics/angle_to_goal";
    /// The reward's terms, one series each (named by [`crate::schema::REWARD_TERMS`]).
    pub const REWARD_TERMS: &str = "reward_terms";
    /// The action log.
    pub const ACTIONS: &str = "actions";
}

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

/// Writes a run's episodes to one `.rrd` file.
pub struct RrdWriter {
    path: PathBuf,
    /// The file, its stream header written; messages arrive encoded (see [`EncodedStores`]).
    file: BufWriter<File>,
    application_id: &'static str,
    /// The footer so far: each store's manifest, encoded as soon as the store is complete, in
    /// file order (rerun's own encoder keeps them in a hash map, written in a per-process random
    /// order, and in memory until the end). An anonymous temporary file, so memory stays flat.
    footer: BufWriter<File>,
    /// Length and running checksum of `footer`.
    footer_len: u64,
    footer_hash: xxhash_rust::xxh32::Xxh32,
    /// Bytes written to the `.rrd` so far.
    written: u64,
}

/// Whole stores' messages encoded as the `.rrd` holds them, with each store's footer manifest
/// whose chunk offsets count from the start of these bytes. Encoding is most of the sink's work
/// and needs nothing of the file, so it runs on any thread ([`RrdEncoder`]); the writer only
/// appends the bytes and moves the offsets to where they landed.
#[derive(Debug)]
pub struct EncodedStores {
    bytes: Vec<u8>,
    manifests: Vec<RawRrdManifest>,
}

impl EncodedStores {
    /// Encodes `messages` (whole stores, each store's messages contiguous).
    fn new(messages: &[Message]) -> Result<Self, String> {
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

/// What `LogMsg::to_transport` makes of a chunk this writer built, LZ4-compressed, byte for
/// byte: rerun's conversion parses the batch back into a chunk batch only to read whether it is
/// static, which was an eighth of an episode's encoding.
fn chunk_transport(
    store: &StoreId,
    msg: &rerun::external::re_log_types::ArrowMsg,
    batch: &re_sorbet::ChunkBatch,
) -> Result<re_protos::log_msg::v1alpha1::log_msg::Msg, String> {
    use re_protos::common::v1alpha1 as common;
    use re_protos::log_msg::v1alpha1 as proto;
    let record: &rerun::external::arrow::array::RecordBatch = &msg.batch;
    let mut ipc = Vec::new();
    let mut w = rerun::external::arrow::ipc::writer::StreamWriter::try_new(
        &mut ipc,
        record.schema_ref().as_ref(),
    )
    .map_err(|e| e.to_string())?;
    w.write(record)
        .and_then(|()| w.finish())
        .map_err(|e| e.to_string())?;
    drop(w);
    Ok(proto::log_msg::Msg::ArrowMsg(proto::ArrowMsg {
        store_id: Some(store.clone().into()),
        chunk_id: Some(msg.chunk_id.into()),
        compression: common::Compression::Lz4 as i32,
        uncompressed_size: ipc.len() as u64,
        encoding: proto::Encoding::ArrowIpc as i32,
        payload: lz4_flex::block::compress(&ipc).into(),
        is_static: Some(batch.is_static()),
    }))
}

/// A store's manifest, its columns in a fixed order (see [`canonical_columns`]).
fn manifest((store, builder): (StoreId, RrdManifestBuilder)) -> Result<RawRrdManifest, String> {
    let mut m = builder.build(store).map_err(|e| e.to_string())?;
    m.data = canonical_columns(&m.data).map_err(|e| e.to_string())?;
    // Rerun builds the schema from a hash map too; its hash sorts the fields already.
    let mut fields = m.sorbet_schema.fields().to_vec();
    fields.sort();
    m.sorbet_schema = rerun::external::arrow::datatypes::Schema::new_with_metadata(
        fields,
        m.sorbet_schema.metadata().clone(),
    );
    Ok(m)
}

/// `m` with its chunks' byte offsets moved on by `base` (where its bytes start in the file).
fn moved(
    mut m: RawRrdManifest,
    base: u64,
) -> Result<RawRrdManifest, rerun::external::arrow::error::ArrowError> {
    use rerun::external::arrow::array::{Array, AsArray, RecordBatch, UInt64Array};
    use rerun::external::arrow::datatypes::UInt64Type;
    let i = m
        .data
        .schema()
        .index_of(RawRrdManifest::FIELD_CHUNK_BYTE_OFFSET)?;
    let offsets = m
        .data
        .column(i)
        .as_primitive_opt::<UInt64Type>()
        .ok_or_else(|| {
            rerun::external::arrow::error::ArrowError::SchemaError(
                "the manifest's chunk offsets are not u64".into(),
            )
        })?;
    if offsets.null_count() > 0 {
        return Err(rerun::external::arrow::error::ArrowError::SchemaError(
            "the manifest has chunks without offsets".into(),
        ));
    }
    let mut columns = m.data.columns().to_vec();
    columns[i] = std::sync::Arc::new(UInt64Array::from_iter_values(
        offsets.values().iter().map(|o| o + base),
    ));
    m.data = RecordBatch::try_new(m.data.schema(), columns)?;
    Ok(m)
}

/// Encodes episodes for an [`RrdWriter`] on any thread (its errors name the writer's file).
#[derive(Debug, Clone)]
pub struct RrdEncoder {
    path: PathBuf,
    application_id: &'static str,
}

impl RrdEncoder {
    /// One episode as its own recording; `ordinal` is its position in the run (ids derive from
    /// it, so it must be the same whenever the same episode is written).
    pub fn episode(&self, ep: &EpisodeRecord, ordinal: u64) -> Result<EncodedStores, RrdError> {
        episode_messages(self.application_id, ep, ordinal)
            .and_then(|m| EncodedStores::new(&m))
            .map_err(|message| RrdError::Rerun {
                path: self.path.clone(),
                message,
            })
    }
}

/// Fixed origin of the ids' clock part (2026-01-01T00:00:00Z): ids stay valid TUIDs without
/// reading the wall clock.
const TUID_EPOCH_NS: u64 = 1_767_225_600_000_000_000;

/// Deterministic row and chunk ids for one store.
struct Ids {
    nanos: u64,
    inc: u64,
}

impl Ids {
    fn new(ordinal: u64) -> Self {
        Self {
            nanos: TUID_EPOCH_NS + ordinal * 1_000_000,
            inc: 0,
        }
    }

    fn next(&mut self) -> Tuid {
        self.inc += 1;
        Tuid::from_nanos_and_inc(self.nanos, self.inc)
    }
}

type Row = (RowId, TimePoint, Vec<rerun::SerializedComponentBatch>);

/// A message and, for a chunk this writer built, its batch as rerun's chunk batch, which the
/// footer's manifest reads (so the manifest need not parse the message's batch back).
type Message = (LogMsg, Option<re_sorbet::ChunkBatch>);

/// Collects rows per entity and turns them into chunks, in the order entities first appear.
struct ChunkLog {
    store: StoreId,
    ids: Ids,
    open: Vec<(EntityPath, Vec<Row>)>,
    messages: Vec<Message>,
    error: Option<String>,
}

impl ChunkLog {
    fn new(store: StoreId, ordinal: u64) -> Self {
        Self {
            store,
            ids: Ids::new(ordinal),
            open: Vec::new(),
            messages: Vec::new(),
            error: None,
        }
    }

    /// Logs `arch` at `entity`, at `time` on the step timeline (`None`: static).
    fn row(&mut self, entity: &str, time: Option<i64>, arch: &dyn AsComponents) {
        let tp = match time {
            Some(t) => TimePoint::default().with(Timeline::new_sequence(TIMELINE), t),
            None => TimePoint::default(),
        };
        self.row_at(EntityPath::from(entity), tp, arch);
    }

    fn row_at(&mut self, entity: EntityPath, tp: TimePoint, arch: &dyn AsComponents) {
        let row_id = RowId::from_tuid(self.ids.next());
        let batches = arch.as_serialized_batches();
        // A chunk's rows are all static or all on the timeline: an entity with both (a series'
        // static names and its values) has a chunk of each.
        let is_static = tp.is_static();
        let i = match self.open.iter().position(|(e, rows)| {
            *e == entity && rows.first().is_some_and(|r| r.1.is_static() == is_static)
        }) {
            Some(i) => i,
            None => {
                self.open.push((entity, Vec::new()));
                self.open.len() - 1
            }
        };
        self.open[i].1.push((row_id, tp, batches));
        if self.open[i].1.len() >= ROWS_PER_CHUNK {
            let (entity, rows) = self.open.remove(i);
            self.seal(entity, rows);
        }
    }

    fn seal(&mut self, entity: EntityPath, rows: Vec<Row>) {
        let mut b = Chunk::builder_with_id(ChunkId::from_tuid(self.ids.next()), entity);
        for (row_id, tp, batches) in rows {
            b = b.with_serialized_batches(row_id, tp, batches);
        }
        let built = b
            .build()
            .and_then(|c| Ok((c.id().as_tuid(), c.to_chunk_batch()?)));
        match built {
            // What `Chunk::to_arrow_msg` makes, the chunk batch kept.
            Ok((chunk_id, batch)) => self.messages.push((
                LogMsg::ArrowMsg(
                    self.store.clone(),
                    rerun::external::re_log_types::ArrowMsg {
                        chunk_id,
                        batch: (&batch).into(),
                        on_release: None,
                    },
                ),
                Some(batch),
            )),
            Err(e) => {
                self.error.get_or_insert(e.to_string());
            }
        }
    }

    /// Seals every open chunk and returns the messages.
    fn finish(mut self) -> Result<Vec<Message>, String> {
        for (entity, rows) in std::mem::take(&mut self.open) {
            self.seal(entity, rows);
        }
        match self.error {
            Some(e) => Err(e),
            None => Ok(self.messages),
        }
    }
}

impl RrdWriter {
    /// Creates (truncates) the file and writes the application's default blueprint.
    pub fn create(path: &Path, application_id: &'static str) -> Result<Self, RrdError> {
        let mut w = Self::create_bare(path, application_id)?;
        let blueprint = blueprint_messages(application_id).map_err(|m| w.rerun(m))?;
        w.append(&blueprint)?;
        Ok(w)
    }

    /// Creates (truncates) the file without a blueprint (for recordings other than episodes,
    /// such as training curves, which rerun's default layout shows well).
    pub fn create_bare(path: &Path, application_id: &'static str) -> Result<Self, RrdError> {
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
        let footer = tempfile::tempfile_in(dir).map_err(|source| RrdError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let w = Self {
            path: path.to_path_buf(),
            file,
            application_id,
            footer: BufWriter::new(footer),
            footer_len: 0,
            footer_hash: xxhash_rust::xxh32::Xxh32::new(StreamFooter::CRC_SEED),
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

    fn rerun(&self, message: impl std::fmt::Display) -> RrdError {
        RrdError::Rerun {
            path: self.path.clone(),
            message: message.to_string(),
        }
    }

    fn append(&mut self, messages: &[Message]) -> Result<(), RrdError> {
        let encoded = EncodedStores::new(messages).map_err(|m| self.rerun(m))?;
        self.append_encoded(encoded)
    }

    /// The encoder of this writer's episodes, for other threads.
    pub fn encoder(&self) -> RrdEncoder {
        RrdEncoder {
            path: self.path.clone(),
            application_id: self.application_id,
        }
    }

    /// Appends stores encoded by [`RrdEncoder`] (or [`EncodedStores::new`]), their manifests to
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
        for m in encoded.manifests {
            let m = moved(m, base).map_err(|e| self.rerun(e))?;
            let proto = m.to_transport(()).map_err(|e| self.rerun(e))?;
            // A footer with one manifest encodes as that manifest's entry of the repeated field:
            // the entries of all stores, one after the other, are the footer with all of them.
            let bytes = re_protos::log_msg::v1alpha1::RrdFooter {
                manifests: vec![proto],
            }
            .encode_to_vec();
            self.footer_hash.update(&bytes);
            self.footer_len += bytes.len() as u64;
            self.footer
                .write_all(&bytes)
                .map_err(|e| io(&self.path, e))?;
        }
        self.file.flush().map_err(|e| io(&self.path, e))
    }

    /// Appends one episode as its own recording; `ordinal` is its position in the run (ids derive
    /// from it, so it must be the same whenever the same episode is written).
    pub fn write(&mut self, ep: &EpisodeRecord, ordinal: u64) -> Result<(), RrdError> {
        let encoded = self.encoder().episode(ep, ordinal)?;
        self.append_encoded(encoded)
    }

    /// Closes the stream with rerun's end marker and footer (the manifests that let readers
    /// find each recording's chunks without a scan) and flushes the file.
    pub fn finish(self) -> Result<(), RrdError> {
        let path = self.path.clone();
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
            len: self.footer_len,
        }
        .to_rrd_bytes(&mut out)
        .map_err(|e| err(&e))?;
        let footer_offset = self.written + out.len() as u64;
        let mut file = self.file;
        file.write_all(&out).map_err(io)?;
        let mut footer = self.footer.into_inner().map_err(|e| io(e.into_error()))?;
        footer.seek(SeekFrom::Start(0)).map_err(io)?;
        let copied = std::io::copy(&mut footer, &mut file).map_err(io)?;
        if copied != self.footer_len {
            return Err(err(&"the footer's temporary file came back short"));
        }
        let mut tail = Vec::new();
        StreamFooter {
            fourcc: re_log_encoding::RRD_FOURCC,
            identifier: StreamFooter::RRD_IDENTIFIER,
            entries: vec![StreamFooterEntry {
                rrd_footer_byte_span_from_start_excluding_header: re_span::Span {
                    start: footer_offset,
                    len: self.footer_len,
                },
                crc_excluding_header: self.footer_hash.digest(),
            }],
        }
        .to_rrd_bytes(&mut tail)
        .map_err(|e| err(&e))?;
        file.write_all(&tail)
            .and_then(|()| file.flush())
            .map_err(io)
    }
}

/// Columns of a footer manifest after rerun's seven fixed ones come from hash maps: put them in
/// name order so that the same recording always gives the same footer.
fn canonical_columns(
    batch: &rerun::external::arrow::array::RecordBatch,
) -> Result<rerun::external::arrow::array::RecordBatch, rerun::external::arrow::error::ArrowError> {
    const FIXED: usize = 7;
    let schema = batch.schema();
    let mut order: Vec<usize> = (0..schema.fields().len()).collect();
    if order.len() > FIXED {
        order[FIXED..].sort_by(|&a, &b| schema.field(a).name().cmp(schema.field(b).name()));
    }
    batch.project(&order)
}

/// The recording name: what the viewer's recording list shows.
pub fn recording_name(ep: &EpisodeRecord) -> String {
    format!(
        "{} · ep {} · {} · {} (spl {:.2})",
        ep.start.scene_id, ep.start.episode_id, ep.start.goal, ep.outcome.outcome, ep.outcome.spl
    )
}

/// The recording id of an episode: `<scene_id>/<episode_id>`.
pub fn recording_id(ep: &EpisodeRecord) -> String {
    format!("{}/{}", ep.start.scene_id, ep.start.episode_id)
}

fn store_info(store: &StoreId) -> LogMsg {
    LogMsg::SetStoreInfo(SetStoreInfo {
        // The store's own first id: derived, not read from the clock.
        row_id: Tuid::from_nanos_and_inc(TUID_EPOCH_NS, 0),
        info: StoreInfo::new(store.clone(), StoreSource::Other("zson".into())),
    })
}

fn image_archetype(img: &ImageData) -> Box<dyn AsComponents> {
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

fn color(rgb: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(rgb[0], rgb[1], rgb[2])
}

const TRAIL: [u8; 3] = [220, 50, 50];
const SHORTEST: [u8; 3] = [40, 160, 60];

/// The episode's start as the `episode/info` document shows it: pretty JSON, with the goal
/// embedding's values left to `episode/goal_embedding` (one line per value would make the
/// document mostly numbers and its chunk the episode's largest).
fn info_json(start: &EpisodeStart) -> serde_json::Result<String> {
    let mut v = serde_json::to_value(start)?;
    if let (Some(e), Some(obj)) = (&start.goal_embedding, v.as_object_mut()) {
        obj.insert(
            "goal_embedding".into(),
            format!("{} values, logged at episode/goal_embedding", e.len()).into(),
        );
    }
    serde_json::to_string_pretty(&v)
}

/// All messages of one episode's recording.
fn episode_messages(
    application_id: &'static str,
    ep: &EpisodeRecord,
    ordinal: u64,
) -> Result<Vec<Message>, String> {
    let start = &ep.start;
    let store = StoreId::recording(application_id, recording_id(ep));
    let mut log = ChunkLog::new(store.clone(), ordinal);
    log.row_at(
        EntityPath::properties(),
        TimePoint::default(),
        &rerun::RecordingInfo::new().with_name(recording_name(ep)),
    );
    let info = info_json(start).map_err(|e| e.to_string())?;
    log.row(
        "episode/info",
        None,
        &rerun::TextDocument::new(format!("```json\n{info}\n```"))
            .with_media_type(rerun::MediaType::markdown()),
    );
    log.row(
        "episode/goal",
        None,
        &rerun::TextDocument::new(start.goal.clone()),
    );
    if let Some(img) = &start.goal_image {
        log.row("episode/goal_image", None, image_archetype(img).as_ref());
    }
    if let Some(e) = &start.goal_embedding {
        log.row(
            "episode/goal_embedding",
            None,
            &rerun::BarChart::new(e.clone()),
        );
    }
    if let Some(map) = &start.map {
        log.row("map/image", None, image_archetype(map).as_ref());
    }
    log.row("world", None, &rerun::ViewCoordinates::RIGHT_HAND_Y_UP());
    if !start.boxes.is_empty() {
        let b = &start.boxes;
        log.row(
            "world/scene",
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
            "map/shortest_path",
            None,
            &rerun::LineStrips2D::new([sp.iter().map(|p| to_map(*p)).collect::<Vec<_>>()])
                .with_colors([color(SHORTEST)]),
        );
        log.row(
            "world/shortest_path",
            None,
            &rerun::LineStrips3D::new([sp.iter().map(|p| [p[0], 0.03, p[2]]).collect::<Vec<_>>()])
                .with_colors([color(SHORTEST)]),
        );
    }
    if let Some(g) = start.goal_position {
        log.row(
            "world/goal",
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
            "world/trajectory",
            t,
            &rerun::LineStrips3D::new([[[p[0], 0.05, p[2]], [x, 0.05, z]]])
                .with_colors([color(TRAIL)]),
        );
        log.row(
            "map/trajectory",
            t,
            &rerun::LineStrips2D::new([[to_map(p), to_map(s.position)]])
                .with_colors([color(TRAIL)]),
        );
        prev = Some(s.position);
        log.row(
            "map/agent",
            t,
            &rerun::Points2D::new([to_map(s.position)])
                .with_radii([4.0])
                .with_colors([color(TRAIL)]),
        );
        log.row(
            paths::REWARD,
            t,
            &rerun::Scalars::single(f64::from(s.reward)),
        );
        log.row(
            paths::REWARD_TERMS,
            t,
            &rerun::Scalars::new(s.reward_terms.map(f64::from)),
        );
        if s.distance_to_goal.is_finite() {
            log.row(
                paths::DISTANCE,
                t,
                &rerun::Scalars::single(f64::from(s.distance_to_goal)),
            );
        }
        if has_heading {
            log.row(
                paths::ANGLE,
                t,
                &rerun::Scalars::single(f64::from(s.angle_to_goal)),
            );
        }
        if let Some(v) = s.goal_visible {
            log.row(
                paths::GOAL_VISIBLE,
                t,
                &rerun::Scalars::single(f64::from(v)),
            );
        }
        if let Some(v) = s.goal_similarity {
            log.row(paths::SIMILARITY, t, &rerun::Scalars::single(f64::from(v)));
        }
        if let Some(v) = s.value {
            log.row(paths::VALUE, t, &rerun::Scalars::single(f64::from(v)));
        }
        if let Some(p) = s.action_probs {
            log.row("policy/action_probs", t, &rerun::BarChart::new(p.to_vec()));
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
        "episode/outcome",
        Some(last.unwrap_or(0)),
        &rerun::TextDocument::new(format!("```json\n{outcome}\n```"))
            .with_media_type(rerun::MediaType::markdown()),
    );
    let mut messages = vec![(store_info(&store), None)];
    messages.extend(log.finish()?);
    Ok(messages)
}

/// A fixed id for a blueprint part, from its name (so the blueprint's bytes never change).
fn part_id(name: &str) -> [u8; 16] {
    // FNV-1a, 128 bits by two 64-bit lanes: ids only need to be distinct and stable.
    let mut out = [0u8; 16];
    for (lane, seed) in [0xcbf2_9ce4_8422_2325u64, 0x8422_2325_cbf2_9ce4]
        .iter()
        .enumerate()
    {
        let mut h = *seed;
        for b in name.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        out[lane * 8..lane * 8 + 8].copy_from_slice(&h.to_le_bytes());
    }
    out[6] = (out[6] & 0x0f) | 0x40; // a version-4 UUID in form
    out[8] = (out[8] & 0x3f) | 0x80;
    out
}

fn uuid_text(b: [u8; 16]) -> String {
    let h: String = b.iter().map(|x| format!("{x:02x}")).collect();
    format!(
        "{}-{}-{}-{}-{}",
        &h[0..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..32]
    )
}

/// A view of the blueprint: class ("3D", "2D", "TimeSeries", "TextLog", "TextDocument",
/// "BarChart"), title, origin and whether it shows all history up to the cursor.
struct View {
    class: &'static str,
    name: &'static str,
    origin: &'static str,
    contents: &'static [&'static str],
    history: bool,
}

enum Part {
    View(View),
    Container(bpc::ContainerKind, &'static str, Vec<f32>, Vec<Part>),
}

impl Part {
    /// The part's blueprint id: the uuid its entity path ends in, and the id the viewport's
    /// root and a container's contents refer to it by.
    fn id(&self) -> [u8; 16] {
        match self {
            Part::View(v) => part_id(&format!("view/{}", v.name)),
            Part::Container(_, name, _, _) => part_id(&format!("container/{name}")),
        }
    }

    /// The entity path rerun's viewer looks the part up at: `view/<uuid>` or `container/<uuid>`.
    fn path(&self) -> String {
        let kind = match self {
            Part::View(_) => "view",
            Part::Container(..) => "container",
        };
        format!("{kind}/{}", uuid_text(self.id()))
    }

    fn log(&self, log: &mut ChunkLog, tp: &TimePoint) {
        match self {
            Part::View(v) => {
                let path = self.path();
                let queries = v.contents.iter().map(|q| bpc::QueryExpression((*q).into()));
                log.row_at(
                    format!("{path}/ViewContents").into(),
                    tp.clone(),
                    &bp::ViewContents::new(queries),
                );
                log.row_at(
                    path.clone().into(),
                    tp.clone(),
                    &bp::ViewBlueprint::new(bpc::ViewClass(v.class.into()))
                        .with_display_name(rerun::components::Name(v.name.into()))
                        .with_space_origin(v.origin),
                );
                if v.history {
                    use rerun::datatypes::{TimeInt, TimeRange, TimeRangeBoundary};
                    let range = rerun::datatypes::VisibleTimeRange {
                        timeline: TIMELINE.into(),
                        range: TimeRange {
                            start: TimeRangeBoundary::Infinite,
                            end: TimeRangeBoundary::CursorRelative(TimeInt(0)),
                        },
                    };
                    log.row_at(
                        format!("{path}/VisibleTimeRanges").into(),
                        tp.clone(),
                        &bp::VisibleTimeRanges::new([bpc::VisibleTimeRange(range)]),
                    );
                }
            }
            Part::Container(kind, name, shares, children) => {
                for c in children {
                    c.log(log, tp);
                }
                let mut arch = bp::ContainerBlueprint::new(*kind)
                    .with_display_name(rerun::components::Name((*name).into()))
                    .with_contents(
                        children
                            .iter()
                            .map(|c| bpc::IncludedContent(c.path().as_str().into())),
                    );
                if !shares.is_empty() {
                    let s = shares.iter().map(|&x| rerun::datatypes::Float32(x));
                    arch = match kind {
                        bpc::ContainerKind::Vertical => arch.with_row_shares(s.map(bpc::RowShare)),
                        _ => arch.with_col_shares(s.map(bpc::ColumnShare)),
                    };
                }
                log.row_at(self.path().into(), tp.clone(), &arch);
            }
        }
    }
}

/// The layout every episode opens with.
fn layout() -> Part {
    use bpc::ContainerKind::{Horizontal, Tabs, Vertical};
    let v = |class, name, origin, contents, history| {
        Part::View(View {
            class,
            name,
            origin,
            contents,
            history,
        })
    };
    Part::Container(
        Horizontal,
        "zson episode",
        vec![3.0, 2.0],
        vec![
            Part::Container(
                Vertical,
                "scene and metrics",
                vec![3.0, 2.0],
                vec![
                    v("3D", "house (3D)", "world", &["+ $origin/**"], true),
                    v("TimeSeries", "metrics", "metrics", &["+ $origin/**"], false),
                ],
            ),
            Part::Container(
                Vertical,
                "agent",
                vec![2.0, 2.0, 1.5],
                vec![
                    v(
                        "2D",
                        "ego RGB",
                        "world/agent/camera",
                        &["+ $origin/**"],
                        false,
                    ),
                    v("2D", "top-down map", "map", &["+ $origin/**"], true),
                    Part::Container(
                        Tabs,
                        "episode",
                        Vec::new(),
                        vec![
                            v("TextLog", "actions", "actions", &["+ $origin/**"], false),
                            v(
                                "TimeSeries",
                                "reward terms",
                                paths::REWARD_TERMS,
                                &["+ $origin"],
                                false,
                            ),
                            v(
                                "TextDocument",
                                "goal",
                                "episode/goal",
                                &["+ $origin"],
                                false,
                            ),
                            v(
                                "2D",
                                "goal image",
                                "episode/goal_image",
                                &["+ $origin/**"],
                                false,
                            ),
                            v(
                                "BarChart",
                                "goal embedding",
                                "episode/goal_embedding",
                                &["+ $origin"],
                                false,
                            ),
                            v(
                                "BarChart",
                                "action probabilities",
                                "policy/action_probs",
                                &["+ $origin"],
                                false,
                            ),
                            v(
                                "TextDocument",
                                "episode",
                                "episode/info",
                                &["+ $origin"],
                                false,
                            ),
                            v(
                                "TextDocument",
                                "outcome",
                                "episode/outcome",
                                &["+ $origin"],
                                false,
                            ),
                        ],
                    ),
                ],
            ),
        ],
    )
}

/// The blueprint store: the layout, made the application's default.
fn blueprint_messages(application_id: &'static str) -> Result<Vec<Message>, String> {
    let store = StoreId::new(StoreKind::Blueprint, application_id, "zson_layout");
    let mut log = ChunkLog::new(store.clone(), 0);
    let tp = TimePoint::default().with(Timeline::new_sequence("blueprint"), 0);
    let root = layout();
    root.log(&mut log, &tp);
    log.row_at(
        "viewport".into(),
        tp.clone(),
        &bp::ViewportBlueprint::new()
            .with_root_container(bpc::RootContainer(rerun::datatypes::Uuid {
                bytes: root.id(),
            }))
            .with_auto_layout(false)
            .with_auto_views(false),
    );
    let mut messages = vec![(store_info(&store), None)];
    messages.extend(log.finish()?);
    messages.push((
        LogMsg::BlueprintActivationCommand(BlueprintActivationCommand {
            blueprint_id: store,
            make_active: true,
            make_default: true,
        }),
        None,
    ));
    Ok(messages)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixture;

    fn write(path: &Path, eps: &[EpisodeRecord]) {
        let mut w = RrdWriter::create(path, "zson_test").unwrap();
        for (i, e) in eps.iter().enumerate() {
            w.write(e, i as u64).unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn the_same_episodes_give_the_same_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let eps: Vec<_> = (0..3).map(|i| fixture::episode("s/0", i, 70)).collect();
        let (a, b) = (dir.path().join("a.rrd"), dir.path().join("b.rrd"));
        write(&a, &eps);
        write(&b, &eps);
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    }

    #[test]
    fn copying_episodes_gives_the_same_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let eps: Vec<_> = (0..3).map(|i| fixture::episode("s/0", i, 20)).collect();
        let full = dir.path().join("full.rrd");
        write(&full, &eps);
        let copy = dir.path().join("copy.rrd");
        let mut w = RrdWriter::create(&copy, "zson_test").unwrap();
        let ids = copy_episodes(&full, &mut w, 2).unwrap();
        assert_eq!(ids, vec!["s/0/0".to_string(), "s/0/1".to_string()]);
        w.write(&eps[2], 2).unwrap();
        w.finish().unwrap();
        assert_eq!(std::fs::read(&full).unwrap(), std::fs::read(&copy).unwrap());
    }

    /// Episodes encoded on other threads, finishing in any order, then appended in run order:
    /// the file is the one written episode by episode, and every chunk its footer lists lies at
    /// the offset the footer gives (its manifest's offsets were moved to where its bytes landed).
    #[test]
    fn episodes_encoded_elsewhere_land_where_the_footer_says() {
        use re_log_encoding::{Decodable as _, ToApplication as _};
        use re_protos::external::prost::Message as _;
        let dir = tempfile::tempdir().unwrap();
        let eps: Vec<_> = [3, 70, 0, 12]
            .iter()
            .enumerate()
            .map(|(i, &n)| fixture::episode("s/0", i as u32, n))
            .collect();
        let direct = dir.path().join("direct.rrd");
        write(&direct, &eps);
        let path = dir.path().join("threads.rrd");
        let mut w = RrdWriter::create(&path, "zson_test").unwrap();
        let encoder = w.encoder();
        let mut encoded: Vec<(usize, EncodedStores)> = std::thread::scope(|s| {
            let handles: Vec<_> = eps
                .iter()
                .enumerate()
                .rev()
                .map(|(i, e)| {
                    let encoder = &encoder;
                    s.spawn(move || (i, encoder.episode(e, i as u64).unwrap()))
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        encoded.sort_by_key(|(i, _)| *i);
        for (_, e) in encoded {
            assert!(!e.is_empty());
            w.append_encoded(e).unwrap();
        }
        w.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes, std::fs::read(&direct).unwrap());

        let tail =
            StreamFooter::from_rrd_bytes(&bytes[bytes.len() - StreamFooter::ENCODED_SIZE_BYTES..])
                .unwrap();
        let span = tail.entries[0].rrd_footer_byte_span_from_start_excluding_header;
        let footer = re_protos::log_msg::v1alpha1::RrdFooter::decode(
            &bytes[span.start as usize..(span.start + span.len) as usize],
        )
        .unwrap();
        // The blueprint's store and one per episode.
        assert_eq!(footer.manifests.len(), 1 + eps.len());
        let mut chunks = 0;
        for m in &footer.manifests {
            let m: RawRrdManifest = m.to_application(()).unwrap();
            let ids = m.col_chunk_id().unwrap();
            let offsets = m.col_chunk_byte_offset().unwrap();
            let sizes = m.col_chunk_byte_size().unwrap();
            for ((id, at), len) in ids.zip(offsets).zip(sizes) {
                let (at, len) = (at as usize, len as usize);
                let head = MessageHeader::from_rrd_bytes(
                    &bytes[at - MessageHeader::ENCODED_SIZE_BYTES..at],
                )
                .unwrap();
                assert!(matches!(head.kind, MessageKind::ArrowMsg));
                assert_eq!(head.len as usize, len);
                let msg =
                    re_protos::log_msg::v1alpha1::ArrowMsg::decode(&bytes[at..at + len]).unwrap();
                let got = Tuid::try_from(msg.chunk_id.unwrap()).unwrap();
                assert_eq!(ChunkId::from_tuid(got), id);
                chunks += 1;
            }
        }
        assert!(chunks > 4 * 15, "{chunks} chunks");
    }

    #[test]
    fn chunks_encode_as_rerun_encodes_them() {
        // Static and temporal chunks, images, depth, bar charts and text: every kind logged.
        let mut ep = fixture::episode("s/0", 0, 70);
        ep.start.goal_image = Some(fixture::jpeg(8, 6, 3));
        let messages = episode_messages("zson_test", &ep, 0).unwrap();
        let mut chunks = 0;
        let mut statics = 0;
        for (m, batch) in &messages {
            let (LogMsg::ArrowMsg(store, msg), Some(batch)) = (m, batch) else {
                continue;
            };
            let ours = chunk_transport(store, msg, batch).unwrap();
            let theirs = m.to_transport(Compression::LZ4).unwrap();
            let (mut a, mut b) = (Vec::new(), Vec::new());
            ours.to_rrd_bytes(&mut a).unwrap();
            theirs.to_rrd_bytes(&mut b).unwrap();
            assert_eq!(a, b, "chunk of {}", batch.entity_path());
            chunks += 1;
            statics += usize::from(batch.is_static());
        }
        assert!(chunks > 20 && statics > 5 && statics < chunks);
    }

    #[test]
    fn chunks_hold_at_most_the_row_limit() {
        let ep = fixture::episode("s/0", 0, 150);
        let msgs = episode_messages("zson_test", &ep, 0).unwrap();
        let mut rgb_chunks = 0;
        for (m, _) in &msgs {
            if let LogMsg::ArrowMsg(_, a) = m {
                assert!(a.batch.num_rows() <= ROWS_PER_CHUNK);
                let c = Chunk::from_arrow_msg(a).unwrap();
                if c.entity_path() == &EntityPath::from(paths::RGB) {
                    rgb_chunks += 1;
                }
            }
        }
        assert_eq!(rgb_chunks, 151usize.div_ceil(ROWS_PER_CHUNK));
    }

    #[test]
    fn blueprint_part_ids_are_stable_and_distinct() {
        // Pinned: a change here changes every .rrd's blueprint.
        assert_eq!(
            uuid_text(part_id("container/zson episode")),
            "dec179b5-e434-4456-b723-5fbe06265081"
        );
        assert_ne!(part_id("ego RGB"), part_id("top-down map"));
        let t = uuid_text(part_id("x"));
        assert_eq!(t.len(), 36);
        assert_eq!(&t[14..15], "4");
    }

    /// Every part of the layout, depth first.
    fn parts(p: &Part) -> Vec<&Part> {
        let mut out = vec![p];
        if let Part::Container(_, _, _, children) = p {
            out.extend(children.iter().flat_map(parts));
        }
        out
    }

    #[test]
    fn every_part_of_the_layout_is_logged_at_the_path_of_its_id() {
        // What the viewport's root refers to is checked as the viewer reads it, through rerun's
        // SDK (scripts/check_blueprint.py, in tests/recording.rs).
        let logged: std::collections::BTreeSet<EntityPath> = blueprint_messages("zson_test")
            .unwrap()
            .iter()
            .filter_map(|(m, _)| match m {
                LogMsg::ArrowMsg(_, a) => {
                    Some(Chunk::from_arrow_msg(a).unwrap().entity_path().clone())
                }
                _ => None,
            })
            .collect();
        let root = layout();
        assert_eq!(root.path(), format!("container/{}", uuid_text(root.id())));
        let all = parts(&root);
        assert_eq!(
            all.iter().filter(|p| matches!(p, Part::View(_))).count(),
            12
        );
        for p in all {
            assert!(
                logged.contains(&EntityPath::from(p.path())),
                "{} not logged",
                p.path()
            );
        }
    }
}
