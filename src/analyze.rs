//! The `zson-analyze` commands that put several library parts together: `plot` (summaries,
//! the taxonomy and the alignment as pictures) and `triage` (the report). Each reads recordings
//! only, except the text × image heatmap, whose image side is rendered from the houses (see
//! [`crate::diagnostics`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use polars::prelude::*;
use zson_agent::encoder::GoalEncoder;
use zson_analysis::clip::alignment;
use zson_analysis::failures::{Failure, classify};
use zson_analysis::plot::{self, Bars, Heatmap, Histogram, Stacked};
use zson_analysis::stats::Resampling;
use zson_analysis::summary::summarize;
use zson_analysis::triage;
use zson_record::mcap::{McapEpisodes, ReadOptions};
use zson_record::rrd::{Footer, RrdWriter};
use zson_record::schema::EpisodeRecord;
use zson_record::sink::EpisodeSink;
use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::generator::Split;

/// Streams the episodes of `.mcap` files, calling `f` with each (and the file's index).
pub fn for_each_episode(
    files: &[PathBuf],
    images: bool,
    mut f: impl FnMut(usize, EpisodeRecord) -> Result<()>,
) -> Result<()> {
    for (i, path) in files.iter().enumerate() {
        if path.extension().and_then(|e| e.to_str()) != Some("mcap") {
            bail!(
                "{}: expected an .mcap recording (this command reads its steps)",
                path.display()
            );
        }
        if !path.is_file() {
            bail!("{}: no such file", path.display());
        }
        let mut eps = McapEpisodes::open(path, ReadOptions { images })?;
        while let Some(ep) = eps.next_episode()? {
            f(i, ep)?;
        }
        if let Some(cut) = eps.cut_short() {
            warn_cut(path, &cut);
        }
    }
    Ok(())
}

/// Says on stderr that a recording was cut short (its writer was killed) and where.
pub fn warn_cut(path: &Path, cut: &str) {
    eprintln!(
        "zson-analyze: {}: cut short ({cut}); its complete episodes are read",
        path.display()
    );
}

/// One run's estimates, a group each (None where it has no episode of the group).
type RunSeries = (String, Vec<Option<zson_analysis::stats::Estimate>>);

fn runs_of(df: &DataFrame) -> Result<Vec<String>> {
    let mut runs: Vec<String> = df
        .column("run")?
        .str()?
        .iter()
        .flatten()
        .map(str::to_string)
        .collect();
    runs.dedup();
    let mut seen = Vec::new();
    for r in runs {
        if !seen.contains(&r) {
            seen.push(r);
        }
    }
    Ok(seen)
}

fn bars_by(
    df: &DataFrame,
    by: &str,
    metric: &str,
    seed: u64,
) -> Result<(Vec<String>, Vec<RunSeries>)> {
    let runs = runs_of(df)?;
    let mut per_run = Vec::new();
    let mut groups: Vec<String> = Vec::new();
    for run in &runs {
        let mask = df.column("run")?.str()?.equal(run.as_str());
        let sub = df.filter(&mask)?;
        let s = summarize(&sub, Some(by), seed, Resampling::default())?;
        for g in s.groups.keys() {
            if !groups.contains(g) {
                groups.push(g.clone());
            }
        }
        per_run.push((run.clone(), s));
    }
    groups.sort();
    let series = per_run
        .into_iter()
        .map(|(run, s)| {
            let v = groups
                .iter()
                .map(|g| s.groups.get(g).and_then(|row| row.0.get(metric).copied()))
                .collect();
            (run, v)
        })
        .collect();
    Ok((groups, series))
}

/// What `plot` draws the heatmap with.
pub struct HeatmapSource<'a> {
    /// The goal encoder.
    pub encoder: &'a dyn GoalEncoder,
    /// The camera the views are rendered with.
    pub config: AgentConfig,
    /// Houses of the validation split to take views from.
    pub houses: usize,
    /// Categories.
    pub categories: Vec<Category>,
}

