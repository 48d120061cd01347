//! The evaluation loop: the episodes of a run, an agent, and the recorders.
//!
//! Episodes run on worker threads; each yields a whole [`EpisodeRecord`] and, when there are
//! several workers, its `.rrd` encoding (most of the recording's work, which needs nothing of the
//! file), and the sinks receive them in episode order, so every file is the same whatever the
//! thread count. A window bounds how far workers run ahead of the writer, so memory stays flat
//! however many episodes there are.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, mpsc};

use anyhow::{Context, Result, bail};
use zson_agent::encoder::{self, GoalEncoder, View, embed_goal, goal_view, similarity};
use zson_agent::frontier::{FrontierParams, FrontierPolicy};
use zson_agent::policy::{self, Policy};
use zson_agent::semnav::{self, SemNavPolicy};
use zson_record::mcap_writer::McapWriter;
use zson_record::rrd::{EncodedStores, RrdEncoder, RrdWriter};
use zson_record::schema::{
    CameraInfo, EpisodeOutcome, EpisodeRecord, EpisodeStart, ImageData, SceneBox, StepRecord,
};
use zson_record::table::{EpisodeRow, TableWriter};
use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::dataset::{Dataset, TaskKind, load_scene};
use zson_sim::episodes::{imagenav_episodes, objectnav_episodes};
use zson_sim::generator::{SceneGenerator, Split};
use zson_sim::geom::{Vec2, heading_quaternion};
use zson_sim::geometry::{SceneGeometry, Surface};
use zson_sim::map::{MapStyle, TopDownMap};
use zson_sim::nav::NavGrid;
use zson_sim::render::{Frame, Outputs};
use zson_sim::rng::seed_for;
use zson_sim::task::{Env, Episode, Goal, Observation, StepInfo};

use crate::resume;

/// Consecutive episodes of one house a worker claims at once.
const HOUSE_BLOCK: usize = 4;

/// The application id of every recording zson-eval writes.
pub const APPLICATION_ID: &str = "zson_eval";

/// The episode table's file name inside `--out`.
pub const TABLE_FILE: &str = "episodes.parquet";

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
}

