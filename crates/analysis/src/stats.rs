//! Means with seeded 95% bootstrap intervals.

use serde::Serialize;

/// A mean and its bootstrap interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    /// The sample mean.
    pub mean: f64,
    /// Lower end of the 95% interval.
    pub lo: f64,
    /// Upper end of the 95% interval.
    pub hi: f64,
    /// Number of values.
    pub n: usize,
}

impl Estimate {
    /// The estimate of no values: NaN throughout.
    pub const NONE: Estimate = Estimate {
        mean: f64::NAN,
        lo: f64::NAN,
        hi: f64::NAN,
        n: 0,
    };

    /// `mean` of `n` values with the percentile 95% interval of the resample means `means`.
    fn from_resamples(mean: f64, n: usize, mut means: Vec<f64>) -> Estimate {
        means.sort_by(f64::total_cmp);
        let at =
            |q: f64| means[((q * (means.len() - 1) as f64).round() as usize).min(means.len() - 1)];
        Estimate {
            mean,
            lo: at(0.025),
            hi: at(0.975),
            n,
        }
    }
}

/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 2000;

/// SplitMix64: a small seeded generator, so intervals are the same on every run.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        // Multiply-shift: unbiased enough for resampling indices.
        ((u128::from(self.next()) * n as u128) >> 64) as usize
    }
}

/// Above this many values the resample means are drawn from their limiting distribution
/// instead of by resampling (see [`bootstrap`]).
pub const LARGE_SAMPLE: usize = 50_000;

/// The mean of `values` with the percentile bootstrap 95% interval (`RESAMPLES` resamples from
/// `seed`). Non-finite values are left out; no values give NaN.
///
/// A resample costs `n` draws, so for more than [`LARGE_SAMPLE`] values the `RESAMPLES`
/// resample means are drawn directly from N(mean, s²/n), the bootstrap distribution of a mean
/// of that many values to well within the resampling noise of 2000 draws (Berry–Esseen: the
/// error shrinks as 1/√n); a million rows then take milliseconds instead of seconds.
pub fn bootstrap(values: &[f64], seed: u64) -> Estimate {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return Estimate::NONE;
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    let mut rng = SplitMix(seed ^ 0x005E_ED0F_B007);
    let means: Vec<f64> = if n > LARGE_SAMPLE {
        // The bootstrap's variance of the mean: the plug-in variance over n.
        let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
        let se = (var / n as f64).sqrt();
        (0..RESAMPLES)
            .map(|_| {
                // Box–Muller from two uniforms in (0, 1].
                let u1 = ((rng.next() >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
                let u2 = (rng.next() >> 11) as f64 / (1u64 << 53) as f64;
                let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                mean + se * z
            })
            .collect()
    } else {
        (0..RESAMPLES)
            .map(|_| (0..n).map(|_| v[rng.below(n)]).sum::<f64>() / n as f64)
            .collect()
    };
    Estimate::from_resamples(mean, n, means)
}

/// Each key's cluster number for [`cluster_bootstrap`]: keys numbered in order of first
/// appearance, so the numbers do not depend on a map's order.
pub fn cluster_ids<'a>(keys: impl IntoIterator<Item = &'a str>) -> Vec<u32> {
    let mut seen: std::collections::HashMap<&str, u32> = std::collections::HashMap::new();
    keys.into_iter()
        .map(|k| {
            let next = seen.len() as u32;
            *seen.entry(k).or_insert(next)
        })
        .collect()
}

/// The mean and the sample standard deviation (n − 1) of `values`, as papers report runs over
/// seeds; the deviation is 0 for one value and both are NaN for none.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
    (mean, var.sqrt())
}

/// How intervals resample a run's episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Resampling {
    /// Whole houses (`scene_id`) with replacement ([`cluster_bootstrap`]): episodes of one house
    /// share its layout, so they are not independent draws.
    #[default]
    Cluster,
    /// Episodes one by one ([`bootstrap`]).
    Episode,
}

impl Resampling {
    /// Parses an `--intervals` value.
    pub fn from_name(s: &str) -> Option<Resampling> {
        match s {
            "cluster" => Some(Resampling::Cluster),
            "episode" => Some(Resampling::Episode),
            _ => None,
        }
    }
}

