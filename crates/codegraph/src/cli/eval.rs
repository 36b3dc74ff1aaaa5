//! `codegraph eval`'s arguments.

use super::{at_least_one, WorldArgs};
use codegraph_tasks::TaskSelection;

#[derive(Debug, clap::Args)]
pub(crate) struct EvalArgs {
    /// Tasks, task groups (swap-cups = both variants) or all; comma-separated lists work too.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "all")]
    pub(crate) task: Vec<TaskSelection>,
    /// codegraph | markovian | history | no-mask | vlm-loop | all (comma-separated lists work
    /// too; all includes vlm-loop when --base-url is given without --synth)
    #[arg(long, default_value = "all")]
    pub(crate) method: String,
    #[command(flatten)]
    pub(crate) planners: EvalPlannerArgs,
    /// The OpenAI-compatible endpoint of the vlm-loop baseline and of --synth, e.g.
    /// http://localhost:8000/v1 (its API key from OPENAI_API_KEY).
    #[arg(long)]
    pub(crate) base_url: Option<String>,
    /// The model of the vlm-loop baseline and of --synth.
    #[arg(long, default_value = "gpt-5")]
    pub(crate) model: String,
    /// Episodes per task and method (swap-cups alternates its two variants).
    #[arg(long, default_value_t = 20, value_parser = at_least_one)]
    pub(crate) episodes: usize,
    /// First seed.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Clutter distractors per scene.
    #[arg(long, default_value_t = 0)]
    pub(crate) clutter: usize,
    #[command(flatten)]
    pub(crate) world: WorldArgs,
    /// Black out the robot too in the masked images (by default its pixels are kept).
    #[arg(long)]
    pub(crate) hide_robot: bool,
    /// Step cap per episode.
    #[arg(long, default_value_t = 40)]
    pub(crate) max_steps: usize,
    #[command(flatten)]
    pub(crate) start: EvalStartArgs,
    /// What the graph gets besides masks: none (the paper's setting), cameras (calibrated
    /// intrinsics and poses: top-down views are known), depth (cameras and each view's depth:
    /// relations decided in 3D).
    #[arg(long, value_enum, default_value = "none")]
    pub(crate) geometry: codegraph_eval::GeometryInput,
    /// The tracker's thresholds and rules as JSON (`codegraph_core::TrackerConfig`; fields
    /// left out keep their defaults), e.g. `{"rules_off": ["identify_held"]}` to ablate a
    /// rule. Rules (`codegraph_core::TrackerRule`): fell_straight, land_among_twins,
    /// complete_across_views, lifted, agree_on_held, land, recolour, reidentify, reclaim,
    /// merge, identify_held, identify_by_support.
    #[arg(long, value_name = "FILE")]
    pub(crate) tracker_config: Option<std::path::PathBuf>,
    /// Write the simulator's ground truth into every step of the episode logs (which object
    /// each node's groundings really show, what the gripper really holds) to audit a run; the
    /// method sees none of it.
    #[arg(long)]
    pub(crate) truth: bool,
    /// Worker threads.
    #[arg(long, default_value_t = 2, value_parser = at_least_one)]
    pub(crate) threads: usize,
    /// scripted (built in) | openpi (a remote VLA at --upstream gets the masked views and the
    /// subtask) | serve (the simulator is the robot client of a `codegraph serve` at --upstream).
    #[arg(long, default_value = "scripted")]
    pub(crate) executor: String,
    /// The openpi policy server for `--executor openpi|serve`, e.g. ws://gpu-box:8000.
    #[arg(long)]
    pub(crate) upstream: Option<String>,
    /// Rows of each action chunk executed before re-planning (`--executor openpi|serve`).
    #[arg(long, default_value_t = 10, value_parser = at_least_one)]
    pub(crate) horizon: usize,
    /// Directory for report.md, report.json and the episode logs.
    #[arg(long)]
    pub(crate) out: Option<std::path::PathBuf>,
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

/// How an episode starts: the frames `G_0` is confirmed over, and what the robot does while the
/// planner cannot plan yet.
#[derive(Debug, clap::Args)]
pub(crate) struct EvalStartArgs {
    /// Frames of the still scene segmented before the first action; G_0 keeps what a strict
    /// majority of them show (1 = the first frame alone).
    #[arg(long, default_value_t = codegraph_eval::DEFAULT_INIT_FRAMES, value_parser = at_least_one)]
    pub(crate) init_frames: usize,
    /// Further frames G_0 may take, one at a time, while the votes over the frames so far are
    /// tied (an object seen in half of them, or read as a cup once and a bowl once).
    #[arg(long, default_value_t = codegraph_eval::DEFAULT_SETTLE_FRAMES)]
    pub(crate) settle_frames: usize,
    /// While the planner raises (its graph may be incomplete), the robot holds still instead
    /// of looking from elsewhere (the scripted executor's survey move; a VLA always holds).
    #[arg(long)]
    pub(crate) no_look: bool,
}

/// Which planner `eval` runs where it does not run the reference planner.
#[derive(Debug, clap::Args)]
pub(crate) struct EvalPlannerArgs {
    /// The planner every method but vlm-loop runs, instead of the reference planner: FILE
    /// (when --task selects one task family) or TASK=FILE (a task, a family or all;
    /// repeatable, a later one wins). It runs in the sandbox worker.
    #[arg(long, value_name = "[TASK=]FILE")]
    pub(crate) planner: Vec<String>,
    /// Synthesize one planner per task instruction (those --planner does not set) from the
    /// G_0 of its first episode, verified and repaired, with the LLM at --base-url / --model,
    /// cached in --synth-cache; every method but vlm-loop runs it.
    #[arg(long)]
    pub(crate) synth: bool,
    /// Most synthesis rounds per planner (the first attempt plus repairs).
    #[arg(long, default_value_t = 4, value_parser = at_least_one)]
    pub(crate) synth_rounds: usize,
    /// Cache directory for synthesized planners.
    #[arg(long, default_value = ".codegraph-cache/planners")]
    pub(crate) synth_cache: std::path::PathBuf,
}
