//! The one error type of `codegraph-serve`, and what is wrong with a request.

use thiserror::Error;

/// What is wrong with a request: each variant names the key.
#[derive(Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum RequestError {
    /// A key the request must have.
    #[error("the request has no `{key}`: {hint}")]
    Missing {
        /// The key.
        key: String,
        /// What it should hold.
        hint: String,
    },
    /// A key of the wrong type.
    #[error("`{key}` must be {expected}, got {got}")]
    WrongType {
        /// The key.
        key: String,
        /// What it must be.
        expected: &'static str,
        /// What it was.
        got: String,
    },
    /// No known camera keys in the first request.
    #[error("found neither LIBERO (`observation/image`) nor DROID (`observation/exterior_image_1_left`) image keys; pass --views")]
    UnknownViewKeys,
    /// A field that fails its contract.
    #[error("`{key}`: {reason}")]
    Invalid {
        /// The key or field path.
        key: String,
        /// What is wrong.
        reason: String,
    },
}

/// What can stop `codegraph serve` from answering a request.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ServeError {
    /// A request it cannot use.
    #[error("bad request: {0}")]
    Request(#[from] RequestError),
    /// The graph core rejected something.
    #[error(transparent)]
    Core(#[from] codegraph_core::CoreError),
    /// Segmenting the request's views failed.
    #[error(transparent)]
    Perception(#[from] codegraph_perception::PerceptionError),
    /// The planner failed (or could not be synthesized).
    #[error(transparent)]
    Planner(#[from] codegraph_planner::PlannerError),
    /// A bad setting.
    #[error("invalid option: {0}")]
    Invalid(String),
    /// The task state directory (`--state-dir`) cannot be used.
    #[error("task state {path}: {reason}")]
    State {
        /// The directory or file.
        path: String,
        /// What failed.
        reason: String,
    },
}

/// Result alias for the serve crate.
pub type Result<T, E = ServeError> = std::result::Result<T, E>;
