//! CodeGraph perception (paper section 3.2, step 1-2): frames in, per-view detections out.
//!
//! - [`Segmenter`]: the one trait every segmenter implements, over a plain [`ImageRef`] from
//!   the core crate (no simulator or wire types). Implementations: [`GivenSegmentation`] (an
//!   instance segmentation that came with the frame: a robot's own segmenter through
//!   `codegraph serve`, recorded id images), the simulator's ground truth (in `codegraph-sim`),
//!   and the ONNX and VLM backends to come.
//! - [`instance_detection`]: how a detection is built from a mask (label, colour attribute,
//!   appearance embedding), shared by every segmenter so they agree.
//! - [`crop_embedding`]: the appearance embedding of a masked crop.
//! - [`colour_of`]: a colour name from pixels (CIELAB palette match, shading-tolerant).
//! - [`InstructionRelevance`]: the offline relevance rule.
//!
//! [`ImageRef`]: codegraph_core::ImageRef

mod colour;
mod embed;
mod error;
mod relevance;
mod segment;

pub use colour::{
    colour_of, name_lab, srgb_to_lab, ColourEstimate, ACHROMATIC_MAX_CHROMA, MAX_MATCH_DISTANCE,
    PALETTE,
};
pub use embed::crop_embedding;
pub use error::{PerceptionError, Result};
pub use relevance::{InstructionRelevance, COLOUR_WORDS};
pub use segment::{
    instance_detection, GivenInstances, GivenSegmentation, InstanceInfo, SegmentInput, Segmented,
    Segmenter, MAX_LISTED_IDS, MIN_AREA_PX, MIN_COLOUR_CONFIDENCE,
};