impl EvalOptions {
    /// The agent's name as episodes record it (`semnav-argmax` for `semnav` with `argmax`).
    pub fn agent_label(&self) -> String {
        if self.argmax && self.agent == semnav::NAME {
            semnav::ARGMAX_NAME.to_string()
        } else {
            self.agent.clone()
        }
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
    /// ([`TableWriter::with_run`]), and `--resume` refuses a run whose options differ. A map in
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
        // Only when given, so that the tables of runs without it keep their bytes.
        if let Some(d) = &self.scenes_dir {
            options.insert("scenes-dir", json!(d.display().to_string()));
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

/// One finished episode, as the progress callback and the summary see it.
#[derive(Debug, Clone)]
pub struct EpisodeResult {
    /// Position in the run.
    pub run_index: usize,
    /// Its goal category (for grouping).
    pub category: String,
    /// Its outcome.
    pub outcome: EpisodeOutcome,
}

/// Where a run stands, as the progress callback sees it after each episode.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    /// Episodes of the run.
    pub total: usize,
    /// Episodes carried over by `--resume` (not this process's work): the first of `results`.
    pub resumed: usize,
    /// Every finished episode so far, in run order.
    pub results: &'a [EpisodeResult],
    /// When this process started running episodes (after building the episode list, and for
    /// `--resume` after copying the episodes done): the pace is this process's from then.
    pub running_since: std::time::Instant,
}

impl Progress<'_> {
    /// Episodes done, those carried over by `--resume` included.
    pub fn done(&self) -> usize {
        self.results.len()
    }
}

/// An episode of the plan. Houses are not kept: workers rebuild each from its scene id when
/// they reach it, so memory does not grow with the number of houses in a run.
#[derive(Debug, Clone)]
pub struct Planned {
    /// Position in the whole (unsharded) run.
    pub run_index: usize,
    /// The episode.
    pub episode: Episode,
}

/// The episodes of a run in order (after sharding).
pub fn plan(opts: &EvalOptions) -> Result<Vec<Planned>> {
    let generator = SceneGenerator::new();
    let mut all: Vec<Episode> = Vec::new();
    if let Some(path) = &opts.dataset {
        let d = Dataset::load(path, &generator, opts.scenes_dir.as_deref())
            .with_context(|| format!("--dataset {}", path.display()))?;
        if d.config != opts.config.name {
            bail!(
                "--dataset {}: its starts were checked for configuration {}, not {} (pass --config {})",
                path.display(),
                d.config,
                opts.config.name,
                d.config
            );
        }
        // Loading checked every episode against its house.
        all.extend(d.episodes.into_iter().take(opts.episodes));
    } else {
        let houses = opts.split.len();
        let per_house = opts.episodes.div_ceil(houses).max(1);
        // Houses are independent, so they are generated on the run's threads. Each is asked for
        // the share it gets when every house before it gives its full share; the loop below
        // then takes them in order, as one thread would, and regenerates a house whose share
        // turned out different (only after a house that gave fewer episodes than asked).
        let wanted = opts.episodes.div_ceil(per_house).min(houses);
        let shares: Vec<usize> = (0..wanted)
            .map(|i| per_house.min(opts.episodes - i * per_house))
            .collect();
        let mut generated = shares.iter().copied().zip(generate_houses(opts, &shares)?);
        let mut left = opts.episodes;
        for i in 0..houses {
            if left == 0 {
                break;
            }
            let share = per_house.min(left);
            let mut eps = match generated.next() {
                Some((asked, eps)) if asked == share => eps?,
                _ => house_episodes(opts, &generator, i, share)?,
            };
            eps.truncate(left);
            left -= eps.len();
            all.extend(eps);
        }
    }
    let n = all.len();
    let (lo, hi) = match opts.shard {
        Some((k, of)) => (k * n / of, (k + 1) * n / of),
        None => (0, n),
    };
    Ok(all
        .into_iter()
        .enumerate()
        .skip(lo)
        .take(hi - lo)
        .map(|(run_index, episode)| Planned { run_index, episode })
        .collect())
}

/// The generated episodes of house `i` of the split, `count` of them.
fn house_episodes(
    opts: &EvalOptions,
    generator: &SceneGenerator,
    i: usize,
    count: usize,
) -> Result<Vec<Episode>> {
    let scene = generator
        .split_scene(opts.split, i)
        .with_context(|| format!("generating house {i} of {}", opts.split.name()))?;
    let geo = Arc::new(SceneGeometry::new(scene)?);
    let nav = NavGrid::new(&geo, opts.config.radius, opts.config.height);
    Ok(match opts.task {
        TaskKind::ObjectNav => {
            objectnav_episodes(&geo, &nav, &opts.categories, count, opts.seed, 1.0)
        }
        TaskKind::ImageNav => imagenav_episodes(&geo, &nav, count, opts.seed, 1.5, 10.0),
    })
}

/// The episodes of houses `0..shares.len()`, house `i` asked for `shares[i]`, generated on
/// `opts.threads` threads; in house order.
fn generate_houses(opts: &EvalOptions, shares: &[usize]) -> Result<Vec<Result<Vec<Episode>>>> {
    use rayon::prelude::*;
    let generator = SceneGenerator::new();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.max(1))
        .build()
        .context("starting the threads that generate episodes")?;
    Ok(pool.install(|| {
        shares
            .par_iter()
            .enumerate()
            .map(|(i, &count)| house_episodes(opts, &generator, i, count))
            .collect()
    }))
}

fn scene_boxes(geo: &SceneGeometry) -> Vec<SceneBox> {
    geo.prisms
        .iter()
        .map(|p| {
            let fp = &p.part.footprint;
            let label = match p.surface {
                Surface::Wall => "wall".to_string(),
                Surface::Object(i) => geo.scene.objects[i as usize].category.name().to_string(),
            };
            SceneBox {
                label,
                center: [fp.center.x, (p.part.y0 + p.part.y1) * 0.5, fp.center.y],
                half_size: [fp.half.x, (p.part.y1 - p.part.y0) * 0.5, fp.half.y],
                yaw: fp.yaw,
                color: match p.surface {
                    Surface::Wall => [170, 170, 175],
                    Surface::Object(_) => p.part.color,
                },
            }
        })
        .collect()
}

fn encode_rgb(frame: &Frame, opts: &EvalOptions) -> Result<ImageData> {
    let (width, height) = (frame.width as u32, frame.height as u32);
    if opts.raw_rgb {
        return Ok(ImageData::Rgb {
            width,
            height,
            pixels: frame.rgb.clone(),
        });
    }
    Ok(ImageData::jpeg_from_rgb(
        width,
        height,
        &frame.rgb,
        opts.jpeg_quality,
    )?)
}

