//! `zson-train`'s run: PPO on the vectorised environments, with checkpoints that resume exactly
//! and training curves in a CSV and a rerun recording.
//!
//! A run's folder holds:
//! - `checkpoint.zsck`: the policy (a SemanticNav checkpoint that `zson-eval --checkpoint` takes),
//! - `trainer.zstr`: what a resume needs besides the weights (options, counters, environment
//!   cursors, the optimizer's moments),
//! - `curves.csv`: one row per update; `curves.rrd`: the same as rerun time series.
//!
//! Every checkpoint ends the running episodes and starts fresh ones (see
//! [`zson_agent::ppo::Ppo::restart_episodes`]), so the saved state holds no half-run episode and
//! a resumed run repeats the uninterrupted one update for update.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use tch::{Device, Tensor, nn};
use zson_agent::encoder::GoalEncoder;
use zson_agent::framed;
use zson_agent::ppo::{Ppo, PpoConfig, STOP_BIAS, UpdateStats};
use zson_agent::registry;
use zson_agent::semnav::{self, SemNavConfig, SemNavNet, VisualEncoder};
use zson_agent::vecenv::{TrainSetup, VecEnv};
use zson_record::rrd::{Footer, RrdWriter};
use zson_sim::category::Category;
use zson_sim::dataset::TaskKind;
use zson_sim::generator::Split;
use zson_sim::motion::Action;
use zson_sim::reward::RewardKind;

/// What a training run does; everything but `steps` and `resume` must match on a resume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    /// The run's folder.
    pub out: PathBuf,
    /// "imagenav" (the paper's) or "objectnav" (fine-tuning).
    pub task: String,
    /// Train-split houses used.
    pub houses: usize,
    /// Parallel environments.
    pub envs: usize,
    /// Environment steps to train for (in all).
    #[serde(skip)]
    pub steps: u64,
    /// Seed of houses, episodes, initial weights and every update's randomness.
    pub seed: u64,
    /// The network.
    pub network: SemNavConfig,
    /// Start from this checkpoint's weights (fine-tuning) instead of random ones.
    pub init: Option<PathBuf>,
    /// "zson" or "objectnav".
    pub reward: String,
    /// Colour jitter and random translation.
    pub augment: bool,
    /// Learning rate.
    pub lr: f64,
    /// Entropy coefficient.
    pub entropy_coef: f64,
    /// Episode step limit.
    pub max_steps: u32,
    /// ImageNav start–goal geodesic distances, metres (from, to).
    pub distance: (f32, f32),
    /// Environment steps of imitation (behaviour cloning of the shortest-path oracle) before
    /// PPO; 0: PPO from the start, as the paper.
    #[serde(default)]
    pub imitation_steps: u64,
    /// Environment steps after imitation (or from the start, with `init`) in which only the
    /// critic learns.
    #[serde(default)]
    pub critic_warmup_steps: u64,
    /// Passes over each rollout during imitation (0: PPO's 2).
    #[serde(default)]
    pub imitation_epochs: usize,
    /// DAgger's β: the share of imitation steps that follow the oracle (1: pure cloning).
    #[serde(default = "one")]
    pub dagger_beta: f32,
    /// Updates between checkpoints.
    pub checkpoint_every: u64,
    /// Distinct episodes a house.
    pub episodes_per_house: usize,
    /// Passes over a house's episodes before an environment moves on.
    pub passes: usize,
    /// Continue from the folder's checkpoint.
    #[serde(skip)]
    pub resume: bool,
}

impl TrainOptions {
    /// The defaults of `zson-train` for `out`.
    pub fn new(out: PathBuf, goal_dim: i64, goal_encoder: &str) -> Self {
        let d = TrainSetup::imagenav_default(0);
        Self {
            out,
            task: "imagenav".into(),
            houses: d.houses,
            envs: 16,
            steps: 2_000_000,
            seed: 0,
            network: SemNavConfig::cpu(goal_dim, goal_encoder),
            init: None,
            reward: "zson".into(),
            augment: true,
            lr: PpoConfig::default().adam.lr,
            entropy_coef: PpoConfig::default().entropy_coef,
            max_steps: d.max_steps,
            distance: d.distance,
            imitation_steps: 0,
            critic_warmup_steps: 0,
            imitation_epochs: 0,
            dagger_beta: 1.0,
            checkpoint_every: 25,
            episodes_per_house: d.episodes_per_house,
            passes: d.passes,
            resume: false,
        }
    }

