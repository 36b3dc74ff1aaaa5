//! `codegraph serve`'s request transform: each openpi request updates this connection's
//! semantic graph, runs the planner, masks the camera images to the relevant objects, and
//! replaces the prompt with the subtask before the proxy forwards it to the real VLA.
//!
//! The request keeps its openpi keys. CodeGraph reads, and removes before forwarding:
//! - [`SEGMENTATION_KEY`]: per image key, `{"ids": (H, W) int array (0 = nothing), "objects":
//!   [{"id", "label", "color"?, "score"?, "embedding"?}], "robot": [ids]?, "gripper": [ids]?}`;
//!   the instance segmentation of that image (from the robot's own segmenter, or a test).
//! - [`GRIPPER_KEY`]: bool, the gripper is closed (else DROID's `observation/gripper_position`
//!   > 0.5, else open).
//!
//! - [`EPISODE_KEY`] (str or int) and [`RESET_KEY`] (bool), optional: task boundaries.
//!
//! The instruction is the request's `prompt`. A new task (new `G_0`, empty task memory) starts
//! when the prompt or the episode id changes, on a reset, or after the planner said done.

mod log;
mod wire;

use crate::episode::{elapsed_us, mask_rgb};
use crate::error::{Result, RuntimeError};
use crate::perception::InstructionRelevance;
use codegraph_core::{GraphTracker, Observation, SemanticGraph, TrackerConfig, ViewId};
use codegraph_planner::{
    synthesize, Endpoint, GraphView, HttpChat, PlannerBackend, PlannerLimits, PlannerSession,
    SynthRequest, WorkerCommand,
};
use codegraph_policy::{Transform, Value};
use log::ConnectionLog;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;
pub(crate) use wire::image_of;
use wire::{droid_gripper_closed, segment};

/// Request key of the per-image instance segmentation (see the module docs).
pub const SEGMENTATION_KEY: &str = "codegraph/segmentation";
/// Request key of the gripper state (bool).
pub const GRIPPER_KEY: &str = "codegraph/gripper_closed";
/// Request key of an episode id (str or int): a new value starts a new task, and a connection
/// whose first request repeats the id of an unfinished task whose connection dropped resumes it.
pub const EPISODE_KEY: &str = "codegraph/episode";
/// Request key (bool): `true` starts a new task from this frame.
pub const RESET_KEY: &str = "codegraph/reset";
/// Response key of CodeGraph's report (subtask, relevant ids, step timings).
pub const ENTRY_KEY: &str = "codegraph";

/// Which request keys hold which camera view, and the prompt.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ViewKeys {
    /// `(view, image key)`, the first view being the fixed over-shoulder camera.
    pub views: Vec<(ViewId, String)>,
    /// The language key.
    pub prompt: String,
}

impl ViewKeys {
    /// LIBERO / UR-style keys: `observation/image`, `observation/wrist_image`.
    pub fn libero() -> Self {
        Self::of(&[
            ("shoulder", "observation/image"),
            ("wrist", "observation/wrist_image"),
        ])
    }

    /// DROID keys: `observation/exterior_image_1_left`, `observation/wrist_image_left`.
    pub fn droid() -> Self {
        Self::of(&[
            ("shoulder", "observation/exterior_image_1_left"),
            ("wrist", "observation/wrist_image_left"),
        ])
    }

    fn of(pairs: &[(&str, &str)]) -> Self {
        Self {
            views: pairs
                .iter()
                .map(|(v, k)| (ViewId::new(*v), (*k).to_owned()))
                .collect(),
            prompt: "prompt".into(),
        }
    }

    /// `libero`, `droid`, or `view=key,view=key,...`.
    pub fn parse(spec: &str) -> Result<Self> {
        match spec {
            "libero" => Ok(Self::libero()),
            "droid" => Ok(Self::droid()),
            custom => {
                let views = custom
                    .split(',')
                    .map(|pair| {
                        pair.split_once('=')
                            .filter(|(v, k)| !v.is_empty() && !k.is_empty())
                            .map(|(v, k)| (ViewId::new(v.trim()), k.trim().to_owned()))
                            .ok_or_else(|| {
                                RuntimeError::Invalid(format!(
                                    "view keys `{custom}`: expected libero, droid or view=key,view=key"
                                ))
                            })
                    })
                    .collect::<Result<Vec<_>>>()?;
                Ok(Self {
                    views,
                    prompt: "prompt".into(),
                })
            }
        }
    }

