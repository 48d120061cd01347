//! The evaluation loop: episodes of a split, an agent, and the recorders.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use zson_agent::policy::{self, Policy};
use zson_record::rrd::RrdWriter;
use zson_record::schema::{
    CameraInfo, EpisodeOutcome, EpisodeStart, ImageData, SceneBox, StepRecord,
};
use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::dataset::{Dataset, TaskKind};
use zson_sim::episodes::{imagenav_episodes, objectnav_episodes};
use zson_sim::generator::{SceneGenerator, Split};
use zson_sim::geometry::{SceneGeometry, Surface};
use zson_sim::map::{MapStyle, TopDownMap};
use zson_sim::nav::NavGrid;
use zson_sim::render::{Frame, Outputs};
use zson_sim::rng::seed_for;
use zson_sim::task::{Env, Episode, Goal, StepInfo};

/// What to evaluate.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Episodes from a dataset file instead of generated ones.
    pub dataset: Option<PathBuf>,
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
    /// Write a rerun recording here.
    pub record: Option<PathBuf>,
    /// JPEG quality of recorded RGB (1–100).
    pub jpeg_quality: u8,
    /// Goal categories to draw from.
    pub categories: Vec<Category>,
}

/// One finished episode.
#[derive(Debug, Clone)]
pub struct EpisodeResult {
    /// Its goal category (for grouping).
    pub category: String,
    /// Its outcome.
    pub outcome: EpisodeOutcome,
}

/// The episodes of a run, grouped by house, in order.
pub fn plan(opts: &EvalOptions) -> Result<Vec<(Arc<SceneGeometry>, Vec<Episode>)>> {
    let generator = SceneGenerator::new();
    if let Some(path) = &opts.dataset {
        let d = Dataset::load(path, &generator)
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
        let mut out: Vec<(Arc<SceneGeometry>, Vec<Episode>)> = Vec::new();
        for e in d.episodes.into_iter().take(opts.episodes) {
            match out.last_mut() {
                Some((geo, eps)) if geo.scene.id == e.scene_id => eps.push(e),
                _ => {
                    let scene = generator
                        .from_scene_id(&e.scene_id)
                        .with_context(|| format!("unknown scene {}", e.scene_id))??;
                    out.push((Arc::new(SceneGeometry::new(scene)?), vec![e]));
                }
            }
        }
        return Ok(out);
    }
    let houses = opts.split.len();
    let per_house = opts.episodes.div_ceil(houses).max(1);
    let mut left = opts.episodes;
    let mut out = Vec::new();
    for i in 0..houses {
        if left == 0 {
            break;
        }
        let scene = generator
            .split_scene(opts.split, i)
            .with_context(|| format!("generating house {i} of {}", opts.split.name()))?;
        let geo = Arc::new(SceneGeometry::new(scene)?);
        let nav = NavGrid::new(&geo, opts.config.radius, opts.config.height);
        let mut eps = match opts.task {
            TaskKind::ObjectNav => objectnav_episodes(
                &geo,
                &nav,
                &opts.categories,
                per_house.min(left),
                opts.seed,
                1.0,
            ),
            TaskKind::ImageNav => {
                imagenav_episodes(&geo, &nav, per_house.min(left), opts.seed, 1.5, 10.0)
            }
        };
        eps.truncate(left);
        left -= eps.len();
        out.push((geo, eps));
    }
    Ok(out)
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

fn jpeg(frame: &Frame, quality: u8) -> Result<ImageData> {
    let mut bytes = Vec::new();
    let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality.clamp(1, 100));
    let img = image::RgbImage::from_raw(frame.width as u32, frame.height as u32, frame.rgb.clone())
        .context("frame size")?;
    img.write_with_encoder(enc)?;
    Ok(ImageData::Jpeg {
        width: frame.width as u32,
        height: frame.height as u32,
        bytes,
    })
}

fn step_record(
    ep: &Episode,
    step: u32,
    obs: &zson_sim::task::Observation,
    action: Option<u8>,
    reward: f32,
    info: &StepInfo,
    decision: Option<&policy::Decision>,
) -> StepRecord {
    let t = &info.reward_terms;
    StepRecord {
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
        rgb: None,
    }
}