    /// The checkpoint file.
    pub fn checkpoint(&self) -> PathBuf {
        self.out.join("checkpoint.zsck")
    }

    fn trainer(&self) -> PathBuf {
        self.out.join("trainer.zstr")
    }

    /// The curves CSV.
    pub fn csv(&self) -> PathBuf {
        self.out.join(CURVES_CSV)
    }

    /// The curves recording.
    pub fn rrd(&self) -> PathBuf {
        self.out.join("curves.rrd")
    }

    fn setup(&self) -> Result<TrainSetup> {
        let task = TaskKind::from_name(&self.task)
            .with_context(|| format!("--task {}: expected imagenav or objectnav", self.task))?;
        let reward = match self.reward.as_str() {
            "zson" => RewardKind::Zson { angle_radius: 1.0 },
            "objectnav" => RewardKind::ObjectNav,
            r => bail!("--reward {r}: expected zson or objectnav"),
        };
        Ok(TrainSetup {
            task,
            split: Split::Train,
            houses: self.houses,
            episodes_per_house: self.episodes_per_house,
            passes: self.passes,
            reward,
            max_steps: self.max_steps,
            distance: self.distance,
            categories: Category::HM3D.to_vec(),
            seed: self.seed,
            obs_embedding: self.network.obs_embedding,
            patches: self.network.patches.max(0) as usize,
            goal_cache: Some(self.out.join("goal_cache")),
            ..TrainSetup::imagenav_default(self.seed)
        })
    }

    fn ppo(&self) -> PpoConfig {
        let mut c = PpoConfig::default();
        c.adam.lr = self.lr;
        c.entropy_coef = self.entropy_coef;
        if !self.augment {
            c.augment = None;
        }
        c
    }
}

fn one() -> f32 {
    1.0
}

/// The trainer file's header.
#[derive(Debug, Serialize, Deserialize)]
struct TrainerState {
    options: TrainOptions,
    updates: u64,
    env_steps: u64,
    episodes: u64,
    adam_steps: i64,
    cursors: Vec<u64>,
    recent: Vec<(f32, bool, f32, u32)>,
}

const TRAINER_MAGIC: &[u8; 8] = b"ZSONTRNR";
const TRAINER_FORMAT: u32 = 1;

/// The name of a run's curves CSV in its `--out` folder.
pub const CURVES_CSV: &str = "curves.csv";

/// The CSV's columns, in order (one definition for the header, the rows and the recording).
pub const CURVE_COLUMNS: [&str; 14] = [
    "update",
    "env_steps",
    "mean_return",
    "success",
    "spl",
    "episode_length",
    "episodes",
    "policy_loss",
    "value_loss",
    "entropy",
    "approx_kl",
    "clip_fraction",
    "grad_norm",
    "step_reward",
];

fn curve_row(s: &UpdateStats) -> [f64; 14] {
    [
        s.update as f64,
        s.env_steps as f64,
        f64::from(s.mean_return),
        f64::from(s.success),
        f64::from(s.spl),
        f64::from(s.episode_length),
        s.episodes as f64,
        f64::from(s.policy_loss),
        f64::from(s.value_loss),
        f64::from(s.entropy),
        f64::from(s.approx_kl),
        f64::from(s.clip_fraction),
        f64::from(s.grad_norm),
        f64::from(s.step_reward),
    ]
}

