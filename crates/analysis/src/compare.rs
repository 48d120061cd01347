//! `zson-analyze compare A B`: two runs paired on `(task, scene_id, episode_id, seed)` (an ImageNav
//! and an ObjectNav set number their episodes alike, and so do runs of two `--seed`s, whose
//! episodes differ) — each metric's mean difference (B − A) with a seeded bootstrap interval over
//! houses and a paired sign-flip test, and the episodes B wins and loses.

use std::collections::HashMap;

use serde::Serialize;
use zson_record::table::EpisodeRow;

use crate::stats::{Estimate, cluster_bootstrap, cluster_ids};
use crate::summary::METRICS;

/// Sign-flip resamples of the paired test.
pub const FLIPS: usize = 10_000;

/// One metric's paired comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Difference {
    /// The metric.
    pub metric: String,
    /// Mean of B − A over the pairs, with its interval.
    pub diff: Estimate,
    /// Two-sided p-value of the paired sign-flip test (no difference).
    pub p_value: f64,
}

/// The whole comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// Episodes in both runs.
    pub paired: usize,
    /// Episodes only in A, only in B.
    pub unpaired: (usize, usize),
    /// Episodes B succeeded on and A failed.
    pub won: usize,
    /// Episodes A succeeded on and B failed.
    pub lost: usize,
    /// Per metric.
    pub metrics: Vec<Difference>,
}

