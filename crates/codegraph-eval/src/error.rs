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
    /// A message that breaks the simulator's openpi spaces.
    #[error(transparent)]
    Space(#[from] SpaceError),
    /// The openpi wire protocol or a remote policy failed.
    #[error(transparent)]
    Policy(#[from] codegraph_policy::PolicyError),
    /// A bad option.
    #[error("invalid option: {0}")]
    Invalid(String),
    /// The `vlm-loop` baseline's VLM failed or answered nonsense.
    #[error("vlm: {0}")]
    Vlm(String),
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

/// What breaks the simulator's openpi spaces (see `openpi.rs`).
#[derive(Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum SpaceError {
    /// An action row with too few columns.
    #[error(
        "action rows have {columns} columns; the simulator needs {needed}: x, y, z, yaw, gripper"
    )]
    ShortRow {
        /// Columns given.
        columns: usize,
        /// Columns needed.
        needed: usize,
    },
    /// An action row with NaN or infinity.
    #[error("non-finite action row {0:?}")]
    NonFiniteRow(Vec<f64>),
    /// A state that is too short or not finite.
    #[error("`observation/state` must hold {needed} finite floats (6 joints, finger gap, gripper closed), got {got:?}")]
    BadState {
        /// Values needed.
        needed: usize,
        /// What came.
        got: Vec<f64>,
    },
    /// Not the two views the simulator sends.
    #[error("the simulator over openpi sends 2 views, got {0}")]
    ViewCount(usize),
    /// A key the scripted VLA needs.
    #[error("the request has no `{0}`")]
    Missing(&'static str),
}

/// Result alias for the eval crate.
pub type Result<T, E = EvalError> = std::result::Result<T, E>;
