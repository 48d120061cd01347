//! Vectorised training environments: `n` simulator environments over the train-split houses,
//! stepped together (in parallel on rayon's pool), each resetting itself when its episode ends.
//!
//! Which episode an environment runs is a function of its index and how many episodes it has
//! started (its cursor): environment `s` takes house blocks `s, s + n, s + 2n, …` of a seeded
//! permutation of the split and runs `episodes_per_house` episodes in each. A trainer that saves
//! the cursors therefore resumes with exactly the episodes an uninterrupted run would have had.

use std::path::PathBuf;
use std::sync::Arc;

use rayon::prelude::*;
use zson_sim::category::Category;
use zson_sim::config::AgentConfig;
use zson_sim::dataset::TaskKind;
use zson_sim::episodes::{imagenav_episodes, objectnav_episodes};
use zson_sim::generator::{SceneGenerator, Split};
use zson_sim::geometry::SceneGeometry;
use zson_sim::geometry::SemanticLabels;
use zson_sim::motion::Action;
use zson_sim::render::{Frame, Outputs};
use zson_sim::reward::RewardKind;
use zson_sim::rng::{Rng, seed_for};
use zson_sim::task::{Env, Episode, Goal};

use crate::encoder::{EncoderError, GoalEncoder, View, observation_features};
use crate::goal_cache::{GoalCache, GoalCacheError};

/// What the training environments run.
#[derive(Debug, Clone)]
pub struct TrainSetup {
    /// ImageNav (the paper's training task) or ObjectNav (fine-tuning).
    pub task: TaskKind,
    /// The houses.
    pub split: Split,
    /// How many of the split's houses to use (the first of the seeded permutation).
    pub houses: usize,
    /// Distinct episodes of a house.
    pub episodes_per_house: usize,
    /// Times an environment runs through a house's episodes before it moves to its next house
    /// (houses take a while to build; their distance fields are kept for the passes).
    pub passes: usize,
    /// The agent (its camera gives the observations).
    pub config: AgentConfig,
    /// ZSON's reward or Habitat's ObjectNav reward.
    pub reward: RewardKind,
    /// Step limit.
    pub max_steps: u32,
    /// Geodesic start–goal distances of ImageNav episodes, metres (from, to).
    pub distance: (f32, f32),
    /// ObjectNav goal categories.
    pub categories: Vec<Category>,
    /// Seeds the house order and the episodes.
    pub seed: u64,
    /// Whether each step needs the goal encoder's embedding of the observation (EmbCLIP).
    pub obs_embedding: bool,
    /// With `obs_embedding`: the side of the grid of patch similarities that follows the
    /// embedding (`encoder::observation_features`; 0: none).
    pub patches: usize,
    /// Directory of per-house goal-embedding caches (ImageNav): read when present, written when
    /// computed, so that goal views are embedded once.
    pub goal_cache: Option<PathBuf>,
}

/// The training camera: configuration B's body and field of view at 160 × 120 (B's 640 × 480
/// scaled by a quarter). Observations are resized to the network's square input either way, so
/// evaluating at B's full resolution shows the policy the same picture, rendered finer.
pub fn training_config() -> AgentConfig {
    let mut c = AgentConfig::B;
    c.camera.width = 160;
    c.camera.height = 120;
    c
}

impl TrainSetup {
    /// ImageNav on all 800 train-split houses with ZSON's reward, 500-step episodes, 16 episodes
    /// a house run three times over, the training camera, the EmbCLIP observation embedding on.
    pub fn imagenav_default(seed: u64) -> Self {
        Self {
            task: TaskKind::ImageNav,
            split: Split::Train,
            houses: Split::Train.len(),
            episodes_per_house: 16,
            passes: 3,
            config: training_config(),
            reward: RewardKind::Zson { angle_radius: 1.0 },
            max_steps: 500,
            distance: (1.5, 10.0),
            categories: Vec::new(),
            seed,
            obs_embedding: true,
            patches: 3,
            goal_cache: None,
        }
    }
}