/// The record of the state after `taken` (the decision and its reward; `None` after reset).
fn step_record(
    ep: &Episode,
    obs: &Observation,
    info: &StepInfo,
    taken: Option<(&policy::Decision, f32)>,
    opts: &EvalOptions,
) -> Result<StepRecord> {
    let t = &info.reward_terms;
    let step = info.num_steps;
    let decision = taken.map(|(d, _)| d);
    let action = decision.map(|d| d.action.id());
    let reward = taken.map_or(0.0, |(_, r)| r);
    let images = opts.records_images();
    Ok(StepRecord {
        episode_id: ep.episode_id.clone(),
        step,
        position: obs.position,
        rotation: obs.rotation,
        action,
        action_name: action
            .and_then(zson_sim::motion::Action::from_id)
            .map(|a| a.name().to_string()),
        reward,
        reward_terms: [
            t.success,
            t.angle_success,
            t.progress,
            t.angle_progress,
            t.slack,
        ],
        distance_to_goal: info.distance_to_goal,
        angle_to_goal: info.angle_to_goal,
        collided: info.collided,
        goal_visible: info.goal_visible,
        room: info.room.map(|r| r.name().to_string()),
        goal_similarity: None,
        action_probs: decision.and_then(|d| d.probs),
        value: decision.and_then(|d| d.value),
        rgb: if images {
            Some(encode_rgb(&obs.frame, opts)?)
        } else {
            None
        },
        depth: (images && opts.depth).then(|| ImageData::Depth {
            width: obs.frame.width as u32,
            height: obs.frame.height as u32,
            metres: obs.frame.depth.clone(),
        }),
    })
}

/// What a worker keeps between episodes of the same house.
struct HouseCache {
    geo: Arc<SceneGeometry>,
    env: Env,
    boxes: Vec<SceneBox>,
    map: Option<ImageData>,
}

/// A worker: one agent, the last house's environment.
struct Worker<'a> {
    opts: &'a EvalOptions,
    agent: Box<dyn Policy>,
    encoder: Option<&'a dyn GoalEncoder>,
    house: Option<HouseCache>,
}

/// The worker's environment for house `scene_id`, built when the house changes.
fn ensure_house<'h>(
    cache: &'h mut Option<HouseCache>,
    opts: &EvalOptions,
    scene_id: &str,
    agent_needs: Outputs,
) -> Result<&'h mut HouseCache> {
    if cache.as_ref().map(|h| h.geo.scene.id.as_str()) != Some(scene_id) {
        let scene = load_scene(scene_id, opts.scenes_dir.as_deref(), &SceneGenerator::new())?;
        let geo = &Arc::new(SceneGeometry::new(scene)?);
        let images = opts.records_images();
        let outputs = Outputs {
            rgb: images || agent_needs.rgb,
            depth: (images && opts.depth) || agent_needs.depth,
            // Semantic pixels give the goal's visible fraction, recorded every step.
            semantic: true,
        };
        let mut env = Env::new(geo.clone(), opts.config, Some(outputs));
        env.max_steps = opts.max_steps;
        let (boxes, map) = if images {
            let m = TopDownMap::new(geo, Some(env.nav()), &MapStyle::default());
            let png = m.png()?;
            (
                scene_boxes(geo),
                Some(ImageData::Png {
                    width: m.image.width(),
                    height: m.image.height(),
                    bytes: png,
                }),
            )
        } else {
            (Vec::new(), None)
        };
        *cache = Some(HouseCache {
            geo: geo.clone(),
            env,
            boxes,
            map,
        });
    }
    cache.as_mut().context("house cache")
}

