//! What a goal encoder costs an agent a step: embedding a view, and a view with its 3×3 patches
//! (what SemanticNav's features and the frontier's localisation take), for `concept` and the
//! shipped zclip, on a frame of each configuration. zclip's patches come from one pass over its
//! feature map; "zclip_cut_patches" embeds each cut-out patch as a view (the trait's default).
//!
//! `cargo bench --workspace --profile dev --bench encoders`

use criterion::{Criterion, criterion_group, criterion_main};
use zson_agent::encoder::{EncoderError, GoalEncoder, View};
use zson_agent::registry;
use zson_sim::config::AgentConfig;
use zson_sim::generator::{SceneGenerator, Split};
use zson_sim::geometry::{SceneGeometry, SemanticLabels};
use zson_sim::render::{Frame, Outputs, Renderer};

/// zclip without its own patch method: each patch cut out and embedded.
struct CutPatches(Box<dyn GoalEncoder>);

impl GoalEncoder for CutPatches {
    fn name(&self) -> String {
        self.0.name()
    }
    fn dim(&self) -> usize {
        self.0.dim()
    }
    fn outputs(&self) -> Outputs {
        self.0.outputs()
    }
    fn fingerprint(&self) -> String {
        self.0.fingerprint()
    }
    fn embed_view(&self, view: View<'_>) -> Result<Vec<f32>, EncoderError> {
        self.0.embed_view(view)
    }
    fn embed_text(&self, text: &str) -> Result<Vec<f32>, EncoderError> {
        self.0.embed_text(text)
    }
}

fn bench(c: &mut Criterion) {
    let scene = SceneGenerator::new()
        .split_scene(Split::Val, 0)
        .expect("val house 0");
    let geo = SceneGeometry::new(scene).expect("its geometry");
    let p = geo.scene.rooms[0].rect().center();
    let encoders: Vec<(&str, Box<dyn GoalEncoder>)> = vec![
        ("concept", registry::encoder("concept").expect("concept")),
        (
            "zclip",
            registry::encoder("zclip").expect("the shipped zclip"),
        ),
        (
            "zclip_cut_patches",
            Box::new(CutPatches(registry::encoder("zclip").expect("zclip"))),
        ),
    ];
    for config in [AgentConfig::A, AgentConfig::B] {
        let mut frame = Frame::default();
        Renderer::new().render(&geo, &config.camera, p, 0.3, Outputs::ALL, &mut frame);
        let view = View {
            frame: &frame,
            labels: SemanticLabels::of(&geo),
        };
        let mut g = c.benchmark_group(format!("goal_encoder_config_{}", config.name));
        g.sample_size(20);
        for (name, enc) in &encoders {
            if *name != "zclip_cut_patches" {
                g.bench_function(format!("{name}_view"), |b| {
                    b.iter(|| enc.embed_view(view).expect("embedding"))
                });
            }
            g.bench_function(format!("{name}_view_and_3x3_patches"), |b| {
                b.iter(|| enc.embed_view_and_patches(view, 3).expect("embeddings"))
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
