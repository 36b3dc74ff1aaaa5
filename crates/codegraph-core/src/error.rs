//! The one error type of `codegraph-core`.

use thiserror::Error;

/// Everything that can go wrong in the core crate. Each variant names the problem.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CoreError {
    /// Two masks (or a mask and an image) that must share a size do not.
    #[error("mask size mismatch: {left_width}x{left_height} vs {right_width}x{right_height}")]
    MaskSizeMismatch {
        /// Width of the left operand.
        left_width: u32,
        /// Height of the left operand.
        left_height: u32,
        /// Width of the right operand.
        right_width: u32,
        /// Height of the right operand.
        right_height: u32,
    },
    /// A pixel buffer whose length is not `width * height`.
    #[error("buffer of {actual} pixels does not match {width}x{height} (= {expected})")]
    BufferLength {
        /// Declared width.
        width: u32,
        /// Declared height.
        height: u32,
        /// `width * height`.
        expected: usize,
        /// The buffer's length.
        actual: usize,
    },
    /// A mask larger than [`crate::MAX_MASK_SIDE_PX`] on a side.
    #[error("mask of {width}x{height} exceeds the maximum side of {max} px")]
    MaskTooLarge {
        /// Requested width.
        width: u64,
        /// Requested height.
        height: u64,
        /// The limit.
        max: u32,
    },
    /// A pixel coordinate outside the mask.
    #[error("pixel ({x}, {y}) is outside a {width}x{height} mask")]
    OutOfBounds {
        /// Column.
        x: u32,
        /// Row.
        y: u32,
        /// Mask width.
        width: u32,
        /// Mask height.
        height: u32,
    },
    /// A COCO RLE that cannot describe a mask of its declared size.
    #[error("invalid COCO RLE: {0}")]
    InvalidRle(String),
    /// A PNG that cannot be read or written.
    #[error("PNG error: {0}")]
    Png(String),
    /// A mask that must have at least one pixel has none.
    #[error("empty mask: {0}")]
    EmptyMask(String),
    /// A threshold that is NaN, infinite, negative or out of its range.
    #[error("invalid threshold `{name}` = {value}: {reason}")]
    InvalidThreshold {
        /// The config field.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What the value must satisfy.
        reason: &'static str,
    },
    /// An edge, grounding or robot field names an object the graph does not have.
    #[error("unknown object id `{id}` in {context}")]
    UnknownObject {
        /// The id.
        id: String,
        /// Where it was named.
        context: String,
    },
    /// A grounding names a view the graph does not declare.
    #[error("unknown view `{view}` in {context}")]
    UnknownView {
        /// The view.
        view: String,
        /// Where it was named.
        context: String,
    },
    /// Two nodes share one id.
    #[error("duplicate object id `{0}`")]
    DuplicateObject(String),
    /// Graph JSON of another schema version.
    #[error("unsupported graph schema `{found}` (this build reads `{expected}`)")]
    SchemaVersion {
        /// The `schema` field found.
        found: String,
        /// The version this build reads.
        expected: &'static str,
    },
    /// A graph whose contents contradict themselves (derived fields that disagree with the mask...).
    #[error("invalid graph: {0}")]
    InvalidGraph(String),
    /// A camera or depth image that cannot be used (not a rigid pose, sizes that disagree...).
    #[error("invalid view geometry: {0}")]
    InvalidGeometry(String),
    /// A subtask that cannot be a VLA prompt (empty, too long, control characters) or, where
    /// the grammar is required, is not in it.
    #[error("bad subtask {text:?}: {reason}")]
    BadSubtask {
        /// The text (truncated to 80 characters).
        text: String,
        /// What is wrong.
        reason: String,
    },
    /// An image whose buffer does not match its declared size.
    #[error("image of {width}x{height} needs {expected} bytes, got {actual}")]
    ImageSize {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// `width * height * 3`.
        expected: usize,
        /// The buffer's length.
        actual: usize,
    },
    /// Malformed JSON.
    #[error("malformed JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Result alias for the core crate.
pub type Result<T, E = CoreError> = std::result::Result<T, E>;