impl Worker<'_> {
    /// Runs one episode to its end.
    fn run(&mut self, p: &Planned) -> Result<EpisodeRecord> {
        let opts = self.opts;
        let ep = &p.episode;
        let key = format!("{}/{}", ep.scene_id, ep.episode_id);
        self.agent.reset(ep, seed_for(opts.seed, &key));
        let agent_name = self.agent.name().to_string();
        let images = opts.records_images();
        let needs = self.agent.outputs();
        let house = ensure_house(&mut self.house, opts, &ep.scene_id, needs)?;
        let geo = house.geo.clone();
        let env = &mut house.env;
        let mut obs = env.reset(ep)?;
        let cam = opts.config.camera;
        let encoder = self.encoder;
        let (goal_position, goal_rotation, goal_image, goal_embedding) = match &ep.goal {
            Goal::Image { position, heading } => {
                // The goal image the agent is given: the view from the goal pose.
                let view = goal_view(&geo, &cam, *position, *heading);
                let embedding = encoder
                    .map(|e| {
                        e.embed_view(View {
                            frame: &view,
                            geometry: &geo,
                        })
                    })
                    .transpose()?;
                let img = if images {
                    Some(encode_rgb(&view, opts)?)
                } else {
                    None
                };
                (
                    Some([position[0], 0.0, position[1]]),
                    Some(heading_quaternion(*heading)),
                    img,
                    embedding,
                )
            }
            Goal::Object(_) => {
                let embedding = encoder
                    .map(|e| embed_goal(e, &ep.goal, &geo, &cam))
                    .transpose()?;
                (None, None, None, embedding)
            }
        };
        // The goal–observation similarity the encoder sees at every step.
        let goal_sim = |obs: &Observation| -> Result<Option<f32>> {
            match (encoder, &goal_embedding) {
                (Some(e), Some(g)) => {
                    let v = e.embed_view(View {
                        frame: &obs.frame,
                        geometry: &geo,
                    })?;
                    Ok(Some(similarity(&v, g)))
                }
                _ => Ok(None),
            }
        };
        let start = EpisodeStart {
            scene_id: ep.scene_id.clone(),
            episode_id: ep.episode_id.clone(),
            task: ep.task_name().into(),
            goal: ep.goal_text(),
            goal_category: match &ep.goal {
                Goal::Object(g) => Some(g.category.name().to_string()),
                Goal::Image { .. } => None,
            },
            goal_room: match &ep.goal {
                Goal::Object(g) => g.room.map(|r| r.name().to_string()),
                Goal::Image { .. } => None,
            },
            agent: agent_name,
            checkpoint: opts.semnav_checkpoint().map(|p| p.display().to_string()),
            goal_encoder: encoder.map(|e| e.name()),
            config: opts.config.name.into(),
            seed: opts.seed,
            start_position: obs.position,
            start_rotation: obs.rotation,
            geodesic_distance: ep.geodesic_distance,
            goal_position,
            goal_rotation,
            goal_image,
            camera: CameraInfo {
                width: cam.width as u32,
                height: cam.height as u32,
                focal: cam.focal(),
                mount_height: cam.mount_height,
            },
            shortest_path: env
                .distance_field()
                .map(|f| f.shortest_path(env.nav(), Vec2::from(ep.start_position)))
                .unwrap_or_default()
                .iter()
                .map(|p| [p.x, 0.0, p.y])
                .collect(),
            goal_embedding: goal_embedding.clone(),
            boxes: house.boxes.clone(),
            map: house.map.clone(),
            map_origin: [geo.bounds.min.x, geo.bounds.min.y],
            map_pixels_per_metre: MapStyle::default().pixels_per_metre,
        };
        let info = env.info().cloned().context("reset gave no info")?;
        let mut steps = vec![step_record(ep, &obs, &info, None, opts)?];
        steps[0].goal_similarity = goal_sim(&obs)?;
        let last = loop {
            let decision = self.agent.act(&obs, env);
            let r = env.step(decision.action)?;
            let mut rec = step_record(
                ep,
                &r.observation,
                &r.info,
                Some((&decision, r.reward)),
                opts,
            )?;
            rec.goal_similarity = goal_sim(&r.observation)?;
            steps.push(rec);
            obs = r.observation;
            if r.done {
                break r.info;
            }
        };
        let outcome = EpisodeOutcome {
            scene_id: ep.scene_id.clone(),
            episode_id: ep.episode_id.clone(),
            success: if last.success { 1.0 } else { 0.0 },
            angle_success: if last.angle_success { 1.0 } else { 0.0 },
            spl: last.spl,
            soft_spl: last.soft_spl,
            distance_to_goal: last.distance_to_goal,
            angle_to_goal: last.angle_to_goal,
            collisions: last.collisions,
            num_steps: last.num_steps,
            path_length: last.path_length,
            outcome: if last.success {
                "success".into()
            } else if last.num_steps >= opts.max_steps {
                "step_limit".into()
            } else {
                "stopped_outside".into()
            },
        };
        Ok(EpisodeRecord {
            start,
            steps,
            outcome,
        })
    }
}

/// The files of a run, written in episode order.
pub struct Sinks {
    rrd: Option<RrdWriter>,
    mcap: Option<McapWriter>,
    table: Option<TableWriter>,
}

/// Makes the file `path` (given to `flag`) with `create`, its folder first, noting it in `made`:
/// a new file before it is written, so that one made partly is noted too; one that was there once
/// its writer has replaced it (a writer that could not open it has not touched it).
fn make_file<W, E>(
    path: &Path,
    flag: &str,
    made: &mut Vec<PathBuf>,
    create: impl FnOnce(&Path) -> Result<W, E>,
) -> Result<W>
where
    E: std::error::Error + Send + Sync + 'static,
{
    create_parent(path, flag)?;
    let existed = path.exists();
    if !existed {
        made.push(path.to_path_buf());
    }
    let w = create(path).with_context(|| format!("{flag} {}", path.display()))?;
    if existed {
        made.push(path.to_path_buf());
    }
    Ok(w)
}

fn create_parent(path: &Path, flag: &str) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{flag} {}: cannot create its folder", path.display()))?;
    }
    Ok(())
}

impl Sinks {
    /// Creates every file the options name (truncating them; a table left by an earlier run is
    /// removed). When one cannot be made, those made before it are removed, and a new one it
    /// made partly: a run that never started leaves no recording behind.
    pub fn create(opts: &EvalOptions) -> Result<Self> {
        Self::create_keeping(opts, false)
    }

