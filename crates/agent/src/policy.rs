//! The `Policy` trait every agent implements, and the two baselines that need no network: the
//! uniform random agent and the shortest-path oracle.

use zson_sim::motion::Action;

use crate::encoder::EncoderError;
use zson_sim::render::Outputs;
use zson_sim::rng::Rng;
use zson_sim::task::{Env, Episode, Observation};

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

/// An agent. The evaluation loop calls `reset` at the start of each episode, then `act` once per
/// step until the episode ends.
pub trait Policy: Send {
    /// The agent's name, as used by `--agent`.
    fn name(&self) -> &str;
    /// Starts an episode; `seed` is derived from the run seed and the episode key.
    fn reset(&mut self, episode: &Episode, seed: u64);
    /// Chooses an action. `env` gives privileged access (only the oracle uses it; others read
    /// the camera and body configuration and, for the concept encoder, the semantic table).
    /// An error (the goal encoder or the network failing) ends the run: no action is made up.
    fn act(&mut self, observation: &Observation, env: &Env) -> Result<Decision, PolicyError>;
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

    fn reset(&mut self, _episode: &Episode, seed: u64) {
        self.rng = Rng::new(seed);
    }

    fn act(&mut self, _observation: &Observation, _env: &Env) -> Result<Decision, PolicyError> {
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

    fn reset(&mut self, _episode: &Episode, _seed: u64) {}

    fn act(&mut self, _observation: &Observation, env: &Env) -> Result<Decision, PolicyError> {
        Ok(Decision {
            action: env.oracle_action(),
            probs: None,
            value: None,
        })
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
        p.reset(&ep, 9);
        let a: Vec<Action> = (0..400)
            .map(|_| p.act(&obs, &env).unwrap().action)
            .collect();
        p.reset(&ep, 9);
        let b: Vec<Action> = (0..400)
            .map(|_| p.act(&obs, &env).unwrap().action)
            .collect();
        assert_eq!(a, b);
        for act in Action::ALL {
            let n = a.iter().filter(|x| **x == act).count();
            assert!((60..140).contains(&n), "{act}: {n} of 400");
        }
    }
}
