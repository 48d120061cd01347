//! Episodes and the environment: a Gymnasium-like `reset` / `step` over one scene, for ImageNav
//! and ObjectNav, with Habitat's metrics and the paper's rewards.

use std::cell::RefCell;
use std::sync::Arc;

use crate::category::Category;
use crate::config::AgentConfig;
use crate::geom::{Vec2, heading_forward, wrap_angle};
use crate::geometry::{SceneGeometry, SemanticKind};
use crate::metrics;
use crate::motion::{Action, AgentState, Collider};
use crate::nav::{DistanceField, NavGrid};
use crate::render::{Frame, Outputs, Renderer};
use crate::reward::{RewardInput, RewardKind, RewardTerms};
use crate::room::RoomType;

/// Default step limit (Habitat's and ZSON's).
pub const MAX_STEPS: u32 = 500;
/// ImageNav success distance, metres.
pub const IMAGENAV_SUCCESS_DISTANCE: f32 = 1.0;
/// ImageNav angle-success threshold, degrees.
pub const IMAGENAV_SUCCESS_ANGLE_DEG: f32 = 25.0;
/// ObjectNav success distance to a view point, metres.
pub const OBJECTNAV_SUCCESS_DISTANCE: f32 = 0.1;

/// An object goal: a text and the instances that satisfy it.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectGoal {
    /// The goal as the agent is told it ("sofa", "kitchen sink", "a sink and a stove").
    pub text: String,
    /// The category sought.
    pub category: Category,
    /// For a room-qualified goal: only instances in rooms of this type count.
    pub room: Option<RoomType>,
    /// For a compound goal: only instances in a room that also holds this category count.
    pub with: Option<Category>,
    /// The qualifying instances, each with its view points.
    pub instances: Vec<GoalInstance>,
}

/// One object instance that satisfies a goal.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalInstance {
    /// Index of the object in the scene's objects.
    pub object: u32,
    /// Its position `[x, z]` (footprint centre).
    pub position: [f32; 2],
    /// View points `[x, z]`: navigable places within 1 m of it that see it.
    pub view_points: Vec<[f32; 2]>,
}

impl ObjectGoal {
    /// Every view point of every instance.
    pub fn view_points(&self) -> impl Iterator<Item = [f32; 2]> + '_ {
        self.instances
            .iter()
            .flat_map(|i| i.view_points.iter().copied())
    }

    /// The object indices of the instances.
    pub fn object_ids(&self) -> impl Iterator<Item = u32> + '_ {
        self.instances.iter().map(|i| i.object)
    }
}

/// What an episode asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum Goal {
    /// ImageNav: reach the place where the goal image was taken.
    Image {
        /// Goal position `[x, z]`.
        position: [f32; 2],
        /// Goal heading, radians.
        heading: f32,
    },
    /// ObjectNav: find an object.
    Object(ObjectGoal),
}

/// One episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// Episode id (unique within its scene).
    pub episode_id: String,
    /// Scene id.
    pub scene_id: String,
    /// Start position `[x, z]`.
    pub start_position: [f32; 2],
    /// Start heading, radians.
    pub start_heading: f32,
    /// The goal.
    pub goal: Goal,
    /// Geodesic start-to-goal distance, metres (SPL's shortest path).
    pub geodesic_distance: f32,
}

impl Episode {
    /// The goal points the distance field is built on.
    pub fn goal_points(&self) -> Vec<Vec2> {
        match &self.goal {
            Goal::Image { position, .. } => vec![Vec2::from(*position)],
            Goal::Object(g) => g.view_points().map(Vec2::from).collect(),
        }
    }

    /// The success distance of this episode's task.
    pub fn success_distance(&self) -> f32 {
        match self.goal {
            Goal::Image { .. } => IMAGENAV_SUCCESS_DISTANCE,
            Goal::Object(_) => OBJECTNAV_SUCCESS_DISTANCE,
        }
    }

