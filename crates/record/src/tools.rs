//! Where the project's Python environment and its tools (rerun's CLI and viewer, Python with the
//! `mcap` reader) live. `scripts/setup.sh` creates the environment; `ZSON_VENV` names it.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The environment variable that names the project's Python environment.
pub const VENV_ENV: &str = "ZSON_VENV";

/// Errors from locating or running the Python-side tools.
#[derive(Debug, thiserror::Error)]
pub enum ToolError {
    /// The environment or a tool in it is missing.
    #[error(
        "{tool} not found at {path}: run ./zson (or scripts/setup.sh) to create the Python environment"
    )]
    Missing {
        /// The tool's name.
        tool: &'static str,
        /// Where it was looked for.
        path: PathBuf,
    },
    /// The tool could not be started.
    #[error("could not run {tool}: {source}")]
    Spawn {
        /// The tool's name.
        tool: &'static str,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// The project's Python environment: `$ZSON_VENV`, else `.venv` at the repository root.
#[derive(Debug, Clone)]
pub struct PythonEnv {
    root: PathBuf,
}

impl PythonEnv {
    /// Locates the environment without checking that it exists.
    pub fn locate() -> Self {
        let root = std::env::var_os(VENV_ENV)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .unwrap_or_else(|| {
                Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../..")
                    .join(".venv")
            });
        Self { root }
    }

    /// The environment's folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Path of an executable in the environment's `bin/`.
    pub fn bin(&self, name: &str) -> PathBuf {
        self.root.join("bin").join(name)
    }

    fn tool(&self, tool: &'static str) -> Result<Command, ToolError> {
        let path = self.bin(tool);
        if !path.is_file() {
            return Err(ToolError::Missing { tool, path });
        }
        let mut cmd = Command::new(path);
        // Rerun's CLI must not try to reach the network or open a window from tests.
        cmd.env("RERUN_ANALYTICS", "0");
        Ok(cmd)
    }

    /// A `Command` for the environment's Python interpreter.
    pub fn python(&self) -> Result<Command, ToolError> {
        self.tool("python")
    }

    /// A `Command` for rerun's CLI (also the viewer: `rerun FILE.rrd`).
    pub fn rerun(&self) -> Result<Command, ToolError> {
        self.tool("rerun")
    }

    /// Runs a command to completion, returning (success, stdout, stderr).
    pub fn run(mut cmd: Command, tool: &'static str) -> Result<(bool, String, String), ToolError> {
        let out = cmd
            .output()
            .map_err(|source| ToolError::Spawn { tool, source })?;
        Ok((
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_tool_names_its_path() {
        let env = PythonEnv {
            root: PathBuf::from("/nonexistent/venv"),
        };
        let err = env.rerun().unwrap_err().to_string();
        assert!(err.contains("/nonexistent/venv/bin/rerun"), "{err}");
        assert!(err.contains("setup.sh"), "{err}");
    }
}