    /// As [`Self::create`], but the table stays as it is until [`Self::set_rows`] replaces it:
    /// `--resume` copies the recordings back first, and a resume killed while copying must
    /// find the table again.
    pub fn reopen(opts: &EvalOptions) -> Result<Self> {
        Self::create_keeping(opts, true)
    }

    fn create_keeping(opts: &EvalOptions, keep_table: bool) -> Result<Self> {
        let mut made: Vec<PathBuf> = Vec::new();
        let sinks = Self::create_each(opts, keep_table, &mut made);
        if sinks.is_err() {
            for p in &made {
                // Best effort: the error that stopped the run is the one to report.
                let _ = std::fs::remove_file(p);
            }
        }
        sinks
    }

    /// [`Self::create`]'s work, noting in `made` each file it made.
    fn create_each(opts: &EvalOptions, keep_table: bool, made: &mut Vec<PathBuf>) -> Result<Self> {
        let rrd = opts
            .record
            .as_deref()
            .map(|p| {
                make_file(p, "--record", made, |p| {
                    RrdWriter::create(p, APPLICATION_ID)
                })
            })
            .transpose()?;
        let mcap = opts
            .mcap
            .as_deref()
            .map(|p| make_file(p, "--mcap", made, McapWriter::create))
            .transpose()?;
        let table = match opts.table_path() {
            Some(p) => {
                create_parent(&p, "--out")?;
                // A stale table from an earlier run would look like this run's.
                if !keep_table {
                    match std::fs::remove_file(&p) {
                        Ok(()) => {}
                        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                        Err(e) => {
                            return Err(e).with_context(|| format!("--out: {}", p.display()));
                        }
                    }
                }
                Some(TableWriter::new(&p, Vec::new())?.with_run(opts.run_options_text()))
            }
            None => None,
        };
        Ok(Self { rrd, mcap, table })
    }

    /// The rrd writer (for resuming).
    pub fn rrd_mut(&mut self) -> Option<&mut RrdWriter> {
        self.rrd.as_mut()
    }

    /// The MCAP writer (for resuming).
    pub fn mcap_mut(&mut self) -> Option<&mut McapWriter> {
        self.mcap.as_mut()
    }

    /// Sets the table's rows (for resuming) and writes it.
    pub fn set_rows(&mut self, rows: Vec<EpisodeRow>) -> Result<()> {
        if let Some(w) = &mut self.table {
            let mut fresh = TableWriter::new(w.path(), rows)?;
            if let Some(run) = w.run() {
                fresh = fresh.with_run(run);
            }
            *w = fresh;
            w.write()?;
        }
        Ok(())
    }

    /// What encodes episodes for these files on the workers' threads.
    pub fn encoder(&self) -> EpisodeEncoder {
        EpisodeEncoder {
            rrd: self.rrd.as_ref().map(RrdWriter::encoder),
        }
    }

    /// Writes one episode, with its encoding from [`Sinks::encoder`], to every file:
    /// recordings first, the table last, so that the table never lists an episode the
    /// recordings lack.
    pub fn write_encoded(
        &mut self,
        ep: &EpisodeRecord,
        encoded: EncodedEpisode,
        run_index: usize,
    ) -> Result<()> {
        if let (Some(w), Some(e)) = (&mut self.rrd, encoded.rrd) {
            w.append_encoded(e)?;
        }
        if let Some(w) = &mut self.mcap {
            w.write(ep)?;
        }
        if let Some(w) = &mut self.table {
            w.push(EpisodeRow::of(ep, run_index as u64))?;
        }
        Ok(())
    }

    /// Closes the recordings (footers and indexes).
    pub fn finish(self) -> Result<()> {
        if let Some(w) = self.rrd {
            w.finish()?;
        }
        if let Some(w) = self.mcap {
            w.finish()?;
        }
        Ok(())
    }
}

/// Encodes episodes for a run's files on any thread: the `.rrd`'s messages, most of its
/// writer's work, so that the one thread that writes in episode order is not the bottleneck.
#[derive(Debug, Clone)]
pub struct EpisodeEncoder {
    rrd: Option<RrdEncoder>,
}

/// An episode encoded by [`EpisodeEncoder`].
#[derive(Debug)]
pub struct EncodedEpisode {
    rrd: Option<EncodedStores>,
}

impl EpisodeEncoder {
    /// Encodes episode `ep`, the run's `run_index`-th.
    pub fn encode(&self, ep: &EpisodeRecord, run_index: usize) -> Result<EncodedEpisode> {
        Ok(EncodedEpisode {
            rrd: self
                .rrd
                .as_ref()
                .map(|r| r.episode(ep, run_index as u64))
                .transpose()?,
        })
    }
}

