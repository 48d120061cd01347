//! zson-analyze: how good is an agent, from its recordings (episodes.parquet, .mcap).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use zson::analyze::{
    HeatmapSource, for_each_episode, mcap_to_rrd, plots, training_curves, triage_report, warn_cut,
};
use zson::diagnostics::alignment_set;
use zson_agent::registry;
use zson_analysis::clip::{alignment, episode_similarity, episodes_table};
use zson_analysis::load::{episodes, load_file};
use zson_analysis::stats::Resampling;
use zson_analysis::summary::{Format, GROUPS, summarize};
use zson_record::table::EpisodeRow;
use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::generator::Split;

/// Analyse zson recordings: metrics with intervals, paired comparisons, the failure taxonomy,
/// CLIP diagnostics, plots and triage reports.
#[derive(Debug, Parser)]
#[command(name = "zson-analyze", version, about, long_about = None)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// SR, SPL, SoftSPL, distance_to_goal, steps and collisions, each with a 95% bootstrap
    /// interval, overall and by a column.
    Summary {
        /// episodes.parquet tables (a run in progress: its episodes.parts folder), .mcap recordings
        /// and ZSON eval_metrics.json files
        /// (shards and runs together).
        #[arg(required = true, value_name = "FILE")]
        files: Vec<PathBuf>,
        /// Group by task, goal_category, scene_id, config, run, agent, difficulty (geodesic
        /// start distance: <3, 3-5, >=5 m) or distance_bin (2 m bins).
        #[arg(long, default_value = "goal_category")]
        by: String,
        /// Output: table, csv, json or markdown.
        #[arg(long, default_value = "table")]
        format: String,
        /// Run labels, one per file (default: the file's folder, or its name).
        #[arg(long, value_name = "LABEL")]
        label: Vec<String>,
        /// Seed of the bootstrap.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// What the 95% intervals resample: cluster (whole houses, by scene_id: episodes of a
        /// house share its layout) or episode (episodes one by one).
        #[arg(long, default_value = "cluster")]
        intervals: String,
        /// Also each metric's mean ± std over the evaluation seeds (the table's seed column: a
        /// zson-eval --seeds run, or runs of several seeds), as the paper reports runs.
        #[arg(long)]
        seeds: bool,
        /// Write the output here instead of printing it.
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// The failure taxonomy: each failed episode's primary mode (and secondary flags) by the
    /// documented rules, counted by mode and category, with the episodes closest first.
    Failures {
        /// .mcap recordings (the rules read their step records).
        #[arg(required = true, value_name = "FILE.mcap")]
        files: Vec<PathBuf>,
        /// Output: table or json.
        #[arg(long, default_value = "table")]
        format: String,
    },
    /// The open-world study: for each qualified goal ("kitchen sink", "a sink and a stove") of a
    /// zson-gen --open-world run, SR and how often it stops in the room it names, beside its
    /// controls (the same start with the bare category); each episode's rooms visited and STOP
    /// room in JSON.
    Openworld {
        /// .mcap recordings of the run.
        #[arg(required = true, value_name = "FILE.mcap")]
        files: Vec<PathBuf>,
        /// Output: table or json.
        #[arg(long, default_value = "table")]
        format: String,
    },
    /// Rollouts of the same episodes (a zson-eval --seeds / --rollouts run): each episode's
    /// trajectories drawn on its map in their own colours, one PNG an episode (the paper's
    /// qualitative figure), with each rollout's outcome and STOP room listed.
    Rollouts {
        /// .mcap recordings of the run.
        #[arg(required = true, value_name = "FILE.mcap")]
        files: Vec<PathBuf>,
        /// Folder for the pictures.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// CLIP diagnostics: the goal encoder's text × image alignment over the categories
    /// (similarity matrix, retrieval top-1/top-5 both ways, matched vs unmatched cosine, the
    /// modality gap, confused categories), from views of every goal object in the validation
    /// houses; and, for recordings given, each episode's goal–observation similarity (maximum,
    /// value at STOP, stops at a peak that was not the goal).
    Clip {
        /// .mcap recordings for the per-episode part (optional).
        #[arg(value_name = "FILE.mcap")]
        files: Vec<PathBuf>,
        /// Goal encoder: zclip (the shipped checkpoint), zclip:PATH, clip:PATH or concept
        /// (privileged: built from semantic labels).
        #[arg(long, default_value = zson::eval::DEFAULT_GOAL_ENCODER)]
        goal_encoder: String,
        /// Validation houses to take object views from (of 20).
        #[arg(long, default_value_t = 20)]
        houses: usize,
        /// Camera configuration of the views: A or B.
        #[arg(long, default_value = "B")]
        config: String,
        /// Categories: hm3d (6), mp3d (21) or all (25).
        #[arg(long, default_value = "mp3d")]
        categories: String,
        /// Each category's text: name (as an ObjectNav goal gives it) or ensemble (the mean
        /// embedding of prompt templates, as CLIP's zero-shot classification averages them).
        #[arg(long, default_value = "name")]
        prompts: String,
        /// Output: table or json.
        #[arg(long, default_value = "table")]
        format: String,
    },
    /// Plots as PNG and SVG: SR and SPL by category, SR and SPL by geodesic start distance,
    /// success by difficulty, episode lengths, failure modes by category (from .mcap files)
    /// and the goal encoder's text × image similarity heatmap; runs side by side.
    Plot {
        /// episodes.parquet tables (a run in progress: its episodes.parts folder), .mcap recordings
        /// and ZSON eval_metrics.json files.
        #[arg(required = true, value_name = "FILE")]
        files: Vec<PathBuf>,
        /// Folder for the pictures.
        #[arg(long, value_name = "DIR", default_value = "recordings/plots")]
        out: PathBuf,
        /// Run labels, one per file (default: the file's folder, or its name).
        #[arg(long, value_name = "LABEL")]
        label: Vec<String>,
        /// Goal encoder of the similarity heatmap: zclip, zclip:PATH, clip:PATH, concept or none
        /// (no heatmap).
        #[arg(long, default_value = zson::eval::DEFAULT_GOAL_ENCODER)]
        goal_encoder: String,
        /// Seed of the bootstrap.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// A triage report in Markdown and as one self-contained HTML page: failed episodes by
    /// mode, each with its trajectory on the map, its last frame, its numbers and the command
    /// that opens it in the rerun viewer.
    Triage {
        /// .mcap recordings (the report needs steps and frames).
        #[arg(required = true, value_name = "FILE.mcap")]
        files: Vec<PathBuf>,
        /// Folder for the report.
        #[arg(long, value_name = "DIR", default_value = "recordings/triage")]
        out: PathBuf,
    },
    /// Converts .mcap recordings into one .rrd for the rerun viewer: one recording per episode,
    /// with zson's layout, as `zson-eval --record` writes them. (`rerun FILE.mcap` opens an MCAP
    /// as a single recording of its raw topics, without zson's layout or house.)
    Rrd {
        /// .mcap recordings, their episodes in order.
        #[arg(required = true, value_name = "FILE.mcap")]
        files: Vec<PathBuf>,
        /// The .rrd to write.
        #[arg(long, value_name = "FILE.rrd")]
        out: PathBuf,
    },
    /// Training curves from zson-train runs: success, SPL, episode length, policy loss and
    /// return against environment steps, one line per run, as PNG and SVG.
    Curves {
        /// Each run's curves.csv, or its --out folder.
        #[arg(required = true, value_name = "RUN")]
        runs: Vec<PathBuf>,
        /// Folder for the plots.
        #[arg(long, value_name = "DIR", default_value = "recordings/plots")]
        out: PathBuf,
        /// A name per run for the legend (default: the run's folder name).
        #[arg(long, value_name = "LABEL")]
        label: Vec<String>,
        /// The runs are stages, each started with --init from the one before: draw each from
        /// where the one before ended.
        #[arg(long)]
        chain: bool,
    },
    /// Two runs paired on (task, scene_id, episode_id): each metric's difference B − A with a 95%
    /// bootstrap interval and a paired sign-flip test, and the episodes B wins and loses.
    Compare {
        /// Run A (episodes.parquet, .mcap or eval_metrics.json).
        a: PathBuf,
        /// Run B.
        b: PathBuf,
        /// Output: table or json.
        #[arg(long, default_value = "table")]
        format: String,
        /// Seed of the bootstrap and the test.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("zson-analyze: error: {}", zson::report::error_text(&e));
            ExitCode::FAILURE
        }
    }
}

fn categories(name: &str) -> Result<Vec<Category>> {
    Ok(match name {
        "hm3d" => Category::HM3D.to_vec(),
        "mp3d" => Category::MP3D.to_vec(),
        "all" => Category::ALL.to_vec(),
        other => bail!("--categories {other}: expected hm3d, mp3d or all"),
    })
}

/// `--label` is given once per input or not at all.
fn check_labels(label: &[String], inputs: usize, what: &str) -> Result<()> {
    if !label.is_empty() && label.len() != inputs {
        bail!(
            "--label given {} times for {inputs} {what}s: give one per {what} or none",
            label.len()
        );
    }
    Ok(())
}

/// One file's run label and episodes, saying on stderr when a recording was cut short.
fn loaded(f: &Path, label: Option<&str>) -> Result<(String, Vec<EpisodeRow>)> {
    let l = load_file(f, label)?;
    if let Some(cut) = &l.cut {
        warn_cut(f, cut);
    }
    for m in &l.missing {
        eprintln!("zson-analyze: {}: {m}", f.display());
    }
    Ok((l.run, l.rows))
}

fn load_runs(files: &[PathBuf], label: &[String]) -> Result<Vec<(String, Vec<EpisodeRow>)>> {
    check_labels(label, files.len(), "file")?;
    let mut runs = Vec::new();
    for (i, f) in files.iter().enumerate() {
        if !f.is_file() {
            bail!("{}: no such file", f.display());
        }
        runs.push(loaded(f, label.get(i).map(String::as_str))?);
    }
    Ok(runs)
}

fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Clip {
            files,
            goal_encoder,
            houses,
            config,
            categories: cats,
            prompts,
            format,
        } => {
            if format != "table" && format != "json" {
                bail!("--format {format}: expected table or json");
            }
            if prompts != "name" && prompts != "ensemble" {
                bail!("--prompts {prompts}: expected name or ensemble");
            }
            let config = AgentConfig::preset(&config)
                .with_context(|| format!("--config {config}: expected A or B"))?;
            if houses == 0 {
                bail!("--houses 0: expected at least one house");
            }
            let enc = registry::encoder(&goal_encoder)
                .with_context(|| format!("--goal-encoder {goal_encoder}"))?;
            let (mut texts, images) = alignment_set(
                enc.as_ref(),
                &config,
                Split::Val,
                houses,
                &categories(&cats)?,
            )?;
            if prompts == "ensemble" {
                texts = zson::diagnostics::prompt_ensemble(enc.as_ref(), &texts)?;
            }
            let a = alignment(&texts, &images).map_err(|e| anyhow::anyhow!("{e}"))?;
            let visible =
                zson::diagnostics::most_visible(&config, Split::Val, houses, &categories(&cats)?)?;
            let mut per_episode = Vec::new();
            for_each_episode(&files, false, |_, ep| {
                per_episode.extend(episode_similarity(&ep));
                Ok(())
            })?;
            if !files.is_empty() && per_episode.is_empty() {
                bail!(
                    "no step in {} file(s) records a goal similarity (run zson-eval with a --goal-encoder)",
                    files.len()
                );
            }
            if format == "json" {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&serde_json::json!({
                        "encoder": enc.name(), "prompts": prompts, "alignment": a,
                        "most_visible": visible, "episodes": per_episode,
                    }))?
                );
            } else {
                println!("goal encoder {}\n", enc.name());
                print!("{}", a.table());
                println!(
                    "\nthe view's category is its most covered in {:.1}% of the {} views, among \
                     the five most covered in {:.1}%: the image → text top-1 and top-5 of an \
                     encoder that names the most visible object",
                    100.0 * visible.top1,
                    visible.views,
                    100.0 * visible.top5
                );
                if !per_episode.is_empty() {
                    println!();
                    print!("{}", episodes_table(&per_episode));
                }
            }
            Ok(())
        }
        Command::Plot {
            files,
            out,
            label,
            goal_encoder,
            seed,
        } => {
            let runs = load_runs(&files, &label)?;
            let df = episodes(&runs)?;
            if df.height() == 0 {
                bail!("no episodes in {} file(s)", files.len());
            }
            let mcaps: Vec<PathBuf> = files
                .iter()
                .filter(|f| f.extension().and_then(|e| e.to_str()) == Some("mcap"))
                .cloned()
                .collect();
            let enc = match goal_encoder.as_str() {
                "none" => None,
                name => Some(
                    registry::encoder(name).with_context(|| format!("--goal-encoder {name}"))?,
                ),
            };
            let heat = enc.as_deref().map(|e| HeatmapSource {
                encoder: e,
                config: AgentConfig::B,
                houses: 20,
                categories: Category::MP3D.to_vec(),
            });
            let written = plots(&df, &mcaps, &out, heat, seed)?;
            for f in &written {
                println!("wrote {}", f.display());
            }
            Ok(())
        }
        Command::Curves {
            runs,
            out,
            label,
            chain,
        } => {
            check_labels(&label, runs.len(), "run")?;
            let mut named = Vec::new();
            for (i, r) in runs.iter().enumerate() {
                let csv = if r.is_dir() {
                    r.join(zson::train::CURVES_CSV)
                } else {
                    r.clone()
                };
                if !csv.is_file() {
                    bail!(
                        "{}: no such file (expected a curves.csv or a zson-train --out folder)",
                        csv.display()
                    );
                }
                let name = label.get(i).cloned().unwrap_or_else(|| {
                    csv.parent().and_then(|p| p.file_name()).map_or_else(
                        || csv.display().to_string(),
                        |n| n.to_string_lossy().into_owned(),
                    )
                });
                named.push((name, csv));
            }
            for f in training_curves(&named, &out, chain)? {
                println!("wrote {}", f.display());
            }
            Ok(())
        }
        Command::Triage { files, out } => {
            let [md, html] = triage_report(&files, &out)?;
            println!("wrote {} and {}", md.display(), html.display());
            Ok(())
        }
        Command::Rrd { files, out } => {
            let n = mcap_to_rrd(&files, &out)?;
            println!(
                "wrote {} ({n} episodes); open it with: rerun {}",
                out.display(),
                out.display()
            );
            Ok(())
        }
        Command::Failures { files, format } => {
            if format != "table" && format != "json" {
                bail!("--format {format}: expected table or json");
            }
            let mut failures = Vec::new();
            let mut episodes = 0usize;
            for_each_episode(&files, false, |_, ep| {
                episodes += 1;
                failures.extend(zson_analysis::failures::classify(&ep));
                Ok(())
            })?;
            if episodes == 0 {
                bail!("no complete episode in {} file(s)", files.len());
            }
            if format == "json" {
                println!("{}", serde_json::to_string_pretty(&failures)?);
            } else {
                print!("{}", zson_analysis::failures::table(&failures, episodes));
            }
            Ok(())
        }
        Command::Rollouts { files, out } => {
            let mut eps = Vec::new();
            // With images: the map is one.
            for_each_episode(&files, true, |_, ep| {
                eps.push(ep);
                Ok(())
            })?;
            // Rollouts of one episode: the same house, start and goal.
            let mut groups: Vec<Vec<&zson_record::schema::EpisodeRecord>> = Vec::new();
            for ep in &eps {
                let same = |g: &Vec<&zson_record::schema::EpisodeRecord>| {
                    let s = &g[0].start;
                    (s.scene_id.as_str(), s.start_position, s.goal.as_str())
                        == (
                            ep.start.scene_id.as_str(),
                            ep.start.start_position,
                            ep.start.goal.as_str(),
                        )
                };
                match groups.iter_mut().find(|g| same(g)) {
                    Some(g) => g.push(ep),
                    None => groups.push(vec![ep]),
                }
            }
            groups.retain(|g| g.len() > 1);
            if groups.is_empty() {
                bail!(
                    "no episode with several rollouts in {} file(s) (record a zson-eval --rollouts N run)",
                    files.len()
                );
            }
            std::fs::create_dir_all(&out)
                .with_context(|| format!("--out {}: cannot create the folder", out.display()))?;
            for g in &groups {
                let s = &g[0].start;
                let name = format!("{}_ep{}.png", s.scene_id.replace('/', "_"), s.episode_id);
                let path = out.join(&name);
                let png = zson_analysis::triage::rollouts_map(g).with_context(|| {
                    format!(
                        "{} ep {}: the recording has no map",
                        s.scene_id, s.episode_id
                    )
                })?;
                std::fs::write(&path, png)
                    .with_context(|| format!("writing {}", path.display()))?;
                let each: Vec<String> = g
                    .iter()
                    .map(|e| {
                        let v = zson_analysis::openworld::visit(e);
                        format!(
                            "seed {} {}{}",
                            e.start.seed,
                            e.outcome.outcome.map_or("-", zson_sim::task::Outcome::name),
                            v.stop_room.map(|r| format!(" in {r}")).unwrap_or_default()
                        )
                    })
                    .collect();
                println!("wrote {} ({}: {})", path.display(), s.goal, each.join(", "));
            }
            Ok(())
        }
        Command::Openworld { files, format } => {
            if format != "table" && format != "json" {
                bail!("--format {format}: expected table or json");
            }
            let mut eps = Vec::new();
            for_each_episode(&files, false, |_, ep| {
                eps.push(ep);
                Ok(())
            })?;
            let rows = zson_analysis::openworld::study(&eps);
            if rows.is_empty() {
                bail!(
                    "no room-qualified or compound goal in {} file(s) (record a zson-gen objectnav --open-world dataset)",
                    files.len()
                );
            }
            if format == "json" {
                let visits: Vec<_> = eps.iter().map(zson_analysis::openworld::visit).collect();
                println!(
                    "{}",
                    serde_json::to_string_pretty(
                        &serde_json::json!({"goals": rows, "episodes": visits})
                    )?
                );
            } else {
                print!("{}", zson_analysis::openworld::table(&rows));
            }
            Ok(())
        }
        Command::Compare { a, b, format, seed } => {
            if format != "table" && format != "json" {
                bail!("--format {format}: expected table or json");
            }
            let mut runs = Vec::new();
            for f in [&a, &b] {
                if !f.is_file() {
                    bail!("{}: no such file", f.display());
                }
                runs.push(loaded(f, None)?);
            }
            let c = zson_analysis::compare::compare(&runs[0].1, &runs[1].1, seed);
            if c.paired == 0 {
                bail!(
                    "{} and {} share no (task, scene_id, episode_id): nothing to pair",
                    a.display(),
                    b.display()
                );
            }
            if format == "json" {
                println!("{}", serde_json::to_string_pretty(&c)?);
            } else {
                print!("{}", c.table(&runs[0].0, &runs[1].0));
            }
            Ok(())
        }
        Command::Summary {
            files,
            by,
            format,
            label,
            seed,
            intervals,
            seeds,
            out,
        } => {
            let fmt = Format::from_name(&format).with_context(|| {
                format!("--format {format}: expected table, csv, json or markdown")
            })?;
            if !GROUPS.contains(&by.as_str()) {
                bail!("--by {by}: expected one of {}", GROUPS.join(", "));
            }
            let runs = load_runs(&files, &label)?;
            let df = episodes(&runs)?;
            if df.height() == 0 {
                bail!("no episodes in {} file(s)", files.len());
            }
            let resampling = Resampling::from_name(&intervals)
                .with_context(|| format!("--intervals {intervals}: expected cluster or episode"))?;
            let s = summarize(&df, Some(&by), seed, resampling)?;
            let mut text = s.render(fmt);
            if seeds {
                let o = zson_analysis::summary::over_seeds(&df)?;
                text = match fmt {
                    // One JSON object: the summary's, with the seeds beside it.
                    Format::Json => {
                        let mut v = serde_json::to_value(&s)?;
                        v["seeds"] = serde_json::to_value(&o)?;
                        serde_json::to_string_pretty(&v)?
                    }
                    _ => format!("{text}\n{}", o.render(fmt)),
                };
            }
            match out {
                Some(p) => {
                    std::fs::write(&p, text).with_context(|| format!("--out {}", p.display()))?
                }
                None => print!("{text}"),
            }
            Ok(())
        }
    }
}