    /// The task's name: "imagenav" or "objectnav".
    pub fn task_name(&self) -> &'static str {
        match self.goal {
            Goal::Image { .. } => "imagenav",
            Goal::Object(_) => "objectnav",
        }
    }

    /// The goal's text (ObjectNav) or a description (ImageNav).
    pub fn goal_text(&self) -> String {
        match &self.goal {
            Goal::Image { position, .. } => {
                format!("image goal at [{:.2}, {:.2}]", position[0], position[1])
            }
            Goal::Object(g) => g.text.clone(),
        }
    }
}

/// An observation.
#[derive(Debug, Clone, Default)]
pub struct Observation {
    /// The rendered view (empty buffers when rendering is off).
    pub frame: Frame,
    /// Agent position `[x, y, z]` (y = 0 on the floor).
    pub position: [f32; 3],
    /// Agent rotation, unit quaternion `[x, y, z, w]`.
    pub rotation: [f32; 4],
    /// Agent heading, radians.
    pub heading: f32,
}

/// What a step reports besides the observation.
#[derive(Debug, Clone, PartialEq)]
pub struct StepInfo {
    /// Geodesic distance to the goal.
    pub distance_to_goal: f32,
    /// Angle between the agent's and the goal's headings (ImageNav; 0 for ObjectNav), radians.
    pub angle_to_goal: f32,
    /// Success (only true on the STOP that ends a successful episode).
    pub success: bool,
    /// ImageNav angle success.
    pub angle_success: bool,
    /// SPL so far (final at the end).
    pub spl: f32,
    /// SoftSPL so far.
    pub soft_spl: f32,
    /// This step's motion hit an obstacle.
    pub collided: bool,
    /// Collisions so far.
    pub collisions: u32,
    /// Actions taken so far.
    pub num_steps: u32,
    /// Path length walked so far, metres.
    pub path_length: f32,
    /// The room the agent is in.
    pub room: Option<RoomType>,
    /// How much of the goal the view shows, when rendering semantic ids. ObjectNav: the
    /// fraction of the image showing a qualifying goal instance. ImageNav: how much of the goal
    /// view's objects the view shows ([`image_goal_overlap`]: 1 when it shows each of them as
    /// fully as the goal view does); `None` when the goal view shows no object.
    pub goal_visible: Option<f32>,
    /// The reward's terms.
    pub reward_terms: RewardTerms,
}

/// The objects' semantic ids in `frame` and the share of the image each covers, in id order.
pub fn object_coverage(geo: &SceneGeometry, frame: &Frame) -> Vec<(u16, f32)> {
    frame
        .coverage()
        .into_iter()
        .filter(|&(id, _)| {
            geo.semantic_info(id)
                .is_some_and(|i| matches!(i.kind, SemanticKind::Object(_)))
        })
        .collect()
}

/// How much of an image goal's objects a view shows: the histogram intersection of the two
/// views' object coverages (each object counted up to the share the goal view gives it), over
/// the goal view's total object share. 1 when the view shows every object of the goal view at
/// least as fully; 0 when it shows none of them. Both lists in id order.
pub fn image_goal_overlap(goal: &[(u16, f32)], view: &[(u16, f32)]) -> f32 {
    let total: f32 = goal.iter().map(|(_, s)| s).sum();
    if total <= 0.0 {
        return 0.0;
    }
    let mut shared = 0.0;
    let mut v = view.iter().peekable();
    for &(id, g) in goal {
        while v.next_if(|(vid, _)| *vid < id).is_some() {}
        if let Some(&&(vid, s)) = v.peek()
            && vid == id
        {
            shared += g.min(s);
        }
    }
    (shared / total).min(1.0)
}

/// How an episode ended.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// STOP within the success distance (and, for ImageNav's angle success, facing the goal).
    Success,
    /// STOP anywhere else.
    StoppedOutside,
    /// The step limit came first (also when STOP outside came on the last step).
    StepLimit,
}