/// A training run in progress.
pub struct Trainer {
    /// Its options.
    pub options: TrainOptions,
    /// PPO's state.
    pub ppo: Ppo,
    rows: Vec<[f64; 14]>,
    csv: std::io::BufWriter<std::fs::File>,
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

impl Trainer {
    /// Starts a run in `options.out`, or resumes the one there when `options.resume`.
    pub fn start(options: TrainOptions) -> Result<Self> {
        std::fs::create_dir_all(&options.out).with_context(|| {
            format!("--out {}: cannot create the folder", options.out.display())
        })?;
        let enc_name = options.network.goal_encoder.clone();
        let enc: Arc<dyn GoalEncoder> = Arc::from(
            registry::encoder(&enc_name).with_context(|| format!("--goal-encoder {enc_name}"))?,
        );
        if !options.network.goal_encoder_fingerprint.is_empty()
            && enc.fingerprint() != options.network.goal_encoder_fingerprint
        {
            bail!(
                "--goal-encoder {enc_name}: its weights ({}) are not the ones this run was started with ({})",
                enc.fingerprint(),
                options.network.goal_encoder_fingerprint
            );
        }
        if enc.dim() as i64 != options.network.goal_dim {
            bail!(
                "--goal-encoder {enc_name} gives {}-d embeddings, the network takes {}",
                enc.dim(),
                options.network.goal_dim
            );
        }
        let device = Device::cuda_if_available();
        if options.resume {
            return Self::resume(options, enc, device);
        }
        if options.checkpoint().exists() || options.trainer().exists() {
            bail!(
                "--out {}: holds a training run already (pass --resume to continue it, or choose another folder)",
                options.out.display()
            );
        }
        tch::manual_seed(options.seed as i64);
        let mut vs = nn::VarStore::new(device);
        let mut net =
            SemNavNet::new(&vs.root(), options.network.clone()).context("building the network")?;
        net.set_action_bias(Action::Stop, STOP_BIAS);
        if let Some(init) = &options.init {
            let (cfg, init_vs, _) = semnav::load_checkpoint(init, device)
                .with_context(|| format!("--init {}", init.display()))?;
            if cfg != options.network {
                bail!(
                    "--init {}: its network ({}) differs from this run's ({})",
                    init.display(),
                    serde_json::to_string(&cfg)?,
                    serde_json::to_string(&options.network)?
                );
            }
            vs.copy(&init_vs)
                .with_context(|| format!("--init {}", init.display()))?;
        }
        let setup = options.setup()?;
        let envs = VecEnv::new(setup, enc, &vec![0; options.envs.max(1)])?;
        let ppo = Ppo::new(options.ppo(), net, vs, envs, options.seed);
        let file = std::fs::File::create(options.csv())
            .with_context(|| format!("creating {}", options.csv().display()))?;
        let mut csv = std::io::BufWriter::new(file);
        writeln!(csv, "{}", CURVE_COLUMNS.join(","))?;
        csv.flush()?;
        Ok(Self {
            options,
            ppo,
            rows: Vec::new(),
            csv,
        })
    }

    fn resume(
        mut options: TrainOptions,
        enc: Arc<dyn GoalEncoder>,
        device: Device,
    ) -> Result<Self> {
        let path = options.trainer();
        let bytes = std::fs::read(&path).with_context(|| {
            format!(
                "--resume: {} is missing or unreadable (no run to resume in {})",
                path.display(),
                options.out.display()
            )
        })?;
        let (json, body) = framed::split(&bytes, TRAINER_MAGIC, TRAINER_FORMAT)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let state: TrainerState =
            serde_json::from_slice(json).with_context(|| format!("{}: header", path.display()))?;
        let mut saved = state.options.clone();
        (saved.steps, saved.resume) = (options.steps, options.resume);
        if saved != options {
            bail!(
                "--resume: the run in {} was started with other options ({}); pass the same ones",
                options.out.display(),
                serde_json::to_string(&state.options)?
            );
        }
        let (cfg, vs, net) = semnav::load_checkpoint(&options.checkpoint(), device)
            .with_context(|| format!("--resume: {}", options.checkpoint().display()))?;
        if cfg != options.network {
            bail!(
                "{}: its network differs from the run's options",
                options.checkpoint().display()
            );
        }
        let setup = options.setup()?;
        let envs = VecEnv::new(setup, enc, &state.cursors)?;
        let mut ppo = Ppo::new(options.ppo(), net, vs, envs, options.seed);
        let moments = Tensor::load_multi_from_stream(std::io::Cursor::new(body))
            .with_context(|| format!("{}: optimizer state", path.display()))?;
        ppo.opt
            .load_state(&moments, state.adam_steps)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        ppo.set_progress(state.updates, state.env_steps, state.episodes, state.recent);
        // Rows after the checkpoint are dropped: the resumed run computes them again.
        let mut rows = Vec::new();
        let csv_path = options.csv();
        let f = std::fs::File::open(&csv_path)
            .with_context(|| format!("--resume: {}", csv_path.display()))?;
        for (i, line) in std::io::BufReader::new(f).lines().enumerate().skip(1) {
            let line = line.with_context(|| format!("{}", csv_path.display()))?;
            let vals: Vec<f64> = line
                .split(',')
                .map(|v| v.parse::<f64>())
                .collect::<Result<_, _>>()
                .with_context(|| format!("{}: line {}", csv_path.display(), i + 1))?;
            let row: [f64; 14] = vals.try_into().map_err(|_| {
                anyhow::anyhow!(
                    "{}: line {}: expected 14 columns",
                    csv_path.display(),
                    i + 1
                )
            })?;
            if row[0] as u64 <= state.updates {
                rows.push(row);
            }
        }
        options.resume = true;
        let file = std::fs::File::create(&csv_path)
            .with_context(|| format!("rewriting {}", csv_path.display()))?;
        let mut csv = std::io::BufWriter::new(file);
        writeln!(csv, "{}", CURVE_COLUMNS.join(","))?;
        for r in &rows {
            write_row(&mut csv, r)?;
        }
        csv.flush()?;
        Ok(Self {
            options,
            ppo,
            rows,
            csv,
        })
    }

