//! The image side of the CLIP diagnostics: views of every goal-category object in a split's
//! houses, from one of its view points, facing it, embedded by the goal encoder, beside the
//! encoder's text embeddings of the category names. `zson_analysis::clip::alignment` does the
//! arithmetic.

use std::sync::Arc;

use anyhow::{Context, Result};
use zson_agent::encoder::{GoalEncoder, View, normalize};
use zson_agent::zclip::captions::category_prompts;
use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::episodes::{category_text, view_points};
use zson_sim::generator::{SceneGenerator, Split};
use zson_sim::geom::{Vec2, heading_of};
use zson_sim::geometry::SceneGeometry;
use zson_sim::geometry::SemanticLabels;
use zson_sim::nav::NavGrid;
use zson_sim::render::{Frame, Outputs, Renderer};

/// Labelled embeddings: (category, embedding).
pub type Labelled = Vec<(String, Vec<f32>)>;

/// Text embeddings of `categories` and image embeddings of their objects in the first `houses`
/// houses of `split` (one view an object, from its first view point), at `config`'s camera.
/// Categories without any object in those houses are left out of both.
pub fn alignment_set(
    encoder: &dyn GoalEncoder,
    config: &AgentConfig,
    split: Split,
    houses: usize,
    categories: &[Category],
) -> Result<(Labelled, Labelled)> {
    let generator = SceneGenerator::new();
    let mut renderer = Renderer::new();
    let mut frame = Frame::default();
    let mut images = Vec::new();
    for h in 0..houses.min(split.len()) {
        let scene = generator
            .split_scene(split, h)
            .with_context(|| format!("generating house {h} of {}", split.name()))?;
        let geo = Arc::new(SceneGeometry::new(scene)?);
        let nav = NavGrid::new(&geo, config.radius, config.height);
        for (i, obj) in geo.scene.objects.iter().enumerate() {
            if !categories.contains(&obj.category) {
                continue;
            }
            let Some(p) = view_points(&geo, &nav, i).first().map(|p| Vec2::from(*p)) else {
                continue;
            };
            let heading = heading_of(Vec2::from(obj.center) - p);
            renderer.render(&geo, &config.camera, p, heading, Outputs::ALL, &mut frame);
            let e = encoder.embed_view(View {
                frame: &frame,
                labels: SemanticLabels::of(&geo),
            })?;
            images.push((obj.category.name().to_string(), e));
        }
    }
    let mut texts = Vec::new();
    for c in categories {
        if images.iter().any(|(n, _)| n == c.name()) {
            texts.push((
                c.name().to_string(),
                encoder.embed_text(&category_text(*c))?,
            ));
        }
    }
    Ok((texts, images))
}

/// `texts` with each category's embedding replaced by the unit mean of its prompt templates'
/// embeddings (`zclip::captions::category_prompts`: "a chair", "a chair in a room", ...), CLIP's
/// prompt ensembling for zero-shot classification.
pub fn prompt_ensemble(encoder: &dyn GoalEncoder, texts: &Labelled) -> Result<Labelled> {
    texts
        .iter()
        .map(|(name, _)| {
            let c = Category::from_name(name)
                .with_context(|| format!("{name}: not a goal category"))?;
            let mut mean = vec![0f32; encoder.dim()];
            for prompt in category_prompts(c) {
                for (m, v) in mean.iter_mut().zip(encoder.embed_text(&prompt)?) {
                    *m += v;
                }
            }
            normalize(&mut mean);
            Ok((name.clone(), mean))
        })
        .collect()
}