impl Outcome {
    /// Every outcome.
    pub const ALL: [Outcome; 3] = [
        Outcome::Success,
        Outcome::StoppedOutside,
        Outcome::StepLimit,
    ];

    /// The name files use ("success", "stopped_outside", "step_limit").
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::StoppedOutside => "stopped_outside",
            Outcome::StepLimit => "step_limit",
        }
    }

    /// The outcome a name names.
    pub fn from_name(name: &str) -> Option<Outcome> {
        Outcome::ALL.into_iter().find(|o| o.name() == name)
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The result of a step, as Gymnasium's `step` returns it.
#[derive(Debug, Clone)]
pub struct StepResult {
    /// The new observation.
    pub observation: Observation,
    /// The reward.
    pub reward: f32,
    /// The agent ended the episode (STOP).
    pub terminated: bool,
    /// The step limit ended it (whether or not the agent also called STOP).
    pub truncated: bool,
    /// Metrics and diagnostics.
    pub info: StepInfo,
}

impl StepResult {
    /// Whether the episode is over.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }

    /// How the episode ended, once it has.
    pub fn outcome(&self) -> Option<Outcome> {
        if self.info.success {
            Some(Outcome::Success)
        } else if self.truncated {
            Some(Outcome::StepLimit)
        } else if self.terminated {
            Some(Outcome::StoppedOutside)
        } else {
            None
        }
    }
}

/// Errors from using the environment.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The episode is for another scene.
    #[error("episode {episode} is for scene {episode_scene}, but this environment holds {scene}")]
    WrongScene {
        /// The episode id.
        episode: String,
        /// Its scene.
        episode_scene: String,
        /// The environment's scene.
        scene: String,
    },
    /// The episode starts off the navigable area.
    #[error(
        "episode {episode}: start [{x:.2}, {z:.2}] is not on the navigable area for radius {radius} m"
    )]
    StartNotNavigable {
        /// The episode id.
        episode: String,
        /// Start x.
        x: f32,
        /// Start z.
        z: f32,
        /// The agent radius.
        radius: f32,
    },
    /// `step` without a running episode.
    #[error("step() called before reset() or after the episode ended")]
    NotRunning,
}

/// The environment: one scene, one agent configuration.
pub struct Env {
    geo: Arc<SceneGeometry>,
    config: AgentConfig,
    nav: NavGrid,
    collider: Collider,
    renderer: Renderer,
    outputs: Option<Outputs>,
    /// Step limit.
    pub max_steps: u32,
    /// Distance fields kept for recent goal sets (8 by default; a trainer cycling through a
    /// house's episodes keeps one per episode).
    pub field_cache: usize,
    reward_kind: Option<RewardKind>,
    episode: Option<Episode>,
    /// Distance fields of recent goal sets, the running episode's first (most recent first).
    fields: Vec<(Vec<Vec2>, DistanceField)>,
    state: AgentState,
    info: Option<StepInfo>,
    running: bool,
    /// For every semantic id, 1 when it is a goal instance: a branch-free lookup a pixel (the
    /// count over a 640×480 frame was a quarter of an unrecorded configuration-B run).
    goal_ids: Box<[u8; 1 << 16]>,
    /// Whether the running episode's goal has instances.
    has_goal_ids: bool,
    /// ImageNav: the objects' semantic ids in the goal view and the share of it each covers,
    /// in id order (empty for ObjectNav, or when the goal view shows no object).
    goal_view_objects: Vec<(u16, f32)>,
    /// The oracle's plan for the running episode: each state and the action taken in it.
    plan: RefCell<Vec<(AgentState, Action)>>,
}

/// Distance fields an environment keeps (goal sets of recent episodes).
const FIELD_CACHE: usize = 8;

