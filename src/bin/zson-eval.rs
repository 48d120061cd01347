//! zson-eval: run an agent over a set of episodes, print how it did, and record every step.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use zson::eval::{self, EvalOptions};
use zson::summary::Summary;
use zson_agent::registry::AGENTS;
use zson_record::rrd::Footer;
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
    /// Episodes from a dataset file (zson-gen's json.gz, Habitat's layout), or a built-in set
    /// by name, generated on the fly: objectnav-val, objectnav-test, objectnav-train,
    /// imagenav-val, imagenav-test, imagenav-train (the same as --task and --split).
    #[arg(long, value_name = "PATH|NAME")]
    dataset: Option<PathBuf>,

    /// With a --dataset file: read each house from its scene file under DIR (the dataset's
    /// scene_id is the path there; zson-gen --scenes-dir writes them) instead of rebuilding it
    /// from its id.
    #[arg(long, value_name = "DIR")]
    scenes_dir: Option<PathBuf>,

    /// Task of generated episodes: objectnav (text goals) or imagenav (goal poses, 1.5–10 m).
    #[arg(long, default_value = "objectnav")]
    task: String,

    /// Split of generated houses: train (800), val (20) or test (20).
    #[arg(long, default_value = "val")]
    split: String,

    /// Number of episodes, spread over the split's houses in order.
    #[arg(long, default_value_t = eval::DEFAULT_EPISODES)]
    episodes: usize,

    /// Agent: random (uniform over the four actions), oracle (shortest-path follower), frontier
    /// (CoW-style zero-shot explorer: depth map, frontiers, goal-encoder localisation) or semnav
    /// (ZSON's SemanticNav network; the shipped checkpoint unless --checkpoint).
    #[arg(long, default_value = eval::DEFAULT_AGENT)]
    agent: String,

    /// The semnav policy's checkpoint (a zson-train checkpoint file; default: the one shipped in
    /// checkpoints/semnav.zsck).
    #[arg(long, value_name = "PATH")]
    checkpoint: Option<PathBuf>,

    /// semnav: take the most likely action at every step instead of sampling from the policy
    /// (the paper samples); recorded as agent `semnav-argmax`.
    #[arg(long)]
    argmax: bool,

    /// frontier: the cosine a view patch must reach with the goal to localise it (default 0.25
    /// with concept, 0.35 with a learned encoder).
    #[arg(long, value_name = "COSINE")]
    frontier_threshold: Option<f32>,

    /// frontier: how much a patch's cosine with the goal must exceed its cosine with every other
    /// object and room name (default: off with concept, 0.04 with a learned encoder).
    #[arg(long, value_name = "COSINE")]
    frontier_label_margin: Option<f32>,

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

    /// Evaluate every episode under this many seeds (--seed, --seed + 1, …; the episodes stay
    /// --seed's), as the paper reports the mean of 3 runs; each further seed's episodes are
    /// recorded as `<id>-s<seed>`, and the summary adds mean ± std over the seeds.
    #[arg(long, visible_alias = "rollouts", default_value_t = 1)]
    seeds: usize,

    /// Step limit per episode.
    #[arg(long, default_value_t = eval::DEFAULT_MAX_STEPS)]
    max_steps: u32,

    /// Worker threads (results and files are the same for any number).
    #[arg(long, default_value_t = default_threads())]
    threads: usize,

    /// Run shard K of N (0-based, K < N): a contiguous block of the episode list, for batch jobs.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,

    /// Continue an interrupted run from its files (same options): completed episodes are kept.
    #[arg(long)]
    resume: bool,

    /// Write a rerun recording (one recording per episode) to this .rrd file.
    #[arg(long, value_name = "OUT.rrd")]
    record: Option<PathBuf>,

    /// Leave rerun's footer out of the .rrd: the manifests (one per episode, about 37 KB each)
    /// that let a Rerun server or catalog fetch chunks without reading the file. The viewer does
    /// not need them; `rerun rrd verify` then needs --check-footers=false.
    #[arg(long, requires = "record")]
    no_rrd_footer: bool,

    /// Write an MCAP recording (Foxglove schemas) to this .mcap file.
    #[arg(long, value_name = "OUT.mcap")]
    mcap: Option<PathBuf>,

    /// JPEG quality of recorded RGB frames (1–100).
    #[arg(long, default_value_t = eval::DEFAULT_JPEG_QUALITY)]
    jpeg_quality: u8,

    /// Record RGB frames raw instead of as JPEG.
    #[arg(long)]
    raw_rgb: bool,

    /// Record depth images too.
    #[arg(long)]
    depth: bool,

    /// Goal encoder the agent works with, and whose goal embedding and goal–view similarity are
    /// recorded: zclip (the shipped zson-train-clip checkpoint, from RGB alone), zclip:PATH
    /// (another such checkpoint), clip:PATH (a TorchScript CLIP archive such as OpenAI's RN50.pt),
    /// concept (zson's CLIP stand-in, privileged: built from semantic labels) or none.
    #[arg(long, default_value = eval::DEFAULT_GOAL_ENCODER)]
    goal_encoder: String,

    /// Folder for episodes.parquet and summary.json. While the run goes the table is the
    /// dataset folder episodes.parts (one part file per 64 episodes, read by polars, pyarrow,
    /// pandas and zson-analyze as one table), compacted into episodes.parquet at the end.
    #[arg(long, value_name = "DIR", default_value = "recordings")]
    out: PathBuf,
}