fn category_of(ep: &EpisodeRecord) -> String {
    ep.start.category_or_task()
}

/// The run's goal encoder, or a clear error naming `--goal-encoder`.
pub fn make_encoder(opts: &EvalOptions) -> Result<Option<Box<dyn GoalEncoder>>> {
    opts.goal_encoder
        .as_deref()
        .map(|name| encoder::by_name(name).with_context(|| format!("--goal-encoder {name}")))
        .transpose()
}

/// The `semnav` checkpoint shipped in the repository (trained by `zson-train` on ImageNav with
/// the concept encoder; the README's "Training" gives the commands), used when `--checkpoint`
/// is not given.
pub fn default_checkpoint() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("checkpoints/semnav.zsck")
}

/// The goal encoder an agent works with: the run's, or the concept encoder when the run records
/// none (`--goal-encoder none`).
fn agent_encoder(opts: &EvalOptions) -> Result<Box<dyn GoalEncoder>> {
    let name = opts.goal_encoder.as_deref().unwrap_or("concept");
    encoder::by_name(name).with_context(|| format!("--goal-encoder {name}"))
}

/// The agent for a worker, or a clear error naming `--agent` or `--checkpoint`.
pub fn make_agent(opts: &EvalOptions) -> Result<Box<dyn Policy>> {
    let name = opts.agent.as_str();
    if let Some(ckpt) = &opts.semnav_checkpoint() {
        if !ckpt.is_file() {
            bail!(
                "--agent semnav: no checkpoint at {} (pass --checkpoint PATH, a zson-train checkpoint)",
                ckpt.display()
            );
        }
        let p = SemNavPolicy::load(ckpt, agent_encoder(opts)?, opts.argmax)
            .with_context(|| format!("--checkpoint {}", ckpt.display()))?;
        return Ok(Box::new(p));
    }
    if name == "frontier" {
        return Ok(Box::new(FrontierPolicy::new(
            FrontierParams::default(),
            agent_encoder(opts)?,
        )));
    }
    policy::by_name(name).with_context(|| {
        format!(
            "--agent {name}: unknown agent (expected one of {})",
            policy::AGENTS.join(", ")
        )
    })
}

/// Runs the evaluation, calling `progress` after each episode (and once at the start of a
/// resumed run, for the episodes carried over).
pub fn run(opts: &EvalOptions, progress: impl FnMut(Progress)) -> Result<Vec<EpisodeResult>> {
    make_agent(opts)?;
    let plan = plan(opts)?;
    run_planned(opts, &plan, progress)
}

/// A worker's episode, with its encoding when the worker made it.
type Finished = (EpisodeRecord, Option<EncodedEpisode>);

