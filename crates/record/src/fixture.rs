//! A small, fully populated episode for the sinks' tests.

use crate::schema::{
    CameraInfo, EpisodeOutcome, EpisodeRecord, EpisodeStart, ImageData, SceneBox, StepRecord,
};

/// A tiny JPEG of `w`×`h` whose pixels depend on `seed`.
pub fn jpeg(w: u32, h: u32, seed: u32) -> ImageData {
    let pixels: Vec<u8> = (0..w * h * 3)
        .map(|i| ((i * 7 + seed * 31) % 251) as u8)
        .collect();
    let mut bytes = Vec::new();
    let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 80);
    image::ImageEncoder::write_image(enc, &pixels, w, h, image::ExtendedColorType::Rgb8)
        .expect("encoding a test JPEG");
    ImageData::Jpeg {
        width: w,
        height: h,
        bytes,
    }
}

/// A one-colour PNG map of `w`×`h`.
pub fn map(w: u32, h: u32, rgb: [u8; 3]) -> ImageData {
    let img = image::RgbImage::from_pixel(w, h, image::Rgb(rgb));
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .expect("encoding a test PNG");
    ImageData::Png {
        width: w,
        height: h,
        bytes,
    }
}

/// Episode `n` of scene `scene` with `steps` actions, RGB and depth on every step.
pub fn episode(scene: &str, n: u32, steps: u32) -> EpisodeRecord {
    let start = EpisodeStart {
        scene_id: scene.into(),
        episode_id: n.to_string(),
        task: "objectnav".into(),
        goal: "sofa".into(),
        goal_category: Some("sofa".into()),
        goal_room: None,
        agent: "random".into(),
        checkpoint: None,
        goal_encoder: None,
        privileged: Some(false),
        config: "A".into(),
        seed: 7,
        start_position: [1.0, 0.0, 2.0],
        start_rotation: [0.0, 0.0, 0.0, 1.0],
        geodesic_distance: 3.5,
        goal_position: None,
        goal_rotation: None,
        goal_image: None,
        camera: CameraInfo {
            width: 8,
            height: 6,
            focal: 4.0,
            mount_height: 1.25,
        },
        shortest_path: vec![[1.0, 0.0, 2.0], [3.0, 0.0, 2.5]],
        goal_embedding: Some(vec![0.5, -0.5, 0.5, 0.5]),
        boxes: vec![SceneBox {
            label: "sofa".into(),
            center: [3.0, 0.4, 2.5],
            half_size: [1.0, 0.4, 0.45],
            yaw: 0.3,
            color: [120, 60, 40],
        }],
        map: Some(map(10, 8, [200, 200, 200])),
        map_origin: [0.0, 0.0],
        map_pixels_per_metre: 20.0,
    };
    let records = (0..=steps)
        .map(|k| StepRecord {
            episode_id: n.to_string(),
            step: k,
            position: [1.0 + 0.25 * k as f32, 0.0, 2.0],
            rotation: [0.0, 0.0, 0.0, 1.0],
            action: (k > 0).then_some(1),
            action_name: (k > 0).then(|| "MOVE_FORWARD".to_string()),
            reward: if k == 0 { 0.0 } else { 0.24 },
            reward_terms: [0.0, 0.0, 0.25, 0.0, -0.01],
            distance_to_goal: 3.5 - 0.25 * k as f32,
            angle_to_goal: 0.0,
            collided: k == 2,
            goal_visible: Some(0.01 * k as f32),
            room: Some("living_room".into()),
            goal_similarity: None,
            action_probs: Some([0.25; 4]),
            value: Some(-0.5),
            rgb: Some(jpeg(8, 6, k + 100 * n)),
            depth: Some(ImageData::Depth {
                width: 8,
                height: 6,
                metres: (0..48)
                    .map(|i| {
                        if i == 0 {
                            f32::INFINITY
                        } else {
                            i as f32 * 0.1
                        }
                    })
                    .collect(),
            }),
        })
        .collect();
    EpisodeRecord {
        start,
        steps: records,
        outcome: EpisodeOutcome {
            scene_id: scene.into(),
            episode_id: n.to_string(),
            success: 0.0,
            angle_success: 0.0,
            spl: 0.0,
            soft_spl: 0.2,
            distance_to_goal: 2.0,
            angle_to_goal: 0.0,
            collisions: 1,
            num_steps: steps,
            path_length: 0.25 * steps as f32,
            outcome: Some(zson_sim::task::Outcome::StepLimit),
        },
    }
}

/// The names of the fields a step record's JSON holds (the images are written elsewhere), as
/// serde writes them for a fixture step.
pub fn step_json_fields() -> Vec<String> {
    let step = &episode("s", 1, 2).steps[1];
    match serde_json::to_value(step) {
        Ok(serde_json::Value::Object(fields)) => fields.keys().cloned().collect(),
        other => panic!("a step record serialises to an object, not {other:?}"),
    }
}

/// Writes over the finished chunk record at `at` of an MCAP file's bytes the placeholder header
/// the mcap writer keeps there while the chunk is being written (`write_placeholder_header`:
/// record length, sizes and CRC all ones, times zero), so that a cut inside the chunk is what a
/// kill there leaves. Returns where the chunk's compressed data begins.
pub fn unfinish_chunk(bytes: &mut [u8], at: usize) -> usize {
    assert_eq!(bytes[at], ::mcap::records::op::CHUNK, "a chunk at {at}");
    let h = at + 9; // the header, after the opcode and the record length
    let compression = u32::from_le_bytes(bytes[h + 28..h + 32].try_into().expect("4 bytes"));
    let data = h + 40 + compression as usize;
    bytes[at + 1..h].fill(0xff);
    bytes[h..h + 16].fill(0);
    bytes[h + 16..h + 28].fill(0xff);
    bytes[data - 8..data].fill(0xff);
    data
}
