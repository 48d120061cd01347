//! CLIP diagnostics: how well a goal encoder aligns text goals with the views of their
//! categories, and, per episode, how the goal–observation similarity behaved.
//!
//! Alignment works on embeddings alone (text embeddings of category names, image embeddings of
//! views labelled by category), so it takes any encoder's output; the per-episode part reads the
//! `goal_similarity` of recorded steps.

use std::collections::BTreeMap;

use serde::Serialize;
use zson_record::schema::EpisodeRecord;

/// Alignment of text and image embeddings over categories.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Alignment {
    /// The categories, in the matrix's order.
    pub categories: Vec<String>,
    /// `matrix[i][j]`: mean cosine of category i's text with category j's images.
    pub matrix: Vec<Vec<f32>>,
    /// Text → image retrieval: category i's text ranks its own images' mean first.
    pub text_to_image_top1: f32,
    /// … among the first five.
    pub text_to_image_top5: f32,
    /// Image → text retrieval: each image ranks its category's text first.
    pub image_to_text_top1: f32,
    /// … among the first five.
    pub image_to_text_top5: f32,
    /// Mean cosine of a text with its own category's images.
    pub matched: f32,
    /// Mean cosine of a text with other categories' images.
    pub unmatched: f32,
    /// Distance between the mean image embedding and the mean text embedding (Liang et al.
    /// 2022's modality gap).
    pub modality_gap: f32,
    /// Categories whose text lies nearer another category's images than its own: (category,
    /// the nearer category, cosine with it, cosine with its own).
    pub confusions: Vec<(String, String, f32, f32)>,
    /// Images per category.
    pub images: BTreeMap<String, usize>,
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Why an alignment cannot be computed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AlignmentError {
    /// No text embedding was given.
    #[error("no text embeddings")]
    NoTexts,
    /// An embedding of another dimension than the first text's.
    #[error("{category}: a {got}-d embedding among {want}-d ones")]
    Dimension {
        /// Its category.
        category: String,
        /// Its dimension.
        got: usize,
        /// The first text's.
        want: usize,
    },
    /// A category with a text but no image.
    #[error("no images of category {0}")]
    NoImages(String),
}

/// The alignment of `texts` (category, embedding; one per category) with `images` (category,
/// embedding). Embeddings are L2-normalised, as every zson goal encoder gives them. Errors name
/// what is missing: a category without images, or mismatched dimensions.
pub fn alignment(
    texts: &[(String, Vec<f32>)],
    images: &[(String, Vec<f32>)],
) -> Result<Alignment, AlignmentError> {
    if texts.is_empty() {
        return Err(AlignmentError::NoTexts);
    }
    let dim = texts[0].1.len();
    if let Some((c, e)) = texts.iter().chain(images).find(|(_, e)| e.len() != dim) {
        return Err(AlignmentError::Dimension {
            category: c.clone(),
            got: e.len(),
            want: dim,
        });
    }
    let categories: Vec<String> = texts.iter().map(|(c, _)| c.clone()).collect();
    let mut by_cat: Vec<Vec<&[f32]>> = vec![Vec::new(); categories.len()];
    for (c, e) in images {
        if let Some(i) = categories.iter().position(|x| x == c) {
            by_cat[i].push(e);
        }
    }
    if let Some(i) = by_cat.iter().position(Vec::is_empty) {
        return Err(AlignmentError::NoImages(categories[i].clone()));
    }
    let n = categories.len();
    let matrix: Vec<Vec<f32>> = texts
        .iter()
        .map(|(_, t)| {
            by_cat
                .iter()
                .map(|imgs| imgs.iter().map(|e| dot(t, e)).sum::<f32>() / imgs.len() as f32)
                .collect()
        })
        .collect();
    let rank_of = |row: &[f32], own: usize| row.iter().filter(|&&v| v > row[own]).count();
    let t2i: Vec<usize> = (0..n).map(|i| rank_of(&matrix[i], i)).collect();
    let mut i2t = Vec::new();
    for (j, imgs) in by_cat.iter().enumerate() {
        for e in imgs {
            let sims: Vec<f32> = texts.iter().map(|(_, t)| dot(t, e)).collect();
            i2t.push(rank_of(&sims, j));
        }
    }
    let share = |ranks: &[usize], k: usize| {
        ranks.iter().filter(|&&r| r < k).count() as f32 / ranks.len().max(1) as f32
    };
    let matched = (0..n).map(|i| matrix[i][i]).sum::<f32>() / n as f32;
    let unmatched = if n > 1 {
        (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| matrix[i][j])
            .sum::<f32>()
            / (n * (n - 1)) as f32
    } else {
        f32::NAN
    };
    let mean = |vs: &mut dyn Iterator<Item = &[f32]>| {
        let mut m = vec![0f32; dim];
        let mut k = 0f32;
        for v in vs {
            for (a, b) in m.iter_mut().zip(v) {
                *a += b;
            }
            k += 1.0;
        }
        m.iter_mut().for_each(|a| *a /= k.max(1.0));
        m
    };
    let mt = mean(&mut texts.iter().map(|(_, e)| e.as_slice()));
    let mi = mean(&mut images.iter().map(|(_, e)| e.as_slice()));
    let modality_gap = mt
        .iter()
        .zip(&mi)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f32>()
        .sqrt();
    let confusions = (0..n)
        .filter_map(|i| {
            let (j, v) = matrix[i]
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .max_by(|a, b| a.1.total_cmp(b.1))?;
            (*v > matrix[i][i]).then(|| {
                (
                    categories[i].clone(),
                    categories[j].clone(),
                    *v,
                    matrix[i][i],
                )
            })
        })
        .collect();
    let images_per = categories
        .iter()
        .zip(&by_cat)
        .map(|(c, v)| (c.clone(), v.len()))
        .collect();
    Ok(Alignment {
        categories,
        matrix,
        text_to_image_top1: share(&t2i, 1),
        text_to_image_top5: share(&t2i, 5),
        image_to_text_top1: share(&i2t, 1),
        image_to_text_top5: share(&i2t, 5),
        matched,
        unmatched,
        modality_gap,
        confusions,
        images: images_per,
    })
}