impl Env {
    /// An environment over `geo` for an agent of `config`, rendering `outputs` (None: no images).
    pub fn new(geo: Arc<SceneGeometry>, config: AgentConfig, outputs: Option<Outputs>) -> Self {
        let nav = NavGrid::new(&geo, config.radius, config.height);
        let collider = Collider::new(&geo, config.radius, config.height);
        Self {
            geo,
            config,
            nav,
            collider,
            renderer: Renderer::new(),
            outputs,
            max_steps: MAX_STEPS,
            field_cache: FIELD_CACHE,
            reward_kind: None,
            episode: None,
            fields: Vec::new(),
            state: AgentState {
                position: Vec2::ZERO,
                heading: 0.0,
            },
            info: None,
            running: false,
            goal_ids: Box::new([0; 1 << 16]),
            has_goal_ids: false,
            goal_view_objects: Vec::new(),
            plan: RefCell::new(Vec::new()),
        }
    }

    /// The scene.
    pub fn geometry(&self) -> &Arc<SceneGeometry> {
        &self.geo
    }

    /// The navigable area for this agent.
    pub fn nav(&self) -> &NavGrid {
        &self.nav
    }

    /// The agent configuration.
    pub fn config(&self) -> &AgentConfig {
        &self.config
    }

    /// The current agent state.
    pub fn state(&self) -> AgentState {
        self.state
    }

    /// The running episode's distance field.
    pub fn distance_field(&self) -> Option<&DistanceField> {
        self.fields.first().map(|(_, f)| f)
    }

    /// Overrides the reward (default: ZSON's for ImageNav, Habitat's ObjectNav reward for ObjectNav).
    pub fn set_reward(&mut self, kind: RewardKind) {
        self.reward_kind = Some(kind);
    }

    /// Which images to render (None: none, for speed).
    pub fn set_outputs(&mut self, outputs: Option<Outputs>) {
        self.outputs = outputs;
    }

    /// Starts an episode.
    pub fn reset(&mut self, episode: &Episode) -> Result<Observation, EnvError> {
        if episode.scene_id != self.geo.scene.id {
            return Err(EnvError::WrongScene {
                episode: episode.episode_id.clone(),
                episode_scene: episode.scene_id.clone(),
                scene: self.geo.scene.id.clone(),
            });
        }
        let start = Vec2::from(episode.start_position);
        if !self.nav.is_navigable(start) {
            return Err(EnvError::StartNotNavigable {
                episode: episode.episode_id.clone(),
                x: start.x,
                z: start.y,
                radius: self.config.radius,
            });
        }
        // Episodes of a house often share a goal set (a category): keep a few fields.
        let goal = episode.goal_points();
        match self.fields.iter().position(|(g, _)| *g == goal) {
            Some(i) => {
                let f = self.fields.remove(i);
                self.fields.insert(0, f);
            }
            None => {
                let f = DistanceField::new(&self.nav, &goal);
                self.fields.insert(0, (goal, f));
                self.fields.truncate(self.field_cache.max(1));
            }
        }
        self.goal_ids.fill(0);
        self.has_goal_ids = false;
        self.goal_view_objects.clear();
        match &episode.goal {
            Goal::Object(g) => {
                for i in g.object_ids() {
                    self.goal_ids[usize::from(self.geo.object_semantic_id(i as usize))] = 1;
                    self.has_goal_ids = true;
                }
            }
            Goal::Image { position, heading } if self.outputs.is_some_and(|o| o.semantic) => {
                let mut view = Frame::default();
                self.renderer.render(
                    &self.geo,
                    &self.config.camera,
                    Vec2::from(*position),
                    *heading,
                    Outputs::SEMANTIC,
                    &mut view,
                );
                self.goal_view_objects = object_coverage(&self.geo, &view);
            }
            Goal::Image { .. } => {}
        }
        self.state = AgentState {
            position: start,
            heading: episode.start_heading,
        };
        self.episode = Some(episode.clone());
        self.running = true;
        self.plan.borrow_mut().clear();
        let obs = self.observe();
        let d = self.distance();
        self.info = Some(StepInfo {
            distance_to_goal: d,
            angle_to_goal: self.angle(),
            success: false,
            angle_success: false,
            spl: 0.0,
            soft_spl: 0.0,
            collided: false,
            collisions: 0,
            num_steps: 0,
            path_length: 0.0,
            room: self.room(),
            goal_visible: self.goal_visible(&obs.frame),
            reward_terms: RewardTerms::default(),
        });
        Ok(obs)
    }

