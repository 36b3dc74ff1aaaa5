//! The serve transform's settings: where planners come from, limits, tracker, logs.

use crate::keys::ViewKeys;
use crate::perceive::ServePerception;
use codegraph_core::TrackerConfig;
use codegraph_planner::{Endpoint, PlannerLimits, WorkerCommand};
use std::path::PathBuf;
use std::sync::Arc;

/// A planner for one instruction.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InstructionPlanner {
    /// The instruction (the robot's prompt), exactly.
    pub instruction: String,
    /// File name (for tracebacks).
    pub file: String,
    /// Python source.
    pub source: String,
}

/// Where the planner comes from.
#[derive(Clone, Debug)]
pub enum PlannerSource {
    /// A planner file for every instruction: `(file name, source)`.
    File(String, String),
    /// One planner per instruction (e.g. the simulator's reference planners); another
    /// instruction is an error that lists the known ones.
    ByInstruction(Vec<InstructionPlanner>),
    /// Synthesized by an LLM at the first request of each new instruction (verified for goal
    /// consistency), cached in memory and in `cache_dir`.
    Synthesize {
        /// The OpenAI-compatible endpoint.
        endpoint: Endpoint,
        /// Synthesis cache directory.
        cache_dir: Option<PathBuf>,
    },
}

/// Settings of the serve transform.
#[derive(Clone, Debug)]
pub struct ServeConfig {
    /// View keys; `None` detects LIBERO or DROID keys from each connection's first request.
    pub keys: Option<ViewKeys>,
    /// The planner.
    pub planner: PlannerSource,
    /// Run planners in this sandbox worker (recommended); `None` runs them in process.
    pub worker: Option<WorkerCommand>,
    /// Planner limits.
    pub limits: PlannerLimits,
    /// Keep the robot's own pixels (ids listed under `robot`) in the masked images.
    pub keep_robot_visible: bool,
    /// Tracker settings.
    pub tracker: TrackerConfig,
    /// Per-connection JSON-lines logs and masked-view PNGs go here.
    pub log_dir: Option<PathBuf>,
    /// Serve's own segmenter and VLM (default: none; requests must carry segmentation).
    pub perception: Arc<ServePerception>,
}

impl ServeConfig {
    /// Defaults for a planner source: detected keys, sandboxed in `worker`, robot kept visible.
    pub fn new(planner: PlannerSource, worker: Option<WorkerCommand>) -> Self {
        Self {
            keys: None,
            planner,
            worker,
            limits: PlannerLimits::default(),
            keep_robot_visible: true,
            tracker: TrackerConfig::default(),
            log_dir: None,
            perception: Arc::default(),
        }
    }
}