/// The mean of `values` with the percentile 95% interval of a cluster bootstrap: `cluster[i]` is
/// the cluster (house) of `values[i]`; each of the [`RESAMPLES`] resamples draws as many clusters
/// as there are, with replacement, and takes the mean of all their values. With one value a
/// cluster it is [`bootstrap`]'s resampling. Non-finite values are left out (and clusters left
/// empty by that); no values give NaN. A resample costs one draw a cluster, whatever the rows.
pub fn cluster_bootstrap(values: &[f64], cluster: &[u32], seed: u64) -> Estimate {
    let mut sums: std::collections::BTreeMap<u32, (f64, usize)> = Default::default();
    for (&v, &c) in values.iter().zip(cluster) {
        if v.is_finite() {
            let e = sums.entry(c).or_default();
            e.0 += v;
            e.1 += 1;
        }
    }
    let clusters: Vec<(f64, usize)> = sums.into_values().collect();
    let n: usize = clusters.iter().map(|c| c.1).sum();
    if n == 0 {
        return Estimate::NONE;
    }
    let mean = clusters.iter().map(|c| c.0).sum::<f64>() / n as f64;
    let k = clusters.len();
    let mut rng = SplitMix(seed ^ 0x00C1_057E_B007);
    let means: Vec<f64> = (0..RESAMPLES)
        .map(|_| {
            let (mut s, mut m) = (0.0, 0usize);
            for _ in 0..k {
                let (cs, cn) = clusters[rng.below(k)];
                s += cs;
                m += cn;
            }
            s / m as f64
        })
        .collect();
    Estimate::from_resamples(mean, n, means)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cluster_intervals_widen_with_correlated_houses_and_match_when_houses_are_single() {
        // Ten houses of ten episodes: in half the houses every episode succeeds, in the rest
        // none does. Episodes look like 100 coin flips; houses say there are ten.
        let values: Vec<f64> = (0..100)
            .map(|i| f64::from(u8::from(i / 10 % 2 == 0)))
            .collect();
        let houses: Vec<u32> = (0..100).map(|i| i / 10).collect();
        let by_episode = bootstrap(&values, 5);
        let by_house = cluster_bootstrap(&values, &houses, 5);
        assert_eq!(by_house.mean, 0.5);
        assert_eq!(by_house.n, 100);
        let width = |e: &Estimate| e.hi - e.lo;
        assert!(
            width(&by_house) > 2.0 * width(&by_episode),
            "{by_house:?} vs {by_episode:?}"
        );
        // A house's ten episodes move together: its interval is about a 10-draw mean's, ±0.3.
        assert!(by_house.lo < 0.25 && by_house.hi > 0.75, "{by_house:?}");
        // One episode a house: the same spread as the episode bootstrap (other draws).
        let single: Vec<u32> = (0..100).collect();
        let e = cluster_bootstrap(&values, &single, 5);
        assert!(
            (width(&e) - width(&by_episode)).abs() < 0.05,
            "{e:?} vs {by_episode:?}"
        );
        assert_eq!(cluster_bootstrap(&values, &houses, 5), by_house, "seeded");
        assert!(cluster_bootstrap(&[f64::NAN], &[0], 0).mean.is_nan());
    }

    #[test]
    fn constant_values_have_no_spread_and_the_interval_holds_the_mean() {
        let e = bootstrap(&[0.5; 40], 1);
        assert_eq!((e.mean, e.lo, e.hi, e.n), (0.5, 0.5, 0.5, 40));
        let v: Vec<f64> = (0..100).map(|i| f64::from(i % 2)).collect();
        let e = bootstrap(&v, 7);
        assert!((e.mean - 0.5).abs() < 1e-12);
        // A proportion of 0.5 over 100 has a standard error of 0.05: the interval is about ±0.1.
        assert!(
            (0.38..0.44).contains(&e.lo) && (0.56..0.62).contains(&e.hi),
            "{e:?}"
        );
        assert_eq!(bootstrap(&v, 7), e, "seeded");
    }

    #[test]
    fn large_samples_agree_with_resampling() {
        // 60,000 proportions of 0.3: the interval is 0.3 ± 1.96·√(0.21/60000) ≈ ±0.0037, as
        // resampling gives.
        let v: Vec<f64> = (0..60_000)
            .map(|i| f64::from(u8::from(i % 10 < 3)))
            .collect();
        let e = bootstrap(&v, 3);
        let half = 1.96 * (0.21f64 / 60_000.0).sqrt();
        assert!((e.mean - 0.3).abs() < 1e-12);
        assert!(((e.mean - e.lo) - half).abs() < 0.0006, "{e:?}");
        assert!(((e.hi - e.mean) - half).abs() < 0.0006, "{e:?}");
        let small = bootstrap(&v[..LARGE_SAMPLE], 3);
        let half_small = 1.96 * (0.21f64 / LARGE_SAMPLE as f64).sqrt();
        assert!(
            ((small.hi - small.lo) / 2.0 - half_small).abs() < 0.0006,
            "{small:?}"
        );
    }

    #[test]
    fn non_finite_values_are_left_out() {
        let e = bootstrap(&[1.0, f64::INFINITY, 3.0], 0);
        assert_eq!((e.mean, e.n), (2.0, 2));
        assert!(bootstrap(&[], 0).mean.is_nan());
    }
}