/// Each seed's overall means, and their mean ± std over the seeds (the paper's report).
#[derive(serde::Serialize)]
struct OverSeeds {
    /// The seeds, in order.
    seeds: Vec<u64>,
    /// Each seed's overall means.
    per_seed: Vec<zson::summary::Row>,
    /// Mean and standard deviation over the seeds of SR, SPL and SoftSPL.
    success: [f64; 2],
    spl: [f64; 2],
    soft_spl: [f64; 2],
}

impl OverSeeds {
    fn line(&self) -> String {
        format!(
            "over {} seeds (mean ± std): SR {:.1} ± {:.1}%, SPL {:.3} ± {:.3}, SoftSPL {:.3} ± {:.3}",
            self.seeds.len(),
            100.0 * self.success[0],
            100.0 * self.success[1],
            self.spl[0],
            self.spl[1],
            self.soft_spl[0],
            self.soft_spl[1]
        )
    }
}

fn over_seeds(results: &[eval::EpisodeResult]) -> OverSeeds {
    let mut seeds: Vec<u64> = results.iter().map(|r| r.seed).collect();
    seeds.sort_unstable();
    seeds.dedup();
    let per_seed: Vec<zson::summary::Row> = seeds
        .iter()
        .map(|s| {
            zson::summary::Row::of(results.iter().filter(|r| r.seed == *s).map(|r| &r.outcome))
        })
        .collect();
    let stat = |f: fn(&zson::summary::Row) -> f64| {
        let (m, s) = zson_analysis::stats::mean_std(&per_seed.iter().map(f).collect::<Vec<_>>());
        [m, s]
    };
    OverSeeds {
        success: stat(|r| r.success),
        spl: stat(|r| r.spl),
        soft_spl: stat(|r| r.soft_spl),
        seeds,
        per_seed,
    }
}

fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || anyhow::anyhow!("--shard {s}: expected K/N with 0 <= K < N, e.g. 0/4");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || k >= n {
        return Err(bad());
    }
    Ok((k, n))
}

/// Refuses an output file that cannot be written, before any episode runs.
fn check_writable(path: &Path, flag: &str, ext: &str) -> Result<()> {
    if path.extension().and_then(|e| e.to_str()) != Some(ext) {
        bail!(
            "{flag} {}: expected a path ending in .{ext}",
            path.display()
        );
    }
    if path.is_dir() {
        bail!("{flag} {}: is a folder, expected a file", path.display());
    }
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    check_folder(dir, flag, path)?;
    if path.exists() {
        // Opened without truncating: a file that cannot be replaced is refused untouched.
        std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .with_context(|| format!("{flag} {}: cannot be written", path.display()))?;
    }
    Ok(())
}

/// Refuses `dir` (the folder of `named`, given to `flag`) unless files can be made there, or
/// in its nearest existing folder when it is still to be made.
fn check_folder(dir: &Path, flag: &str, named: &Path) -> Result<()> {
    let mut existing = dir;
    while !existing.exists() {
        existing = existing
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
    }
    if !existing.is_dir() {
        bail!(
            "{flag} {}: {} is a file, expected a folder",
            named.display(),
            existing.display()
        );
    }
    can_create_in(existing).with_context(|| {
        format!(
            "{flag} {}: cannot write in the folder {}",
            named.display(),
            existing.display()
        )
    })
}