/// Runs the episodes of `plan` (from [`plan`]) and writes the files.
pub fn run_planned(
    opts: &EvalOptions,
    plan: &[Planned],
    mut progress: impl FnMut(Progress),
) -> Result<Vec<EpisodeResult>> {
    if plan.is_empty() {
        bail!(
            "no episodes: the {} split gave no goals of the chosen categories{}",
            opts.split.name(),
            if opts.shard.is_some() {
                " in this shard"
            } else {
                ""
            }
        );
    }
    let total = plan.len();
    // The encoder first: a bad one must fail before any file is created.
    let encoder = make_encoder(opts)?;
    let encoder = &encoder;
    let mut sinks = Sinks::create_or_resume(opts, plan)?;
    let mut results: Vec<EpisodeResult> = sinks.done.clone();
    let first = results.len();
    let running_since = std::time::Instant::now();
    if first > 0 {
        progress(Progress {
            total,
            resumed: first,
            results: &results,
            running_since,
        });
    }
    let threads = opts.threads.clamp(1, (total - first).max(1));
    let window = 4 * threads;
    let next = Mutex::new(first);
    let written = Mutex::new(first);
    let room = Condvar::new();
    let abort = AtomicBool::new(false);
    let (tx, rx) = mpsc::sync_channel::<(usize, Result<Finished>)>(window);
    let episode_encoder = &sinks.inner.encoder();
    // With one worker the writer has time to spare (the two threads were balanced with the
    // encoding on the writer); with more, the writer alone would cap the run.
    let encode_on_workers = threads > 1;
    let outcome: Result<()> = std::thread::scope(|scope| {
        for _ in 0..threads {
            let tx = tx.clone();
            let (next, written, room, abort) = (&next, &written, &room, &abort);
            scope.spawn(move || {
                let mut worker = match make_agent(opts) {
                    Ok(agent) => Worker {
                        opts,
                        agent,
                        encoder: encoder.as_deref(),
                        house: None,
                    },
                    Err(e) => {
                        let _ = tx.send((usize::MAX, Err(e)));
                        return;
                    }
                };
                loop {
                    // Claim the next few episodes of one house, so that two workers do not
                    // both build the same house for one short episode each.
                    let block = {
                        let mut n = next.lock().unwrap_or_else(|e| e.into_inner());
                        let i = *n;
                        let mut j = (i + 1).min(plan.len());
                        while j < plan.len()
                            && j - i < HOUSE_BLOCK
                            && plan[j].episode.scene_id == plan[i].episode.scene_id
                        {
                            j += 1;
                        }
                        *n = j;
                        i..j
                    };
                    if block.is_empty() || abort.load(Ordering::SeqCst) {
                        return;
                    }
                    for i in block {
                        // Wait until the writer is within the window of this episode.
                        let mut w = written.lock().unwrap_or_else(|e| e.into_inner());
                        while i >= *w + window && !abort.load(Ordering::SeqCst) {
                            w = room.wait(w).unwrap_or_else(|e| e.into_inner());
                        }
                        drop(w);
                        if abort.load(Ordering::SeqCst) {
                            return;
                        }
                        let r = worker
                            .run(&plan[i])
                            .and_then(|ep| {
                                let e = encode_on_workers
                                    .then(|| episode_encoder.encode(&ep, plan[i].run_index))
                                    .transpose()?;
                                Ok((ep, e))
                            })
                            .with_context(|| {
                                format!(
                                    "episode {} of {}",
                                    plan[i].episode.episode_id, plan[i].episode.scene_id
                                )
                            });
                        if tx.send((i, r)).is_err() {
                            return;
                        }
                    }
                }
            });
        }
        drop(tx);
        let mut pending: BTreeMap<usize, Finished> = BTreeMap::new();
        let mut expect = first;
        let stop = |e: anyhow::Error| {
            abort.store(true, Ordering::SeqCst);
            room.notify_all();
            Err(e)
        };
        for (i, r) in rx.iter() {
            match r {
                Ok(ep) => {
                    pending.insert(i, ep);
                }
                Err(e) => return stop(e),
            }
            while let Some((ep, encoded)) = pending.remove(&expect) {
                let run_index = plan[expect].run_index;
                let done = match encoded {
                    Some(e) => Ok(e),
                    None => episode_encoder.encode(&ep, run_index),
                }
                .and_then(|e| sinks.inner.write_encoded(&ep, e, run_index));
                if let Err(e) = done {
                    return stop(e);
                }
                results.push(EpisodeResult {
                    run_index: plan[expect].run_index,
                    category: category_of(&ep),
                    outcome: ep.outcome.clone(),
                });
                expect += 1;
                *written.lock().unwrap_or_else(|e| e.into_inner()) = expect;
                room.notify_all();
                progress(Progress {
                    total,
                    resumed: first,
                    results: &results,
                    running_since,
                });
            }
        }
        if expect < total {
            bail!("the workers stopped after {expect} of {total} episodes");
        }
        Ok(())
    });
    outcome?;
    sinks.inner.finish()?;
    Ok(results)
}

/// The sinks of a run and the episodes already done (when resuming).
pub struct RunSinks {
    /// The files.
    pub inner: Sinks,
    /// Episodes completed by an earlier, interrupted run.
    pub done: Vec<EpisodeResult>,
}

