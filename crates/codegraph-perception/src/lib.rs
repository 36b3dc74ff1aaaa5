//! CodeGraph perception (paper section 3.2, step 1-2): frames in, per-view detections out.
//!
//! - [`Segmenter`]: the one trait every segmenter implements, over a plain [`ImageRef`] from
//!   the core crate (no simulator or wire types). Implementations: [`GivenSegmentation`] (an
//!   instance segmentation that came with the frame: a robot's own segmenter through
//!   `codegraph serve`, recorded id images), the simulator's ground truth (in `codegraph-sim`),
//!   and [`YoloSegmenter`] (YOLO-seg on ONNX Runtime).
//! - [`OnnxEmbedder`]: crop embeddings from any ONNX image encoder.
//! - [`instance_detection`]: how a detection is built from a mask (label, colour attribute,
//!   appearance embedding), shared by every segmenter so they agree.
//! - [`crop_embedding`]: the appearance embedding of a masked crop.
//! - [`colour_of`]: a colour name from pixels (CIELAB palette match, shading-tolerant).
//! - [`InstructionRelevance`]: the offline relevance rule; [`VlmRelevance`]: a VLM picks the
//!   objects from Set-of-Mark images ([`draw_marks`]); [`Relevance`] is either.
//!
//! [`ImageRef`]: codegraph_core::ImageRef

mod colour;
mod embed;
mod embedder;
mod error;
mod onnx;
mod relevance;
mod segment;
mod som;
mod vlm;
mod yolo;

pub use colour::{
    colour_of, name_lab, srgb_to_lab, ColourEstimate, ACHROMATIC_MAX_CHROMA, HALO_PX,
    MAX_MATCH_DISTANCE, PALETTE,
};
pub use embed::crop_embedding;
pub use embedder::{EmbedderConfig, OnnxEmbedder};
pub use error::{PerceptionError, Result};
pub use onnx::{
    ExecutionProvider, ModelMetadata, OnnxModel, OnnxOptions, TensorInfo, TensorView,
    ORT_DYLIB_PATH_ENV, ORT_INSTALL_HINT,
};
pub use relevance::{InstructionRelevance, COLOUR_WORDS, SYNONYMS};
pub use segment::{
    instance_detection, GivenInstances, GivenSegmentation, InstanceInfo, SegmentInput, Segmented,
    Segmenter, MAX_LISTED_IDS, MIN_AREA_PX, MIN_COLOUR_CONFIDENCE,
};
pub use som::{draw_label, draw_marks, mark_anchor, Mark, MARK_COLOURS};
pub use vlm::{
    apply_selection, mark_ids, parse_relevance, relevance_schema, MarkedView, Relevance,
    RelevantObject, SelectedRelevance, VlmRelevance, MAX_RELEVANT, RELEVANCE_SCHEMA_NAME,
};
pub use yolo::{
    decode_outputs, dynamic_input_size, parse_names_metadata, read_labels_file, Letterbox,
    SegmentedObject, YoloConfig, YoloLayout, YoloSegmenter, YoloTimings, DEFAULT_LONG_SIDE_PX,
    PAD_VALUE, YOLO_STRIDE_PX,
};