/// Errors of the training environments.
#[derive(Debug, thiserror::Error)]
pub enum VecEnvError {
    /// A house could not be built.
    #[error("house {scene}: {message}")]
    House {
        /// The scene id.
        scene: String,
        /// What failed.
        message: String,
    },
    /// The goal encoder failed.
    #[error(transparent)]
    Encoder(#[from] EncoderError),
    /// The goal cache could not be read or written.
    #[error(transparent)]
    Cache(#[from] GoalCacheError),
}

/// One environment's house: its simulator, episodes and their goal embeddings.
struct House {
    env: Env,
    episodes: Vec<Episode>,
    goals: Vec<Vec<f32>>,
}

/// One training environment.
struct Slot {
    index: usize,
    /// The next episode's position in the slot's stream.
    cursor: u64,
    /// The running episode's position.
    current: u64,
    house: Option<(usize, House)>,
    frame: Frame,
    goal: Vec<f32>,
    obs_embedding: Vec<f32>,
}

/// What one environment reports after a step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Transition {
    /// The step's reward.
    pub reward: f32,
    /// The episode ended with this step (the environment has already reset).
    pub done: bool,
    /// The ended episode's success (when `done`).
    pub success: bool,
    /// The ended episode's SPL (when `done`).
    pub spl: f32,
    /// The step collided.
    pub collided: bool,
}

/// `n` environments stepped together.
pub struct VecEnv {
    setup: TrainSetup,
    order: Vec<usize>,
    encoder: Arc<dyn GoalEncoder>,
    slots: Vec<Slot>,
}

impl VecEnv {
    /// `n` environments, each at its `cursors[i]`-th episode (zeros for a fresh run).
    pub fn new(
        setup: TrainSetup,
        encoder: Arc<dyn GoalEncoder>,
        cursors: &[u64],
    ) -> Result<Self, VecEnvError> {
        let mut order: Vec<usize> = (0..setup.split.len()).collect();
        Rng::new(seed_for(setup.seed, "house-order")).shuffle(&mut order);
        order.truncate(setup.houses.clamp(1, setup.split.len()));
        let slots = cursors
            .iter()
            .enumerate()
            .map(|(index, &cursor)| Slot {
                index,
                cursor,
                current: cursor,
                house: None,
                frame: Frame::default(),
                goal: Vec::new(),
                obs_embedding: Vec::new(),
            })
            .collect();
        let mut v = Self {
            setup,
            order,
            encoder,
            slots,
        };
        let (setup, order, encoder) = (&v.setup, &v.order, v.encoder.as_ref());
        let n = v.slots.len();
        v.slots
            .par_iter_mut()
            .try_for_each(|s| s.start(n, setup, order, encoder))?;
        Ok(v)
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Each environment's running episode (its position in the environment's stream): a set
    /// made with these cursors starts these episodes.
    pub fn cursors(&self) -> Vec<u64> {
        self.slots.iter().map(|s| s.current).collect()
    }

    /// The current observations.
    pub fn frames(&self) -> Vec<&Frame> {
        self.slots.iter().map(|s| &s.frame).collect()
    }

    /// The current episodes' goal embeddings.
    pub fn goals(&self) -> Vec<&[f32]> {
        self.slots.iter().map(|s| s.goal.as_slice()).collect()
    }

    /// The goal encoder's embeddings of the current observations (empty without the option).
    pub fn obs_embeddings(&self) -> Vec<&[f32]> {
        self.slots
            .iter()
            .map(|s| s.obs_embedding.as_slice())
            .collect()
    }

    /// The shortest-path follower's action in every environment (imitation's labels).
    pub fn oracle_actions(&self) -> Vec<Action> {
        self.slots
            .iter()
            .map(|s| {
                s.house
                    .as_ref()
                    .map_or(Action::Stop, |(_, h)| h.env.oracle_action())
            })
            .collect()
    }

    /// Every environment takes its action; those whose episode ended start their next one.
    pub fn step(&mut self, actions: &[Action]) -> Result<Vec<Transition>, VecEnvError> {
        let (setup, order, encoder) = (&self.setup, &self.order, self.encoder.as_ref());
        let n = self.slots.len();
        self.slots
            .par_iter_mut()
            .zip(actions)
            .map(|(s, &a)| s.step(a, n, setup, order, encoder))
            .collect()
    }