impl Alignment {
    /// The numbers and the matrix as text.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{} categories, {} images\n\
             text → image retrieval: top-1 {:.1}%, top-5 {:.1}%\n\
             image → text retrieval: top-1 {:.1}%, top-5 {:.1}%\n\
             cosine: matched {:.3}, unmatched {:.3} (margin {:.3})\n\
             modality gap ‖mean image − mean text‖: {:.3}\n",
            self.categories.len(),
            self.images.values().sum::<usize>(),
            100.0 * self.text_to_image_top1,
            100.0 * self.text_to_image_top5,
            100.0 * self.image_to_text_top1,
            100.0 * self.image_to_text_top5,
            self.matched,
            self.unmatched,
            self.matched - self.unmatched,
            self.modality_gap
        );
        if self.confusions.is_empty() {
            s.push_str("every category's text is nearest its own images\n");
        } else {
            s.push_str("texts nearer another category's images than their own:\n");
            for (c, o, v, own) in &self.confusions {
                s.push_str(&format!("  {c} → {o}: {v:.3} (own {own:.3})\n"));
            }
        }
        s.push_str("\nmean cosine, text (rows) × images (columns):\n");
        let w = self
            .categories
            .iter()
            .map(String::len)
            .max()
            .unwrap_or(4)
            .min(18);
        s.push_str(&format!("{:<w$}", ""));
        for c in &self.categories {
            s.push_str(&format!(" {:>6}", c.chars().take(6).collect::<String>()));
        }
        s.push('\n');
        for (c, row) in self.categories.iter().zip(&self.matrix) {
            s.push_str(&format!("{:<w$}", c.chars().take(w).collect::<String>()));
            for v in row {
                s.push_str(&format!(" {v:>6.3}"));
            }
            s.push('\n');
        }
        s
    }
}

/// Similarity within this of the episode's maximum counts as "at the peak".
pub const PEAK_TOLERANCE: f32 = 0.02;

/// One episode's goal–observation similarity.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeSimilarity {
    /// Scene id.
    pub scene_id: String,
    /// Episode id.
    pub episode_id: String,
    /// Goal category (or the task).
    pub category: String,
    /// Success.
    pub success: bool,
    /// The similarity at every step.
    pub series: Vec<f32>,
    /// Its maximum.
    pub max: f32,
    /// The step of the maximum.
    pub max_step: u32,
    /// The similarity at the step that called STOP.
    pub at_stop: Option<f32>,
    /// STOP within [`PEAK_TOLERANCE`] of the maximum, in a failed episode: the agent stopped
    /// at a similarity peak that was not the goal.
    pub stopped_at_false_peak: bool,
}

/// The episode's similarity diagnostics; `None` when its steps carry no similarity.
pub fn episode_similarity(ep: &EpisodeRecord) -> Option<EpisodeSimilarity> {
    let series: Vec<f32> = ep.steps.iter().filter_map(|s| s.goal_similarity).collect();
    if series.is_empty() {
        return None;
    }
    let (k, max) = series
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    let stop = ep.steps.iter().rev().find(|s| s.action == Some(0));
    let at_stop = stop.and_then(|s| s.goal_similarity);
    let success = ep.outcome.success > 0.5;
    Some(EpisodeSimilarity {
        scene_id: ep.start.scene_id.clone(),
        episode_id: ep.start.episode_id.clone(),
        category: ep.start.category_or_task(),
        success,
        max_step: ep.steps.get(k).map_or(k as u32, |s| s.step),
        series,
        max,
        at_stop,
        stopped_at_false_peak: !success && at_stop.is_some_and(|v| v >= max - PEAK_TOLERANCE),
    })
}

