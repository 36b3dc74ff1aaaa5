//! The crate's one error type.

/// What can go wrong relabelling or merging.
#[derive(Debug, thiserror::Error)]
pub enum RelabelError {
    /// Reading or writing a dataset.
    #[error(transparent)]
    Dataset(#[from] codegraph_lerobot::LeRobotError),
    /// The transform (perception, graph, planner) failed on an episode.
    #[error("episode {episode}, frame {frame}: {source}")]
    Transform {
        /// Input episode index.
        episode: u64,
        /// Frame index.
        frame: usize,
        /// Why.
        source: codegraph_serve::ServeError,
    },
    /// Bad arguments or inputs.
    #[error("{0}")]
    Invalid(String),
}

/// Shorthand.
pub type Result<T, E = RelabelError> = std::result::Result<T, E>;
