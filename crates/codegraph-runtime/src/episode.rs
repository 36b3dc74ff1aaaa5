//! One episode of the closed loop (BRIEF section 2): observe -> perceive -> graph -> planner ->
//! clutter-free prompt -> executor -> simulate, with per-stage timings and a JSON-lines log.

use crate::error::{Result, RuntimeError};
use crate::openpi::RemoteExecutor;
use crate::perception::{
    GroundTruthSegmenter, InstructionRelevance, SegmentationNoise, Segmented, Segmenter,
};
use codegraph_core::{
    GraphTracker, Mask, ObjectId, Observation, SemanticGraph, TrackerConfig, ViewDetections, ViewId,
};
use codegraph_planner::{GraphView, Planner, PlannerLimits};
use codegraph_sim::{progress, ExecutorView, Frame, ScriptedExecutor, Sim, SimConfig, TaskKind};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::time::Instant;

/// What the robot is given, i.e. which system is evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The full system: persistent graph, task memory, masked images, subtask language.
    #[serde(rename = "codegraph")]
    CodeGraph,
    /// Same perception, planner code and executor, but no persistence: the graph is rebuilt from
    /// the latest observation every step and task memory is discarded (the present only).
    Markovian,
    /// The full system, except the executor gets the raw images (no clutter-free visual cue).
    NoMask,
}

impl Method {
    /// All methods.
    pub const ALL: [Method; 3] = [Method::CodeGraph, Method::Markovian, Method::NoMask];

    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            Method::CodeGraph => "codegraph",
            Method::Markovian => "markovian",
            Method::NoMask => "no-mask",
        }
    }

    /// Parses a CLI name.
    pub fn parse(name: &str) -> Result<Method> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| {
                RuntimeError::Invalid(format!(
                    "unknown method `{name}` (codegraph, markovian, no-mask)"
                ))
            })
    }
}

/// The reference planner of a task (file name, source).
pub fn reference_planner(task: TaskKind) -> (&'static str, &'static str) {
    match task {
        TaskKind::PickPlaceTwice => (
            "pick_place_twice.py",
            include_str!("../../../planners/pick_place_twice.py"),
        ),
        TaskKind::PlaceAndStack => (
            "place_and_stack.py",
            include_str!("../../../planners/place_and_stack.py"),
        ),
        TaskKind::SwapCupsBlackFirst | TaskKind::SwapCupsBlueFirst => (
            "swap_cups.py",
            include_str!("../../../planners/swap_cups.py"),
        ),
    }
}

/// What turns the subtask and the (masked) images into actions.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind", deny_unknown_fields)]
pub enum ExecutorSpec {
    /// The built-in scripted executor, in process.
    #[default]
    Scripted,
    /// A remote VLA over the openpi protocol (see [`crate::RemoteExecutor`]).
    Openpi {
        /// `ws://host:port` of the policy server.
        upstream: String,
        /// Rows of each returned chunk executed before the next query.
        horizon: usize,
    },
    /// The simulator as the robot client of a `codegraph serve` (raw images, the instruction,
    /// ground-truth segmentation): graph, planner and masking all run in the server.
    Serve {
        /// `ws://host:port` of the `codegraph serve`.
        upstream: String,
        /// Rows of each returned chunk executed before the next query.
        horizon: usize,
    },
}

/// Everything that defines an episode (and its replay).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Task.
    pub task: TaskKind,
    /// Seed (layout, noise).
    pub seed: u64,
    /// Method.
    pub method: Method,
    /// Simulator settings (clutter, noise).
    pub sim: SimConfig,
    /// Segmentation noise; `None` is exact ground truth.
    pub noise: Option<SegmentationNoise>,
    /// Step cap.
    pub max_steps: usize,
    /// Keep the robot's own pixels in the masked images.
    pub keep_robot_visible: bool,
    /// Planner `(file name, source)`; `None` = the task's reference planner.
    pub planner: Option<(String, String)>,
    /// The executor.
    #[serde(default)]
    pub executor: ExecutorSpec,
}

impl EpisodeConfig {
    /// Defaults for a task, seed and method.
    pub fn new(task: TaskKind, seed: u64, method: Method) -> Self {
        Self {
            task,
            seed,
            method,
            sim: SimConfig::default(),
            noise: None,
            max_steps: 40,
            keep_robot_visible: true,
            planner: None,
            executor: ExecutorSpec::Scripted,
        }
    }
}