/// Runs the evaluation, calling `progress(done, total, results so far)` after each episode.
pub fn run(
    opts: &EvalOptions,
    mut progress: impl FnMut(usize, usize, &[EpisodeResult]),
) -> Result<Vec<EpisodeResult>> {
    let mut agent: Box<dyn Policy> = policy::by_name(&opts.agent).with_context(|| {
        format!(
            "--agent {}: unknown agent (expected one of {})",
            opts.agent,
            policy::AGENTS.join(", ")
        )
    })?;
    let plan = plan(opts)?;
    let total: usize = plan.iter().map(|(_, e)| e.len()).sum();
    if total == 0 {
        bail!(
            "no episodes: the {} split gave no goals of the chosen categories",
            opts.split.name()
        );
    }
    let mut rrd = match &opts.record {
        Some(p) => {
            if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).with_context(|| {
                    format!("--record {}: cannot create its folder", p.display())
                })?;
            }
            Some(
                RrdWriter::create(p, "zson_eval")
                    .with_context(|| format!("--record {}", p.display()))?,
            )
        }
        None => None,
    };
    let mut results = Vec::new();
    let cam = opts.config.camera;
    for (geo, episodes) in plan {
        let outputs = if rrd.is_some() {
            Outputs::ALL
        } else {
            Outputs {
                rgb: false,
                depth: false,
                semantic: true,
            }
        };
        let mut env = Env::new(geo.clone(), opts.config, Some(outputs));
        env.max_steps = opts.max_steps;
        let (map_img, boxes) = if rrd.is_some() {
            let m = TopDownMap::new(&geo, Some(env.nav()), &MapStyle::default());
            let mut png = Vec::new();
            m.image
                .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
            (
                Some(ImageData::Png {
                    width: m.image.width(),
                    height: m.image.height(),
                    bytes: png,
                }),
                scene_boxes(&geo),
            )
        } else {
            (None, Vec::new())
        };
        for ep in &episodes {
            let key = format!("{}/{}", ep.scene_id, ep.episode_id);
            agent.reset(ep, seed_for(opts.seed, &key));
            let mut obs = env.reset(ep)?;
            let category = match &ep.goal {
                Goal::Object(g) => g.category.name().to_string(),
                Goal::Image { .. } => "imagenav".to_string(),
            };
            if let Some(w) = rrd.as_mut() {
                w.begin(EpisodeStart {
                    scene_id: ep.scene_id.clone(),
                    episode_id: ep.episode_id.clone(),
                    task: ep.task_name().into(),
                    goal: ep.goal_text(),
                    goal_category: Some(category.clone()),
                    agent: agent.name().into(),
                    config: opts.config.name.into(),
                    seed: opts.seed,
                    start_position: obs.position,
                    start_rotation: obs.rotation,
                    geodesic_distance: ep.geodesic_distance,
                    camera: CameraInfo {
                        width: cam.width as u32,
                        height: cam.height as u32,
                        focal: cam.focal(),
                        mount_height: cam.mount_height,
                    },
                    shortest_path: env
                        .distance_field()
                        .map(|f| {
                            f.shortest_path(
                                env.nav(),
                                zson_sim::geom::Vec2::from(ep.start_position),
                            )
                        })
                        .unwrap_or_default()
                        .iter()
                        .map(|p| [p.x, 0.0, p.y])
                        .collect(),
                    goal_embedding: None,
                    boxes: boxes.clone(),
                    map: map_img.clone(),
                    map_origin: [geo.bounds.min.x, geo.bounds.min.y],
                    map_pixels_per_metre: MapStyle::default().pixels_per_metre,
                });
                let info = env.info().cloned().context("reset gave no info")?;
                let mut rec = step_record(ep, 0, &obs, None, 0.0, &info, None);
                rec.rgb = Some(jpeg(&obs.frame, opts.jpeg_quality)?);
                w.step(rec);
            }
            let last = loop {
                let decision = agent.act(&obs, &env);
                let r = env.step(decision.action)?;
                if let Some(w) = rrd.as_mut() {
                    let mut rec = step_record(
                        ep,
                        r.info.num_steps,
                        &r.observation,
                        Some(decision.action.id()),
                        r.reward,
                        &r.info,
                        Some(&decision),
                    );
                    rec.rgb = Some(jpeg(&r.observation.frame, opts.jpeg_quality)?);
                    w.step(rec);
                }
                obs = r.observation;
                if r.done {
                    break r.info;
                }
            };
            let outcome = EpisodeOutcome {
                scene_id: ep.scene_id.clone(),
                episode_id: ep.episode_id.clone(),
                success: if last.success { 1.0 } else { 0.0 },
                spl: last.spl,
                soft_spl: last.soft_spl,
                distance_to_goal: last.distance_to_goal,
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
            if let Some(w) = rrd.as_mut() {
                w.end(&outcome)?;
            }
            results.push(EpisodeResult { category, outcome });
            progress(results.len(), total, &results);
        }
    }
    if let Some(w) = rrd {
        w.finish()?;
    }
    Ok(results)
}