    /// Ends every running episode and starts each environment's next one (a checkpoint
    /// boundary: the trainer's state then holds no half-run episode).
    pub fn restart(&mut self) -> Result<(), VecEnvError> {
        let (setup, order, encoder) = (&self.setup, &self.order, self.encoder.as_ref());
        let n = self.slots.len();
        self.slots
            .par_iter_mut()
            .try_for_each(|s| s.start(n, setup, order, encoder))
    }
}

impl Slot {
    /// Loads the house of the slot's cursor if needed and resets to its episode.
    fn start(
        &mut self,
        slots: usize,
        setup: &TrainSetup,
        order: &[usize],
        encoder: &dyn GoalEncoder,
    ) -> Result<(), VecEnvError> {
        loop {
            let per = (setup.episodes_per_house.max(1) * setup.passes.max(1)) as u64;
            let block = self.cursor / per;
            // Slots interleave over the house order, so that they are in different houses.
            let j = (block as usize * slots + self.index) % order.len();
            let house_index = order[j];
            if self.house.as_ref().map(|(h, _)| *h) != Some(house_index) {
                self.house = Some((house_index, load_house(setup, house_index, encoder)?));
            }
            let Some((_, house)) = self.house.as_mut() else {
                unreachable!("house loaded above")
            };
            let k = (self.cursor % per) as usize;
            self.current = self.cursor;
            self.cursor += 1;
            if house.episodes.is_empty() {
                // A house without usable episodes: move on to the next block.
                self.cursor = (block + 1) * per;
                continue;
            }
            let ep = &house.episodes[k % house.episodes.len()];
            let obs = house
                .env
                .reset(ep)
                .map_err(|e| house_error(&ep.scene_id, &e))?;
            self.goal = house.goals[k % house.goals.len()].clone();
            self.frame = obs.frame;
            self.embed_observation(setup, encoder)?;
            return Ok(());
        }
    }

    fn embed_observation(
        &mut self,
        setup: &TrainSetup,
        encoder: &dyn GoalEncoder,
    ) -> Result<(), VecEnvError> {
        if setup.obs_embedding
            && let Some((_, house)) = &self.house
        {
            self.obs_embedding = observation_features(
                encoder,
                View {
                    frame: &self.frame,
                    labels: SemanticLabels::of(house.env.geometry()),
                },
                &self.goal,
                setup.patches,
            )?;
        }
        Ok(())
    }