/// Microseconds spent per stage in one step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimings {
    /// Segmentation of both views.
    pub perception_us: u64,
    /// Graph init/update and relation refresh.
    pub graph_us: u64,
    /// `policy(graph)`.
    pub planner_us: u64,
    /// Masking the images.
    pub prompt_us: u64,
    /// The executor choosing the chunk.
    pub executor_us: u64,
    /// Simulating the chunk and rendering.
    pub sim_us: u64,
}

/// One step of the log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Step index.
    pub step: u64,
    /// The planner's subtask.
    pub subtask: String,
    /// Relevant ids.
    pub relevant: Vec<ObjectId>,
    /// Whether the planner declared done.
    pub done: bool,
    /// Task memory after the step.
    pub task_memory: Vec<serde_json::Value>,
    /// The graph the planner saw (`codegraph.graph/v1`).
    pub graph: serde_json::Value,
    /// Stage timings.
    pub timings: StageTimings,
}

/// Pictures of a step, for contact sheets.
#[derive(Clone, Debug)]
pub struct KeyFrame {
    /// Step.
    pub step: u64,
    /// Subtask issued.
    pub subtask: String,
    /// Raw shoulder view.
    pub raw: Frame,
    /// What the executor was given of the shoulder view.
    pub given: Vec<u8>,
    /// The graph at that step.
    pub graph: SemanticGraph,
}

/// How an episode ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// Its configuration.
    pub config: EpisodeConfig,
    /// Task success (simulator predicate at the end).
    pub success: bool,
    /// The task's milestone.
    pub milestone: bool,
    /// Planner steps taken.
    pub steps: usize,
    /// Why it failed, when it did: `step_cap`, `planner_error: ...`, `executor_error: ...`,
    /// `done_but_failed`.
    pub failure: Option<String>,
    /// Per-step records.
    pub records: Vec<StepRecord>,
}

const VIEWS: [&str; 2] = ["shoulder", "wrist"];

struct Loop {
    sim: Sim,
    segmenter: GroundTruthSegmenter,
    relevance: InstructionRelevance,
    views: Vec<ViewId>,
    robot_masks: Vec<Mask>,
    frames: Vec<Frame>,
}

impl Loop {
    /// A simulator episode with its segmenter and relevance rule.
    fn new(
        task: TaskKind,
        seed: u64,
        sim: SimConfig,
        noise: Option<SegmentationNoise>,
    ) -> Result<Self> {
        let sim = Sim::new(task, seed, sim)?;
        Ok(Self {
            segmenter: GroundTruthSegmenter::new(&sim, noise, seed),
            relevance: InstructionRelevance::new(task.instruction()),
            views: VIEWS.iter().map(|v| ViewId::new(*v)).collect(),
            robot_masks: Vec::new(),
            frames: Vec::new(),
            sim,
        })
    }

    /// A graph built from `obs` alone (`G_0`, or the Markovian baseline's every step).
    fn fresh_graph(&self, obs: &Observation) -> Result<GraphTracker> {
        Ok(GraphTracker::init(
            self.sim.task().instruction(),
            self.views.clone(),
            obs,
            &self.relevance,
            TrackerConfig::default(),
        )?)
    }
    /// Renders and segments both views; returns the observation, perception and render time.
    fn perceive(&mut self, step: u64) -> Result<(Observation, u64, u64)> {
        let started = Instant::now();
        let obs = self.sim.observe();
        let sim_us = elapsed_us(started);
        let started = Instant::now();
        let mut views: Vec<ViewDetections> = Vec::new();
        self.robot_masks.clear();
        self.frames = vec![obs.shoulder, obs.wrist];
        for (view, frame) in self.views.iter().zip(&self.frames) {
            let Segmented { detections, robot } = self.segmenter.segment(view, frame, step)?;
            views.push(detections);
            self.robot_masks.push(robot);
        }
        Ok((
            Observation {
                views,
                gripper_closed: obs.proprio.gripper_closed,
            },
            elapsed_us(started),
            sim_us,
        ))
    }

    /// The executor's view of `frame`: masked to the relevant objects' masks in `G_t`.
    fn prompt(
        &self,
        graph: &SemanticGraph,
        relevant: &[ObjectId],
        v: usize,
        keep_robot: bool,
    ) -> Result<Vec<u8>> {
        let frame = &self.frames[v];
        let mut rgb = frame.rgb.clone();
        let robot = keep_robot.then_some(&self.robot_masks[v]);
        mask_rgb(
            &mut rgb,
            frame.width,
            frame.height,
            graph,
            &self.views[v],
            relevant,
            robot,
        )?;
        Ok(rgb)
    }
}

