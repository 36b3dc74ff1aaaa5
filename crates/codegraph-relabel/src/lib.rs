//! `codegraph relabel`: a recorded LeRobot dataset turned into the data CodeGraph's VLA is
//! fine-tuned on (paper section 3.5). Each episode is replayed through the same transform
//! `codegraph serve` runs on a robot: G_0 at the first frame, the graph updated every frame,
//! the planner every `horizon` frames; every camera frame is masked to that step's relevant
//! objects and each frame's task is its subtask (the instruction kept in a column).
//!
//! Sharding splits the episodes into contiguous ranges, each written as a complete dataset;
//! [`merge`] joins shards into the dataset one process would have written, byte for byte.

mod error;
mod ids;
mod merge;
mod relabel;

pub use error::{RelabelError, Result};
pub use ids::{carried_segmentation, ids_key, ids_of_rgb, ids_png, objects_key};
pub use merge::merge;
pub use relabel::{
    relabel, shard_range, GripperRule, Progress, RelabelConfig, RelabelReport, Shard,
    DEFAULT_HORIZON, INSTRUCTION_KEY,
};
