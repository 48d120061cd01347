//! What a run evaluates and where it writes: the options of `zson-eval`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use zson_agent::registry::FrontierLocalisation;
use zson_agent::semnav;
use zson_record::rrd::Footer;
use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::dataset::TaskKind;
use zson_sim::generator::Split;

/// The application id of every recording zson-eval writes.
pub const APPLICATION_ID: &str = "zson_eval";

/// The episode table's file name inside `--out`.
pub const TABLE_FILE: &str = "episodes.parquet";

/// zson-eval's default agent.
pub const DEFAULT_AGENT: &str = "oracle";
/// zson-eval's default number of episodes.
pub const DEFAULT_EPISODES: usize = 20;
/// zson-eval's default step limit (Habitat's ObjectNav limit).
pub const DEFAULT_MAX_STEPS: u32 = 500;
/// zson-eval's default JPEG quality of recorded frames.
pub const DEFAULT_JPEG_QUALITY: u8 = 85;
/// zson-eval's default goal encoder.
pub const DEFAULT_GOAL_ENCODER: &str = "zclip";

/// What to evaluate and where to write it.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Episodes from a dataset file instead of generated ones.
    pub dataset: Option<PathBuf>,
    /// With a dataset: the folder its houses' scene files are read from (else each house is
    /// rebuilt from its id).
    pub scenes_dir: Option<PathBuf>,
    /// The task of generated episodes.
    pub task: TaskKind,
    /// Split of generated houses.
    pub split: Split,
    /// Number of episodes in all (spread over the split's houses, in house order).
    pub episodes: usize,
    /// Agent name.
    pub agent: String,
    /// Agent configuration.
    pub config: AgentConfig,
    /// Run seed.
    pub seed: u64,
    /// Step limit.
    pub max_steps: u32,
    /// Goal categories to draw from.
    pub categories: Vec<Category>,
    /// Worker threads.
    pub threads: usize,
    /// Run only shard `k` of `n` (0-based): a contiguous block of the episode list.
    pub shard: Option<(usize, usize)>,
    /// Continue an interrupted run from its files.
    pub resume: bool,
    /// Write a rerun recording here.
    pub record: Option<PathBuf>,
    /// Whether the `.rrd` ends with rerun's footer of manifests.
    pub rrd_footer: Footer,
    /// Write an MCAP recording here.
    pub mcap: Option<PathBuf>,
    /// Folder of `episodes.parquet` (and the program's `summary.json`).
    pub out: Option<PathBuf>,
    /// JPEG quality of recorded RGB (1–100).
    pub jpeg_quality: u8,
    /// Record raw RGB instead of JPEG.
    pub raw_rgb: bool,
    /// Record depth images.
    pub depth: bool,
    /// The goal encoder whose embeddings and goal–view similarities are recorded (None: none).
    pub goal_encoder: Option<String>,
    /// The policy checkpoint (`semnav`).
    pub checkpoint: Option<PathBuf>,
    /// `semnav` takes its most likely action instead of sampling one (the paper samples).
    pub argmax: bool,
    /// `frontier`'s localisation, where not its encoder's defaults.
    pub frontier: FrontierLocalisation,
    /// Evaluation seeds: every episode is run under `seed`, `seed + 1`, … (`--seeds`; the
    /// episodes themselves come from `seed`).
    pub seeds: usize,
}

impl EvalOptions {
    /// zson-eval's defaults for `episodes` generated episodes of `task` at `config` in the val
    /// houses: the oracle, seed 0, the step limit, HM3D's categories, one thread, no files, the
    /// zclip goal encoder. Programs' flags and tests change what they need from here.
    pub fn new(task: TaskKind, config: AgentConfig, episodes: usize) -> Self {
        Self {
            dataset: None,
            scenes_dir: None,
            task,
            split: Split::Val,
            episodes,
            agent: DEFAULT_AGENT.into(),
            config,
            seed: 0,
            max_steps: DEFAULT_MAX_STEPS,
            categories: Category::HM3D.to_vec(),
            threads: 1,
            shard: None,
            resume: false,
            record: None,
            rrd_footer: Footer::Written,
            mcap: None,
            out: None,
            jpeg_quality: DEFAULT_JPEG_QUALITY,
            raw_rgb: false,
            depth: false,
            goal_encoder: Some(DEFAULT_GOAL_ENCODER.into()),
            checkpoint: None,
            argmax: false,
            frontier: FrontierLocalisation::default(),
            seeds: 1,
        }
    }