    /// The info of the latest reset or step.
    pub fn info(&self) -> Option<&StepInfo> {
        self.info.as_ref()
    }

    /// The running episode.
    pub fn episode(&self) -> Option<&Episode> {
        self.episode.as_ref()
    }

    fn distance(&self) -> f32 {
        self.distance_field().map_or(f32::INFINITY, |f| {
            f.distance(&self.nav, self.state.position)
        })
    }

    fn angle(&self) -> f32 {
        match self.episode.as_ref().map(|e| &e.goal) {
            Some(Goal::Image { heading, .. }) => wrap_angle(self.state.heading - heading).abs(),
            _ => 0.0,
        }
    }

    fn room(&self) -> Option<RoomType> {
        self.geo
            .room_at(self.state.position)
            .map(|r| self.geo.room_type(r))
    }

    fn goal_visible(&self, frame: &Frame) -> Option<f32> {
        if frame.semantic.is_empty() {
            return None;
        }
        if !self.goal_view_objects.is_empty() {
            return Some(image_goal_overlap(
                &self.goal_view_objects,
                &object_coverage(&self.geo, frame),
            ));
        }
        if !self.has_goal_ids {
            return None;
        }
        let n: u32 = frame
            .semantic
            .iter()
            .map(|&id| u32::from(self.goal_ids[usize::from(id)]))
            .sum();
        Some(n as f32 / frame.semantic.len() as f32)
    }

    /// Renders the current view (following the environment's outputs).
    pub fn observe(&mut self) -> Observation {
        let mut frame = Frame::default();
        if let Some(outputs) = self.outputs {
            self.renderer.render(
                &self.geo,
                &self.config.camera,
                self.state.position,
                self.state.heading,
                outputs,
                &mut frame,
            );
        }
        Observation {
            frame,
            position: [self.state.position.x, 0.0, self.state.position.y],
            rotation: crate::geom::heading_quaternion(self.state.heading),
            heading: self.state.heading,
        }
    }

    /// Takes an action.
    pub fn step(&mut self, action: Action) -> Result<StepResult, EnvError> {
        if !self.running {
            return Err(EnvError::NotRunning);
        }
        let (Some(prev), Some(ep)) = (self.info.clone(), self.episode.as_ref()) else {
            return Err(EnvError::NotRunning);
        };
        let success_distance = ep.success_distance();
        let shortest = ep.geodesic_distance;
        let is_image = matches!(ep.goal, Goal::Image { .. });
        let reward_kind = self.reward_kind.unwrap_or(if is_image {
            RewardKind::Zson {
                angle_radius: IMAGENAV_SUCCESS_DISTANCE,
            }
        } else {
            RewardKind::ObjectNav
        });
        let before = self.state;
        let moved = self.collider.apply(
            before,
            action,
            self.config.forward_step,
            self.config.turn_deg.to_radians(),
            self.config.allow_sliding,
        );
        self.state = moved.state;
        let num_steps = prev.num_steps + 1;
        let path_length = prev.path_length + (moved.state.position - before.position).length();
        let distance = self.distance();
        let angle = self.angle();
        let stop = action == Action::Stop;
        let success = stop && distance <= success_distance;
        let angle_success = success && is_image && angle <= IMAGENAV_SUCCESS_ANGLE_DEG.to_radians();
        let truncated = num_steps >= self.max_steps;
        let done = stop || truncated;
        let terms = reward_kind.terms(&RewardInput {
            success,
            angle_success,
            distance: (prev.distance_to_goal, distance),
            angle: (prev.angle_to_goal, angle),
        });
        let obs = self.observe();
        let info = StepInfo {
            distance_to_goal: distance,
            angle_to_goal: angle,
            success,
            angle_success,
            spl: metrics::spl(success, shortest, path_length),
            soft_spl: metrics::soft_spl(distance, shortest, shortest, path_length),
            collided: moved.collided,
            collisions: prev.collisions + u32::from(moved.collided),
            num_steps,
            path_length,
            room: self.room(),
            goal_visible: self.goal_visible(&obs.frame),
            reward_terms: terms,
        };
        self.info = Some(info.clone());
        self.running = !done;
        Ok(StepResult {
            observation: obs,
            reward: terms.total(),
            terminated: stop,
            truncated,
            info,
        })
    }

