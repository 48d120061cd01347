//! zson-analyze: how good is an agent, from its recordings (episodes.parquet, .mcap).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use zson_analysis::load::{episodes, load_file};
use zson_analysis::summary::{Format, GROUPS, summarize};

/// Analyse zson recordings: metrics with intervals, paired comparisons, the failure taxonomy.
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
        /// episodes.parquet tables and .mcap recordings (shards and runs together).
        #[arg(required = true, value_name = "FILE")]
        files: Vec<PathBuf>,
        /// Group by goal_category, scene_id, config, run, agent or difficulty (geodesic start
        /// distance: <3, 3-5, >=5 m).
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
    /// Two runs paired on (scene_id, episode_id): each metric's difference B − A with a 95%
    /// bootstrap interval and a paired sign-flip test, and the episodes B wins and loses.
    Compare {
        /// Run A (episodes.parquet or .mcap).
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
            eprintln!("zson-analyze: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Failures { files, format } => {
            if format != "table" && format != "json" {
                bail!("--format {format}: expected table or json");
            }
            let mut failures = Vec::new();
            let mut episodes = 0usize;
            for f in &files {
                if f.extension().and_then(|e| e.to_str()) != Some("mcap") {
                    bail!(
                        "{}: expected an .mcap recording (the rules need its steps)",
                        f.display()
                    );
                }
                if !f.is_file() {
                    bail!("{}: no such file", f.display());
                }
                let eps = zson_record::mcap_reader::McapEpisodes::open(f, Default::default())?;
                for ep in eps {
                    let ep = ep?;
                    episodes += 1;
                    failures.extend(zson_analysis::failures::classify(&ep));
                }
            }
            if format == "json" {
                println!("{}", serde_json::to_string_pretty(&failures)?);
            } else {
                print!("{}", zson_analysis::failures::table(&failures, episodes));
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
                runs.push(load_file(f, None)?);
            }
            let c = zson_analysis::compare::compare(&runs[0].1, &runs[1].1, seed);
            if c.paired == 0 {
                bail!(
                    "{} and {} share no (scene_id, episode_id): nothing to pair",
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
            out,
        } => {
            let fmt = Format::from_name(&format).with_context(|| {
                format!("--format {format}: expected table, csv, json or markdown")
            })?;
            if !GROUPS.contains(&by.as_str()) {
                bail!("--by {by}: expected one of {}", GROUPS.join(", "));
            }
            if !label.is_empty() && label.len() != files.len() {
                bail!(
                    "--label given {} times for {} files: give one per file or none",
                    label.len(),
                    files.len()
                );
            }
            let mut runs = Vec::new();
            for (i, f) in files.iter().enumerate() {
                if !f.is_file() {
                    bail!("{}: no such file", f.display());
                }
                runs.push(load_file(f, label.get(i).map(String::as_str))?);
            }
            let df = episodes(&runs)?;
            if df.height() == 0 {
                bail!("no episodes in {} file(s)", files.len());
            }
            let s = summarize(&df, Some(&by), seed)?;
            let text = s.render(fmt);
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