impl Sinks {
    /// Fresh files, or with `--resume` the files of an interrupted run with its completed
    /// episodes carried over.
    pub fn create_or_resume(opts: &EvalOptions, plan: &[Planned]) -> Result<RunSinks> {
        if opts.resume {
            resume::resume(opts, plan)
        } else {
            Ok(RunSinks {
                inner: Sinks::create(opts)?,
                done: Vec::new(),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(task: TaskKind, episodes: usize, threads: usize) -> EvalOptions {
        EvalOptions {
            dataset: None,
            scenes_dir: None,
            task,
            split: Split::Val,
            episodes,
            agent: "random".into(),
            config: AgentConfig::A,
            seed: 3,
            max_steps: 500,
            categories: Category::HM3D.to_vec(),
            threads,
            shard: None,
            resume: false,
            record: None,
            mcap: None,
            out: None,
            jpeg_quality: 85,
            raw_rgb: false,
            depth: false,
            goal_encoder: None,
            checkpoint: None,
            argmax: false,
        }
    }

    /// The houses' episodes as one thread generates them, house after house.
    fn serial(opts: &EvalOptions) -> Vec<Episode> {
        let generator = SceneGenerator::new();
        let per_house = opts.episodes.div_ceil(opts.split.len()).max(1);
        let mut left = opts.episodes;
        let mut all = Vec::new();
        for i in 0..opts.split.len() {
            if left == 0 {
                break;
            }
            let mut eps =
                house_episodes(opts, &generator, i, per_house.min(left)).expect("a house");
            eps.truncate(left);
            left -= eps.len();
            all.extend(eps);
        }
        all
    }

    #[test]
    fn the_plan_is_the_one_thread_plan_whatever_the_thread_count() {
        // 45 episodes over 20 houses: three a house, and a last house with a smaller share.
        for task in [TaskKind::ImageNav, TaskKind::ObjectNav] {
            let want = serial(&options(task, 45, 1));
            assert_eq!(want.len(), 45);
            for threads in [1, 2, 3] {
                let got: Vec<Episode> = plan(&options(task, 45, threads))
                    .expect("a plan")
                    .into_iter()
                    .map(|p| p.episode)
                    .collect();
                assert_eq!(got, want, "{task:?} on {threads} threads");
            }
        }
    }

    #[test]
    fn a_house_that_gives_fewer_episodes_moves_the_later_shares_as_on_one_thread() {
        // A category some early houses lack: they give no episodes, so houses past the parallel
        // pass's are needed, and its last house (asked for a partial share) is asked for more
        // and generated again, in order.
        let generator = SceneGenerator::new();
        // Each house's scene id, and which categories it has.
        let (ids, has): (Vec<String>, Vec<Vec<bool>>) = (0..Split::Val.len())
            .map(|i| {
                let scene = generator.split_scene(Split::Val, i).expect("a house");
                let has = Category::ALL
                    .iter()
                    .map(|c| scene.objects.iter().any(|o| o.category == *c))
                    .collect();
                (scene.id, has)
            })
            .unzip();
        let rare = (0..Category::ALL.len())
            .find(|&c| {
                let n = has.iter().filter(|h| h[c]).count();
                (0..10).any(|i| !has[i][c]) && n >= 17
            })
            .map(|c| Category::ALL[c])
            .expect("a category that some of the first houses lack");
        // 44 episodes: three a house, the parallel pass's 15th house asked for two.
        let mut opts = options(TaskKind::ObjectNav, 44, 1);
        opts.categories = vec![rare];
        let want = serial(&opts);
        let asked = 3;
        let short = ids[..14]
            .iter()
            .filter(|id| want.iter().filter(|e| e.scene_id == **id).count() < asked)
            .count();
        assert!(
            short > 0,
            "{rare:?}: no house gave fewer episodes than asked"
        );
        assert_eq!(want.len(), 44, "{rare:?}");
        // Which episodes first (short to print), then all of each.
        let keys = |eps: &[Episode]| -> Vec<(String, String)> {
            eps.iter()
                .map(|e| (e.scene_id.clone(), e.episode_id.clone()))
                .collect()
        };
        for threads in [1, 2, 3] {
            opts.threads = threads;
            let got: Vec<Episode> = plan(&opts)
                .expect("a plan")
                .into_iter()
                .map(|p| p.episode)
                .collect();
            assert_eq!(keys(&got), keys(&want), "{rare:?} on {threads} threads");
            assert!(got == want, "{rare:?} on {threads} threads");
        }
    }

    #[test]
    fn recordings_made_before_one_that_cannot_be_made_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let mut opts = options(TaskKind::ImageNav, 1, 1);
        opts.record = Some(dir.path().join("r.rrd"));
        // sysfs takes no new file, for root too.
        opts.mcap = Some(PathBuf::from("/sys/kernel/zson.mcap"));
        opts.out = Some(dir.path().join("out"));
        let e = Sinks::create(&opts).err().expect("the MCAP cannot be made");
        assert!(
            format!("{e:#}").contains("--mcap /sys/kernel/zson.mcap"),
            "{e:#}"
        );
        assert!(!dir.path().join("r.rrd").exists(), "the .rrd is left");
        assert!(!dir.path().join("out").join(TABLE_FILE).exists());
    }

    #[test]
    fn run_options_are_the_flags_as_given_in_key_order() {
        let mut opts = options(TaskKind::ImageNav, 3, 2);
        let text = opts.run_options_text();
        let keys: Vec<String> =
            serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(&text)
                .unwrap()
                .keys()
                .cloned()
                .collect();
        let mut sorted = keys.clone();
        sorted.sort();
        assert_eq!(keys, sorted, "{text}");
        assert!(
            text.starts_with(r#"{"agent":"random","argmax":false,"categories":["#),
            "{text}"
        );
        // The thread count and the files' places are not the run's options.
        opts.threads = 1;
        opts.out = Some(PathBuf::from("elsewhere"));
        opts.record = Some(PathBuf::from("elsewhere.rrd"));
        assert_eq!(opts.run_options_text(), text);
        opts.max_steps = 30;
        assert_ne!(opts.run_options_text(), text);
    }
}
