//! The toolchain check: files written with our Rust dependencies open in the formats' own readers
//! (rerun's CLI, Python's `mcap` reader with its protobuf decoder).

use std::collections::BTreeMap;
use std::io::BufWriter;

use foxglove::Encode;
use zson_record::tools::PythonEnv;

#[test]
fn tiny_rrd_passes_rerun_rrd_verify() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tiny.rrd");
    let rec = rerun::RecordingStreamBuilder::new("zson_toolchain_check")
        .enabled(true)
        .save(&path)
        .unwrap();
    for step in 0..5i64 {
        rec.set_time_sequence("step", step);
        rec.log("reward", &rerun::Scalars::single(step as f64 * 0.5))
            .unwrap();
        let rgb: Vec<u8> = (0..8 * 6 * 3)
            .map(|i| (i as i64 * 7 + step) as u8)
            .collect();
        rec.log("rgb", &rerun::Image::from_rgb24(rgb, [8, 6]))
            .unwrap();
    }
    rec.flush_blocking().unwrap();
    drop(rec);
    assert!(std::fs::metadata(&path).unwrap().len() > 0);

    let env = PythonEnv::locate();
    let mut cmd = env.rerun().unwrap();
    cmd.args(["rrd", "verify"]).arg(&path);
    let (ok, out, err) = PythonEnv::run(cmd, "rerun").unwrap();
    assert!(ok, "rerun rrd verify refused the file:\n{out}\n{err}");
}

/// The Python side: prints one JSON line per message, decoding protobuf messages.
const READ_MCAP_PY: &str = r#"
import json, sys
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
protobuf = DecoderFactory()
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        if channel.message_encoding == "json":
            value = json.loads(message.data)
        else:
            decoded = protobuf.decoder_for(channel.message_encoding, schema)(message.data)
            value = {"format": decoded.format, "frame_id": decoded.frame_id, "len": len(decoded.data),
                     "sum": sum(decoded.data)}
        print(json.dumps({"topic": channel.topic, "schema": schema.name, "log_time": message.log_time,
                          "sequence": message.sequence, "value": value}, sort_keys=True))
"#;

#[test]
fn tiny_mcap_reads_back_message_for_message_in_python() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tiny.mcap");
    let file = BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .create(file)
        .unwrap();

    let json_schema =
        br#"{"type":"object","properties":{"step":{"type":"integer"},"reward":{"type":"number"}}}"#;
    let step_schema = w
        .add_schema("zson.Step", "jsonschema", json_schema)
        .unwrap();
    let step_ch = w
        .add_channel(step_schema, "/step", "json", &BTreeMap::new())
        .unwrap();
    let img_schema = foxglove::schemas::CompressedImage::get_schema().unwrap();
    let img_schema_id = w
        .add_schema(&img_schema.name, &img_schema.encoding, &img_schema.data)
        .unwrap();
    let img_ch = w
        .add_channel(img_schema_id, "/camera/rgb", "protobuf", &BTreeMap::new())
        .unwrap();

    let mut expected = Vec::new();
    for step in 0..4u32 {
        let t = u64::from(step) * 100_000_000;
        let body = serde_json::json!({"step": step, "reward": f64::from(step) - 0.01});
        let header = mcap::records::MessageHeader {
            channel_id: step_ch,
            sequence: step * 2,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, body.to_string().as_bytes())
            .unwrap();
        expected.push(
            serde_json::json!({"topic": "/step", "schema": "zson.Step", "log_time": t,
            "sequence": step * 2, "value": body}),
        );

        let data: Vec<u8> = (0..32u32).map(|i| (i * 3 + step) as u8).collect();
        let sum: u64 = data.iter().map(|&b| u64::from(b)).sum();
        let img = foxglove::schemas::CompressedImage {
            timestamp: None,
            frame_id: "camera".into(),
            data: data.into(),
            format: "jpeg".into(),
        };
        let mut buf = Vec::new();
        img.encode(&mut buf).unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: img_ch,
            sequence: step * 2 + 1,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, &buf).unwrap();
        expected.push(
            serde_json::json!({"topic": "/camera/rgb", "schema": "foxglove.CompressedImage",
            "log_time": t, "sequence": step * 2 + 1,
            "value": {"format": "jpeg", "frame_id": "camera", "len": 32, "sum": sum}}),
        );
    }
    w.finish().unwrap();
    drop(w);

    let env = PythonEnv::locate();
    let mut cmd = env.python().unwrap();
    cmd.arg("-c").arg(READ_MCAP_PY).arg(&path);
    let (ok, out, err) = PythonEnv::run(cmd, "python").unwrap();
    assert!(ok, "python mcap reader failed:\n{err}");
    let got: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(got, expected);
}

/// Another producer (Python's `mcap` writer, as a Habitat run would use) in zson's schema, with
/// only the fields such a producer has.
const WRITE_FOREIGN_MCAP_PY: &str = r#"
import json, sys
from mcap.writer import Writer
with open(sys.argv[1], "wb") as f:
    w = Writer(f)
    w.start()
    schema = w.register_schema(name="zson.Episode", encoding="jsonschema", data=b"{}")
    ep = w.register_channel(topic="/episode", message_encoding="json", schema_id=schema)
    st_schema = w.register_schema(name="zson.Step", encoding="jsonschema", data=b"{}")
    st = w.register_channel(topic="/step", message_encoding="json", schema_id=st_schema)
    def put(ch, t, v):
        w.add_message(channel_id=ch, log_time=t, publish_time=t, data=json.dumps(v).encode())
    put(ep, 0, {"event": "start", "scene_id": "hm3d/val/00800", "episode_id": "17",
                "goal": "chair", "start_position": [1.0, 0.0, 2.0]})
    for k in range(3):
        put(st, k, {"episode_id": "17", "step": k, "position": [1.0 + 0.25 * k, 0.0, 2.0],
                    "rotation": [0.0, 0.0, 0.0, 1.0], "reward": -0.01,
                    "distance_to_goal": None if k == 0 else 3.0 - 0.25 * k, "action": None if k == 0 else 1})
    put(ep, 3, {"event": "end", "scene_id": "hm3d/val/00800", "episode_id": "17",
                "success": 0.0, "spl": 0.0, "num_steps": 2})
    w.finish()
