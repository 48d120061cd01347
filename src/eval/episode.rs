//! One episode on a worker: the environment, the agent and the step records.

use super::options::EvalOptions;
use super::plan::Planned;
use anyhow::{Context, Result};
use std::sync::Arc;
use zson_agent::encoder::{GoalEncoder, View, embed_goal, goal_view, similarity};
use zson_agent::policy::{self, Body, GoalSpec, Policy};
use zson_record::schema::{
    CameraInfo, EpisodeOutcome, EpisodeRecord, EpisodeStart, ImageData, SceneBox, StepRecord,
};
use zson_sim::dataset::load_scene;
use zson_sim::generator::SceneGenerator;
use zson_sim::geom::{Vec2, heading_quaternion};
use zson_sim::geometry::SemanticLabels;
use zson_sim::geometry::{SceneGeometry, Surface};
use zson_sim::map::{MapStyle, TopDownMap};
use zson_sim::render::{Frame, Outputs};
use zson_sim::rng::seed_for;
use zson_sim::task::{Env, Episode, Goal, Observation, StepInfo};

pub(super) fn scene_boxes(geo: &SceneGeometry) -> Vec<SceneBox> {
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

pub(super) fn encode_rgb(frame: &Frame, opts: &EvalOptions) -> Result<ImageData> {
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
pub(super) fn step_record(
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
        reward_terms: t.values(),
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
pub(super) struct HouseCache {
    pub(super) geo: Arc<SceneGeometry>,
    pub(super) env: Env,
    pub(super) boxes: Vec<SceneBox>,
    pub(super) map: Option<ImageData>,
}

/// A worker: one agent, the last house's environment.
pub(super) struct Worker<'a> {
    pub(super) opts: &'a EvalOptions,
    pub(super) agent: Box<dyn Policy>,
    pub(super) encoder: Option<&'a dyn GoalEncoder>,
    pub(super) house: Option<HouseCache>,
}

/// The worker's environment for house `scene_id`, built when the house changes.
pub(super) fn ensure_house<'h>(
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
    pub(super) fn run(&mut self, p: &Planned) -> Result<EpisodeRecord> {
        let opts = self.opts;
        let ep = &p.episode;
        let key = format!("{}/{}", ep.scene_id, ep.episode_id);
        let agent_name = self.agent.name().to_string();
        let images = opts.records_images();
        // The agent's inputs, and what the recorded goal–view similarity's encoder reads.
        let needs = self
            .agent
            .outputs()
            .union(self.encoder.map_or(Outputs::NONE, |e| e.outputs()));
        let house = ensure_house(&mut self.house, opts, &ep.scene_id, needs)?;
        let geo = house.geo.clone();
        let env = &mut house.env;
        let mut obs = env.reset(ep)?;
        let cam = opts.config.camera;
        let encoder = self.encoder;
        // The goal as the task gives it to the agent: the object's name, or the goal image.
        let goal_frame = match &ep.goal {
            Goal::Image { position, heading } => Some(goal_view(&geo, &cam, *position, *heading)),
            Goal::Object(_) => None,
        };
        let text = ep.goal_text();
        let spec = match &goal_frame {
            Some(frame) => GoalSpec::Image(frame),
            None => GoalSpec::Text(&text),
        };
        self.agent
            .reset(spec, &Body::of(env), seed_for(p.seed, &key))
            .with_context(|| format!("{} ep {}", ep.scene_id, ep.episode_id))?;
        let (goal_position, goal_rotation, goal_image, goal_embedding) = match &ep.goal {
            Goal::Image { position, heading } => {
                // The goal image the agent is given: the view from the goal pose.
                let view = goal_frame.as_ref().context("the goal view")?;
                let embedding = encoder
                    .map(|e| {
                        e.embed_view(View {
                            frame: view,
                            labels: SemanticLabels::of(&geo),
                        })
                    })
                    .transpose()?;
                let img = if images {
                    Some(encode_rgb(view, opts)?)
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
                        labels: SemanticLabels::of(&geo),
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
            privileged: Some(!opts.privileged().is_empty()),
            config: opts.config.name.into(),
            seed: p.seed,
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
        let (last, ended) = loop {
            let sim = self.agent.privileged().then_some(&*env);
            let decision = self
                .agent
                .act(&obs, &Body::of(env), sim)
                .with_context(|| format!("{} ep {}", ep.scene_id, ep.episode_id))?;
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
            let ended = r.outcome();
            obs = r.observation;
            if let Some(outcome) = ended {
                break (r.info, outcome);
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
            outcome: Some(ended),
        };
        Ok(EpisodeRecord {
            start,
            steps,
            outcome,
        })
    }
}