    /// The preset whose first image key the request has.
    fn detect(request: &Value) -> Option<Self> {
        [Self::libero(), Self::droid()]
            .into_iter()
            .find(|k| request.get(&k.views[0].1).is_some())
    }
}

/// Where the planner comes from.
#[derive(Clone, Debug)]
pub enum PlannerSource {
    /// A planner file: `(file name, source)`.
    File(String, String),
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
        }
    }
}

/// Makes one [`CodeGraphTransform`] per connection; synthesized planners are shared.
#[derive(Clone, Debug)]
pub struct CodeGraphServe {
    config: Arc<ServeConfig>,
    synthesized: Arc<Mutex<BTreeMap<String, String>>>,
    connections: Arc<AtomicU64>,
    parked: Arc<Mutex<Vec<Parked>>>,
}

impl CodeGraphServe {
    /// From settings.
    pub fn new(config: ServeConfig) -> Self {
        Self {
            config: Arc::new(config),
            synthesized: Arc::default(),
            connections: Arc::default(),
            parked: Arc::default(),
        }
    }

    /// A fresh transform for a new connection.
    pub fn transform(&self) -> CodeGraphTransform {
        let connection = self.connections.fetch_add(1, Ordering::SeqCst);
        CodeGraphTransform {
            serve: self.clone(),
            keys: self.config.keys.clone(),
            episode: None,
            log: self
                .config
                .log_dir
                .as_deref()
                .map(|dir| ConnectionLog::new(dir, connection)),
        }
    }

    fn park(&self, task: Task) {
        if let Ok(mut parked) = self.parked.lock() {
            parked.retain(|p| p.since.elapsed().as_secs() < PARK_SECS);
            if parked.len() >= MAX_PARKED {
                parked.remove(0);
            }
            parked.push(Parked {
                since: Instant::now(),
                task,
            });
        }
    }

    fn unpark(&self, instruction: &str, episode: &Value) -> Option<Task> {
        let mut parked = self.parked.lock().ok()?;
        parked.retain(|p| p.since.elapsed().as_secs() < PARK_SECS);
        let i = parked.iter().position(|p| {
            p.task.instruction() == instruction && p.task.episode.as_ref() == Some(episode)
        })?;
        Some(parked.remove(i).task)
    }

    fn planner_for(&self, instruction: &str, g0: &SemanticGraph) -> Result<(String, String)> {
        match &self.config.planner {
            PlannerSource::File(name, source) => Ok((name.clone(), source.clone())),
            PlannerSource::Synthesize {
                endpoint,
                cache_dir,
            } => {
                let known = self
                    .synthesized
                    .lock()
                    .ok()
                    .and_then(|m| m.get(instruction).cloned());
                if let Some(source) = known {
                    return Ok(("synthesized.py".into(), source));
                }
                eprintln!("codegraph serve: synthesizing a planner for {instruction:?}");
                let request = SynthRequest {
                    instruction: instruction.to_owned(),
                    g0: GraphView::of(g0),
                    task: None,
                    max_rounds: 4,
                    trials: 8,
                    worker: self.config.worker.clone(),
                };
                let outcome = synthesize(
                    &HttpChat::new(endpoint.clone()),
                    &request,
                    cache_dir.as_deref(),
                )?;
                if let Ok(mut m) = self.synthesized.lock() {
                    m.insert(instruction.to_owned(), outcome.source.clone());
                }
                Ok(("synthesized.py".into(), outcome.source))
            }
        }
    }
}

/// One task on one connection.
#[derive(Debug)]
struct Task {
    /// The request's episode id, if it sends one.
    episode: Option<Value>,
    relevance: InstructionRelevance,
    tracker: GraphTracker,
    planner: PlannerSession,
    last_subtask: String,
    /// The relevant ids of `last_subtask`.
    last_relevant: Vec<codegraph_core::ObjectId>,
}

impl Task {
    fn instruction(&self) -> &str {
        &self.tracker.graph().instruction
    }

