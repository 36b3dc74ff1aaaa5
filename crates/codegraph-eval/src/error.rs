//! The one error type of `codegraph-eval`.

use thiserror::Error;

/// What can stop an episode or an evaluation.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum EvalError {
    /// The graph core rejected something.
    #[error(transparent)]
    Core(#[from] codegraph_core::CoreError),
    /// The planner failed.
    #[error(transparent)]
    Planner(#[from] codegraph_planner::PlannerError),
    /// The simulator or executor failed.
    #[error(transparent)]
    Sim(#[from] codegraph_sim::SimError),
    /// Perception failed.
    #[error(transparent)]
    Perception(#[from] codegraph_perception::PerceptionError),
    /// `codegraph serve` failed or its request or response broke the contract.
    #[error(transparent)]
    Serve(#[from] codegraph_serve::ServeError),
    /// A request or response that breaks the openpi contract (action rows, state, entry).
    #[error("bad message: {0}")]
    Wire(#[from] codegraph_serve::RequestError),
    /// The simulator's openpi spaces: a malformed action row or state.
    #[error("{0}")]
    Space(String),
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

/// Result alias for the eval crate.
pub type Result<T, E = EvalError> = std::result::Result<T, E>;