    /// The agent's name as episodes record it (`semnav-argmax` for `semnav` with `argmax`).
    pub fn agent_label(&self) -> String {
        if self.argmax && self.agent == semnav::NAME {
            semnav::ARGMAX_NAME.to_string()
        } else {
            self.agent.clone()
        }
    }

    /// Why the run's inputs are privileged (empty: a real robot's), by
    /// [`zson_agent::registry::privileged_inputs`].
    pub fn privileged(&self) -> Vec<&'static str> {
        let encoder = self.goal_encoder.as_deref().unwrap_or_default();
        zson_agent::registry::privileged_inputs(&self.agent, encoder)
    }

    /// The checkpoint `semnav` runs: the one given, else the shipped one; `None` for other
    /// agents.
    pub fn semnav_checkpoint(&self) -> Option<PathBuf> {
        (self.agent == semnav::NAME)
            .then(|| self.checkpoint.clone().unwrap_or_else(default_checkpoint))
    }

    /// The options that decide a run's episodes and what its files hold (all but the thread
    /// count and where the files go), under the flags' names, with the values as given (a
    /// `--dataset` path as typed, no `--checkpoint` for the shipped one). The table keeps them
    /// ([`zson_record::TableWriter::with_run`]), and `--resume` refuses a run whose options differ. A map in
    /// key order, so that the text the table keeps does not depend on serde_json's features.
    pub fn run_options(&self) -> BTreeMap<&'static str, serde_json::Value> {
        use serde_json::json;
        let mut options = BTreeMap::from([
            (
                "dataset",
                json!(self.dataset.as_ref().map(|d| d.display().to_string())),
            ),
            ("task", json!(self.task.name())),
            ("split", json!(self.split.name())),
            ("episodes", json!(self.episodes)),
            ("agent", json!(self.agent)),
            ("argmax", json!(self.argmax)),
            (
                "checkpoint",
                json!(self.checkpoint.as_ref().map(|c| c.display().to_string())),
            ),
            ("goal-encoder", json!(self.goal_encoder)),
            ("config", json!(self.config.name)),
            ("seed", json!(self.seed)),
            ("max-steps", json!(self.max_steps)),
            (
                "categories",
                json!(self.categories.iter().map(|c| c.name()).collect::<Vec<_>>()),
            ),
            ("shard", json!(self.shard.map(|(k, n)| format!("{k}/{n}")))),
            ("jpeg-quality", json!(self.jpeg_quality)),
            ("raw-rgb", json!(self.raw_rgb)),
            ("depth", json!(self.depth)),
        ]);
        // Only when given, so that the tables of runs without them keep their bytes.
        if let Some(d) = &self.scenes_dir {
            options.insert("scenes-dir", json!(d.display().to_string()));
        }
        if self.seeds > 1 {
            options.insert("seeds", json!(self.seeds));
        }
        if let Some(t) = self.frontier.threshold {
            options.insert("frontier-threshold", json!(t));
        }
        if let Some(m) = self.frontier.label_margin {
            options.insert("frontier-label-margin", json!(m));
        }
        options
    }

    /// [`Self::run_options`] as the JSON text the table keeps.
    pub fn run_options_text(&self) -> String {
        // A map of strings to JSON values always serialises.
        serde_json::to_string(&self.run_options()).unwrap_or_default()
    }

    /// Whether any sink needs images.
    pub fn records_images(&self) -> bool {
        self.record.is_some() || self.mcap.is_some()
    }

    /// Path of the episode table, when there is an output folder.
    pub fn table_path(&self) -> Option<PathBuf> {
        self.out.as_ref().map(|d| d.join(TABLE_FILE))
    }
}

/// The `semnav` checkpoint shipped in the repository (trained by `zson-train` on ImageNav with
/// the concept encoder; the README's "Training" gives the commands), used when `--checkpoint`
/// is not given.
pub fn default_checkpoint() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("checkpoints/semnav.zsck")
}
