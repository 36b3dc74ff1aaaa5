//! The CodeGraph closed loop on the built-in simulator, and its evaluation: per episode,
//! perception (the simulator's ground-truth segmenter behind perception's `Segmenter`) -> the
//! online graph -> the sandboxed planner -> clutter-free prompts -> an [`Executor`] (scripted,
//! or a remote VLA over openpi) -> simulate; or the simulator as the robot client of a
//! `codegraph serve`. Per-stage timings, JSON-lines episode logs, replay, and the evaluation
//! that reproduces the paper's Tables 1 and 3.
//!
//! Modules depend one way: `config` <- `record` <- `executor` <- `openpi` <- `episode`,
//! `served` <- `run` <- `eval`, `replay`, `report`; `planners` (which planner an episode runs)
//! builds on `config` and `episode`.

mod clutter;
mod config;
mod dataset;
mod episode;
mod error;
mod eval;
mod executor;
mod openpi;
mod planners;
mod record;
mod relbench;
mod replay;
mod report;
mod run;
mod served;
mod vlm_loop;

pub use clutter::{clutter_cells, clutter_markdown, clutter_sweep, ClutterCell, CLUTTER_METHODS};
pub use config::{
    EpisodeConfig, ExecutorSpec, GeometryInput, Method, DEFAULT_INIT_FRAMES, DEFAULT_SETTLE_FRAMES,
    HISTORY_GRAPHS,
};
pub use dataset::{
    record_episode, sim_dataset_info, sim_features, IDS_PREFIX, SHOULDER_KEY, SIM_FPS,
    SIM_ROBOT_TYPE, WRIST_KEY,
};
pub use episode::{
    initial_graph, initial_graph_of, run_loop, run_loop_observed, TickSink, EVAL_PLANNER_LIMITS,
};
pub use error::{EvalError, Result, SpaceError};
pub use eval::{
    aggregate, configs, latency_markdown, log_name, markdown, run_many, run_many_with, table,
    wilson_ci95, Percentiles, Row, StageMs,
};
pub use executor::{Executor, ExecutorInput, Scripted};
pub use openpi::{
    action_rows, actions_from_rows, add_geometry, add_ground_truth_segmentation,
    ground_truth_request, ground_truth_request_with, proprio_from_state, segmentation_objects,
    sim_request, RemoteExecutor, ScriptedVla, SIM_ACTION_DIM, SIM_STATE_DIM,
};
pub use planners::{
    assign_planners, runs_a_planner, synthesize_planners, PlannerName, PlannerOverride,
    SynthSettings, SynthesizedPlanner, MAX_PLANNER_BYTES,
};
pub use record::{
    EndRecord, EpisodeLogLine, EpisodeResult, KeyFrame, LogHeader, StageTimings, StepRecord,
    StepTruth,
};
pub use relbench::external::{
    external_bench_table, load_scene, load_scenes, run_external_benchmark, write_pictures,
    Disagreement, ErrorClass, ExternalBenchReport, ExternalCondition, ExternalScene, LoadedView,
    ObjectEntry, Pair, SceneFile, TruthEdge, ViewEntry, MAX_SCENES, SCENE_FILE_VERSION,
};
pub use relbench::{
    relation_bench_table, run_relation_benchmark, scene as relation_bench_scene, BenchScene,
    ConditionReport, Counts, GeometryLevel, GroupErrors, GroupKind, RelationBenchConfig,
    RelationBenchReport, NOISE_MORPH_PX,
};
pub use replay::{replay, replay_with_key_frames, ReplayReport};
pub use report::{contact_sheet_svg, success_chart_svg};
pub use run::{run_episode, run_episode_with};
pub use served::{reference_planners, run_served_episode};
pub use vlm_loop::{vlm_loop_schema, VlmLoopPlanner, VlmLoopSpec, VLM_LOOP_SCHEMA_NAME};
