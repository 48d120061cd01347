//! The `clip:PATH` goal encoder on real TorchScript archives that the test makes itself with the
//! project's torch (no CLIP weights can be downloaded here): two methods like OpenAI's RN50.pt,
//! and one archive that lacks `encode_text`.

use std::path::{Path, PathBuf};
use std::process::Command;

use zson_agent::clip::ClipEncoder;
use zson_agent::encoder::{GoalEncoder, View, similarity};
use zson_agent::registry;
use zson_record::mcap::{ReadOptions, read_episodes};
use zson_record::tools::PythonEnv;
use zson_sim::config::AgentConfig;
use zson_sim::generator::{SceneGenerator, Split};
use zson_sim::geom::Vec2;
use zson_sim::geometry::SceneGeometry;
use zson_sim::geometry::SemanticLabels;
use zson_sim::render::{Frame, Outputs, Renderer};

const MAKE: &str = r#"
import sys, torch
torch.manual_seed(0)
class Tiny(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.img = torch.nn.Conv2d(3, 8, 16, stride=16)
        self.txt = torch.nn.Embedding(49408, 8)
    @torch.jit.export
    def encode_image(self, x):
        return self.img(x).mean(dim=(2, 3))
    @torch.jit.export
    def encode_text(self, t):
        return self.txt(t).sum(dim=1)
    def forward(self, x):
        return self.encode_image(x)
class ImageOnly(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.img = torch.nn.Conv2d(3, 8, 16, stride=16)
    @torch.jit.export
    def encode_image(self, x):
        return self.img(x).mean(dim=(2, 3))
    def forward(self, x):
        return self.encode_image(x)
torch.jit.script(Tiny()).save(sys.argv[1])
torch.jit.script(ImageOnly()).save(sys.argv[2])
"#;

fn make_archives(dir: &Path) -> (PathBuf, PathBuf) {
    let (good, bad) = (dir.join("tiny_clip.pt"), dir.join("image_only.pt"));
    let env = PythonEnv::locate();
    let mut cmd = env.python().expect("the project's Python");
    // TorchScript reads the classes' source, so the script must be a file.
    let script = dir.join("make_clip.py");
    std::fs::write(&script, MAKE).unwrap();
    cmd.arg(&script).arg(&good).arg(&bad);
    let (ok, _, err) = PythonEnv::run(cmd, "python").expect("python runs");
    assert!(ok, "making the TorchScript archives failed:\n{err}");
    (good, bad)
}

fn view_frame(geo: &SceneGeometry) -> Frame {
    let cfg = AgentConfig::A;
    let mut frame = Frame::default();
    let c = geo.scene.rooms[0].min;
    let p = Vec2::new(c[0] + 1.0, c[1] + 1.0);
    Renderer::new().render(geo, &cfg.camera, p, 0.7, Outputs::ALL, &mut frame);
    frame
}

#[test]
fn a_torchscript_clip_embeds_views_and_texts() {
    let dir = tempfile::tempdir().unwrap();
    let (good, _) = make_archives(dir.path());
    let enc = ClipEncoder::load(&good, tch::Device::Cpu).unwrap();
    assert_eq!(enc.dim(), 8, "the dimension is read from the model");
    let a = enc.embed_text("a sofa").unwrap();
    let b = enc.embed_text("a sofa").unwrap();
    assert_eq!(a, b, "deterministic");
    assert_eq!(a.len(), 8);
    assert!((similarity(&a, &a) - 1.0).abs() < 1e-5, "L2-normalised");
    assert_ne!(a, enc.embed_text("a toilet").unwrap());
    let geo =
        SceneGeometry::new(SceneGenerator::new().split_scene(Split::Val, 0).unwrap()).unwrap();
    let frame = view_frame(&geo);
    let v = enc
        .embed_view(View {
            frame: &frame,
            labels: SemanticLabels::of(&geo),
        })
        .unwrap();
    assert_eq!(v.len(), 8);
    assert!((similarity(&v, &v) - 1.0).abs() < 1e-5);
    let no_rgb = Frame {
        width: frame.width,
        height: frame.height,
        semantic: frame.semantic.clone(),
        ..Default::default()
    };
    assert!(
        enc.embed_view(View {
            frame: &no_rgb,
            labels: SemanticLabels::of(&geo),
        })
        .is_err()
    );
}

#[test]
fn archives_without_both_methods_or_not_torchscript_are_refused_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let (_, bad) = make_archives(dir.path());
    let e = registry::encoder(&format!("clip:{}", bad.display()))
        .err()
        .expect("an archive without encode_text is refused")
        .to_string();
    assert!(
        e.contains("image_only.pt") && e.contains("encode_text"),
        "{e}"
    );
    let junk = dir.path().join("junk.pt");
    std::fs::write(&junk, b"not a model").unwrap();
    let e = registry::encoder(&format!("clip:{}", junk.display()))
        .err()
        .expect("junk is refused")
        .to_string();
    assert!(e.contains("junk.pt"), "{e}");
}

#[test]
fn zson_eval_records_clip_embeddings_and_similarities() {
    let dir = tempfile::tempdir().unwrap();
    let (good, bad) = make_archives(dir.path());
    let mcap = dir.path().join("c.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_zson-eval"))
        .args(["--episodes", "1", "--config", "A", "--goal-encoder"])
        .arg(format!("clip:{}", good.display()))
        .arg("--mcap")
        .arg(&mcap)
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let eps = read_episodes(&mcap, ReadOptions::default()).unwrap();
    assert_eq!(eps[0].start.goal_embedding.as_ref().map(Vec::len), Some(8));
    assert!(
        eps[0]
            .start
            .goal_encoder
            .as_deref()
            .unwrap()
            .starts_with("clip:")
    );
    // The recorded embedding is the model's for the goal's text, and each step's similarity is
    // the model's for the view rendered again at the recorded pose.
    let enc = ClipEncoder::load(&good, tch::Device::Cpu).unwrap();
    let ep = &eps[0];
    let goal = enc.embed_text(&ep.start.goal).unwrap();
    let recorded = ep.start.goal_embedding.as_ref().unwrap();
    for (a, b) in recorded.iter().zip(&goal) {
        assert!(
            (a - b).abs() < 1e-5,
            "goal embedding {recorded:?} vs {goal:?}"
        );
    }
    let scene = SceneGenerator::new()
        .from_scene_id(&ep.start.scene_id)
        .unwrap()
        .unwrap();
    let geo = SceneGeometry::new(scene).unwrap();
    let cam = AgentConfig::A.camera;
    let mut frame = Frame::default();
    let mut sims = Vec::new();
    for s in &ep.steps {
        let heading = zson_sim::geom::quaternion_heading(s.rotation);
        let at = Vec2::new(s.position[0], s.position[2]);
        Renderer::new().render(&geo, &cam, at, heading, Outputs::ALL, &mut frame);
        let v = enc
            .embed_view(View {
                frame: &frame,
                labels: SemanticLabels::of(&geo),
            })
            .unwrap();
        let want = similarity(&v, &goal);
        let got = s.goal_similarity.expect("a similarity at every step");
        assert!(
            (got - want).abs() < 1e-4,
            "step {}: recorded {got}, model {want}",
            s.step
        );
        sims.push(got);
    }
    // The views differ, so the similarities do: a constant would not be the model's.
    let spread = sims.iter().copied().fold(f32::MIN, f32::max)
        - sims.iter().copied().fold(f32::MAX, f32::min);
    assert!(sims.len() > 2 && spread > 1e-4, "{sims:?}");
    // A bad archive fails before any episode, naming the flag and the file.
    let out = Command::new(env!("CARGO_BIN_EXE_zson-eval"))
        .args(["--episodes", "1", "--goal-encoder"])
        .arg(format!("clip:{}", bad.display()))
        .arg("--out")
        .arg(dir.path().join("bad"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--goal-encoder") && err.contains("image_only.pt"),
        "{err}"
    );
    assert!(!dir.path().join("bad").join("episodes.parquet").exists());
}
