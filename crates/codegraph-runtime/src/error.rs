//! The one error type of `codegraph-runtime`.

use thiserror::Error;

/// What can stop an episode or an evaluation.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// The graph core rejected something.
    #[error(transparent)]
    Core(#[from] codegraph_core::CoreError),
    /// The planner failed.
    #[error(transparent)]
    Planner(#[from] codegraph_planner::PlannerError),
    /// The simulator or executor failed.
    #[error(transparent)]
    Sim(#[from] codegraph_sim::SimError),
    /// A request `codegraph serve` cannot use.
    #[error("bad request: {0}")]
    Request(String),
    /// The openpi wire protocol or a remote policy failed.
    #[error(transparent)]
    Policy(#[from] codegraph_policy::PolicyError),
    /// A bad option.
    #[error("invalid option: {0}")]
    Invalid(String),
    /// Reading or writing logs and reports.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A log that cannot be parsed.
    #[error("episode log {path}: {reason}")]
    Log {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
}

/// Result alias for the runtime crate.
pub type Result<T, E = RuntimeError> = std::result::Result<T, E>;
