//! zson-train: train the SemanticNav policy with PPO (ZSON's recipe) on zson's houses.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use zson::train::{TrainOptions, Trainer, visual_encoder};
use zson_agent::registry;

/// Train ZSON's SemanticNav policy with PPO on ImageNav in the train-split houses (goals are goal
/// images embedded by the goal encoder), or fine-tune it on ObjectNav.
///
/// The run's folder gets checkpoint.zsck (for `zson-eval --agent semnav --checkpoint`),
/// curves.csv and curves.rrd (open with `rerun`), and what --resume needs.
#[derive(Debug, Parser)]
#[command(name = "zson-train", version, about, long_about = None)]
struct Args {
    /// The run's folder.
    #[arg(long, value_name = "DIR", default_value = "recordings/train")]
    out: PathBuf,

    /// Environment steps to train for, in all (a resumed run counts its earlier steps).
    #[arg(long, default_value_t = 2_000_000)]
    steps: u64,

    /// imagenav (the paper's training task, ZSON reward) or objectnav (fine-tuning, text goals).
    #[arg(long, default_value = "imagenav")]
    task: String,

    /// Reward: zson (ImageNav) or objectnav (Habitat's). Default: the task's.
    #[arg(long)]
    reward: Option<String>,

    /// Parallel environments.
    #[arg(long, default_value_t = 16)]
    envs: usize,

    /// Train-split houses to use (of 800).
    #[arg(long, default_value_t = 800)]
    houses: usize,

    /// Seed of houses, episodes, initial weights and every update's randomness.
    #[arg(long, default_value_t = 0)]
    seed: u64,

    /// Visual encoder: small (CPU), resnet9 (ZER), resnet18 or resnet50 (the paper's, GroupNorm).
    #[arg(long, default_value = "small")]
    visual: String,

    /// Side of the square network input (observations are resized to it).
    #[arg(long, default_value_t = 64)]
    image_size: i64,

    /// Goal encoder: zclip (the shipped zson-train-clip checkpoint, from RGB alone), zclip:PATH
    /// (another), clip:PATH (a TorchScript CLIP archive) or concept (zson's CLIP stand-in,
    /// privileged: built from semantic labels).
    #[arg(long, default_value = zson::eval::DEFAULT_GOAL_ENCODER)]
    goal_encoder: String,

    /// Leave out EmbCLIP's input (the goal encoder's embedding of each observation).
    #[arg(long)]
    no_obs_embedding: bool,

    /// With the observation embedding: the side of the grid of patches whose similarities to the
    /// goal go in too, so the policy sees where in the view the goal is (0: none, as in networks
    /// trained before this input existed).
    #[arg(long, default_value_t = 3)]
    patches: i64,

    /// Turn off colour-jitter and random-translation augmentation.
    #[arg(long)]
    no_augment: bool,

    /// Adam's learning rate.
    #[arg(long, default_value_t = 2.25e-4)]
    lr: f64,

    /// Entropy coefficient.
    #[arg(long, default_value_t = 0.01)]
    entropy_coef: f64,

    /// Episode step limit.
    #[arg(long, default_value_t = 500)]
    max_steps: u32,

    /// ImageNav start–goal geodesic distance range in metres, FROM-TO (evaluation uses 1.5-10).
    #[arg(long, default_value = "1.5-10")]
    distance: String,

    /// Environment steps of imitation first: the environments follow the shortest-path oracle
    /// and the policy learns its actions (behaviour cloning, as PIRLNav's first stage); PPO
    /// follows. 0: PPO from the start, as the paper.
    #[arg(long, default_value_t = 0)]
    imitation_steps: u64,

    /// Environment steps after imitation (or at the start of a run from --init) in which only
    /// the critic learns, as PIRLNav warms up the critic before RL fine-tuning.
    #[arg(long, default_value_t = 0)]
    critic_warmup_steps: u64,

    /// Passes over each rollout during imitation (0: PPO's 2; supervised data bears more).
    #[arg(long, default_value_t = 0)]
    imitation_epochs: usize,

    /// DAgger's β during imitation: the share of steps on which the environments follow the
    /// oracle; on the others they follow the policy, labelled with the oracle's action (1: pure
    /// behaviour cloning).
    #[arg(long, default_value_t = 1.0)]
    dagger_beta: f32,

    /// Updates between checkpoints.
    #[arg(long, default_value_t = 25)]
    checkpoint_every: u64,

    /// Start from this checkpoint's weights (e.g. ObjectNav fine-tuning of an ImageNav policy).
    #[arg(long, value_name = "PATH")]
    init: Option<PathBuf>,

    /// Continue the run in --out from its last checkpoint (same options; --steps may grow).
    #[arg(long)]
    resume: bool,
}

