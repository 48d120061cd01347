//! The agent and goal encoder a run uses, from its options (names in `zson_agent::registry`).

use super::options::EvalOptions;
use anyhow::{Context, Result, bail};
use zson_agent::encoder::GoalEncoder;
use zson_agent::policy::Policy;
use zson_agent::registry::{self, AgentParts, RegistryError};

/// The run's goal encoder, or a clear error naming `--goal-encoder`.
pub fn make_encoder(opts: &EvalOptions) -> Result<Option<Box<dyn GoalEncoder>>> {
    opts.goal_encoder
        .as_deref()
        .map(|name| registry::encoder(name).with_context(|| format!("--goal-encoder {name}")))
        .transpose()
}

/// The goal encoder an agent works with: the run's (an error for `--goal-encoder none`).
pub(super) fn agent_encoder(opts: &EvalOptions) -> Result<Box<dyn GoalEncoder>> {
    let Some(name) = opts.goal_encoder.as_deref() else {
        bail!(
            "--goal-encoder none: --agent {} works with a goal encoder (expected {})",
            opts.agent,
            registry::ENCODERS
        );
    };
    registry::encoder(name).with_context(|| format!("--goal-encoder {name}"))
}

/// The agent for a worker, or a clear error naming `--agent` or `--checkpoint`.
pub fn make_agent(opts: &EvalOptions) -> Result<Box<dyn Policy>> {
    let name = opts.agent.as_str();
    let checkpoint = opts.semnav_checkpoint();
    if let Some(ckpt) = &checkpoint
        && !ckpt.is_file()
    {
        bail!(
            "--agent semnav: no checkpoint at {} (pass --checkpoint PATH, a zson-train checkpoint)",
            ckpt.display()
        );
    }
    let parts = AgentParts {
        encoder: if registry::uses_encoder(name) {
            Some(agent_encoder(opts)?)
        } else {
            None
        },
        checkpoint: checkpoint.clone(),
        argmax: opts.argmax,
        frontier: opts.frontier,
    };
    registry::agent(name, parts).map_err(|e| match (&e, &checkpoint) {
        (RegistryError::UnknownAgent(_), _) => anyhow::anyhow!("--agent {name}: {e}"),
        (_, Some(ckpt)) => {
            anyhow::Error::new(e).context(format!("--checkpoint {}", ckpt.display()))
        }
        _ => anyhow::Error::new(e).context(format!("--agent {name}")),
    })
}
