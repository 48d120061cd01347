//! `zson-analyze summary`: every metric with a seeded 95% bootstrap interval, overall and by a
//! grouping column, as a terminal table, CSV, JSON or Markdown.

use std::collections::BTreeMap;

use polars::prelude::*;
use serde::Serialize;

use zson_sim::metrics::Metric;

use crate::stats::{Estimate, Resampling, bootstrap, cluster_bootstrap, cluster_ids, mean_std};

/// The metrics summarised (columns of the episode table).
pub const METRICS: [Metric; 6] = [
    Metric::Success,
    Metric::Spl,
    Metric::SoftSpl,
    Metric::DistanceToGoal,
    Metric::NumSteps,
    Metric::Collisions,
];

/// What a summary can be grouped by: columns, and `difficulty` (geodesic start distance in the
/// design note's ImageNav bins).
pub const GROUPS: [&str; 8] = [
    "task",
    "goal_category",
    "scene_id",
    "config",
    "run",
    "agent",
    "difficulty",
    "distance_bin",
];

/// The difficulty bin of a geodesic start distance (metres): easy below 3, medium below 5, hard
/// from 5 (ImageNav's 1.5–3, 3–5 and 5–10 m).
pub fn difficulty(geodesic: f64) -> &'static str {
    if geodesic < 3.0 {
        "1 easy (<3 m)"
    } else if geodesic < 5.0 {
        "2 medium (3-5 m)"
    } else {
        "3 hard (>=5 m)"
    }
}

/// The 2-metre bin of a geodesic start distance ("00-02 m", …, "10+ m"; zero-padded so that
/// bins sort in order).
pub fn distance_bin(geodesic: f64) -> String {
    if !geodesic.is_finite() || geodesic >= 10.0 {
        return "10+ m".into();
    }
    let lo = ((geodesic.max(0.0) / 2.0).floor() * 2.0) as u32;
    format!("{lo:02}-{:02} m", lo + 2)
}

/// Each metric's estimate for one group of episodes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row(pub BTreeMap<String, Estimate>);

/// A whole summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// How the intervals resampled the episodes.
    pub intervals: Resampling,
    /// All episodes.
    pub overall: Row,
    /// The grouping column, when grouped.
    pub by: Option<String>,
    /// One row per value of the grouping column, in sorted order.
    pub groups: BTreeMap<String, Row>,
}

fn column(df: &DataFrame, name: &str) -> PolarsResult<Vec<f64>> {
    Ok(df
        .column(name)?
        .cast(&DataType::Float64)?
        .f64()?
        .iter()
        .map(|v| v.unwrap_or(f64::NAN))
        .collect())
}

/// Each row's house as a number (in order of first appearance), for the cluster bootstrap.
fn houses(df: &DataFrame) -> PolarsResult<Vec<u32>> {
    let ids = df.column("scene_id")?.cast(&DataType::String)?;
    Ok(cluster_ids(
        ids.str()?.iter().map(Option::unwrap_or_default),
    ))
}

fn row(
    values: &BTreeMap<&str, Vec<f64>>,
    clusters: Option<&[u32]>,
    idx: &[usize],
    seed: u64,
) -> Row {
    Row(values
        .iter()
        .map(|(m, v)| {
            let picked: Vec<f64> = idx.iter().map(|&i| v[i]).collect();
            let e = match clusters {
                Some(c) => {
                    let of: Vec<u32> = idx.iter().map(|&i| c[i]).collect();
                    cluster_bootstrap(&picked, &of, seed)
                }
                None => bootstrap(&picked, seed),
            };
            (m.to_string(), e)
        })
        .collect())
}