"#;

#[test]
fn the_rust_reader_reads_another_producers_mcap_in_the_same_schema() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("habitat.mcap");
    let env = PythonEnv::locate();
    let mut cmd = env.python().unwrap();
    cmd.arg("-c").arg(WRITE_FOREIGN_MCAP_PY).arg(&path);
    let (ok, _, err) = PythonEnv::run(cmd, "python").unwrap();
    assert!(ok, "python mcap writer failed:\n{err}");
    let eps = zson_record::mcap::read_episodes(&path, Default::default()).unwrap();
    assert_eq!(eps.len(), 1);
    let e = &eps[0];
    assert_eq!(e.start.scene_id, "hm3d/val/00800");
    assert_eq!(e.start.goal, "chair");
    assert_eq!(e.steps.len(), 3);
    assert!(e.steps[0].distance_to_goal.is_infinite());
    assert_eq!(e.steps[2].distance_to_goal, 2.5);
    assert_eq!(e.steps[1].action, Some(1));
    assert_eq!(e.outcome.num_steps, 2);
    assert!(e.outcome.distance_to_goal.is_infinite());
}

/// rerun's public SDK and zson's own `.rrd` writer log the same content: the same episode through
/// zson's writer, the SDK's logging and zson's chunks sent through the SDK, read back by rerun's
/// Python SDK, gives the same rows (scripts/rrd_content.py) and so the same steps, poses, images,
/// scalars, probabilities and action log (scripts/read_rrd.py).
#[test]
fn the_public_sdk_and_zsons_writer_log_the_same_content() {
    let dir = tempfile::tempdir().unwrap();
    let mut ep = zson_record::fixture::episode("synth/val/0", 3, 6);
    ep.steps[2].goal_similarity = Some(0.25);
    let ours = dir.path().join("ours.rrd");
    let mut w =
        zson_record::rrd::RrdWriter::create(&ours, "zson_eval", zson_record::rrd::Footer::Written)
            .unwrap();
    w.write(&ep, 0).unwrap();
    w.finish().unwrap();
    // Through the SDK's file sink: its rows logged, and zson's chunks encoded by the SDK.
    type ToStream = fn(
        &rerun::RecordingStream,
        &zson_record::EpisodeRecord,
    ) -> Result<(), zson_record::rrd::StreamError>;
    let through_sdk = |name: &str, to_stream: ToStream| {
        let path = dir.path().join(name);
        let rec = rerun::RecordingStreamBuilder::new("zson_eval")
            .recording_id(zson_record::rrd::recording_id(&ep))
            .save(&path)
            .unwrap();
        to_stream(&rec, &ep).unwrap();
        rec.flush_blocking().unwrap();
        path
    };
    let sdk = through_sdk("sdk.rrd", zson_record::rrd::log_to_stream);
    let sent = through_sdk("sent.rrd", zson_record::rrd::send_chunks_to_stream);
    // Every row's entity, times and values (scripts/rrd_content.py): the same in all three.
    let content = |p: &std::path::Path| -> String {
        let env = PythonEnv::locate();
        let mut cmd = env.python().unwrap();
        cmd.arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scripts/rrd_content.py"
        ))
        .arg(p);
        let (ok, out, err) = PythonEnv::run(cmd, "python").unwrap();
        assert!(ok, "rrd_content.py {}: {err}", p.display());
        // The digest and row count, without the file's name.
        out.split_whitespace().take(2).collect::<Vec<_>>().join(" ")
    };
    let (c_ours, c_sdk, c_sent) = (content(&ours), content(&sdk), content(&sent));
    assert_eq!(c_ours, c_sent, "zson's chunks sent through the SDK");
    assert_eq!(c_ours, c_sdk, "the SDK's logging");
    let read = |p: &std::path::Path| -> serde_json::Value {
        let env = PythonEnv::locate();
        let mut cmd = env.python().unwrap();
        cmd.arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scripts/read_rrd.py"
        ))
        .arg(p)
        .arg("--all");
        let (ok, out, err) = PythonEnv::run(cmd, "python").unwrap();
        assert!(ok, "read_rrd.py {}: {err}", p.display());
        serde_json::from_str(&out).unwrap()
    };
    let (a, b) = (read(&ours), read(&sdk));
    let id = zson_record::rrd::recording_id(&ep);
    let (a, b) = (&a["episodes"][id.as_str()], &b["episodes"][id.as_str()]);
    assert!(a.is_object() && b.is_object(), "{a}\n{b}");
    assert_eq!(a["steps"].as_array().unwrap().len(), ep.steps.len());
    for field in [
        "steps",
        "rgb_sha256",
        "translations",
        "rotations",
        "reward",
        "distance_to_goal",
        "goal_similarity",
        "angle_to_goal",
        "goal_visible",
        "value",
        "reward_terms",
        "action_probs",
        "actions",
        "reward_term_names",
        "goal_image_sha256",
        "timelines",
    ] {
        assert_eq!(a[field], b[field], "{field}");
    }
}
