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
use crate::zclip::encoder::{ZclipEncoder, ZclipError};

/// The agents `--agent` accepts.
pub const AGENTS: [&str; 4] = ["random", "oracle", "frontier", semnav::NAME];

/// The goal encoders `--goal-encoder` accepts, for messages.
pub const ENCODERS: &str = "concept, zclip, clip:PATH or zclip:PATH";

/// The zclip checkpoint shipped in the repository (`--goal-encoder zclip`; the README's
/// "Training" gives the command that trained it).
pub fn shipped_zclip() -> std::path::PathBuf {
    // The repository root, two folders above this crate's.
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../checkpoints/zclip.ckpt")
        .components()
        .collect()
}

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
    /// A zclip checkpoint could not be used.
    #[error(transparent)]
    Zclip(#[from] ZclipError),
}

/// Whether `name` has the form of a goal encoder's name (what [`encoder`] takes), without loading
/// anything: programs check their flags with it before they start work.
pub fn is_encoder_name(name: &str) -> bool {
    matches!(name, "concept" | "zclip")
        || ["clip:", "zclip:"]
            .iter()
            .any(|p| name.strip_prefix(p).is_some_and(|rest| !rest.is_empty()))
}

/// The goal encoder `name` names: `concept` (default parameters), `zclip` (the shipped
/// checkpoint, [`shipped_zclip`]), `clip:PATH` (a TorchScript CLIP archive, on the GPU when there
/// is one) or `zclip:PATH` (a checkpoint of `zson-train-clip`).
pub fn encoder(name: &str) -> Result<Box<dyn GoalEncoder>, RegistryError> {
    if name == "concept" {
        return Ok(Box::new(ConceptEncoder::new(ConceptParams::default())));
    }
    if name == "zclip" {
        return Ok(Box::new(ZclipEncoder::load_named(
            &shipped_zclip(),
            "zclip",
        )?));
    }
    if let Some(path) = name.strip_prefix("clip:").filter(|p| !p.is_empty()) {
        return Ok(Box::new(ClipEncoder::load(
            Path::new(path),
            tch::Device::cuda_if_available(),
        )?));
    }
    if let Some(path) = name.strip_prefix("zclip:").filter(|p| !p.is_empty()) {
        return Ok(Box::new(ZclipEncoder::load(Path::new(path))?));
    }
    Err(RegistryError::UnknownEncoder(name.to_string()))
}

/// What building an agent may need besides its name.
#[derive(Default)]
pub struct AgentParts {
    /// The goal encoder the agent works with, for the agents that use one ([`uses_encoder`]).
    pub encoder: Option<Box<dyn GoalEncoder>>,
    /// SemanticNav's checkpoint.
    pub checkpoint: Option<std::path::PathBuf>,
    /// SemanticNav takes its most likely action instead of sampling.
    pub argmax: bool,
    /// The frontier explorer's goal localisation: its absolute threshold and label margin
    /// (`None`: [`FrontierParams::for_encoder`]'s).
    pub frontier: FrontierLocalisation,
}

/// Overrides of the frontier explorer's localisation ([`FrontierParams`]' `threshold` and
/// `label_margin`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrontierLocalisation {
    /// The absolute threshold.
    pub threshold: Option<f32>,
    /// The margin over the other labels.
    pub label_margin: Option<f32>,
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
        frontier,
    } = parts;
    let encoder = || encoder.ok_or(RegistryError::NoEncoder(name.to_string()));
    match name {
        "random" => Ok(Box::new(RandomPolicy::default())),
        "oracle" => Ok(Box::new(OraclePolicy)),
        "frontier" => {
            let encoder = encoder()?;
            let d = FrontierParams::for_encoder(&encoder.name());
            let params = FrontierParams {
                threshold: frontier.threshold.unwrap_or(d.threshold),
                label_margin: frontier.label_margin.unwrap_or(d.label_margin),
                ..d
            };
            Ok(Box::new(FrontierPolicy::new(params, encoder)))
        }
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
            frontier: FrontierLocalisation::default(),
        }
    }

    #[test]
    fn encoder_names_are_told_apart_without_loading() {
        for ok in ["concept", "zclip", "clip:rn50.pt", "zclip:z.ckpt"] {
            assert!(is_encoder_name(ok), "{ok}");
        }
        for bad in ["", "clip", "clip:", "zclip:", "none", "Concept", "rn50.pt"] {
            assert!(!is_encoder_name(bad), "{bad}");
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
            frontier: FrontierLocalisation::default(),
        };
        let e = agent("frontier", bare()).err().unwrap().to_string();
        assert_eq!(e, "frontier needs a goal encoder");
        let e = agent("semnav", parts()).err().unwrap().to_string();
        assert_eq!(e, "semnav needs a checkpoint");
        let e = encoder("clip:").err().unwrap().to_string();
        assert!(e.contains("concept, zclip, clip:PATH or zclip:PATH"), "{e}");
        assert!(privileged_inputs("frontier", "zclip:z.ckpt").is_empty());
    }

    #[test]
    fn zclip_builds_from_a_checkpoint_and_a_missing_one_is_named() {
        use crate::zclip::encoder::{ZclipHeader, save};
        use crate::zclip::model::{Zclip, ZclipConfig};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("z.ckpt");
        let config = ZclipConfig {
            image_size: 32,
            width: 8,
            buckets: 256,
            token_dim: 16,
            dim: 32,
        };
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        let _ = Zclip::new(&vs.root(), config);
        let header = ZclipHeader {
            config,
            steps: 0,
            trained_by: "a test".into(),
        };
        save(&path, &header, &vs).unwrap();
        let e = encoder(&format!("zclip:{}", path.display())).unwrap();
        assert_eq!(e.dim(), 32);
        assert_eq!(e.name(), format!("zclip:{}", path.display()));
        let missing = dir.path().join("none.ckpt");
        let err = encoder(&format!("zclip:{}", missing.display()))
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("none.ckpt"), "{err}");
        assert!(encoder("zclip:").is_err());
        // The shipped checkpoint, by its short name.
        let shipped = encoder("zclip").unwrap();
        assert_eq!((shipped.name().as_str(), shipped.dim()), ("zclip", 1024));
        assert!(privileged_inputs("semnav", "zclip").is_empty());
    }
}
