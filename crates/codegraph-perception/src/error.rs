//! The one error type of `codegraph-perception`.

use thiserror::Error;

/// What can go wrong turning a frame into detections.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PerceptionError {
    /// A mask or image the core rejected (sizes, empty masks...).
    #[error(transparent)]
    Core(#[from] codegraph_core::CoreError),
    /// The segmenter needs an instance segmentation with the frame and none came.
    #[error("{segmenter} needs an instance segmentation with each frame of view `{view}`")]
    NoSegmentation {
        /// Which segmenter.
        segmenter: &'static str,
        /// The view.
        view: String,
    },
    /// A given segmentation lists more instance ids than are accepted.
    #[error("view `{view}` lists {count} instance ids; at most {max} are accepted")]
    TooManyIds {
        /// The view.
        view: String,
        /// Ids listed.
        count: usize,
        /// The bound.
        max: usize,
    },
    /// A given object entry that cannot be used.
    #[error("view `{view}`, object {id}: {reason}")]
    BadObject {
        /// The view.
        view: String,
        /// The instance id.
        id: u32,
        /// What is wrong.
        reason: String,
    },
    /// ONNX Runtime could not be loaded or lacks what was asked (the message names the fix).
    #[error("{0}")]
    OnnxRuntime(String),
    /// A model that cannot be used as configured.
    #[error("model {}: {reason}", path.display())]
    Model {
        /// The model file.
        path: std::path::PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A labels file that cannot be read.
    #[error("labels file {}: {reason}", path.display())]
    Labels {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A model run that failed.
    #[error("ONNX Runtime: {0}")]
    Onnx(String),
    /// The VLM endpoint failed or kept answering badly.
    #[error("VLM: {0}")]
    Vlm(String),
    /// A configuration value out of range.
    #[error("{0}")]
    Config(String),
}

/// Result alias for the perception crate.
pub type Result<T, E = PerceptionError> = std::result::Result<T, E>;