/// Summarises the episode table `df`, grouped by `by` (one of [`GROUPS`]) when given, with
/// intervals resampled by `resampling` (houses need the `scene_id` column).
pub fn summarize(
    df: &DataFrame,
    by: Option<&str>,
    seed: u64,
    resampling: Resampling,
) -> PolarsResult<Summary> {
    let mut values = BTreeMap::new();
    for m in METRICS {
        values.insert(m.name(), column(df, m.name())?);
    }
    let clusters = match resampling {
        Resampling::Cluster => Some(houses(df)?),
        Resampling::Episode => None,
    };
    let clusters = clusters.as_deref();
    let all: Vec<usize> = (0..df.height()).collect();
    let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    match by {
        Some("difficulty") => {
            for (i, g) in column(df, "geodesic_distance")?.into_iter().enumerate() {
                groups.entry(difficulty(g).to_string()).or_default().push(i);
            }
        }
        Some("distance_bin") => {
            for (i, g) in column(df, "geodesic_distance")?.into_iter().enumerate() {
                groups.entry(distance_bin(g)).or_default().push(i);
            }
        }
        Some(key) => {
            let keys = df.column(key)?.cast(&DataType::String)?;
            // An ImageNav episode has no goal category: it is grouped under its task, as the
            // failure taxonomy counts it.
            let tasks = match (key, df.column("task")) {
                ("goal_category", Ok(t)) => Some(t.cast(&DataType::String)?),
                _ => None,
            };
            let task_of = |i: usize| -> Option<String> {
                let t = tasks.as_ref()?.str().ok()?.get(i)?;
                Some(t.to_string())
            };
            for (i, k) in keys.str()?.iter().enumerate() {
                let k = match k {
                    Some(k) => k.to_string(),
                    None => task_of(i).unwrap_or_else(|| "(none)".into()),
                };
                groups.entry(k).or_default().push(i);
            }
        }
        None => {}
    }
    Ok(Summary {
        intervals: resampling,
        overall: row(&values, clusters, &all, seed),
        by: by.map(str::to_string),
        groups: groups
            .into_iter()
            .map(|(k, idx)| (k, row(&values, clusters, &idx, seed)))
            .collect(),
    })
}

/// A metric over evaluation seeds: its mean for each seed, and their mean and standard deviation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedStat {
    /// Mean over the seeds of the seeds' means.
    pub mean: f64,
    /// Their sample standard deviation.
    pub std: f64,
    /// Each seed's mean, in seed order.
    pub per_seed: Vec<f64>,
}

/// Every metric of [`METRICS`] over the evaluation seeds of a run (the table's `seed` column),
/// as the paper reports the mean of 3 runs over the same episodes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OverSeeds {
    /// The seeds, in order.
    pub seeds: Vec<u64>,
    /// Each metric's statistics, by name.
    pub metrics: BTreeMap<String, SeedStat>,
}

/// [`OverSeeds`] of the episode table `df`.
pub fn over_seeds(df: &DataFrame) -> PolarsResult<OverSeeds> {
    let seed = df.column("seed")?.cast(&DataType::UInt64)?;
    let seed: Vec<u64> = seed.u64()?.iter().map(|s| s.unwrap_or(0)).collect();
    let mut seeds = seed.clone();
    seeds.sort_unstable();
    seeds.dedup();
    let mut metrics = BTreeMap::new();
    for m in METRICS {
        let v = column(df, m.name())?;
        let per_seed: Vec<f64> = seeds
            .iter()
            .map(|s| {
                let of: Vec<f64> = v
                    .iter()
                    .zip(&seed)
                    .filter(|&(x, k)| k == s && x.is_finite())
                    .map(|(x, _)| *x)
                    .collect();
                of.iter().sum::<f64>() / of.len().max(1) as f64
            })
            .collect();
        let (mean, std) = mean_std(&per_seed);
        metrics.insert(
            m.name().to_string(),
            SeedStat {
                mean,
                std,
                per_seed,
            },
        );
    }
    Ok(OverSeeds { seeds, metrics })
}

