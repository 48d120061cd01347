//! The rerun sink: one recording per episode, all in the one `.rrd` file of the run, with a
//! default blueprint for the application.
//!
//! Rerun's `RecordingStream` stamps rows and chunks with clock-based ids and batches on timers, so
//! the same run would give different bytes. This writer builds the chunks itself (one per entity,
//! at most [`ROWS_PER_CHUNK`] rows) with ids derived from the episode's position in the run, and
//! appends them to the file's one rerun stream, flushing after every episode: the same run gives
//! the same file, and an interrupted run keeps every episode completed before it.
//!
//! [`log`] (what an episode logs), [`layout`] (the blueprint), [`transport`] (the chunk and footer
//! encoding), [`writer`] (the file) and [`paths`] (every entity path).

pub mod layout;
pub mod log;
pub mod paths;
pub mod transport;
pub mod writer;

pub use log::{
    Rows, StreamError, log_to_stream, recording_id, recording_name, send_chunks_to_stream,
};
pub use paths::TIMELINE;
pub use transport::ROWS_PER_CHUNK;
pub use writer::{EncodedStores, Footer, RrdEncoder, RrdError, RrdWriter, copy_episodes};

#[cfg(test)]
mod tests {
    use super::layout::{Part, blueprint_messages, layout, part_id, uuid_text};
    use super::log::episode_messages;
    use super::transport::chunk_transport;
    use super::*;

    #[test]
    fn every_step_field_is_logged_where_the_tables_say() {
        use crate::schema::{STEP_FIELDS, Shown};
        // The drawn fields are those of the paths table; every series has its value.
        let drawn: Vec<&str> = STEP_FIELDS
            .iter()
            .filter(|f| f.shown == Shown::Drawn)
            .map(|f| f.name)
            .collect();
        assert_eq!(drawn, paths::DRAWN.map(|(f, _)| f));
        for f in STEP_FIELDS {
            assert_eq!(f.series.is_some(), f.shown != Shown::Drawn, "{}", f.name);
        }
        // An image-goal episode logs a row at every entity of both, at the step timeline.
        let mut ep = fixture::episode("s/0", 0, 3);
        ep.start.goal_rotation = Some([0.0, 0.0, 0.0, 1.0]);
        for s in &mut ep.steps {
            s.goal_similarity = Some(0.3);
        }
        let logged: std::collections::BTreeSet<EntityPath> = episode_messages("zson_test", &ep, 0)
            .unwrap()
            .iter()
            .filter_map(|(m, _)| match m {
                LogMsg::ArrowMsg(_, a) => {
                    let c = Chunk::from_arrow_msg(a).unwrap();
                    let timed = c.timelines().keys().any(|t| t.as_str() == paths::TIMELINE);
                    timed.then(|| c.entity_path().clone())
                }
                _ => None,
            })
            .collect();
        let entities = STEP_FIELDS
            .iter()
            .filter(|f| f.shown != Shown::Drawn)
            .map(|f| paths::series(f.name))
            .chain(paths::DRAWN.iter().skip(2).map(|(_, e)| e.to_string()));
        for e in entities {
            assert!(
                logged.contains(&EntityPath::from(e.as_str())),
                "{e} not logged"
            );
        }
    }

    use std::path::Path;

    use re_log_encoding::{
        Compression, Encodable, MessageHeader, MessageKind, RawRrdManifest, StreamFooter,
        ToTransport,
    };
    use rerun::external::re_log_types::external::re_tuid::Tuid;

    use rerun::EntityPath;
    use rerun::log::{Chunk, ChunkId, LogMsg};

    use crate::fixture;
    use crate::schema::EpisodeRecord;

    fn write(path: &Path, eps: &[EpisodeRecord], footer: Footer) {
        let mut w = RrdWriter::create(path, "zson_test", footer).unwrap();
        for (i, e) in eps.iter().enumerate() {
            w.write(e, i as u64).unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn the_same_episodes_give_the_same_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let eps: Vec<_> = (0..3).map(|i| fixture::episode("s/0", i, 70)).collect();
        for footer in [Footer::Omitted, Footer::Written] {
            let (a, b) = (dir.path().join("a.rrd"), dir.path().join("b.rrd"));
            write(&a, &eps, footer);
            write(&b, &eps, footer);
            assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        }
    }

    /// Without a footer the file is the footered one cut before its end marker, and rerun's
    /// decoder reads every message of it.
    #[test]
    fn a_file_without_footer_is_the_stream_before_the_end_marker() {
        use re_log_encoding::Decodable as _;
        use rerun::external::re_log_encoding::DecoderApp;
        let dir = tempfile::tempdir().unwrap();
        let eps: Vec<_> = (0..3).map(|i| fixture::episode("s/0", i, 9)).collect();
        let (bare, full) = (dir.path().join("bare.rrd"), dir.path().join("full.rrd"));
        write(&bare, &eps, Footer::Omitted);
        write(&full, &eps, Footer::Written);
        let (bare, full) = (std::fs::read(&bare).unwrap(), std::fs::read(&full).unwrap());
        assert!(
            full.len() > bare.len() + 3 * 1000,
            "{} {}",
            full.len(),
            bare.len()
        );
        assert_eq!(full[..bare.len()], bare[..]);
        let end = &full[bare.len()..bare.len() + MessageHeader::ENCODED_SIZE_BYTES];
        assert!(matches!(
            MessageHeader::from_rrd_bytes(end).unwrap().kind,
            MessageKind::End
        ));
        let messages: Vec<_> = DecoderApp::decode_lazy(std::io::Cursor::new(bare))
            .collect::<Result<_, _>>()
            .unwrap();
        let stores: std::collections::BTreeSet<_> =
            messages.iter().map(|m| m.store_id().clone()).collect();
        assert_eq!(stores.len(), 1 + eps.len());
        assert!(messages.len() > 3 * 20, "{} messages", messages.len());
    }

    #[test]
    fn copying_episodes_gives_the_same_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let eps: Vec<_> = (0..3).map(|i| fixture::episode("s/0", i, 20)).collect();
        for footer in [Footer::Omitted, Footer::Written] {
            let full = dir.path().join("full.rrd");
            write(&full, &eps, footer);
            let copy = dir.path().join("copy.rrd");
            let mut w = RrdWriter::create(&copy, "zson_test", footer).unwrap();
            let ids = copy_episodes(&full, &mut w, 2).unwrap();
            assert_eq!(ids, vec!["s/0/0".to_string(), "s/0/1".to_string()]);
            w.write(&eps[2], 2).unwrap();
            w.finish().unwrap();
            assert_eq!(std::fs::read(&full).unwrap(), std::fs::read(&copy).unwrap());
        }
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
        write(&direct, &eps, Footer::Written);
        let path = dir.path().join("threads.rrd");
        let mut w = RrdWriter::create(&path, "zson_test", Footer::Written).unwrap();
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
