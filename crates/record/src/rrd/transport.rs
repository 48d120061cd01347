//! Rerun's transport encoding, built here so that bytes depend only on the episodes: chunk and
//! row ids derived from the episode's position, chunks as `LogMsg::to_transport` makes them, and
//! the footer manifest in a fixed column order.

use re_log_encoding::{RawRrdManifest, RrdManifestBuilder};
use rerun::external::re_log_types::external::re_tuid::Tuid;
use rerun::external::re_log_types::{SetStoreInfo, StoreInfo, StoreSource};
use rerun::log::{Chunk, ChunkId, LogMsg, RowId};
use rerun::{AsComponents, EntityPath, StoreId, TimePoint, Timeline};

use super::paths::TIMELINE;

/// Rows in one chunk at most (images make rows large; the viewer streams chunks).
pub const ROWS_PER_CHUNK: usize = 64;

/// What `LogMsg::to_transport` makes of a chunk this writer built, LZ4-compressed, byte for
/// byte: rerun's conversion parses the batch back into a chunk batch only to read whether it is
/// static, which was an eighth of an episode's encoding.
pub(super) fn chunk_transport(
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
pub(super) fn manifest(
    (store, builder): (StoreId, RrdManifestBuilder),
) -> Result<RawRrdManifest, String> {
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
pub(super) fn moved(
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

/// Fixed origin of the ids' clock part (2026-01-01T00:00:00Z): ids stay valid TUIDs without
/// reading the wall clock.
pub(super) const TUID_EPOCH_NS: u64 = 1_767_225_600_000_000_000;

/// Deterministic row and chunk ids for one store.
pub(super) struct Ids {
    pub(super) nanos: u64,
    pub(super) inc: u64,
}

impl Ids {
    pub(super) fn new(ordinal: u64) -> Self {
        Self {
            nanos: TUID_EPOCH_NS + ordinal * 1_000_000,
            inc: 0,
        }
    }

    pub(super) fn next(&mut self) -> Tuid {
        self.inc += 1;
        Tuid::from_nanos_and_inc(self.nanos, self.inc)
    }
}

pub(super) type Row = (RowId, TimePoint, Vec<rerun::SerializedComponentBatch>);

/// A message and, for a chunk this writer built, its batch as rerun's chunk batch, which the
/// footer's manifest reads (so the manifest need not parse the message's batch back).
pub(super) type Message = (LogMsg, Option<re_sorbet::ChunkBatch>);

/// Collects rows per entity and turns them into chunks, in the order entities first appear.
pub(super) struct ChunkLog {
    pub(super) store: StoreId,
    pub(super) ids: Ids,
    pub(super) open: Vec<(EntityPath, Vec<Row>)>,
    pub(super) messages: Vec<Message>,
    pub(super) error: Option<String>,
}

impl ChunkLog {
    pub(super) fn new(store: StoreId, ordinal: u64) -> Self {
        Self {
            store,
            ids: Ids::new(ordinal),
            open: Vec::new(),
            messages: Vec::new(),
            error: None,
        }
    }

    /// Logs `arch` at `entity`, at `time` on the step timeline (`None`: static).
    pub(super) fn row(&mut self, entity: &str, time: Option<i64>, arch: &dyn AsComponents) {
        let tp = match time {
            Some(t) => TimePoint::default().with(Timeline::new_sequence(TIMELINE), t),
            None => TimePoint::default(),
        };
        self.row_at(EntityPath::from(entity), tp, arch);
    }

    pub(super) fn row_at(&mut self, entity: EntityPath, tp: TimePoint, arch: &dyn AsComponents) {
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

    pub(super) fn seal(&mut self, entity: EntityPath, rows: Vec<Row>) {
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
    pub(super) fn finish(mut self) -> Result<Vec<Message>, String> {
        for (entity, rows) in std::mem::take(&mut self.open) {
            self.seal(entity, rows);
        }
        match self.error {
            Some(e) => Err(e),
            None => Ok(self.messages),
        }
    }
}

/// Columns of a footer manifest after rerun's seven fixed ones come from hash maps: put them in
/// name order so that the same recording always gives the same footer.
pub(super) fn canonical_columns(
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

pub(super) fn store_info(store: &StoreId) -> LogMsg {
    LogMsg::SetStoreInfo(SetStoreInfo {
        // The store's own first id: derived, not read from the clock.
        row_id: Tuid::from_nanos_and_inc(TUID_EPOCH_NS, 0),
        info: StoreInfo::new(store.clone(), StoreSource::Other("zson".into())),
    })
}