impl OverSeeds {
    /// The statistics in `format` (JSON: the object itself).
    pub fn render(&self, format: Format) -> String {
        let stat = |m: Metric| self.metrics.get(m.name());
        let cell = |m: Metric| {
            stat(m).map_or("-".into(), |s| {
                let (k, d) = if m.is_rate() { (100.0, 1) } else { (1.0, 3) };
                format!("{:.d$} ± {:.d$}", s.mean * k, s.std * k, d = d)
            })
        };
        let seeds: Vec<String> = self.seeds.iter().map(u64::to_string).collect();
        match format {
            Format::Json => serde_json::to_string_pretty(self).unwrap_or_default(),
            Format::Csv => {
                let mut s = String::from("metric,seeds,mean,std\n");
                for (m, st) in &self.metrics {
                    s.push_str(&format!("{m},{},{},{}\n", seeds.join(" "), st.mean, st.std));
                }
                s
            }
            Format::Table | Format::Markdown => {
                let md = format == Format::Markdown;
                let cols = METRICS.map(Metric::label);
                let cells: Vec<String> = METRICS.iter().map(|&m| cell(m)).collect();
                let head = format!("over {} seeds ({})", self.seeds.len(), seeds.join(", "));
                if md {
                    format!(
                        "| seeds | {} |\n|---|{}\n| {head} | {} |\n",
                        cols.join(" | "),
                        "---|".repeat(cols.len()),
                        cells.join(" | ")
                    )
                } else {
                    let mut s = format!("{:<24}", "mean ± std");
                    for c in cols {
                        s.push_str(&format!(" {c:>16}"));
                    }
                    s.push_str(&format!("\n{head:<24}"));
                    for c in cells {
                        s.push_str(&format!(" {c:>16}"));
                    }
                    s.push('\n');
                    s
                }
            }
        }
    }
}

/// Output formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Aligned text for the terminal.
    Table,
    /// Comma-separated values, one line per group and metric.
    Csv,
    /// JSON (`overall` holds each metric's mean and interval).
    Json,
    /// A Markdown table.
    Markdown,
}

impl Format {
    /// Parses a `--format` value.
    pub fn from_name(s: &str) -> Option<Format> {
        match s {
            "table" => Some(Format::Table),
            "csv" => Some(Format::Csv),
            "json" => Some(Format::Json),
            "markdown" | "md" => Some(Format::Markdown),
            _ => None,
        }
    }
}

fn cell(e: &Estimate, percent: bool) -> String {
    if e.n == 0 {
        return "-".into();
    }
    let k = if percent { 100.0 } else { 1.0 };
    let d = if percent { 1 } else { 3 };
    format!(
        "{:.d$} [{:.d$}, {:.d$}]",
        e.mean * k,
        e.lo * k,
        e.hi * k,
        d = d
    )
}

impl Summary {
    fn rows(&self) -> Vec<(&str, &Row)> {
        let mut out: Vec<(&str, &Row)> = self.groups.iter().map(|(k, r)| (k.as_str(), r)).collect();
        out.push(("overall", &self.overall));
        out
    }

