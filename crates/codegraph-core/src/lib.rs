//! CodeGraph core: the persistent semantic-graph state of CodeGraphVLP (paper section 3.2).
//!
//! Pure and IO-free: newtype ids, bit-packed masks, the graph and its JSON contract
//! (`codegraph.graph/v1`), and geometric relation induction. Modules are private; this file
//! re-exports the public API once.

mod association;
mod error;
mod geometry;
mod graph;
mod ids;
mod image;
mod mask;
mod png;
mod relations;
mod streak;
mod subtask;
mod tracker;

pub use association::{associate_views, AssociationConfig, Cluster, Detection, ViewDetections};
pub use error::{CoreError, Result};
pub use geometry::{
    world_points, CameraIntrinsics, CameraModel, DepthMap, ViewGeometry, MAX_DEPTH_SPREAD_M,
    MAX_POINTS_PER_MASK,
};
pub use graph::{
    relevant_mask, Edge, Grounding, Held, Node, Relation, RobotState, SemanticGraph, GRAPH_SCHEMA,
};
pub use ids::{ObjectId, StepIndex, ViewId};
pub use image::{black_out, ImageRef};
pub use mask::{CocoRle, IdBuffer, Mask, MaskSummary, PixelBox, PixelPoint, MAX_MASK_SIDE_PX};
pub use png::{decode_image_rgb, decode_png_rgb, decode_png_u16, encode_png, fnv1a64, PngColour};
pub use relations::{
    induce_relations, RelationConfig, RelationEvidence, SceneObject, SceneRelations, ViewScene,
    DEFAULT_CLASS_ALIASES, DEFAULT_CONTAINER_CLASSES, DEFAULT_ENCLOSURE_CLASSES,
    DEFAULT_FIXTURE_CLASSES, DEFAULT_FLAT_SUPPORT_CLASSES,
};
pub use streak::Streak;
pub use subtask::{
    ObjectPhrase, Placement, Subtask, SubtaskAction, DONE as SUBTASK_DONE, MAX_SUBTASK_CHARS,
};
pub use tracker::{
    handled_object, rename_in_memory, AllRelevant, DecisionKind, GraphTracker, Observation,
    RelevanceFilter, RuleDecision, TrackerConfig, TrackerRule, TrackerState, UpdateReport,
    MERGE_MIN_OVERLAP, MERGE_STEPS, RECOLOUR_MIN_OVERLAP, RECOLOUR_STEPS, SETTLE_STEPS,
    TRACKED_MIN_IOU, TRACKER_STATE_SCHEMA,
};
