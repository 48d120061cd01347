//! `--resume`: continue an interrupted run from its files.
//!
//! The episode table lists the episodes that every file holds (it is written last, after each
//! episode). Each recording is moved aside to `<file>.resume` and copied back, unchanged, up to
//! that many episodes; the run then goes on with the rest. A run killed while resuming leaves the
//! `.resume` copy, which the next `--resume` starts from, so nothing recorded is ever lost.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use zson_record::table;

use super::options::EvalOptions;
use super::plan::Planned;
use super::sinks::{EpisodeResult, RunSinks, Sinks};

/// Where a recording waits while it is copied back.
fn aside(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".resume");
    PathBuf::from(s)
}

/// Moves `path` aside (unless an earlier resume already did) and returns the source to copy.
fn move_aside(path: &Path, flag: &str) -> Result<PathBuf> {
    let src = aside(path);
    if !src.exists() {
        std::fs::rename(path, &src).with_context(|| {
            format!(
                "{flag} {}: cannot resume: the file of the interrupted run is missing",
                path.display()
            )
        })?;
    }
    Ok(src)
}

/// Refuses to resume with options other than those the interrupted run kept in its table
/// (`recorded`), naming each that differs: the finished files must be those of one run. An
/// option the recorded ones lack came after that table was written, and is not held against it.
fn check_same_options(
    recorded: &str,
    now: &BTreeMap<&'static str, serde_json::Value>,
    table: &Path,
) -> Result<()> {
    let then: BTreeMap<String, serde_json::Value> =
        serde_json::from_str(recorded).with_context(|| {
            format!(
                "--resume: {}: its run's options are not a JSON object",
                table.display()
            )
        })?;
    let show = |v: Option<&serde_json::Value>| match v {
        None | Some(serde_json::Value::Null) => "none".to_string(),
        Some(serde_json::Value::String(s)) => s.clone(),
        Some(v) => v.to_string(),
    };
    let differ: Vec<String> = then
        .iter()
        .filter(|(k, v)| now.get(k.as_str()) != Some(*v))
        .map(|(k, v)| {
            format!(
                "--{k} {} then, {} now",
                show(Some(v)),
                show(now.get(k.as_str()))
            )
        })
        .collect();
    if !differ.is_empty() {
        bail!(
            "--resume: {} was written by a run with other options ({}); pass the options of the interrupted run",
            table.display(),
            differ.join("; ")
        );
    }
    Ok(())
}

/// Opens the sinks of an interrupted run with its completed episodes copied over.
pub fn resume(opts: &EvalOptions, plan: &[Planned]) -> Result<RunSinks> {
    let Some(table_path) = opts.table_path() else {
        bail!("--resume needs the run's --out folder (its episodes.parquet lists what is done)");
    };
    if !table::table_exists(&table_path) {
        // Nothing was completed (or the run never started): start from the beginning.
        return Ok(RunSinks {
            inner: Sinks::create(opts)?,
            done: Vec::new(),
        });
    }
    let (rows, recorded) = table::read_table_and_run(&table_path)
        .with_context(|| format!("--resume: reading {}", table_path.display()))?;
    // Tables written before the options were kept have none: their rows are checked below.
    if let Some(recorded) = recorded {
        check_same_options(&recorded, &opts.run_options(), &table_path)?;
    }
    if rows.len() > plan.len() {
        bail!(
            "--resume: {} lists {} episodes but this run has {}: the options differ from the interrupted run's",
            table_path.display(),
            rows.len(),
            plan.len()
        );
    }
    for (row, p) in rows.iter().zip(plan) {
        let same = row.run_index == p.run_index as u64
            && row.scene_id == p.episode.scene_id
            && row.episode_id == p.episode.episode_id
            && row.agent == opts.agent_label()
            && row.config == opts.config.name
            && row.seed == p.seed;
        if !same {
            bail!(
                "--resume: {} was written by a different run (episode {} of {}, agent {}, configuration {}, seed {}); \
                 pass the options of the interrupted run",
                table_path.display(),
                row.episode_id,
                row.scene_id,
                row.agent,
                row.config,
                row.seed
            );
        }
    }
    let n = rows.len();
    let sources: Vec<(PathBuf, &str)> = [(&opts.record, "--record"), (&opts.mcap, "--mcap")]
        .into_iter()
        .filter_map(|(p, flag)| p.as_ref().map(|p| (p.clone(), flag)))
        .collect();
    let mut moved = Vec::new();
    for (p, flag) in &sources {
        moved.push(move_aside(p, flag)?);
    }
    let mut sinks = Sinks::reopen(opts)?;
    let want: Vec<(String, String)> = rows
        .iter()
        .map(|r| (r.scene_id.clone(), r.episode_id.clone()))
        .collect();
    for ((p, flag), src) in sources.iter().zip(&moved) {
        let got: Vec<(String, String)> = if *flag == "--record" {
            let w = sinks.rrd_mut().context("rrd writer")?;
            zson_record::rrd::copy_episodes(src, w, n)?
                .into_iter()
                .map(|id| match id.rsplit_once('/') {
                    Some((s, e)) => (s.to_string(), e.to_string()),
                    None => (id, String::new()),
                })
                .collect()
        } else {
            let w = sinks.mcap_mut().context("mcap writer")?;
            zson_record::mcap::copy_episodes(src, w, n)?
        };
        if got != want {
            bail!(
                "{flag} {}: cannot resume: it holds {} of the {n} episodes the table lists (or others)",
                p.display(),
                got.len()
            );
        }
    }
    for src in &moved {
        std::fs::remove_file(src).with_context(|| format!("removing {}", src.display()))?;
    }
    let done = rows
        .iter()
        .map(|r| EpisodeResult {
            run_index: r.run_index as usize,
            category: r.goal_category.clone().unwrap_or_else(|| r.task.clone()),
            seed: r.seed,
            outcome: r.outcome.clone(),
        })
        .collect();
    sinks.set_rows(rows)?;
    Ok(RunSinks { inner: sinks, done })
}

/// Fresh files, or with `--resume` the files of an interrupted run with its completed episodes
/// carried over.
pub fn create_or_resume(opts: &EvalOptions, plan: &[Planned]) -> Result<RunSinks> {
    if opts.resume {
        resume(opts, plan)
    } else {
        Ok(RunSinks {
            inner: Sinks::create(opts)?,
            done: Vec::new(),
        })
    }
}