    /// The planner said done: the next request starts a new task.
    fn done(&self) -> bool {
        self.planner
            .snapshot()
            .last
            .as_ref()
            .is_some_and(|p| p.done)
    }
}

/// An unfinished task whose connection dropped, kept for a reconnect with its episode id.
#[derive(Debug)]
struct Parked {
    since: Instant,
    task: Task,
}

/// Most parked tasks (each may hold a planner worker process); the oldest go first.
const MAX_PARKED: usize = 16;
/// How long a parked task waits for its robot to reconnect.
const PARK_SECS: u64 = 600;

/// The per-connection state: keys, graph, planner session.
pub struct CodeGraphTransform {
    serve: CodeGraphServe,
    keys: Option<ViewKeys>,
    episode: Option<Task>,
    log: Option<ConnectionLog>,
}

impl std::fmt::Debug for CodeGraphTransform {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CodeGraphTransform")
            .field("keys", &self.keys)
            .field("step", &self.graph().map(|g| g.step))
            .finish_non_exhaustive()
    }
}

impl Drop for CodeGraphTransform {
    /// An unfinished task with an episode id waits for its robot to reconnect.
    fn drop(&mut self) {
        if let Some(task) = self.episode.take() {
            if !task.done() && task.episode.is_some() {
                self.serve.park(task);
            }
        }
    }
}

impl Transform for CodeGraphTransform {
    fn request(&mut self, request: &mut Value) -> std::result::Result<Value, String> {
        self.rewrite(request).map_err(|e| format!("codegraph: {e}"))
    }
}

fn bad(reason: impl Into<String>) -> RuntimeError {
    RuntimeError::Request(reason.into())
}

/// Removes the optional bool `key` from the request.
fn take_bool(request: &mut Value, key: &str) -> Result<Option<bool>> {
    match request.remove(key) {
        None => Ok(None),
        Some(Value::Bool(b)) => Ok(Some(b)),
        Some(other) => Err(bad(format!(
            "`{key}` must be a bool, got a {}",
            other.kind()
        ))),
    }
}

impl CodeGraphTransform {
    /// The graph of the current task.
    pub fn graph(&self) -> Option<&SemanticGraph> {
        self.episode.as_ref().map(|t| t.tracker.graph())
    }