/// The clutter-free visual cue: blacks out every pixel of a row-major RGB image of `view`
/// outside the relevant objects' masks in `graph` (and outside `robot`, when given).
pub(crate) fn mask_rgb(
    rgb: &mut [u8],
    width: u32,
    height: u32,
    graph: &SemanticGraph,
    view: &ViewId,
    relevant: &[ObjectId],
    robot: Option<&Mask>,
) -> Result<()> {
    let mut keep = Mask::new(width, height)?;
    for id in relevant {
        if let Some(g) = graph.node(id.as_str()).and_then(|n| n.views.get(view)) {
            keep.union_in_place(g.mask())?;
        }
    }
    if let Some(robot) = robot {
        keep.union_in_place(robot)?;
    }
    for (y, row) in rgb
        .chunks_exact_mut(3 * (width as usize).max(1))
        .enumerate()
    {
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            if !keep.get(x as u32, y as u32) {
                px.fill(0);
            }
        }
    }
    Ok(())
}

pub(crate) fn elapsed_us(t: Instant) -> u64 {
    u64::try_from(t.elapsed().as_micros()).unwrap_or(u64::MAX)
}

/// Runs one episode; writes a JSON-lines log (header line, then one line per step) when `log`
/// is given, and collects key frames (steps where the subtask changes) when `key_frames` is.
pub fn run_episode(
    config: &EpisodeConfig,
    mut log: Option<&mut dyn Write>,
    mut key_frames: Option<&mut Vec<KeyFrame>>,
) -> Result<EpisodeResult> {
    if let ExecutorSpec::Serve { upstream, horizon } = &config.executor {
        return crate::served::run_served_episode(config, upstream, *horizon, log);
    }
    write_header(&mut log, config)?;
    let mut lp = Loop::new(
        config.task,
        config.seed,
        config.sim.clone(),
        config.noise.clone(),
    )?;
    let (file, source) = if let Some((f, s)) = &config.planner {
        (f.clone(), s.clone())
    } else {
        let (f, s) = reference_planner(config.task);
        (f.to_owned(), s.to_owned())
    };
    let planner = Planner::compile(&source, &file, PlannerLimits::default())?;
    let mut remote = match &config.executor {
        ExecutorSpec::Scripted | ExecutorSpec::Serve { .. } => None,
        ExecutorSpec::Openpi { upstream, horizon } => {
            Some(RemoteExecutor::connect(upstream, *horizon)?)
        }
    };
    let (obs, perception_us, render_us) = lp.perceive(0)?;
    let started = Instant::now();
    let mut tracker = lp.fresh_graph(&obs)?;
    let mut graph_us = elapsed_us(started);
    let mut perception_us = perception_us;
    let mut sim_us = render_us;
    let mut records = Vec::new();
    let mut failure = None;
    let mut done = false;
    let mut last_subtask = String::new();
    for step in 0..config.max_steps as u64 {
        // Task memory lives in the graph: it persists with it, and the Markovian baseline's
        // graph, rebuilt every step, starts with none.
        let plan = match planner.step(&GraphView::of(tracker.graph())) {
            Ok(p) => p,
            Err(e) => {
                failure = Some(format!(
                    "planner_error: {}",
                    e.to_string().lines().next().unwrap_or_default()
                ));
                break;
            }
        };
        tracker
            .graph_mut()
            .task_memory
            .clone_from(&plan.task_memory);
        let mut timings = StageTimings {
            perception_us,
            graph_us,
            planner_us: plan.elapsed_us,
            sim_us,
            ..StageTimings::default()
        };
        let mut record = StepRecord {
            step,
            subtask: plan.subtask.clone(),
            relevant: plan.relevant.clone(),
            done: plan.done,
            task_memory: plan.task_memory.clone(),
            graph: tracker.graph().to_json_value()?,
            timings,
        };
        if plan.done {
            done = true;
            write_record(&mut log, &record)?;
            records.push(record);
            break;
        }
        let started = Instant::now();
        let given: Vec<Vec<u8>> = (0..lp.views.len())
            .map(|v| match config.method {
                Method::NoMask => Ok(lp.frames[v].rgb.clone()),
                _ => lp.prompt(
                    tracker.graph(),
                    &plan.relevant,
                    v,
                    config.keep_robot_visible,
                ),
            })
            .collect::<Result<_>>()?;
        timings.prompt_us = elapsed_us(started);
        if let Some(frames) = key_frames.as_deref_mut() {
            if plan.subtask != last_subtask {
                frames.push(KeyFrame {
                    step,
                    subtask: plan.subtask.clone(),
                    raw: lp.frames[0].clone(),
                    given: given[0].clone(),
                    graph: tracker.graph().clone(),
                });
            }
        }
        last_subtask.clone_from(&plan.subtask);
        let started = Instant::now();
        let obs_now = (
            lp.sim.shoulder_camera(),
            lp.sim.wrist_camera(),
            lp.sim.proprio(),
        );
        let shoulder = ExecutorView {
            rgb: &given[0],
            camera: obs_now.0,
        };
        let wrist = ExecutorView {
            rgb: &given[1],
            camera: obs_now.1,
        };
        let chunk = match remote.as_mut() {
            None => ScriptedExecutor
                .act(&plan.subtask, &shoulder, Some(&wrist), &obs_now.2)
                .map_err(|e| e.to_string()),
            Some(r) => r
                .act(
                    &plan.subtask,
                    [&given[0], &given[1]],
                    lp.frames[0].width,
                    lp.frames[0].height,
                    &obs_now.2,
                )
                .map_err(|e| e.to_string()),
        };
        let actions = match chunk {
            Ok(a) => a,
            Err(e) => {
                failure = Some(format!("executor_error: {e}"));
                break;
            }
        };
        timings.executor_us = elapsed_us(started);
        record.timings = timings;
        write_record(&mut log, &record)?;
        records.push(record);
        let started = Instant::now();
        for action in &actions {
            lp.sim.step(action);
        }
        let chunk_us = elapsed_us(started);
        let (obs, p_us, render_us) = lp.perceive(step + 1)?;
        perception_us = p_us;
        sim_us = chunk_us + render_us;
        let started = Instant::now();
        match config.method {
            Method::Markovian => {
                tracker = lp.fresh_graph(&obs)?;
                tracker.graph_mut().step = codegraph_core::StepIndex(step + 1);
            }
            _ => {
                tracker.update(&obs, &lp.relevance)?;
            }
        }
        graph_us = elapsed_us(started);
    }
    finish(config, &lp.sim, records, failure, done, log)
}

