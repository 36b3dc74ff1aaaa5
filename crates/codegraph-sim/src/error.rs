//! The one error type of `codegraph-sim`.

use thiserror::Error;

/// What can go wrong configuring or running the simulator.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SimError {
    /// A configuration value out of range.
    #[error("invalid simulator config: {0}")]
    InvalidConfig(String),
    /// A subtask outside the executor's grammar.
    #[error("cannot parse subtask `{0}` (grammar: pick up the X | put the X on the Y | put the X inside the Y | stack the X on the Y | put down the X)")]
    BadSubtask(String),
    /// An image of the wrong size handed to the executor.
    #[error("image of {got} bytes, expected {expected} ({width}x{height} RGB)")]
    ImageSize {
        /// Bytes given.
        got: usize,
        /// Bytes expected.
        expected: usize,
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// The core rejected something (PNG encoding, image sizes, masks).
    #[error(transparent)]
    Core(#[from] codegraph_core::CoreError),
    /// Segmentation failed.
    #[error(transparent)]
    Perception(#[from] codegraph_perception::PerceptionError),
}

/// Result alias for the simulator crate.
pub type Result<T, E = SimError> = std::result::Result<T, E>;