/// Writes every plot for `df` (and the failure modes of `mcaps`) to `out`; returns the files.
pub fn plots(
    df: &DataFrame,
    mcaps: &[PathBuf],
    out: &Path,
    heat: Option<HeatmapSource<'_>>,
    seed: u64,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("--out {}", out.display()))?;
    let mut files = Vec::new();
    let charts = [
        (
            "sr_by_category",
            "goal_category",
            "success",
            "Success rate by goal category",
            "goal category",
            "success rate (SR)",
            Some(1.0),
        ),
        (
            "spl_by_category",
            "goal_category",
            "spl",
            "SPL by goal category",
            "goal category",
            "SPL",
            Some(1.0),
        ),
        (
            "sr_by_distance",
            "distance_bin",
            "success",
            "Success rate by geodesic start distance",
            "geodesic start distance",
            "success rate (SR)",
            Some(1.0),
        ),
        (
            "spl_by_distance",
            "distance_bin",
            "spl",
            "SPL by geodesic start distance",
            "geodesic start distance",
            "SPL",
            Some(1.0),
        ),
        (
            "success_by_difficulty",
            "difficulty",
            "success",
            "Success by difficulty",
            "difficulty (geodesic start distance)",
            "success rate (SR)",
            Some(1.0),
        ),
    ];
    for (name, by, metric, title, x, y, y_max) in charts {
        let (groups, series) = bars_by(df, by, metric, seed)?;
        files.extend(plot::bars(
            &out.join(name),
            &Bars {
                title: format!("{title} (95% bootstrap intervals)"),
                x_label: x.into(),
                y_label: y.into(),
                groups,
                series,
                y_max,
            },
        )?);
    }
    let lengths: Vec<(String, Vec<f64>)> = runs_of(df)?
        .into_iter()
        .map(|run| -> Result<(String, Vec<f64>)> {
            let mask = df.column("run")?.str()?.equal(run.as_str());
            let sub = df.filter(&mask)?;
            let v = sub
                .column("num_steps")?
                .cast(&DataType::Float64)?
                .f64()?
                .iter()
                .flatten()
                .collect();
            Ok((run, v))
        })
        .collect::<Result<_>>()?;
    let longest = lengths
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .fold(0.0, f64::max)
        .max(1.0);
    files.extend(plot::histogram(
        &out.join("episode_length"),
        &Histogram {
            title: "Episode length".into(),
            x_label: "steps".into(),
            bin: (longest / 20.0).ceil().max(1.0),
            x_max: longest + 1.0,
            series: lengths,
        },
    )?);
    if !mcaps.is_empty() {
        let mut failures: Vec<Failure> = Vec::new();
        for_each_episode(mcaps, false, |_, ep| {
            failures.extend(classify(&ep));
            Ok(())
        })?;
        let mut cats: Vec<String> = failures.iter().map(|f| f.category.clone()).collect();
        cats.sort();
        cats.dedup();
        let mut modes: BTreeMap<_, Vec<f64>> = BTreeMap::new();
        for f in &failures {
            let row = modes.entry(f.mode).or_insert_with(|| vec![0.0; cats.len()]);
            if let Some(i) = cats.iter().position(|c| *c == f.category) {
                row[i] += 1.0;
            }
        }
        files.extend(plot::stacked(
            &out.join("failure_modes"),
            &Stacked {
                title: format!(
                    "Failure modes by category ({} failed episodes)",
                    failures.len()
                ),
                x_label: "goal category".into(),
                y_label: "failed episodes".into(),
                groups: cats,
                layers: modes
                    .into_iter()
                    .map(|(m, v)| (m.name().to_string(), v))
                    .collect(),
            },
        )?);
    }
    if let Some(h) = heat {
        let (texts, images) = crate::diagnostics::alignment_set(
            h.encoder,
            &h.config,
            Split::Val,
            h.houses,
            &h.categories,
        )?;
        let a = alignment(&texts, &images).map_err(|e| anyhow::anyhow!("alignment: {e}"))?;
        files.extend(plot::heatmap(
            &out.join("similarity_heatmap"),
            &Heatmap {
                title: format!(
                    "{}: text × image cosine (mean per category; gap {:.2})",
                    h.encoder.name(),
                    a.modality_gap
                ),
                rows: a.categories.clone(),
                columns: a.categories.clone(),
                values: a.matrix.clone(),
                y_label: "text goal".into(),
                x_label: "views of the category".into(),
            },
        )?);
    }
    Ok(files)
}

/// Writes the triage report of `mcaps` to `out`: the reports, their pictures, and each failed
/// episode as its own `.rrd` under `out/episodes/` (the command in the report opens it).
pub fn triage_report(mcaps: &[PathBuf], out: &Path) -> Result<[PathBuf; 2]> {
    let ep_dir = out.join("episodes");
    std::fs::create_dir_all(&ep_dir).with_context(|| format!("--out {}", out.display()))?;
    let mut entries = Vec::new();
    let mut episodes = 0usize;
    for_each_episode(mcaps, true, |_, ep| {
        episodes += 1;
        let Some(f) = classify(&ep) else {
            return Ok(());
        };
        let stem = format!("{}_ep{}", ep.start.scene_id, ep.start.episode_id)
            .replace(['/', ' ', '\\'], "_");
        let rrd = ep_dir.join(format!("{stem}.rrd"));
        let mut w = RrdWriter::create(&rrd, crate::eval::APPLICATION_ID, Footer::Written)
            .with_context(|| format!("writing {}", rrd.display()))?;
        w.write(&ep, 0)?;
        w.finish()?;
        let command = format!("rerun {}", rrd.display());
        entries.push(triage::entry(&ep, f, command));
        Ok(())
    })?;
    if episodes == 0 {
        bail!("no complete episode in {} file(s)", mcaps.len());
    }
    Ok(triage::write_report(out, &entries, episodes)?)
}