fn options(a: &Args) -> Result<TrainOptions> {
    if a.envs == 0 {
        bail!("--envs 0: expected at least one environment");
    }
    if a.steps == 0 {
        bail!("--steps 0: expected a positive number of environment steps");
    }
    if a.houses == 0 || a.houses > 800 {
        bail!("--houses {}: expected 1–800", a.houses);
    }
    if a.max_steps == 0 {
        bail!("--max-steps 0: expected at least one step");
    }
    if !(a.lr > 0.0 && a.lr.is_finite()) {
        bail!("--lr {}: expected a positive number", a.lr);
    }
    if a.image_size < 36 {
        bail!("--image-size {}: expected at least 36", a.image_size);
    }
    if a.out.exists() && !a.out.is_dir() {
        bail!("--out {}: is a file, expected a folder", a.out.display());
    }
    if let Some(i) = &a.init
        && !i.is_file()
    {
        bail!("--init {}: no such file", i.display());
    }
    let enc = registry::encoder(&a.goal_encoder)
        .with_context(|| format!("--goal-encoder {}", a.goal_encoder))?;
    let mut o = TrainOptions::new(a.out.clone(), enc.dim() as i64, &enc.name());
    o.network.goal_encoder_fingerprint = enc.fingerprint();
    o.steps = a.steps;
    o.task = a.task.clone();
    o.reward = a.reward.clone().unwrap_or_else(|| {
        if a.task == "objectnav" {
            "objectnav"
        } else {
            "zson"
        }
        .to_string()
    });
    o.envs = a.envs;
    o.houses = a.houses;
    o.seed = a.seed;
    o.network.visual = visual_encoder(&a.visual)?;
    o.network.image_size = a.image_size;
    o.network.obs_embedding = !a.no_obs_embedding;
    if !(0..=8).contains(&a.patches) {
        bail!("--patches {}: expected 0 to 8", a.patches);
    }
    o.network.patches = if a.no_obs_embedding { 0 } else { a.patches };
    o.augment = !a.no_augment;
    o.lr = a.lr;
    o.entropy_coef = a.entropy_coef;
    o.max_steps = a.max_steps;
    o.distance = parse_range(&a.distance)?;
    o.imitation_steps = a.imitation_steps;
    o.critic_warmup_steps = a.critic_warmup_steps;
    o.imitation_epochs = a.imitation_epochs;
    if !(0.0..=1.0).contains(&a.dagger_beta) {
        bail!(
            "--dagger-beta {}: expected a share from 0 to 1",
            a.dagger_beta
        );
    }
    o.dagger_beta = a.dagger_beta;
    o.checkpoint_every = a.checkpoint_every.max(1);
    o.init = a.init.clone();
    o.resume = a.resume;
    Ok(o)
}

fn parse_range(s: &str) -> Result<(f32, f32)> {
    let bad = || {
        anyhow::anyhow!(
            "--distance {s}: expected FROM-TO in metres with 0 <= FROM < TO, e.g. 1.5-10"
        )
    };
    let (a, b) = s.split_once('-').ok_or_else(bad)?;
    let (a, b): (f32, f32) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if !(a >= 0.0 && b > a && b.is_finite()) {
        return Err(bad());
    }
    Ok((a, b))
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("zson-train: error: {}", zson::report::error_text(&e));
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<()> {
    let opts = options(args)?;
    eprintln!(
        "zson-train: {}; preparing {} environments",
        zson_agent::device::describe(),
        opts.envs
    );
    // What the policy's goal and observation features come from, as the checkpoint records it.
    let privileged =
        registry::privileged_inputs(zson_agent::semnav::NAME, &opts.network.goal_encoder);
    eprintln!(
        "zson-train: goal encoder {} ({}); {}",
        opts.network.goal_encoder,
        opts.network.goal_encoder_fingerprint,
        if privileged.is_empty() {
            "its inputs are a robot's".to_string()
        } else {
            format!("PRIVILEGED: {}", privileged.join("; "))
        }
    );
    let mut t = Trainer::start(opts)?;
    let bar = ProgressBar::new(t.options.steps);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {human_pos}/{human_len} steps  {msg}  (eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(t.ppo.env_steps);
    let start = std::time::Instant::now();
    let first = t.ppo.env_steps;
    while !t.done() {
        let s = t.update()?;
        bar.set_position(s.env_steps);
        let sps = (s.env_steps - first) as f64 / start.elapsed().as_secs_f64().max(1e-9);
        let msg = format!(
            "{sps:.0} steps/s  return {:.2}  success {:.1}%  SPL {:.3}  len {:.0}",
            s.mean_return,
            100.0 * s.success,
            s.spl,
            s.episode_length
        );
        // Without a terminal (nohup, CI logs) the bar is hidden: a line per checkpoint instead.
        if bar.is_hidden() && t.ppo.updates.is_multiple_of(t.options.checkpoint_every) {
            eprintln!(
                "zson-train: update {} at {} steps: {msg}",
                t.ppo.updates, s.env_steps
            );
        }
        bar.set_message(msg);
    }
    bar.finish();
    println!(
        "\ntrained {} environment steps ({} updates, {} episodes); checkpoint {}, curves {} and {}",
        t.ppo.env_steps,
        t.ppo.updates,
        t.ppo.episodes,
        t.options.checkpoint().display(),
        t.options.csv().display(),
        t.options.rrd().display()
    );
    Ok(())
}