    /// The summary in `format`.
    pub fn render(&self, format: Format) -> String {
        let head = self.by.as_deref().unwrap_or("group");
        let n = |r: &Row| r.0.get(Metric::Success.name()).map_or(0, |e| e.n);
        match format {
            Format::Json => serde_json::to_string_pretty(self).unwrap_or_default(),
            Format::Csv => {
                let mut s = format!("{head},metric,n,mean,lo,hi\n");
                for (g, r) in self.rows() {
                    for (m, e) in &r.0 {
                        s.push_str(&format!("{g},{m},{},{},{},{}\n", e.n, e.mean, e.lo, e.hi));
                    }
                }
                s
            }
            Format::Table | Format::Markdown => {
                let md = format == Format::Markdown;
                let cols = METRICS.map(Metric::label);
                let mut s = String::new();
                if md {
                    s.push_str(&format!("| {head} | n | {} |\n", cols.join(" | ")));
                    s.push_str(&format!("|---|---|{}\n", "---|".repeat(cols.len())));
                } else {
                    s.push_str(&format!("{head:<18} {:>5}", "n"));
                    for c in cols {
                        s.push_str(&format!(" {c:>22}"));
                    }
                    s.push('\n');
                }
                for (g, r) in self.rows() {
                    let cells: Vec<String> = METRICS
                        .iter()
                        .map(|m| {
                            r.0.get(m.name())
                                .map_or("-".into(), |e| cell(e, m.is_rate()))
                        })
                        .collect();
                    if md {
                        s.push_str(&format!("| {g} | {} | {} |\n", n(r), cells.join(" | ")));
                    } else {
                        s.push_str(&format!("{g:<18} {:>5}", n(r)));
                        for c in cells {
                            s.push_str(&format!(" {c:>22}"));
                        }
                        s.push('\n');
                    }
                }
                s.push_str(match (self.intervals, md) {
                    (Resampling::Cluster, false) => {
                        "95% intervals: bootstrap over houses (scene_id)\n"
                    }
                    (Resampling::Episode, false) => "95% intervals: bootstrap over episodes\n",
                    (Resampling::Cluster, true) => {
                        "\n95% intervals: bootstrap over houses (`scene_id`).\n"
                    }
                    (Resampling::Episode, true) => "\n95% intervals: bootstrap over episodes.\n",
                });
                s
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> DataFrame {
        df!(
            "goal_category" => ["bed", "bed", "sofa", "sofa"],
            "success" => [1.0f32, 0.0, 1.0, 1.0],
            "spl" => [0.8f32, 0.0, 0.5, 0.7],
            "soft_spl" => [0.8f32, 0.2, 0.5, 0.7],
            "distance_to_goal" => [0.05f32, f32::INFINITY, 0.1, 0.02],
            "num_steps" => [40u32, 500, 30, 20],
            "collisions.count" => [0u32, 3, 1, 0],
            "geodesic_distance" => [2.0f32, 6.0, 4.0, 2.5],
        )
        .unwrap()
    }

    /// Four ObjectNav episodes (one success) and four ImageNav ones (three).
    fn two_tasks() -> DataFrame {
        df!(
            "task" => ["objectnav", "objectnav", "objectnav", "objectnav",
                       "imagenav", "imagenav", "imagenav", "imagenav"],
            "success" => [0.0f32, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0],
            "spl" => [0.0f32, 0.0, 0.0, 0.6, 0.9, 0.5, 0.0, 0.7],
            "soft_spl" => [0.1f32, 0.2, 0.3, 0.6, 0.9, 0.5, 0.4, 0.7],
            "distance_to_goal" => [2.0f32, f32::INFINITY, 1.0, 0.05, 0.5, 0.25, 3.0, 0.75],
            "num_steps" => [500u32, 500, 120, 80, 40, 60, 500, 30],
            "collisions.count" => [4u32, 0, 2, 0, 0, 1, 7, 0],
            "geodesic_distance" => [6.0f32, 7.0, 4.0, 2.0, 2.0, 3.5, 5.5, 1.5],
        )
        .unwrap()
    }

    #[test]
    fn intervals_worked_out_from_the_binomial() {
        let s = summarize(&two_tasks(), Some("task"), 0, Resampling::Episode).unwrap();
        let (obj, img) = (&s.groups["objectnav"].0, &s.groups["imagenav"].0);
        // A resample of ObjectNav's four successes (0, 0, 0, 1) holds k ~ Binomial(4, 1/4)
        // successes: P(k = 0) = 0.32, P(k ≤ 2) = 0.949, P(k ≤ 3) = 0.996. The 2.5th percentile
        // of the resample means is 0 and the 97.5th is 3/4 (the 1950th of 2000 sorted means
        // lies 5 standard deviations past the expected 1898 means with k ≤ 2).
        let sr = obj["success"];
        assert_eq!((sr.mean, sr.lo, sr.hi, sr.n), (0.25, 0.0, 0.75, 4));
        // ImageNav's (1, 1, 0, 1) mirrors it: [1/4, 1].
        let sr = img["success"];
        assert_eq!((sr.mean, sr.lo, sr.hi, sr.n), (0.75, 0.25, 1.0, 4));
        // SPL (0, 0, 0, 0.6) is 0.6 times the successes: mean 0.15 in [0, 0.45].
        let spl = obj["spl"];
        assert!((spl.mean - 0.15).abs() < 1e-6 && spl.lo == 0.0, "{spl:?}");
        assert!((spl.hi - 0.45).abs() < 1e-6, "{spl:?}");
        // Means by hand: ImageNav SPL (0.9 + 0.5 + 0 + 0.7)/4, SoftSPL (0.9 + 0.5 + 0.4 + 0.7)/4.
        assert!((img["spl"].mean - 0.525).abs() < 1e-6);
        assert!((img["soft_spl"].mean - 0.625).abs() < 1e-6);
        // The unreachable distance is left out: (2 + 1 + 0.05)/3.
        let d = obj["distance_to_goal"];
        assert_eq!(d.n, 3);
        assert!((d.mean - 3.05 / 3.0).abs() < 1e-6, "{d:?}");
        assert_eq!(obj["num_steps"].mean, 300.0);
        assert_eq!(img["collisions.count"].mean, 2.0);
        assert_eq!(s.overall.0["success"].mean, 0.5);
        assert_eq!(s.overall.0["success"].n, 8);
        // As the table shows them: SR in percent, the rest to three places.
        let md = s.render(Format::Markdown);
        assert!(
            md.contains("| objectnav | 4 | 25.0 [0.0, 75.0] | 0.150 [0.000, 0.450] |"),
            "{md}"
        );
        assert!(
            md.contains("| imagenav | 4 | 75.0 [25.0, 100.0] | 0.525 ["),
            "{md}"
        );
        // Rows in sorted order, overall last.
        let rows: Vec<&str> = md
            .lines()
            .skip(2)
            .take_while(|l| l.starts_with('|'))
            .map(|l| l.split(" | ").next().unwrap())
            .collect();
        assert_eq!(rows, ["| imagenav", "| objectnav", "| overall"]);
        assert!(
            md.ends_with("\n\n95% intervals: bootstrap over episodes.\n"),
            "{md}"
        );
        // By goal category, ImageNav's episodes (no category) form their task's group.
        let mut df = two_tasks();
        let cats: Vec<Option<&str>> = vec![
            Some("bed"),
            Some("bed"),
            Some("sofa"),
            Some("sofa"),
            None,
            None,
            None,
            None,
        ];
        df.with_column(Column::new("goal_category".into(), cats))
            .unwrap();
        let c = summarize(&df, Some("goal_category"), 0, Resampling::Episode).unwrap();
        let keys: Vec<&str> = c.groups.keys().map(String::as_str).collect();
        assert_eq!(keys, ["bed", "imagenav", "sofa"]);
        assert_eq!(c.groups["imagenav"].0["success"].mean, 0.75);
        assert_eq!(c.groups["sofa"].0["success"].mean, 0.5);
        // The difficulty bins: start distances 6, 7, 4, 2 | 2, 3.5, 5.5, 1.5.
        let d = summarize(&two_tasks(), Some("difficulty"), 0, Resampling::Episode).unwrap();
        let n = |g: &str| d.groups[g].0["success"].n;
        assert_eq!(
            (
                n("1 easy (<3 m)"),
                n("2 medium (3-5 m)"),
                n("3 hard (>=5 m)")
            ),
            (3, 2, 3)
        );
        // Easy: ObjectNav's success at 2 m and ImageNav's at 2 and 1.5 m.
        assert_eq!(d.groups["1 easy (<3 m)"].0["success"].mean, 1.0);
        assert_eq!(d.groups["3 hard (>=5 m)"].0["success"].mean, 0.0);
    }

    #[test]
    fn means_by_hand_with_intervals_that_hold_them() {
        let s = summarize(&frame(), Some("goal_category"), 0, Resampling::Episode).unwrap();
        let o = &s.overall.0;
        assert_eq!(o["success"].mean, 0.75);
        assert!((o["spl"].mean - 0.5).abs() < 1e-6);
        assert_eq!(
            o["distance_to_goal"].n, 3,
            "the unreachable distance is left out"
        );
        assert_eq!(s.groups["bed"].0["success"].mean, 0.5);
        assert_eq!(s.groups["sofa"].0["success"].mean, 1.0);
        for e in o.values() {
            assert!(e.lo <= e.mean && e.mean <= e.hi, "{e:?}");
        }
        let json: serde_json::Value = serde_json::from_str(&s.render(Format::Json)).unwrap();
        assert_eq!(json["overall"]["success"]["mean"], 0.75);
        assert!(s.render(Format::Markdown).contains("| sofa | 2 |"));
        assert!(s.render(Format::Csv).contains("bed,success,2,0.5,"));
        assert!(s.render(Format::Table).contains("overall"));
        let d = summarize(&frame(), Some("difficulty"), 0, Resampling::Episode).unwrap();
        assert_eq!(d.groups["1 easy (<3 m)"].0["success"].n, 2);
        assert_eq!(d.groups["3 hard (>=5 m)"].0["success"].mean, 0.0);
    }
}
