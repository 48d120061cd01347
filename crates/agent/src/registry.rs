//! Every agent and goal encoder zson builds, under the names `--agent` and `--goal-encoder`
//! take: the one module that knows the implementations. The traits ([`crate::policy::Policy`],
//! [`crate::encoder::GoalEncoder`]) live in modules that import none of them, so adding an agent
//! is its module plus a line here.

use std::path::Path;

use crate::clip::{ClipEncoder, ClipError};
use crate::concept::{ConceptEncoder, ConceptParams};
use crate::encoder::GoalEncoder;
use crate::frontier::{FrontierParams, FrontierPolicy};
use crate::policy::{OraclePolicy, Policy, RandomPolicy};
use crate::semnav::{self, SemNavError, SemNavPolicy};

/// The agents `--agent` accepts.
pub const AGENTS: [&str; 4] = ["random", "oracle", "frontier", semnav::NAME];

/// The goal encoders `--goal-encoder` accepts, for messages.
pub const ENCODERS: &str = "concept or clip:PATH";

/// An agent or encoder that could not be built.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// No agent has this name.
    #[error("unknown agent {0:?} (expected one of {agents})", agents = AGENTS.join(", "))]
    UnknownAgent(String),
    /// SemanticNav was asked for without a checkpoint.
    #[error("{} needs a checkpoint", semnav::NAME)]
    NoCheckpoint,
    /// An agent that works with a goal encoder was given none.
    #[error("{0} needs a goal encoder")]
    NoEncoder(String),
    /// No goal encoder has this name.
    #[error("unknown goal encoder {0:?} (expected {ENCODERS})")]
    UnknownEncoder(String),
    /// A CLIP archive could not be used.
    #[error(transparent)]
    Clip(#[from] ClipError),
    /// A SemanticNav checkpoint could not be used.
    #[error(transparent)]
    SemNav(#[from] SemNavError),
}

/// The goal encoder `name` names: `concept` (default parameters) or `clip:PATH` (a TorchScript
/// CLIP archive, on the GPU when there is one).
pub fn encoder(name: &str) -> Result<Box<dyn GoalEncoder>, RegistryError> {
    match name {
        "concept" => Ok(Box::new(ConceptEncoder::new(ConceptParams::default()))),
        _ => match name.strip_prefix("clip:") {
            Some(path) if !path.is_empty() => Ok(Box::new(ClipEncoder::load(
                Path::new(path),
                tch::Device::cuda_if_available(),
            )?)),
            _ => Err(RegistryError::UnknownEncoder(name.to_string())),
        },
    }
}

/// What building an agent may need besides its name.
pub struct AgentParts {
    /// The goal encoder the agent works with, for the agents that use one ([`uses_encoder`]).
    pub encoder: Option<Box<dyn GoalEncoder>>,
    /// SemanticNav's checkpoint.
    pub checkpoint: Option<std::path::PathBuf>,
    /// SemanticNav takes its most likely action instead of sampling.
    pub argmax: bool,
}

/// Whether the agent `name` works with a goal encoder (the frontier explorer localises goals
/// with one, SemanticNav embeds its goal and views with one).
pub fn uses_encoder(name: &str) -> bool {
    matches!(name, "frontier" | semnav::NAME)
}

/// Why a run of agent `agent` with goal encoder `encoder` (the one the agent works with) reads
/// what a real robot could not: the simulator (the oracle), or ground-truth semantic labels (the
/// `concept` encoder, for the agents that use one). Empty when its inputs are a robot's.
pub fn privileged_inputs(agent: &str, encoder: &str) -> Vec<&'static str> {
    let mut why = Vec::new();
    if agent == "oracle" {
        why.push("the oracle plans on the simulator's map");
    }
    if uses_encoder(agent) && encoder == "concept" {
        why.push("the concept goal encoder reads ground-truth semantic labels");
    }
    why
}

/// The agent `name` names, built from `parts` where it needs them.
pub fn agent(name: &str, parts: AgentParts) -> Result<Box<dyn Policy>, RegistryError> {
    let AgentParts {
        encoder,
        checkpoint,
        argmax,
    } = parts;
    let encoder = || encoder.ok_or(RegistryError::NoEncoder(name.to_string()));
    match name {
        "random" => Ok(Box::new(RandomPolicy::default())),
        "oracle" => Ok(Box::new(OraclePolicy)),
        "frontier" => Ok(Box::new(FrontierPolicy::new(
            FrontierParams::default(),
            encoder()?,
        ))),
        semnav::NAME => {
            let ckpt = checkpoint.ok_or(RegistryError::NoCheckpoint)?;
            Ok(Box::new(SemNavPolicy::load(&ckpt, encoder()?, argmax)?))
        }
        _ => Err(RegistryError::UnknownAgent(name.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parts() -> AgentParts {
        AgentParts {
            encoder: Some(encoder("concept").unwrap()),
            checkpoint: None,
            argmax: false,
        }
    }

    #[test]
    fn every_name_builds_its_agent_and_others_are_refused() {
        for name in ["random", "oracle", "frontier"] {
            assert_eq!(agent(name, parts()).unwrap().name(), name);
        }
        let e = agent("nope", parts()).err().unwrap().to_string();
        assert!(
            e.contains("\"nope\"") && e.contains("random, oracle, frontier, semnav"),
            "{e}"
        );
        assert_eq!(encoder("concept").unwrap().name(), "concept");
        assert_eq!(privileged_inputs("random", "concept"), Vec::<&str>::new());
        assert_eq!(privileged_inputs("oracle", "concept").len(), 1);
        assert_eq!(privileged_inputs("frontier", "concept").len(), 1);
        assert!(privileged_inputs("semnav", "clip:rn50.pt").is_empty());
        // The agents that need a goal encoder or a checkpoint say so when they lack one.
        let bare = || AgentParts {
            encoder: None,
            checkpoint: None,
            argmax: false,
        };
        let e = agent("frontier", bare()).err().unwrap().to_string();
        assert_eq!(e, "frontier needs a goal encoder");
        let e = agent("semnav", parts()).err().unwrap().to_string();
        assert_eq!(e, "semnav needs a checkpoint");
        let e = encoder("clip:").err().unwrap().to_string();
        assert!(e.contains("concept or clip:PATH"), "{e}");
    }
}