fn log_io(e: std::io::Error) -> RuntimeError {
    RuntimeError::Io {
        path: "episode log".into(),
        source: e,
    }
}

/// The log's header line.
pub(crate) fn write_header(log: &mut Option<&mut dyn Write>, config: &EpisodeConfig) -> Result<()> {
    if let Some(w) = log.as_deref_mut() {
        writeln!(
            w,
            "{}",
            serde_json::json!({"codegraph_episode": 1, "config": config})
        )
        .map_err(log_io)?;
    }
    Ok(())
}

/// Scores the episode on the simulator and writes the log's end line.
pub(crate) fn finish(
    config: &EpisodeConfig,
    sim: &Sim,
    records: Vec<StepRecord>,
    mut failure: Option<String>,
    done: bool,
    log: Option<&mut dyn Write>,
) -> Result<EpisodeResult> {
    let p = progress(sim);
    if failure.is_none() && !p.success {
        failure = Some(if done {
            "done_but_failed".into()
        } else {
            "step_cap".into()
        });
    }
    let result = EpisodeResult {
        config: config.clone(),
        success: p.success,
        milestone: p.milestone,
        steps: records.len(),
        failure,
        records,
    };
    if let Some(w) = log {
        let summary = serde_json::json!({"end": {"success": result.success, "milestone": result.milestone, "steps": result.steps, "failure": result.failure}});
        writeln!(w, "{summary}").map_err(log_io)?;
    }
    Ok(result)
}

/// Appends one step to the log (a record that cannot be serialized is an error, never a blank
/// line).
pub(crate) fn write_record(log: &mut Option<&mut dyn Write>, record: &StepRecord) -> Result<()> {
    let Some(w) = log.as_deref_mut() else {
        return Ok(());
    };
    let line = serde_json::to_string(record).map_err(|e| log_io(std::io::Error::other(e)))?;
    writeln!(w, "{line}").map_err(log_io)
}

/// `G_0` of a task as the loop would build it: the first frame of a seeded episode, segmented
/// (exactly), filtered by the instruction and associated across views.
pub fn initial_graph(task: TaskKind, seed: u64, sim: SimConfig) -> Result<SemanticGraph> {
    let mut lp = Loop::new(task, seed, sim, None)?;
    let (obs, _, _) = lp.perceive(0)?;
    Ok(lp.fresh_graph(&obs)?.graph().clone())
}
