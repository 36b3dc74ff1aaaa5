//! The CodeGraph closed loop on the built-in simulator: perception (ground-truth or noisy
//! segmentation behind [`Segmenter`]), the online graph, the sandboxed planner, clutter-free
//! prompting and the scripted executor; per-stage timings, JSON-lines episode logs, replay, and
//! the evaluation that reproduces the paper's Tables 1 and 3.

mod episode;
mod error;
mod eval;
mod openpi;
mod perception;
mod replay;
mod report;
mod serve;
mod served;

pub use episode::{
    initial_graph, reference_planner, run_episode, EpisodeConfig, EpisodeResult, ExecutorSpec,
    KeyFrame, Method, StageTimings, StepRecord,
};
pub use error::{Result, RuntimeError};
pub use eval::{
    aggregate, log_name, markdown, run_many, table, task_label, Percentiles, Row, StageMs,
};
pub use openpi::{
    action_rows, actions_from_rows, add_ground_truth_segmentation, ground_truth_request,
    proprio_from_state, sim_request, RemoteExecutor, ScriptedVla, SIM_ACTION_DIM, SIM_STATE_DIM,
};
pub use perception::{
    GroundTruthSegmenter, InstructionRelevance, SegmentationNoise, Segmented, Segmenter,
};
pub use replay::{replay, ReplayReport};
pub use report::{contact_sheet_svg, success_chart_svg};
pub use serve::{
    CodeGraphServe, CodeGraphTransform, PlannerSource, ServeConfig, ViewKeys, ENTRY_KEY,
    EPISODE_KEY, GRIPPER_KEY, RESET_KEY, SEGMENTATION_KEY,
};