/// Makes a file in `dir` and removes it. Permission bits alone say too little: root passes them,
/// and read-only mounts and kernel file systems (`/proc`, `/sys`) refuse whatever they say.
fn can_create_in(dir: &Path) -> std::io::Result<()> {
    // Another name when one is taken: a probe left by a killed run must not block the folder.
    let mut taken = None;
    for n in 0..100 {
        let probe = dir.join(format!(".zson-eval-probe-{}-{n}", std::process::id()));
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&probe)
        {
            Ok(_) => {
                // The file could be made, which is what the run needs; failing to remove it
                // again leaves an empty file, not a reason to refuse the run.
                let _ = std::fs::remove_file(&probe);
                return Ok(());
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => taken = Some(e),
            Err(e) => return Err(e),
        }
    }
    Err(taken.unwrap_or_else(|| std::io::Error::other("no probe name was free")))
}

/// A built-in dataset name: `<task>-<split>`.
fn builtin_dataset(name: &str) -> Option<(TaskKind, Split)> {
    let (t, s) = name.split_once('-')?;
    Some((TaskKind::from_name(t)?, Split::from_name(s)?))
}

fn options(a: &Args) -> Result<EvalOptions> {
    let mut split = Split::from_name(&a.split)
        .with_context(|| format!("--split {}: expected train, val or test", a.split))?;
    let mut task = TaskKind::from_name(&a.task)
        .with_context(|| format!("--task {}: expected objectnav or imagenav", a.task))?;
    let mut dataset = a.dataset.clone();
    if let Some(d) = &a.dataset
        && !d.exists()
        && let Some((t, s)) = d.to_str().and_then(builtin_dataset)
    {
        (task, split) = (t, s);
        dataset = None;
    }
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
    if let Some(r) = &a.record {
        check_writable(r, "--record", "rrd")?;
    }
    if let Some(m) = &a.mcap {
        check_writable(m, "--mcap", "mcap")?;
    }
    // Also refuses an --out that is a file.
    check_folder(&a.out, "--out", &a.out)?;
    if a.argmax && a.agent != "semnav" {
        bail!(
            "--argmax: only --agent semnav takes it (got --agent {})",
            a.agent
        );
    }
    for (flag, v) in [
        ("--frontier-threshold", a.frontier_threshold),
        ("--frontier-label-margin", a.frontier_label_margin),
    ] {
        if let Some(v) = v {
            if a.agent != "frontier" {
                bail!(
                    "{flag}: only --agent frontier takes it (got --agent {})",
                    a.agent
                );
            }
            if !(-1.0..=2.0).contains(&v) {
                bail!("{flag} {v}: expected a cosine difference between -1 and 2");
            }
        }
    }
    if a.threads == 0 {
        bail!("--threads 0: expected at least one thread");
    }
    if a.seeds == 0 {
        bail!("--seeds 0: expected at least one seed");
    }
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    if let Some(c) = &a.checkpoint {
        if a.agent != "semnav" {
            bail!(
                "--checkpoint {}: only --agent semnav takes a checkpoint",
                c.display()
            );
        }
        if !c.is_file() {
            bail!("--checkpoint {}: no such file", c.display());
        }
    }
    let goal_encoder = match a.goal_encoder.as_str() {
        "none" => None,
        // Loaded once, by the run, before any file is created: a bad archive fails there.
        name if zson_agent::registry::is_encoder_name(name) => Some(name.to_string()),
        name => bail!(
            "--goal-encoder {name}: expected {}, or none",
            zson_agent::registry::ENCODERS
        ),
    };
    if let Some(d) = &dataset
        && !d.is_file()
    {
        bail!(
            "--dataset {}: no such file, nor a built-in set (objectnav-val, objectnav-test, objectnav-train, imagenav-val, imagenav-test, imagenav-train)",
            d.display()
        );
    }
    if let Some(s) = &a.scenes_dir {
        if dataset.is_none() {
            bail!(
                "--scenes-dir {}: needs a --dataset file (generated houses are built from their ids)",
                s.display()
            );
        }
        if !s.is_dir() {
            bail!("--scenes-dir {}: no such folder", s.display());
        }
    }
    Ok(EvalOptions {
        dataset,
        scenes_dir: a.scenes_dir.clone(),
        task,
        split,
        episodes: a.episodes,
        agent: a.agent.clone(),
        config,
        seed: a.seed,
        seeds: a.seeds,
        max_steps: a.max_steps,
        threads: a.threads,
        shard,
        resume: a.resume,
        record: a.record.clone(),
        rrd_footer: if a.no_rrd_footer {
            Footer::Omitted
        } else {
            Footer::Written
        },
        mcap: a.mcap.clone(),
        out: Some(a.out.clone()),
        jpeg_quality: a.jpeg_quality,
        raw_rgb: a.raw_rgb,
        depth: a.depth,
        goal_encoder,
        argmax: a.argmax,
        frontier: zson_agent::registry::FrontierLocalisation {
            threshold: a.frontier_threshold,
            label_margin: a.frontier_label_margin,
        },
        checkpoint: a.checkpoint.clone(),
        categories,
    })
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("zson-eval: error: {}", zson::report::error_text(&e));
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<()> {
    let opts = options(args)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("--out {}: cannot create the folder", args.out.display()))?;
    let summary_path = args.out.join("summary.json");
    // A summary left from an earlier run would look like this run's until it ends.
    if summary_path.exists() {
        std::fs::remove_file(&summary_path)
            .with_context(|| format!("removing the old {}", summary_path.display()))?;
    }
    let bar = ProgressBar::new(opts.episodes as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} episodes  {msg}  (eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message("generating episodes");
    let mut steps = 0u64;
    let results = eval::run(&opts, |p| {
        let (done, total, res) = (p.done(), p.total, p.results);
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        if done == p.resumed {
            // Episodes carried over by --resume are not this process's work, nor its pace.
            bar.reset_eta();
        } else {
            steps += u64::from(res.last().map_or(0, |r| r.outcome.num_steps));
        }
        let n = res.len() as f32;
        let sr = res.iter().map(|r| r.outcome.success).sum::<f32>() / n;
        let spl = res.iter().map(|r| r.outcome.spl).sum::<f32>() / n;
        let elapsed = p.running_since.elapsed();
        let sps = steps as f64 / elapsed.as_secs_f64().max(1e-9);
        let msg = format!("SR {:.1}%  SPL {:.3}  {:.0} steps/s", 100.0 * sr, spl, sps);
        // Without a terminal (nohup, batch jobs) the bar is hidden: a line every tenth of the run.
        if bar.is_hidden() && (done % total.div_ceil(10).max(1) == 0 || done == total) {
            // Time left at this process's pace so far.
            let left = (done > p.resumed).then(|| {
                let each = elapsed / (done - p.resumed) as u32;
                format!(
                    "  ({} left)",
                    indicatif::HumanDuration(each * (total - done) as u32)
                )
            });
            eprintln!(
                "zson-eval: {done}/{total} episodes  {msg}{}",
                left.unwrap_or_default()
            );
        }
        bar.set_message(msg);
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
    let privileged = opts.privileged();
    if privileged.is_empty() {
        println!("inputs: not privileged (a real robot's)\n");
    } else {
        println!("inputs: PRIVILEGED: {}\n", privileged.join("; "));
    }
    print!("{}", summary.table());
    let over_seeds = (opts.seeds > 1).then(|| over_seeds(&results));
    if let Some(s) = &over_seeds {
        println!("\n{}", s.line());
    }
    let mut json = serde_json::json!({
        "agent": opts.agent_label(), "goal_encoder": opts.goal_encoder, "privileged": privileged, "checkpoint": opts.semnav_checkpoint(), "task": opts.task.name(), "dataset": opts.dataset, "split": opts.split.name(), "config": opts.config.name,
        "seed": opts.seed, "shard": opts.shard.map(|(k, n)| format!("{k}/{n}")), "episodes": results.len(), "overall": summary.overall, "by_category": summary.by_category,
    });
    if let Some(s) = &over_seeds {
        json["seeds"] = serde_json::to_value(s)?;
    }
    let tmp = summary_path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &summary_path)
        .with_context(|| format!("writing {}", summary_path.display()))?;
    println!("\nwrote {}", summary_path.display());
    if let Some(t) = opts.table_path() {
        println!(
            "wrote {} (one row per episode; polars, pandas or the notebooks read it)",
            t.display()
        );
    }
    let env = zson_record::tools::PythonEnv::locate();
    if let Some(r) = &opts.record {
        println!(
            "wrote {} — open it in the rerun viewer: {} {}",
            r.display(),
            env.bin("rerun").display(),
            r.display()
        );
    }
    if let Some(m) = &opts.mcap {
        println!(
            "wrote {} — open it in Foxglove (app.foxglove.dev, Open local file); for the rerun viewer with zson's layout: ./zson analyze rrd {} --out {}",
            m.display(),
            m.display(),
            m.with_extension("rrd").display()
        );
    }
    Ok(())
}