/// Per-episode similarity as a table: max, at STOP, false peaks, and the share of failures that
/// stopped at one.
pub fn episodes_table(eps: &[EpisodeSimilarity]) -> String {
    let failed: Vec<&EpisodeSimilarity> = eps.iter().filter(|e| !e.success).collect();
    let false_peaks = failed.iter().filter(|e| e.stopped_at_false_peak).count();
    let mean = |f: &dyn Fn(&EpisodeSimilarity) -> Option<f32>, set: &[&EpisodeSimilarity]| {
        let v: Vec<f32> = set.iter().filter_map(|e| f(e)).collect();
        if v.is_empty() {
            f32::NAN
        } else {
            v.iter().sum::<f32>() / v.len() as f32
        }
    };
    let ok: Vec<&EpisodeSimilarity> = eps.iter().filter(|e| e.success).collect();
    let mut s = format!(
        "{} episodes with similarity ({} succeeded)\n\
         mean max similarity: success {:.3}, failure {:.3}\n\
         mean similarity at STOP: success {:.3}, failure {:.3}\n\
         failures that stopped at a similarity peak that was not the goal: {} of {}\n\n",
        eps.len(),
        ok.len(),
        mean(&|e| Some(e.max), &ok),
        mean(&|e| Some(e.max), &failed),
        mean(&|e| e.at_stop, &ok),
        mean(&|e| e.at_stop, &failed),
        false_peaks,
        failed.len()
    );
    s.push_str(&format!(
        "{:<18} {:>6} {:<16} {:>7} {:>6} {:>8} {:>10}\n",
        "scene", "ep", "goal", "success", "max", "max_step", "at_stop"
    ));
    for e in eps {
        s.push_str(&format!(
            "{:<18} {:>6} {:<16} {:>7} {:>6.3} {:>8} {:>10}\n",
            e.scene_id,
            e.episode_id,
            e.category,
            if e.success { "yes" } else { "no" },
            e.max,
            e.max_step,
            match e.at_stop {
                Some(v) if e.stopped_at_false_peak => format!("{v:.3} peak!"),
                Some(v) => format!("{v:.3}"),
                None => "-".into(),
            }
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(v: &[f32]) -> Vec<f32> {
        let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        v.iter().map(|x| x / n).collect()
    }

    #[test]
    fn alignment_by_hand() {
        // Two categories in 3-d: texts along x and y, images near them but offset along z
        // (a modality gap), and one "b" image that looks like "a".
        let texts = vec![
            ("a".into(), unit(&[1.0, 0.0, 0.0])),
            ("b".into(), unit(&[0.0, 1.0, 0.0])),
        ];
        let images = vec![
            ("a".into(), unit(&[1.0, 0.0, 1.0])),
            ("b".into(), unit(&[0.0, 1.0, 1.0])),
            ("b".into(), unit(&[1.0, 0.2, 1.0])),
        ];
        let a = alignment(&texts, &images).unwrap();
        let r = std::f32::consts::FRAC_1_SQRT_2;
        assert!((a.matrix[0][0] - r).abs() < 1e-5);
        // b's images: r and 1/|(1, .2, 1)| · .2.
        let n = (2.04f32).sqrt();
        assert!((a.matrix[1][1] - (r + 0.2 / n) / 2.0).abs() < 1e-5);
        assert!((a.matrix[0][1] - (0.0 + 1.0 / n) / 2.0).abs() < 1e-5);
        assert_eq!(a.text_to_image_top1, 1.0);
        // The look-alike "b" image ranks text a first: 2 of 3 images retrieve their text.
        assert!((a.image_to_text_top1 - 2.0 / 3.0).abs() < 1e-6);
        assert_eq!(a.image_to_text_top5, 1.0);
        assert!(a.matched > a.unmatched);
        assert!(a.modality_gap > 0.5, "{}", a.modality_gap);
        assert!(a.confusions.is_empty());
        assert!(a.table().contains("top-1 100.0%"));
        let err = alignment(&texts, &images[..1]).unwrap_err();
        assert_eq!(err, AlignmentError::NoImages("b".into()));
        assert_eq!(err.to_string(), "no images of category b");
    }

    #[test]
    fn false_peaks_are_stops_at_the_maximum_of_failed_episodes() {
        let mut ep = zson_record::fixture::episode("s", 0, 6);
        ep.steps.truncate(6);
        for (k, s) in ep.steps.iter_mut().enumerate() {
            s.goal_similarity = Some([0.1, 0.2, 0.5, 0.3, 0.2, 0.49][k]);
            s.action = Some(if k == 5 { 0 } else { 1 });
        }
        ep.outcome.success = 0.0;
        let e = episode_similarity(&ep).unwrap();
        assert_eq!(
            (e.max, e.max_step, e.at_stop),
            (0.5, ep.steps[2].step, Some(0.49))
        );
        assert!(e.stopped_at_false_peak);
        ep.steps[5].goal_similarity = Some(0.3);
        assert!(!episode_similarity(&ep).unwrap().stopped_at_false_peak);
        assert!(episodes_table(&[e]).contains("1 of 1"));
    }
}