/// Writes the episodes of `mcaps` to the `.rrd` `out`, one recording per episode with zson's
/// layout, and returns how many. The file is written beside `out` and renamed into place once
/// whole, so an interrupted conversion leaves no `out` that looks complete.
pub fn mcap_to_rrd(mcaps: &[PathBuf], out: &Path) -> Result<usize> {
    if out.extension().and_then(|e| e.to_str()) != Some("rrd") {
        bail!("--out {}: expected a path ending in .rrd", out.display());
    }
    let tmp = out.with_extension("rrd.tmp");
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("--out {}", out.display()))?;
    }
    let mut w: Box<dyn EpisodeSink> = Box::new(
        RrdWriter::create(&tmp, crate::eval::APPLICATION_ID, Footer::Written)
            .with_context(|| format!("--out {}", out.display()))?,
    );
    let mut n = 0u64;
    let written = for_each_episode(mcaps, true, |_, ep| {
        w.write_episode(&ep, n)?;
        n += 1;
        Ok(())
    })
    .and_then(|()| {
        if n == 0 {
            bail!("no complete episode in {} file(s)", mcaps.len());
        }
        Ok(w.finish()?)
    });
    if let Err(e) = written {
        // Best effort: the conversion's own error is the one to report.
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, out).with_context(|| format!("--out {}", out.display()))?;
    Ok(n as usize)
}

/// The training curves `zson-analyze curves` draws: (CSV column, title, y axis).
pub const CURVE_PLOTS: [(&str, &str, &str); 5] = [
    (
        "success",
        "Success of the training episodes",
        "success (last 100 episodes)",
    ),
    (
        "spl",
        "SPL of the training episodes",
        "SPL (last 100 episodes)",
    ),
    (
        "episode_length",
        "Length of the training episodes",
        "steps (last 100 episodes)",
    ),
    (
        "policy_loss",
        "Policy loss (cross-entropy while imitating)",
        "loss",
    ),
    ("mean_return", "Return of the training episodes", "return"),
];

/// One run's curves as `zson-train` writes them: the named columns of `curves.csv`, by row.
pub fn read_curves(path: &Path) -> Result<BTreeMap<String, Vec<f64>>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .with_context(|| {
            format!(
                "{}: empty, expected zson-train's curves.csv",
                path.display()
            )
        })?
        .split(',')
        .collect();
    for want in ["env_steps", "success"] {
        if !header.contains(&want) {
            bail!(
                "{}: no `{want}` column; expected zson-train's curves.csv (columns {})",
                path.display(),
                crate::train::CURVE_COLUMNS.join(",")
            );
        }
    }
    let mut cols: BTreeMap<String, Vec<f64>> =
        header.iter().map(|h| (h.to_string(), Vec::new())).collect();
    for (n, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != header.len() {
            bail!(
                "{} line {}: {} cells, expected {}",
                path.display(),
                n + 2,
                cells.len(),
                header.len()
            );
        }
        for (h, c) in header.iter().zip(cells) {
            let v: f64 = c.trim().parse().map_err(|_| {
                anyhow::anyhow!(
                    "{} line {}: `{c}` in {h} is not a number",
                    path.display(),
                    n + 2
                )
            })?;
            if let Some(col) = cols.get_mut(*h) {
                col.push(v);
            }
        }
    }
    Ok(cols)
}

/// Draws the [`CURVE_PLOTS`] of `runs` (label, curves.csv) against environment steps, one line
/// per run, into `out` as `curves_<column>.png` and `.svg`; returns the files. With `chain`, the
/// runs are stages that followed one another (each `--init` from the one before), so each
/// starts on the x axis where the one before ended.
pub fn training_curves(
    runs: &[(String, PathBuf)],
    out: &Path,
    chain: bool,
) -> Result<Vec<PathBuf>> {
    let mut read: Vec<(String, BTreeMap<String, Vec<f64>>)> = runs
        .iter()
        .map(|(label, p)| Ok((label.clone(), read_curves(p)?)))
        .collect::<Result<_>>()?;
    if chain {
        let mut offset = 0.0;
        for (_, cols) in &mut read {
            if let Some(xs) = cols.get_mut("env_steps") {
                xs.iter_mut().for_each(|x| *x += offset);
                offset = xs.last().copied().unwrap_or(offset);
            }
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("--out {}", out.display()))?;
    let mut files = Vec::new();
    for (column, title, y_label) in CURVE_PLOTS {
        let series = read
            .iter()
            .filter_map(|(label, cols)| {
                let ys = cols.get(column)?;
                let xs = &cols["env_steps"];
                Some((
                    label.clone(),
                    xs.iter().copied().zip(ys.iter().copied()).collect(),
                ))
            })
            .collect();
        let lines = plot::Lines {
            title: title.to_string(),
            x_label: "environment steps".into(),
            y_label: y_label.to_string(),
            series,
        };
        files.extend(plot::lines(&out.join(format!("curves_{column}")), &lines)?);
    }
    Ok(files)
}
