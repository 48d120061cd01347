//! zson-eval: run an agent over a set of episodes, print how it did, and record every step.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use zson::eval::{self, EvalOptions};
use zson::summary::Summary;
use zson_agent::policy::AGENTS;
use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::dataset::TaskKind;
use zson_sim::generator::Split;

/// Evaluate a navigation agent on zson's generated houses and record every step.
///
/// With no options it evaluates the default agent on the built-in ObjectNav validation set
/// (generated on the fly) and writes to recordings/.
#[derive(Debug, Parser)]
#[command(name = "zson-eval", version, about, long_about = None)]
struct Args {
    /// Episodes from a dataset file (zson-gen's json.gz, Habitat's layout) instead of generated ones.
    #[arg(long, value_name = "PATH")]
    dataset: Option<PathBuf>,

    /// Task of generated episodes: objectnav (text goals) or imagenav (goal poses, 1.5–10 m).
    #[arg(long, default_value = "objectnav")]
    task: String,

    /// Split of generated houses: train (800), val (20) or test (20).
    #[arg(long, default_value = "val")]
    split: String,

    /// Number of episodes, spread over the split's houses in order.
    #[arg(long, default_value_t = 20)]
    episodes: usize,

    /// Agent: random (uniform over the four actions) or oracle (shortest-path follower).
    #[arg(long, default_value = "oracle")]
    agent: String,

    /// Agent configuration: A (1.5 m tall, r 0.1 m, 128×128 RGB) or B (0.88 m, r 0.18 m, 640×480).
    /// Default: B for ObjectNav, A for ImageNav, as in the paper.
    #[arg(long)]
    config: Option<String>,

    /// Goal categories: hm3d (the six of HM3D), mp3d (21) or all (25).
    #[arg(long, default_value = "hm3d")]
    categories: String,

    /// Run seed: episodes and agents' random choices derive from it.
    #[arg(long, default_value_t = 0)]
    seed: u64,

    /// Step limit per episode.
    #[arg(long, default_value_t = 500)]
    max_steps: u32,

    /// Write a rerun recording (one recording per episode) to this .rrd file.
    #[arg(long, value_name = "OUT.rrd")]
    record: Option<PathBuf>,

    /// JPEG quality of recorded RGB frames (1–100).
    #[arg(long, default_value_t = 85)]
    jpeg_quality: u8,

    /// Folder for summary.json.
    #[arg(long, value_name = "DIR", default_value = "recordings")]
    out: PathBuf,
}

fn options(a: &Args) -> Result<EvalOptions> {
    let split = Split::from_name(&a.split)
        .with_context(|| format!("--split {}: expected train, val or test", a.split))?;
    let task = TaskKind::from_name(&a.task)
        .with_context(|| format!("--task {}: expected objectnav or imagenav", a.task))?;
    let config = match &a.config {
        Some(c) => {
            AgentConfig::preset(c).with_context(|| format!("--config {c}: expected A or B"))?
        }
        None if task == TaskKind::ImageNav => AgentConfig::A,
        None => AgentConfig::B,
    };
    if !AGENTS.contains(&a.agent.as_str()) {
        bail!(
            "--agent {}: unknown agent (expected one of {})",
            a.agent,
            AGENTS.join(", ")
        );
    }
    let categories = match a.categories.as_str() {
        "hm3d" => Category::HM3D.to_vec(),
        "mp3d" => Category::MP3D.to_vec(),
        "all" => Category::ALL.to_vec(),
        other => bail!("--categories {other}: expected hm3d, mp3d or all"),
    };
    if a.episodes == 0 {
        bail!("--episodes 0: expected at least one episode");
    }
    if !(1..=100).contains(&a.jpeg_quality) {
        bail!("--jpeg-quality {}: expected 1–100", a.jpeg_quality);
    }
    if a.max_steps == 0 {
        bail!("--max-steps 0: expected at least one step");
    }
    if let Some(r) = &a.record
        && r.extension().and_then(|e| e.to_str()) != Some("rrd")
    {
        bail!("--record {}: expected a path ending in .rrd", r.display());
    }
    if let Some(d) = &a.dataset
        && !d.is_file()
    {
        bail!("--dataset {}: no such file", d.display());
    }
    Ok(EvalOptions {
        dataset: a.dataset.clone(),
        task,
        split,
        episodes: a.episodes,
        agent: a.agent.clone(),
        config,
        seed: a.seed,
        max_steps: a.max_steps,
        record: a.record.clone(),
        jpeg_quality: a.jpeg_quality,
        categories,
    })
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("zson-eval: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<()> {
    let opts = options(args)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("--out {}: cannot create the folder", args.out.display()))?;
    let summary_path = args.out.join("summary.json");
    let bar = ProgressBar::new(opts.episodes as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} episodes  {msg}  (eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message("generating episodes");
    let start = std::time::Instant::now();
    let mut steps = 0u64;
    let results = eval::run(&opts, |done, total, res| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        steps += u64::from(res.last().map_or(0, |r| r.outcome.num_steps));
        let n = res.len() as f32;
        let sr = res.iter().map(|r| r.outcome.success).sum::<f32>() / n;
        let spl = res.iter().map(|r| r.outcome.spl).sum::<f32>() / n;
        let sps = steps as f64 / start.elapsed().as_secs_f64().max(1e-9);
        bar.set_message(format!(
            "SR {:.1}%  SPL {:.3}  {:.0} steps/s",
            100.0 * sr,
            spl,
            sps
        ));
    })?;
    bar.finish();
    let rows: Vec<(String, _)> = results
        .iter()
        .map(|r| (r.category.clone(), r.outcome.clone()))
        .collect();
    let summary = Summary::new(&rows);
    let source = match &opts.dataset {
        Some(d) => d.display().to_string(),
        None => format!("the {} split", opts.split.name()),
    };
    println!(
        "\n{} on {} episodes of {source} (configuration {}, seed {}):\n",
        opts.agent,
        results.len(),
        opts.config.name,
        opts.seed
    );
    print!("{}", summary.table());
    let json = serde_json::json!({
        "agent": opts.agent, "task": opts.task.name(), "dataset": opts.dataset, "split": opts.split.name(), "config": opts.config.name,
        "seed": opts.seed, "episodes": results.len(), "overall": summary.overall, "by_category": summary.by_category,
    });
    let tmp = summary_path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &summary_path)
        .with_context(|| format!("writing {}", summary_path.display()))?;
    println!("\nwrote {}", summary_path.display());
    if let Some(r) = &opts.record {
        let viewer = zson_record::tools::PythonEnv::locate().bin("rerun");
        println!(
            "wrote {} — open it with: {} {}",
            r.display(),
            viewer.display(),
            r.display()
        );
    }
    Ok(())
}
