//! The `Policy` trait every agent implements, and the two baselines that need no network: the
//! uniform random agent and the shortest-path oracle.

use zson_sim::motion::Action;

use crate::encoder::EncoderError;
use zson_sim::config::AgentConfig;
use zson_sim::geometry::SemanticLabels;
use zson_sim::render::Frame;
use zson_sim::render::Outputs;
use zson_sim::rng::Rng;
use zson_sim::task::{Env, Observation};

/// What a policy decided for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The action to take.
    pub action: Action,
    /// Probabilities of the four actions (in action-id order), when the policy has them.
    pub probs: Option<[f32; 4]>,
    /// The critic's value estimate, when the policy has one.
    pub value: Option<f32>,
}

/// What an agent knows besides its observations: its body and camera, and what its semantic
/// sensor's ids stand for. Nothing of where things are: that is the simulator's, and only a
/// privileged agent ([`Policy::privileged`]) is given the simulator.
#[derive(Clone, Copy)]
pub struct Body<'a> {
    /// The body, its actions and its camera.
    pub config: &'a AgentConfig,
    /// The labels of the semantic sensor's ids.
    pub labels: SemanticLabels<'a>,
}

impl<'a> Body<'a> {
    /// The body of the agent in `env`.
    pub fn of(env: &'a Env) -> Self {
        Self {
            config: env.config(),
            labels: SemanticLabels::of(env.geometry()),
        }
    }
}

/// The goal an agent is given when an episode starts, as a task gives it: the object goal's
/// text, or ImageNav's goal image (the view from the goal pose, with every output).
#[derive(Clone, Copy)]
pub enum GoalSpec<'a> {
    /// "sofa", "kitchen sink", "a sink and a stove".
    Text(&'a str),
    /// The goal view.
    Image(&'a Frame),
}

/// An agent. The evaluation loop calls `reset` at the start of each episode, then `act` once per
/// step until the episode ends.
pub trait Policy: Send {
    /// The agent's name, as used by `--agent`.
    fn name(&self) -> &str;
    /// Starts an episode towards `goal`; `seed` is derived from the run seed and the episode key.
    fn reset(&mut self, goal: GoalSpec<'_>, body: &Body<'_>, seed: u64) -> Result<(), PolicyError>;
    /// Chooses an action from the observation and the body. `sim` is the simulator for an agent
    /// that [`Policy::privileged`] says reads it (the oracle), and `None` for every other.
    /// An error (the goal encoder or the network failing) ends the run: no action is made up.
    fn act(
        &mut self,
        observation: &Observation,
        body: &Body<'_>,
        sim: Option<&Env>,
    ) -> Result<Decision, PolicyError>;
    /// Whether the agent reads the simulator's truth (its runs say they were privileged).
    fn privileged(&self) -> bool {
        false
    }
    /// The sensors the policy needs rendered, besides what the recorders ask for.
    fn outputs(&self) -> Outputs {
        Outputs {
            rgb: false,
            depth: false,
            semantic: false,
        }
    }
}

/// Why a policy could not choose an action.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The goal encoder failed on the goal or the view.
    #[error(transparent)]
    Encoder(#[from] EncoderError),
    /// A privileged agent was not given the simulator.
    #[error("the agent reads the simulator but was not given it")]
    NotPrivileged,
    /// The network's output could not be read.
    #[error("the policy network failed: {0}")]
    Model(String),
}

/// Uniform over the four actions.
#[derive(Debug, Clone)]
pub struct RandomPolicy {
    rng: Rng,
}

impl Default for RandomPolicy {
    fn default() -> Self {
        Self { rng: Rng::new(0) }
    }
}

impl Policy for RandomPolicy {
    fn name(&self) -> &str {
        "random"
    }

    fn reset(
        &mut self,
        _goal: GoalSpec<'_>,
        _body: &Body<'_>,
        seed: u64,
    ) -> Result<(), PolicyError> {
        self.rng = Rng::new(seed);
        Ok(())
    }

    fn act(
        &mut self,
        _observation: &Observation,
        _body: &Body<'_>,
        _sim: Option<&Env>,
    ) -> Result<Decision, PolicyError> {
        let id = self.rng.below(Action::COUNT) as u8;
        Ok(Decision {
            action: Action::from_id(id).unwrap_or(Action::Stop),
            probs: Some([0.25; 4]),
            value: None,
        })
    }
}

/// The simulator's shortest-path follower.
#[derive(Debug, Clone, Default)]
pub struct OraclePolicy;

impl Policy for OraclePolicy {
    fn name(&self) -> &str {
        "oracle"
    }

    fn reset(
        &mut self,
        _goal: GoalSpec<'_>,
        _body: &Body<'_>,
        _seed: u64,
    ) -> Result<(), PolicyError> {
        Ok(())
    }

    fn act(
        &mut self,
        _observation: &Observation,
        _body: &Body<'_>,
        sim: Option<&Env>,
    ) -> Result<Decision, PolicyError> {
        let env = sim.ok_or(PolicyError::NotPrivileged)?;
        Ok(Decision {
            action: env.oracle_action(),
            probs: None,
            value: None,
        })
    }

    fn privileged(&self) -> bool {
        true
    }
}

/// The index drawn by inverse transform from `probs` with a uniform `u` in [0, 1): the first
/// whose running sum exceeds `u`, the last when rounding leaves the sum below it.
pub fn sample_index(probs: impl IntoIterator<Item = f32>, u: f32) -> usize {
    let mut acc = 0.0;
    let mut last = 0;
    for (i, p) in probs.into_iter().enumerate() {
        acc += p;
        if u < acc {
            return i;
        }
        last = i;
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use zson_sim::category::Category;
    use zson_sim::config::AgentConfig;
    use zson_sim::episodes::objectnav_episodes;
    use zson_sim::generator::{SceneGenerator, Split};
    use zson_sim::geometry::SceneGeometry;

    #[test]
    fn random_is_uniform_and_seeded() {
        let geo = Arc::new(
            SceneGeometry::new(SceneGenerator::new().split_scene(Split::Val, 0).unwrap()).unwrap(),
        );
        let env = Env::new(geo.clone(), AgentConfig::B, None);
        let ep = objectnav_episodes(&geo, env.nav(), &Category::HM3D, 1, 1, 1.0).remove(0);
        let obs = Observation::default();
        let mut p = RandomPolicy::default();
        let body = Body::of(&env);
        let text = ep.goal_text();
        p.reset(GoalSpec::Text(&text), &body, 9).unwrap();
        let a: Vec<Action> = (0..400)
            .map(|_| p.act(&obs, &body, None).unwrap().action)
            .collect();
        p.reset(GoalSpec::Text(&text), &body, 9).unwrap();
        let b: Vec<Action> = (0..400)
            .map(|_| p.act(&obs, &body, None).unwrap().action)
            .collect();
        assert_eq!(a, b);
        for act in Action::ALL {
            let n = a.iter().filter(|x| **x == act).count();
            assert!((60..140).contains(&n), "{act}: {n} of 400");
        }
    }
}
