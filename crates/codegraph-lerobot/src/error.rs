//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong reading or writing a LeRobot dataset.
#[derive(Debug, thiserror::Error)]
pub enum LeRobotError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A JSON file or line did not parse.
    #[error("{path}: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// A parquet file could not be read or written.
    #[error("{path}: parquet: {message}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// The dataset's `codebase_version` is not one this crate reads.
    #[error("unsupported LeRobot codebase version {0:?} (supported: v2.1, v3.0)")]
    UnsupportedVersion(String),
    /// A video feature uses a codec this crate does not decode.
    #[error(
        "video feature {key:?} uses codec {codec:?}; only AV1 (lerobot's default) is supported"
    )]
    UnsupportedCodec {
        /// The feature.
        key: String,
        /// Its `video.codec`.
        codec: String,
    },
    /// A feature or column the caller asked for is not in the dataset.
    #[error("no feature {key:?} in the dataset (it has: {available})")]
    MissingKey {
        /// The key asked for.
        key: String,
        /// The keys there are, comma-separated.
        available: String,
    },
    /// The dataset's contents contradict its metadata, or the caller's input contradicts the spec.
    #[error("{0}")]
    Invalid(String),
    /// `ffmpeg` is missing or lacks the AV1 encoder/decoder lerobot uses.
    #[error("{0}")]
    Ffmpeg(String),
}

/// Shorthand.
pub type Result<T, E = LeRobotError> = std::result::Result<T, E>;

pub(crate) fn io_err(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> LeRobotError {
    let path = path.into();
    move |source| LeRobotError::Io { path, source }
}