    /// The action the shortest-path oracle takes from the current state: the next action of a
    /// plan made with the body's own motion (the simulator's `oracle` module) to a state in the success area
    /// (for ImageNav facing the goal heading), then STOP. The plan is kept while the agent
    /// follows it, and made again from any state off it.
    pub fn oracle_action(&self) -> Action {
        let (Some(ep), Some(field)) = (self.episode.as_ref(), self.distance_field()) else {
            return Action::Stop;
        };
        let now = self.state;
        {
            let plan = self.plan.borrow();
            if let Some((_, a)) = plan.iter().find(|(s, _)| *s == now) {
                return *a;
            }
        }
        // Off the plan (a new episode, or another agent drove here): plan from where the agent is.
        let planner = crate::oracle::Planner {
            collider: &self.collider,
            nav: &self.nav,
            field,
            step: self.config.forward_step,
            turn: self.config.turn_deg.to_radians(),
            sliding: self.config.allow_sliding,
            success_distance: ep.success_distance(),
            heading: match ep.goal {
                Goal::Image { heading, .. } => Some(heading),
                Goal::Object(_) => None,
            },
        };
        match planner.plan(now) {
            Some(plan) => {
                let a = plan[0].1;
                *self.plan.borrow_mut() = plan;
                a
            }
            None => self.greedy_action(ep, field),
        }
    }

    /// The oracle's fallback when no plan reaches the goal: greedy over the 12 headings one
    /// forward step can take.
    fn greedy_action(&self, ep: &Episode, field: &DistanceField) -> Action {
        let p = self.state.position;
        let d = field.distance(&self.nav, p);
        let sd = ep.success_distance();
        // ObjectNav's radius is tighter than one step: aim at the nearest view point's own
        // distance, and stop when inside.
        if d <= sd * 0.999 {
            if let Goal::Image { heading, .. } = ep.goal {
                // Also face the goal heading (angle success) before stopping.
                let diff = wrap_angle(heading - self.state.heading);
                let half = self.config.turn_deg.to_radians() * 0.5;
                if diff.abs() > half {
                    return if diff > 0.0 {
                        Action::TurnLeft
                    } else {
                        Action::TurnRight
                    };
                }
            }
            return Action::Stop;
        }
        // The heading whose step ends nearest the goal (geodesically), preferring fewer turns;
        // turn towards it, or step when it is ahead.
        let turn = self.config.turn_deg.to_radians();
        let n = (std::f32::consts::TAU / turn).round().max(1.0) as i32;
        let step = self.config.forward_step;
        let mut best = (f32::INFINITY, 0i32);
        for k in 0..n {
            let signed = if k <= n / 2 { k } else { k - n };
            let h = self.state.heading + signed as f32 * turn;
            let (end, _) = self.collider.sweep(p, heading_forward(h) * step);
            let score = field.distance(&self.nav, end) + 0.01 * signed.abs() as f32;
            if score < best.0 {
                best = (score, signed);
            }
        }
        match best.1 {
            0 => Action::MoveForward,
            k if k > 0 => Action::TurnLeft,
            _ => Action::TurnRight,
        }
    }
}
