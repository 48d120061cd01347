//! One episode through each sink, shaped like the random agent's at configuration A (five
//! steps of 128×128 JPEG, a 1,024-value goal embedding, a goal image, a house of 120 boxes and
//! its 557×407 map): what recording costs an episode apart from the simulator. The `.rrd`
//! encoding is what `zson-eval`'s workers do; the MCAP row writes to a file on the writer thread,
//! and after its first write the house is the one already logged (so `/scene` and `/map` are not
//! written again), as for 99 of every 100 episodes of a 2,000-episode val run.
//!
//! `rrd_sdk_encode` logs the same entities, components and times through rerun's public
//! `RecordingStream` (to memory, then encoded): the cost of the public SDK against zson's own
//! encoder. `rrd_sdk_send_chunks` sends the chunks zson builds through the same stream, which
//! encodes them: the cheapest public path.
//!
//! `cargo bench --workspace --profile dev --bench sinks`

use criterion::{Criterion, criterion_group, criterion_main};
use zson_record::fixture;
use zson_record::mcap::McapWriter;
use zson_record::rrd::{Footer, RrdWriter, StreamError};
use zson_record::schema::{EpisodeRecord, SceneBox};

fn random_agent_episode() -> EpisodeRecord {
    let mut ep = fixture::episode("synth/val/0", 0, 5);
    ep.start.goal_embedding = Some((0..1024).map(|i| ((i * 37) % 101) as f32 / 101.0).collect());
    ep.start.goal_image = Some(fixture::jpeg(128, 128, 7));
    ep.start.map = Some(fixture::map(557, 407, [200, 200, 200]));
    ep.start.boxes = (0..120)
        .map(|i| SceneBox {
            label: format!("object {i}"),
            center: [i as f32 * 0.1, 0.4, 2.5],
            half_size: [0.5, 0.4, 0.45],
            yaw: 0.3,
            color: [120, 60, 40],
        })
        .collect();
    for (k, s) in ep.steps.iter_mut().enumerate() {
        s.rgb = Some(fixture::jpeg(128, 128, k as u32));
        s.depth = None;
        s.goal_similarity = Some(0.2);
        s.value = None;
    }
    ep
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let ep = random_agent_episode();
    let mut g = c.benchmark_group("sinks_random_agent_episode");
    // zson's default file, with rerun's footer, and without it (`--no-rrd-footer`): the
    // manifest's share of the encoding.
    for (name, footer) in [
        ("rrd_encode", Footer::Written),
        ("rrd_encode_no_footer", Footer::Omitted),
    ] {
        let rrd = RrdWriter::create(&dir.path().join(format!("{name}.rrd")), "zson", footer)
            .expect("an .rrd");
        let encoder = rrd.encoder();
        g.bench_function(name, |b| {
            b.iter(|| encoder.episode(&ep, 1).expect("an encoded episode"))
        });
    }
    // The same episode through rerun's public SDK, a RecordingStream to memory, flushed and
    // encoded to .rrd bytes (what a file sink would write): its rows logged, or zson's chunks
    // sent for the stream to encode.
    type ToStream = fn(&rerun::RecordingStream, &EpisodeRecord) -> Result<(), StreamError>;
    let paths: [(&str, ToStream); 2] = [
        ("rrd_sdk_encode", zson_record::rrd::log_to_stream),
        (
            "rrd_sdk_send_chunks",
            zson_record::rrd::send_chunks_to_stream,
        ),
    ];
    for (name, to_stream) in paths {
        g.bench_function(name, |b| {
            b.iter(|| {
                let (rec, storage) = rerun::RecordingStreamBuilder::new("zson")
                    .recording_id(zson_record::rrd::recording_id(&ep))
                    .memory()
                    .expect("a stream");
                to_stream(&rec, &ep).expect("sent");
                rec.flush_blocking().expect("flushed");
                storage.drain_as_bytes().expect("bytes")
            })
        });
    }
    let mut mcap = McapWriter::create(&dir.path().join("bench.mcap")).expect("an .mcap");
    g.bench_function("mcap_write", |b| {
        b.iter(|| mcap.write(&ep).expect("a written episode"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
