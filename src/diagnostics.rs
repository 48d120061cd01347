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
use zson_sim::geometry::{SemanticKind, SemanticLabels};
use zson_sim::nav::NavGrid;
use zson_sim::render::{Frame, Outputs, Renderer};

/// Labelled embeddings: (category, embedding).
pub type Labelled = Vec<(String, Vec<f32>)>;

/// Calls `f` with each view of the CLIP diagnostics: every object of `categories` in the first
/// `houses` houses of `split`, from its first view point, facing it, at `config`'s camera (every
/// output rendered), with the house and the object's category.
fn for_each_view(
    config: &AgentConfig,
    split: Split,
    houses: usize,
    categories: &[Category],
    mut f: impl FnMut(&SceneGeometry, &Frame, Category) -> Result<()>,
) -> Result<()> {
    let generator = SceneGenerator::new();
    let mut renderer = Renderer::new();
    let mut frame = Frame::default();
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
            f(&geo, &frame, obj.category)?;
        }
    }
    Ok(())
}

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
    let mut images = Vec::new();
    for_each_view(config, split, houses, categories, |geo, frame, category| {
        let e = encoder.embed_view(View {
            frame,
            labels: SemanticLabels::of(geo),
        })?;
        images.push((category.name().to_string(), e));
        Ok(())
    })?;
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

/// How often the views of [`alignment_set`] show their own category best: the share of views
/// whose category covers the most pixels of all `categories` there, and the share where it is
/// among the five most covered. An encoder that names the most visible object would get these
/// as its image → text top-1 and top-5 (ground truth, read from the semantic pixels).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MostVisible {
    /// Views counted.
    pub views: usize,
    /// Share whose category covers the most.
    pub top1: f32,
    /// Share whose category is among the five most covered.
    pub top5: f32,
}

/// [`MostVisible`] of the views [`alignment_set`] embeds.
pub fn most_visible(
    config: &AgentConfig,
    split: Split,
    houses: usize,
    categories: &[Category],
) -> Result<MostVisible> {
    let (mut views, mut top1, mut top5) = (0usize, 0usize, 0usize);
    for_each_view(config, split, houses, categories, |geo, frame, category| {
        let mut cover: Vec<(Category, f32)> = Vec::new();
        for (id, share) in frame.coverage() {
            if let Some(SemanticKind::Object(c)) = geo.semantic_info(id).map(|i| i.kind)
                && categories.contains(&c)
            {
                match cover.iter_mut().find(|(k, _)| *k == c) {
                    Some(e) => e.1 += share,
                    None => cover.push((c, share)),
                }
            }
        }
        // Most covered first; ties keep category order, so the rank does not depend on ids.
        cover.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        let rank = cover.iter().position(|(c, _)| *c == category);
        views += 1;
        top1 += usize::from(rank == Some(0));
        top5 += usize::from(rank.is_some_and(|r| r < 5));
        Ok(())
    })?;
    let share = |k: usize| k as f32 / views.max(1) as f32;
    Ok(MostVisible {
        views,
        top1: share(top1),
        top5: share(top5),
    })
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_one_category_a_view_shows_its_category_best_whenever_it_shows_it() {
        // Beds in two val houses: only one category is ranked, so top-1 and top-5 are the
        // share of views that show their bed at all, nearly every one (it is faced from a
        // view point).
        let one = most_visible(&AgentConfig::A, Split::Val, 2, &[Category::Bed]).unwrap();
        assert!(one.views > 0);
        assert_eq!(one.top1, one.top5);
        assert!(one.top1 >= 0.9, "{one:?}");
        // With every category the bed competes with what stands around it.
        let all = most_visible(&AgentConfig::A, Split::Val, 2, &Category::ALL).unwrap();
        assert!(all.views > one.views && all.top1 < all.top5, "{all:?}");
    }
}