    fn step(
        &mut self,
        action: Action,
        slots: usize,
        setup: &TrainSetup,
        order: &[usize],
        encoder: &dyn GoalEncoder,
    ) -> Result<Transition, VecEnvError> {
        let Some((_, house)) = self.house.as_mut() else {
            return Err(VecEnvError::House {
                scene: String::new(),
                message: "stepped before a house was loaded".into(),
            });
        };
        // The scene id is read only on failure: no allocation a step.
        let r = match house.env.step(action) {
            Ok(r) => r,
            Err(e) => return Err(house_error(&house.env.geometry().scene.id, &e)),
        };
        let t = Transition {
            reward: r.reward,
            done: r.done(),
            success: r.info.success,
            spl: r.info.spl,
            collided: r.info.collided,
        };
        if r.done() {
            self.start(slots, setup, order, encoder)?;
        } else {
            self.frame = r.observation.frame;
            self.embed_observation(setup, encoder)?;
        }
        Ok(t)
    }
}

fn house_error(scene: &str, e: &dyn std::fmt::Display) -> VecEnvError {
    VecEnvError::House {
        scene: scene.to_string(),
        message: e.to_string(),
    }
}

/// Builds house `index` of the split: its environment, episodes and goal embeddings.
fn load_house(
    setup: &TrainSetup,
    index: usize,
    encoder: &dyn GoalEncoder,
) -> Result<House, VecEnvError> {
    let scene_id = setup.split.scene_id(index);
    let scene = SceneGenerator::new()
        .split_scene(setup.split, index)
        .map_err(|e| house_error(&scene_id, &e))?;
    let geo = Arc::new(SceneGeometry::new(scene).map_err(|e| house_error(&scene_id, &e))?);
    // RGB for the visual encoder; the goal encoder's own inputs for the observation embedding.
    let outputs = if setup.obs_embedding {
        Outputs::RGB.union(encoder.outputs())
    } else {
        Outputs::RGB
    };
    let mut env = Env::new(geo.clone(), setup.config, Some(outputs));
    env.max_steps = setup.max_steps;
    env.field_cache = setup.episodes_per_house.max(1);
    env.set_reward(setup.reward);
    let seed = seed_for(setup.seed, &scene_id);
    let n = setup.episodes_per_house.max(1);
    let episodes = match setup.task {
        TaskKind::ImageNav => {
            let (lo, hi) = setup.distance;
            imagenav_episodes(&geo, env.nav(), n, seed, lo, hi)
        }
        TaskKind::ObjectNav => objectnav_episodes(&geo, env.nav(), &setup.categories, n, seed, 1.0),
    };
    let goals = goal_embeddings(setup, &scene_id, &geo, &episodes, encoder)?;
    Ok(House {
        env,
        episodes,
        goals,
    })
}

/// The episodes' goal embeddings: text embeddings for object goals; for image goals the goal
/// view's (heading 0 of the goal cache), read from the cache directory when it holds the house.
fn goal_embeddings(
    setup: &TrainSetup,
    scene_id: &str,
    geo: &SceneGeometry,
    episodes: &[Episode],
    encoder: &dyn GoalEncoder,
) -> Result<Vec<Vec<f32>>, VecEnvError> {
    if setup.task == TaskKind::ObjectNav {
        return episodes
            .iter()
            .map(|e| match &e.goal {
                Goal::Object(g) => encoder.embed_text(&g.text).map_err(VecEnvError::from),
                Goal::Image { .. } => Err(house_error(scene_id, &"an image goal in ObjectNav")),
            })
            .collect();
    }
    let path = setup.goal_cache.as_ref().map(|d| {
        d.join(format!(
            "{}-{}-seed{}-{}eps.zsg",
            scene_id.replace('/', "_"),
            setup.config.name,
            setup.seed,
            episodes.len()
        ))
    });
    let cache = match &path {
        Some(p) if p.exists() => {
            let c = GoalCache::load(p)?;
            if c.encoder() == encoder.name()
                && c.dim() == encoder.dim()
                && c.len() == episodes.len()
            {
                Some(c)
            } else {
                None
            }
        }
        _ => None,
    };
    let cache = match cache {
        Some(c) => c,
        None => {
            let c = GoalCache::build_in(episodes, geo, encoder, &setup.config)?;
            if let Some(p) = &path {
                if let Some(d) = p.parent() {
                    std::fs::create_dir_all(d).map_err(|source| GoalCacheError::Io {
                        path: d.to_path_buf(),
                        source,
                    })?;
                }
                c.save(p)?;
            }
            c
        }
    };
    episodes
        .iter()
        .map(|e| {
            cache
                .get(&e.scene_id, &e.episode_id, 0)
                .map(<[f32]>::to_vec)
                .ok_or_else(|| {
                    house_error(
                        scene_id,
                        &format!("goal cache lacks episode {}", e.episode_id),
                    )
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::concept::ConceptEncoder;

    fn setup(obs_embedding: bool) -> TrainSetup {
        TrainSetup {
            task: TaskKind::ImageNav,
            split: Split::Train,
            houses: 4,
            episodes_per_house: 2,
            passes: 1,
            config: AgentConfig::A,
            reward: RewardKind::Zson { angle_radius: 1.0 },
            max_steps: 20,
            distance: (1.5, 10.0),
            categories: Vec::new(),
            seed: 1,
            obs_embedding,
            patches: 3,
            goal_cache: None,
        }
    }

    #[test]
    fn environments_reset_themselves_and_resume_from_cursors() {
        let enc: Arc<dyn GoalEncoder> = Arc::new(ConceptEncoder::new(Default::default()));
        let mut v = VecEnv::new(setup(true), enc.clone(), &[0, 0]).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v.goals()[0].len(), enc.dim());
        // The view's embedding, then its 3×3 patch similarities, centred.
        let feats = v.obs_embeddings()[1];
        assert_eq!(feats.len(), enc.dim() + 9);
        let centred: f32 = feats[enc.dim()..].iter().sum();
        assert!(centred.abs() < 1e-3, "patch similarities sum to {centred}");
        let mut dones = 0;
        for _ in 0..45 {
            let t = v.step(&[Action::MoveForward, Action::TurnLeft]).unwrap();
            dones += t.iter().filter(|t| t.done).count();
        }
        // Twenty-step limit: each environment ended at least twice.
        assert!(dones >= 4, "{dones} episodes ended");
        // A new set at the cursors starts the episodes the old one is running.
        v.restart().unwrap();
        let cursors = v.cursors();
        assert!(cursors.iter().all(|&c| c >= 3), "{cursors:?}");
        let w = VecEnv::new(setup(true), enc, &cursors).unwrap();
        for i in 0..2 {
            assert!(!w.frames()[i].rgb.is_empty());
            assert_eq!(v.frames()[i].rgb, w.frames()[i].rgb);
        }
        assert_eq!(v.goals(), w.goals());
        assert_eq!(v.cursors(), w.cursors());
    }
}