/// SplitMix64 bits for the sign flips.
fn flips(seed: u64) -> impl FnMut() -> u64 {
    let mut s = seed ^ 0xF11F_5EED;
    move || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// The paired sign-flip test of mean(d) = 0: the share of random sign assignments whose mean is
/// at least as far from 0 (with the observed one counted, so p > 0).
pub fn sign_flip_p(d: &[f64], seed: u64) -> f64 {
    let d: Vec<f64> = d.iter().copied().filter(|x| x.is_finite()).collect();
    if d.is_empty() {
        return f64::NAN;
    }
    let observed = d.iter().sum::<f64>().abs();
    let mut bits = flips(seed);
    let mut extreme = 1usize;
    for _ in 0..FLIPS {
        let mut s = 0.0;
        let mut word = 0u64;
        for (i, x) in d.iter().enumerate() {
            if i % 64 == 0 {
                word = bits();
            }
            s += if word >> (i % 64) & 1 == 1 { *x } else { -*x };
        }
        if s.abs() >= observed - 1e-12 {
            extreme += 1;
        }
    }
    extreme as f64 / (FLIPS + 1) as f64
}

/// Compares run `b` against run `a`.
pub fn compare(a: &[EpisodeRow], b: &[EpisodeRow], seed: u64) -> Comparison {
    let key = |r: &EpisodeRow| {
        (
            r.task.clone(),
            r.scene_id.clone(),
            r.episode_id.clone(),
            r.seed,
        )
    };
    let in_a: HashMap<_, &EpisodeRow> = a.iter().map(|r| (key(r), r)).collect();
    let pairs: Vec<(&EpisodeRow, &EpisodeRow)> = b
        .iter()
        .filter_map(|rb| in_a.get(&key(rb)).map(|ra| (*ra, rb)))
        .collect();
    let won = pairs
        .iter()
        .filter(|(x, y)| y.outcome.success > 0.5 && x.outcome.success <= 0.5)
        .count();
    let lost = pairs
        .iter()
        .filter(|(x, y)| x.outcome.success > 0.5 && y.outcome.success <= 0.5)
        .count();
    // Each pair's house, for intervals that resample houses.
    let house = cluster_ids(pairs.iter().map(|(x, _)| x.scene_id.as_str()));
    let metrics = METRICS
        .iter()
        .map(|m| {
            let d: Vec<f64> = pairs
                .iter()
                .map(|(x, y)| y.outcome.metric(*m) - x.outcome.metric(*m))
                .collect();
            Difference {
                metric: m.to_string(),
                diff: cluster_bootstrap(&d, &house, seed),
                p_value: sign_flip_p(&d, seed),
            }
        })
        .collect();
    Comparison {
        paired: pairs.len(),
        unpaired: (a.len() - pairs.len(), b.len() - pairs.len()),
        won,
        lost,
        metrics,
    }
}

impl Comparison {
    /// As aligned text.
    pub fn table(&self, a: &str, b: &str) -> String {
        let mut s = format!(
            "{b} vs {a}: {} paired episodes ({} only in {a}, {} only in {b}); {b} wins {}, loses {}\n",
            self.paired, self.unpaired.0, self.unpaired.1, self.won, self.lost
        );
        s.push_str(&format!(
            "{:<18} {:>12} {:>24} {:>10}\n",
            "metric", "mean diff", "95% interval", "p"
        ));
        for d in &self.metrics {
            s.push_str(&format!(
                "{:<18} {:>12.4} {:>24} {:>10.4}\n",
                d.metric,
                d.diff.mean,
                format!("[{:.4}, {:.4}]", d.diff.lo, d.diff.hi),
                d.p_value
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use zson_record::schema::EpisodeOutcome;

    fn row(ep: &str, success: f32, spl: f32) -> EpisodeRow {
        EpisodeRow {
            run_index: 0,
            scene_id: "s".into(),
            episode_id: ep.into(),
            task: "objectnav".into(),
            goal: "bed".into(),
            goal_category: Some("bed".into()),
            agent: "x".into(),
            checkpoint: None,
            goal_encoder: None,
            privileged: None,
            config: "B".into(),
            seed: 0,
            geodesic_distance: 3.0,
            outcome: EpisodeOutcome {
                scene_id: "s".into(),
                episode_id: ep.into(),
                success,
                angle_success: 0.0,
                spl,
                soft_spl: spl,
                distance_to_goal: 1.0,
                angle_to_goal: 0.0,
                collisions: 0,
                num_steps: 10,
                path_length: 1.0,
                outcome: None,
            },
        }
    }

    #[test]
    fn pairs_wins_losses_and_a_clear_difference() {
        let a: Vec<_> = (0..30).map(|i| row(&i.to_string(), 0.0, 0.0)).collect();
        let mut b: Vec<_> = (0..30).map(|i| row(&i.to_string(), 1.0, 0.6)).collect();
        b[0] = row("0", 0.0, 0.0);
        b.push(row("extra", 1.0, 1.0));
        let c = compare(&a, &b, 0);
        assert_eq!((c.paired, c.unpaired, c.won, c.lost), (30, (0, 1), 29, 0));
        let sr = &c.metrics[0];
        assert!((sr.diff.mean - 29.0 / 30.0).abs() < 1e-9);
        assert!(sr.p_value < 0.001, "{}", sr.p_value);
        assert!(c.table("a", "b").contains("wins 29"));
    }

    #[test]
    fn pairs_within_a_task_when_both_tasks_number_episodes_alike() {
        let task = |mut r: EpisodeRow, t: &str| {
            r.task = t.into();
            r
        };
        // Episode 0 of each task in each run: ObjectNav (1, 0.2) → (1, 0.5), ImageNav (0, 0) →
        // (1, 0.8).
        let a = [
            task(row("0", 1.0, 0.2), "objectnav"),
            task(row("0", 0.0, 0.0), "imagenav"),
        ];
        let b = [
            task(row("0", 1.0, 0.8), "imagenav"),
            task(row("0", 1.0, 0.5), "objectnav"),
        ];
        let c = compare(&a, &b, 0);
        // B − A: success 0 and 1 (the ImageNav episode won), SPL 0.3 and 0.8, mean 0.55.
        assert_eq!((c.paired, c.unpaired, c.won, c.lost), (2, (0, 0), 1, 0));
        let m = |name: &str| c.metrics.iter().find(|d| d.metric == name).unwrap();
        assert!((m("success").diff.mean - 0.5).abs() < 1e-12);
        assert!(
            (m("spl").diff.mean - 0.55).abs() < 1e-6,
            "{}",
            m("spl").diff.mean
        );
        // Two positive differences: of the 4 sign patterns only the observed and its mirror
        // reach |0.55|, p = 1/2 (success: 0 and 1, likewise 1/2).
        assert!((m("spl").p_value - 0.5).abs() < 0.03);
    }

    #[test]
    fn episodes_pair_only_under_the_same_seed() {
        // Two --seed runs number their (different) episodes alike; --seeds parts share ids
        // only under the same seed.
        let a = vec![row("0", 1.0, 0.5), row("1", 0.0, 0.0)];
        let mut b = a.clone();
        b[0].seed = 1;
        let c = compare(&a, &b, 0);
        assert_eq!((c.paired, c.unpaired), (1, (1, 1)));
    }

    #[test]
    fn pairs_by_key_with_hand_worked_differences() {
        // A: (success, SPL) per episode; B lists the same episodes backwards, and one more.
        let a = [
            ("0", 1.0, 0.2),
            ("1", 0.0, 0.4),
            ("2", 1.0, 0.6),
            ("3", 0.0, 0.8),
        ]
        .map(|(e, s, p)| row(e, s, p));
        let b = [
            ("x", 1.0, 1.0),
            ("3", 0.0, 0.7),
            ("2", 0.0, 0.9),
            ("1", 1.0, 0.4),
            ("0", 1.0, 0.5),
        ]
        .map(|(e, s, p)| row(e, s, p));
        let c = compare(&a, &b, 0);
        // Paired by episode: B − A is 0, 1, −1, 0 in success (episode 1 won, 2 lost) and
        // 0.3, 0, 0.3, −0.1 in SPL, mean 0.125.
        assert_eq!((c.paired, c.unpaired, c.won, c.lost), (4, (0, 1), 1, 1));
        let m = |name: &str| c.metrics.iter().find(|d| d.metric == name).unwrap();
        assert!(m("success").diff.mean.abs() < 1e-12);
        assert!((m("spl").diff.mean - 0.125).abs() < 1e-6);
        // Of the 8 sign patterns of (0.3, 0.3, 0.1) (the 0 flips nothing), 4 reach |0.5|: p = 1/2,
        // estimated from 10,000 flips (standard error 0.005).
        let p = m("spl").p_value;
        assert!((p - 0.5).abs() < 0.03, "p = {p}");
        // Success differences 1 and −1: every pattern reaches |0|, p = 1.
        assert!(m("success").p_value > 0.999);
    }
}