    /// Whether the run has reached its step target.
    pub fn done(&self) -> bool {
        self.ppo.env_steps >= self.options.steps
    }

    /// One update; checkpoints when it falls on the interval or ends the run.
    pub fn update(&mut self) -> Result<UpdateStats> {
        let o = &self.options;
        self.ppo.imitation = self.ppo.env_steps < o.imitation_steps;
        if o.imitation_epochs > 0 {
            self.ppo.imitation_epochs = o.imitation_epochs;
        }
        self.ppo.dagger_beta = o.dagger_beta;
        self.ppo.critic_only =
            !self.ppo.imitation && self.ppo.env_steps < o.imitation_steps + o.critic_warmup_steps;
        let s = self.ppo.update()?;
        let row = curve_row(&s);
        write_row(&mut self.csv, &row)?;
        self.csv.flush()?;
        self.rows.push(row);
        if s.update
            .is_multiple_of(self.options.checkpoint_every.max(1))
            || self.done()
        {
            self.checkpoint()?;
        }
        Ok(s)
    }

    /// Writes the policy, the trainer state and the curves recording; restarts the episodes.
    pub fn checkpoint(&mut self) -> Result<()> {
        self.ppo.restart_episodes()?;
        semnav::save_checkpoint(
            &self.options.checkpoint(),
            &self.options.network,
            &self.ppo.vs,
        )?;
        let state = TrainerState {
            options: self.options.clone(),
            updates: self.ppo.updates,
            env_steps: self.ppo.env_steps,
            episodes: self.ppo.episodes,
            adam_steps: self.ppo.opt.steps,
            cursors: self.ppo.envs.cursors(),
            recent: self.ppo.recent(),
        };
        let mut bytes = framed::header(TRAINER_MAGIC, TRAINER_FORMAT, &serde_json::to_vec(&state)?);
        Tensor::save_multi_to_stream(&self.ppo.opt.state(), &mut bytes)?;
        write_atomic(&self.options.trainer(), &bytes)?;
        self.write_rrd()
    }

    fn write_rrd(&self) -> Result<()> {
        let path = self.options.rrd();
        let tmp = path.with_extension("rrd.tmp");
        let mut w = RrdWriter::create_bare(&tmp, "zson-train", Footer::Written)?;
        let steps: Vec<i64> = self.rows.iter().map(|r| r[1] as i64).collect();
        let columns: Vec<(&str, Vec<f64>)> = CURVE_COLUMNS
            .iter()
            .enumerate()
            .skip(2)
            .map(|(i, name)| (*name, self.rows.iter().map(|r| r[i]).collect()))
            .collect();
        let name = format!("training · {}", self.options.out.display());
        w.write_series(&name, 0, "env_steps", &steps, &columns)?;
        w.finish()?;
        std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))
    }
}

fn write_row(w: &mut impl Write, row: &[f64; 14]) -> Result<()> {
    let cells: Vec<String> = row.iter().map(|v| format!("{v}")).collect();
    writeln!(w, "{}", cells.join(","))?;
    Ok(())
}

/// Parses a visual encoder name.
pub fn visual_encoder(name: &str) -> Result<VisualEncoder> {
    Ok(match name {
        "small" => VisualEncoder::Small,
        "resnet9" => VisualEncoder::Resnet9,
        "resnet18" => VisualEncoder::Resnet18,
        "resnet50" | "resnet50_gn" => VisualEncoder::Resnet50Gn,
        other => bail!("--visual {other}: expected small, resnet9, resnet18 or resnet50"),
    })
}