    /// Rewrites one request in place; returns the `codegraph` response entry.
    pub fn rewrite(&mut self, request: &mut Value) -> Result<Value> {
        if self.keys.is_none() {
            self.keys = Some(ViewKeys::detect(request).ok_or_else(|| {
                bad("found neither LIBERO (`observation/image`) nor DROID (`observation/exterior_image_1_left`) image keys; pass --views")
            })?);
        }
        let keys = self.keys.clone().unwrap_or_else(ViewKeys::libero);
        let instruction = request
            .get(&keys.prompt)
            .and_then(Value::as_str)
            .ok_or_else(|| bad(format!("the request has no `{}` string", keys.prompt)))?
            .to_owned();
        let segmentation = request.remove(SEGMENTATION_KEY).ok_or_else(|| {
            bad(format!("the request has no `{SEGMENTATION_KEY}`: send per-image instance-id images (no built-in segmenter is configured)"))
        })?;
        let gripper_closed = match take_bool(request, GRIPPER_KEY)? {
            Some(closed) => closed,
            None => droid_gripper_closed(request),
        };
        let reset = take_bool(request, RESET_KEY)?.unwrap_or(false);
        let episode = match request.remove(EPISODE_KEY) {
            None => None,
            Some(v @ (Value::Str(_) | Value::Int(_))) => Some(v),
            Some(other) => {
                return Err(bad(format!(
                    "`{EPISODE_KEY}` must be a str or an int, got a {}",
                    other.kind()
                )))
            }
        };

        let started = Instant::now();
        let mut views = Vec::new();
        let mut robots = Vec::new();
        for (view, key) in &keys.views {
            let image = image_of(request, key)?;
            let seg = segmentation
                .get(key)
                .ok_or_else(|| bad(format!("`{SEGMENTATION_KEY}` has no entry for `{key}`")))?;
            let (detections, robot) = segment(view, key, image, seg)?;
            views.push(detections);
            robots.push(robot);
        }
        let obs = Observation {
            views,
            gripper_closed,
        };
        let perception_us = elapsed_us(started);

        let started = Instant::now();
        let mut resumed = false;
        if let (None, Some(id), false) = (&self.episode, &episode, reset) {
            self.episode = self.serve.unpark(&instruction, id);
            resumed = self.episode.is_some();
            if resumed {
                eprintln!("codegraph serve: resumed task {instruction:?} (episode {id:?})");
            }
        }
        let same_task = !reset
            && self.episode.as_ref().is_some_and(|t| {
                t.instruction() == instruction
                    && !t.done()
                    && (episode.is_none() || t.episode == episode)
            });
        if same_task {
            if let Some(task) = &mut self.episode {
                task.tracker.update(&obs, &task.relevance)?;
            }
        } else {
            self.episode = None;
            let relevance = InstructionRelevance::new(&instruction);
            let tracker = GraphTracker::init(
                &instruction,
                keys.views.iter().map(|(v, _)| v.clone()).collect(),
                &obs,
                &relevance,
                self.serve.config.tracker.clone(),
            )?;
            eprintln!(
                "codegraph serve: new task {instruction:?}: G_0 has {} relevant objects",
                tracker.graph().nodes().len()
            );
            let (name, source) = self.serve.planner_for(&instruction, tracker.graph())?;
            let config = &self.serve.config;
            let backend = PlannerBackend::start(
                config.worker.clone(),
                &source,
                &name,
                config.limits.clone(),
            )?;
            self.episode = Some(Task {
                planner: PlannerSession::new(backend, &source, None)?,
                episode,
                relevance,
                tracker,
                last_subtask: String::new(),
                last_relevant: Vec::new(),
            });
        }
        let graph_us = elapsed_us(started);
        let Some(task) = &mut self.episode else {
            return Err(bad("internal: no task"));
        };

        let plan = task.planner.step(task.tracker.graph_mut())?;
        // When the planner says done, the VLA keeps the last working subtask and its objects
        // (the client still needs actions; stopping is its call, told by `done`).
        let subtask_changed = !plan.done && plan.subtask != task.last_subtask;
        if !plan.done {
            task.last_subtask.clone_from(&plan.subtask);
            task.last_relevant.clone_from(&plan.relevant);
        }

        let started = Instant::now();
        for ((view, key), robot) in keys.views.iter().zip(&robots) {
            let keep_robot = self.serve.config.keep_robot_visible.then_some(robot);
            if let Some(Value::NdArray(image)) = request.get_mut(key) {
                let (h, w) = (image.shape[0] as u32, image.shape[1] as u32);
                mask_rgb(
                    &mut image.data,
                    w,
                    h,
                    task.tracker.graph(),
                    view,
                    &task.last_relevant,
                    keep_robot,
                )?;
            }
        }
        request.insert(&keys.prompt, Value::Str(task.last_subtask.clone()));
        let prompt_us = elapsed_us(started);
        if let Some(log) = &mut self.log {
            let entry = log::Entry {
                instruction: &instruction,
                plan: &plan,
                graph: task.tracker.graph(),
                timing_us: [perception_us, graph_us, plan.elapsed_us, prompt_us],
                subtask_changed,
            };
            log.record(&entry, &keys, request);
        }

        let ms = |us: u64| Value::Float(us as f64 / 1e3);
        Ok(Value::Map(vec![
            (
                "step".into(),
                Value::Int(task.tracker.graph().step.0 as i64),
            ),
            ("instruction".into(), Value::Str(instruction)),
            ("subtask".into(), Value::Str(plan.subtask.clone())),
            (
                "relevant".into(),
                Value::Array(
                    plan.relevant
                        .iter()
                        .map(|id| Value::Str(id.as_str().to_owned()))
                        .collect(),
                ),
            ),
            ("done".into(), Value::Bool(plan.done)),
            ("resumed".into(), Value::Bool(resumed)),
            (
                "timing_ms".into(),
                Value::Map(vec![
                    ("perception".into(), ms(perception_us)),
                    ("graph".into(), ms(graph_us)),
                    ("planner".into(), ms(plan.elapsed_us)),
                    ("prompt".into(), ms(prompt_us)),
                ]),
            ),
        ]))
    }
}

#[cfg(test)]
mod tests;
