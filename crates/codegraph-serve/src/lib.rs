//! `codegraph serve`: CodeGraph in front of a real VLA server, speaking openpi on both sides.
//!
//! Each robot connection gets a [`CodeGraphTransform`] (its own tracker and planner session).
//! Per request: pick the view keys ([`ViewKeys`]), read each image and its entry of
//! [`SEGMENTATION_KEY`] into detections (perception's `GivenSegmentation`), init or update the
//! graph, run the planner, black out each image outside the relevant objects, replace `prompt`
//! with the subtask, strip the `codegraph/*` keys; the proxy (`codegraph-policy`) forwards it
//! and returns the VLA's actions with a [`ServeEntry`] under [`ENTRY_KEY`].
//!
//! The request keeps its openpi keys. CodeGraph reads, and removes before forwarding:
//! - [`SEGMENTATION_KEY`]: per image key, `{"ids": (H, W) int array (0 = nothing), "objects":
//!   [{"id", "label", "color"?, "score"?, "embedding"?}], "robot": [ids]?, "gripper": [ids]?}`;
//! - [`GRIPPER_KEY`]: bool, the gripper is closed (else DROID's `observation/gripper_position`
//!   > 0.5, else open);
//! - [`EPISODE_KEY`] (str or int) and [`RESET_KEY`] (bool), optional: task boundaries;
//! - [`DEPTH_KEY`] and [`CAMERAS_KEY`], optional, per image key: depth (`uint16` mm or
//!   `float32` m) and the calibrated camera (`intrinsics`, `world_from_camera`, `top_down`); with
//!   both, relations are decided in 3D (see [`view_geometry`]).
//!
//! Without [`SEGMENTATION_KEY`] for an image, serve's own segmenter ([`ServePerception`], e.g.
//! YOLO-seg on ONNX Runtime) segments it; with a VLM configured, each new task's relevant
//! objects are picked from Set-of-Mark views. A view named `wrist` is the gripper camera: with no
//! finger ids, `holding` is read from its grasp region.
//!
//! A new task (new `G_0`, empty task memory) starts when the prompt or the episode id changes,
//! on a reset, or after the planner said done. This crate does not depend on the simulator.

mod config;
mod contract;
mod error;
mod geometry;
mod keys;
mod log;
mod perceive;
mod pool;
mod reading;
mod request;
mod state;
mod task;
mod transform;

pub use config::{InstructionPlanner, PlannerSource, ServeConfig};
pub use contract::{
    decode, encode, from_json, to_json, LogTimings, SegmentationObject, ServeEntry, ServeLogLine,
    ServeTimings,
};
pub use error::{RequestError, Result, ServeError};
pub use geometry::view_geometry;
pub use keys::{
    ViewKeys, CAMERAS_KEY, DEPTH_KEY, ENTRY_KEY, EPISODE_KEY, GRIPPER_KEY, RESET_KEY,
    SEGMENTATION_KEY,
};
pub use perceive::{ServePerception, VlmSettings};
pub use request::{image_of, segment_view};
pub use state::{StateDirConfig, MAX_STATE_FILE_BYTES, STALE_TMP_SECS, TASK_STATE_SCHEMA};
pub use transform::{CodeGraphServe, CodeGraphTransform};
