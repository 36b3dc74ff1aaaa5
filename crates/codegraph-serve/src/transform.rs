//! `codegraph serve`'s request transform: each openpi request updates this connection's
//! semantic graph, runs the planner, masks the camera images to the relevant objects, and
//! replaces the prompt with the subtask before the proxy forwards it to the real VLA.

use crate::config::{PlannerSource, ServeConfig};
use crate::contract::{encode, ServeEntry, ServeTimings};
use crate::error::{RequestError, Result, ServeError};
use crate::keys::ViewKeys;
use crate::log::{ConnectionLog, Entry};
use crate::reading::{read_request, Reading};
use crate::request::image_of;
use crate::state::{episode_json, in_synth_cache, StateDirConfig, StateStore, TaskFile};
use crate::task::Task;
use codegraph_core::{
    handled_object, relevant_mask, GraphTracker, ImageRef, RelevanceFilter, SemanticGraph,
};
use codegraph_perception::{InstructionRelevance, Relevance};
use codegraph_planner::{
    synthesize, GraphView, HttpChat, Planned, PlannerBackend, PlannerSession, RaiseStreak,
    SynthRequest,
};
use codegraph_policy::{HandlerError, Transform, Value};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

fn elapsed_us(t: Instant) -> u64 {
    u64::try_from(t.elapsed().as_micros()).unwrap_or(u64::MAX)
}

/// Makes one [`CodeGraphTransform`] per connection; synthesized planners are shared.
#[derive(Clone, Debug)]
pub struct CodeGraphServe {
    config: Arc<ServeConfig>,
    synthesized: Arc<Mutex<BTreeMap<String, String>>>,
    connections: Arc<AtomicU64>,
    parked: Arc<Mutex<Vec<Parked>>>,
    state: Option<Arc<StateStore>>,
}

impl CodeGraphServe {
    /// From settings.
    pub fn new(config: ServeConfig) -> Self {
        Self {
            config: Arc::new(config),
            synthesized: Arc::default(),
            connections: Arc::default(),
            parked: Arc::default(),
            state: None,
        }
    }

    /// Keeps every task with an episode id in `state` after each request, so it survives a
    /// crash of this process (see [`StateDirConfig`]); opens the directory now.
    pub fn with_state_dir(mut self, state: StateDirConfig) -> Result<Self> {
        self.state = Some(Arc::new(StateStore::open(state)?));
        Ok(self)
    }

    /// A fresh transform for a new connection.
    pub fn transform(&self) -> CodeGraphTransform {
        let connection = self.connections.fetch_add(1, Ordering::SeqCst);
        CodeGraphTransform {
            serve: self.clone(),
            keys: self.config.keys.clone(),
            episode: None,
            answered_with_error: false,
            started_task: false,
            log: self
                .config
                .log_dir
                .as_deref()
                .map(|dir| ConnectionLog::new(dir, connection)),
        }
    }

    /// Parks an unfinished task until its robot reconnects; it replaces any task parked
    /// earlier for the same instruction and episode id (the newer one is the robot's).
    fn park(&self, task: Task) {
        if let Ok(mut parked) = self.parked.lock() {
            parked.retain(|p| {
                p.since.elapsed().as_secs() < PARK_SECS
                    && !(p.task.instruction() == task.instruction()
                        && p.task.episode == task.episode)
            });
            if parked.len() >= MAX_PARKED {
                parked.remove(0);
            }
            parked.push(Parked {
                since: Instant::now(),
                task,
            });
        }
    }

    /// A reset of `episode`: the task parked for it, and its saved state, are gone, so no
    /// later connection with that id resumes what the robot was told to abandon.
    fn forget(&self, instruction: &str, episode: &Value) {
        if let Ok(mut parked) = self.parked.lock() {
            parked.retain(|p| {
                !(p.task.instruction() == instruction && p.task.episode.as_ref() == Some(episode))
            });
        }
        if let (Some(store), Some(id)) = (&self.state, episode_json(episode)) {
            store.remove(instruction, &id);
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

    /// The task `episode` of `instruction` to resume, if any: the copy parked here, unless the
    /// state directory holds a newer one, i.e. a write other than the parked copy's last one:
    /// another serve sharing the directory carried the task on or reset it since. A state that
    /// cannot be resumed (damaged, or written for another planner than the one configured now)
    /// is logged and set aside, and the parked copy, if any, goes on.
    fn claim(&self, instruction: &str, episode: &Value) -> Option<Task> {
        let parked = self.unpark(instruction, episode);
        let Some((store, id)) = self.state.as_ref().zip(episode_json(episode)) else {
            return parked;
        };
        let Some(file) = store.load(instruction, &id) else {
            return parked;
        };
        if parked
            .as_ref()
            .is_some_and(|p| p.written == Some(file.write_id))
        {
            return parked;
        }
        match self.resume(file, episode) {
            Ok(task) => Some(task),
            Err(e) => {
                tracing::warn!("cannot resume task {instruction:?} (episode {id}): {e}");
                store.reject(instruction, &id);
                parked
            }
        }
    }

    fn resume(&self, file: TaskFile, episode: &Value) -> Result<Task> {
        let tracker = GraphTracker::thaw(file.tracker)?;
        let source = if let PlannerSource::Synthesize { cache_dir, .. } = &self.config.planner {
            // A state file is not trusted code: its planner runs only if synthesis verified
            // it, in this process (the one made for this instruction) or before a restart (a
            // file of the synthesis cache with exactly this source).
            let known = self
                .synthesized
                .lock()
                .ok()
                .and_then(|m| m.get(&file.instruction).cloned());
            let trusted = match &known {
                Some(made) => *made == file.planner_source,
                None => cache_dir
                    .as_deref()
                    .is_some_and(|dir| in_synth_cache(dir, &file.planner_source)),
            };
            if !trusted {
                return Err(ServeError::Invalid(
                    "its planner is neither the one synthesized for this instruction here nor one in the synthesis cache".into(),
                ));
            }
            if let Ok(mut m) = self.synthesized.lock() {
                m.entry(file.instruction.clone())
                    .or_insert_with(|| file.planner_source.clone());
            }
            file.planner_source
        } else {
            // The configured planner; `PlannerSession::resume` refuses a snapshot of another.
            self.planner_for(&file.instruction, tracker.graph())?.1
        };
        let config = &self.config;
        let backend = PlannerBackend::start(
            config.worker.clone(),
            &source,
            &file.planner_file,
            config.limits.clone(),
        )?;
        Ok(Task {
            episode: Some(episode.clone()),
            relevance: file.relevance.unwrap_or_else(|| {
                Relevance::Instruction(InstructionRelevance::new(&file.instruction))
            }),
            planner: PlannerSession::resume(backend, &source, file.planner)?,
            tracker,
            last_subtask: file.last_subtask,
            last_relevant: file.last_relevant,
            planner_file: file.planner_file,
            planner_source: source,
            raises: RaiseStreak::default(),
            written: Some(file.write_id),
        })
    }

    fn planner_for(&self, instruction: &str, g0: &SemanticGraph) -> Result<(String, String)> {
        match &self.config.planner {
            PlannerSource::File(name, source) => Ok((name.clone(), source.clone())),
            PlannerSource::ByInstruction(table) => table
                .iter()
                .find(|p| p.instruction == instruction)
                .map(|p| (p.file.clone(), p.source.clone()))
                .ok_or_else(|| {
                    ServeError::Invalid(format!(
                        "no planner for the instruction {instruction:?}; known: {:?}",
                        table.iter().map(|p| &p.instruction).collect::<Vec<_>>()
                    ))
                }),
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
                tracing::info!("synthesizing a planner for {instruction:?}");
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
    /// This request's error is its answer (the task goes on; [`Self::rewrite_at`]).
    answered_with_error: bool,
    /// This request started the current task.
    started_task: bool,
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
    fn request(&mut self, request: &mut Value) -> std::result::Result<Value, HandlerError> {
        self.rewrite(request)
            .map(|entry| encode(&entry))
            .map_err(|e| HandlerError::from(format!("codegraph: {e}")))
    }
}

impl CodeGraphTransform {
    /// The view keys in use (`None` until detected from the first request).
    pub fn keys(&self) -> Option<&ViewKeys> {
        self.keys.as_ref()
    }

    /// The graph of the current task.
    pub fn graph(&self) -> Option<&SemanticGraph> {
        self.episode.as_ref().map(|t| t.tracker.graph())
    }

    /// Rewrites one request in place; returns the `codegraph` response entry.
    pub fn rewrite(&mut self, request: &mut Value) -> Result<ServeEntry> {
        self.rewrite_at(request, true)
    }

    /// [`rewrite`](Self::rewrite), running the planner only when `replan` (or at a task's first
    /// frame); otherwise the graph is updated and the frame masked to the last plan's objects
    /// with its subtask (frames between two replanning steps, as `relabel` writes them).
    ///
    /// A request that fails changes no task: the task it continued is as before it (graph,
    /// step, planner memory, last subtask), and a task it started is dropped; with a state
    /// directory that includes a state that could not be written. The one exception is a
    /// planner that raises before its first subtask: that error is the answer, and the task
    /// (its observation, its count of raises) goes on.
    pub fn rewrite_at(&mut self, request: &mut Value, replan: bool) -> Result<ServeEntry> {
        let before = self.episode.as_ref().map(Task::checkpoint);
        self.answered_with_error = false;
        self.started_task = false;
        let outcome = self.rewrite_unchecked(request, replan);
        if outcome.is_err() && !self.answered_with_error {
            match (before, &mut self.episode) {
                (Some(before), Some(task)) if !self.started_task && task.is(&before) => {
                    task.restore(before)?;
                }
                (_, episode) if self.started_task => *episode = None,
                _ => {}
            }
        }
        outcome
    }

    fn rewrite_unchecked(&mut self, request: &mut Value, replan: bool) -> Result<ServeEntry> {
        if self.keys.is_none() {
            self.keys = Some(ViewKeys::detect(request).ok_or(RequestError::UnknownViewKeys)?);
        }
        let keys = self.keys.clone().unwrap_or_else(ViewKeys::libero);
        let Reading {
            instruction,
            reset,
            episode,
            mut obs,
            robots,
            served,
            perception_us,
        } = read_request(request, &keys, &self.serve.config.perception)?;
        let perception = Arc::clone(&self.serve.config.perception);

        let started = Instant::now();
        if let (true, Some(id)) = (reset, &episode) {
            self.serve.forget(&instruction, id);
        }
        let mut resumed = false;
        if let (None, Some(id), false) = (&self.episode, &episode, reset) {
            self.episode = self.serve.claim(&instruction, id);
            resumed = self.episode.is_some();
            if resumed {
                tracing::info!("resumed task {instruction:?} (episode {id:?})");
            }
        }
        let same_task = !reset
            && self.episode.as_ref().is_some_and(|t| {
                t.instruction() == instruction
                    && (!t.done() || !replan)
                    && (episode.is_none() || t.episode == episode)
            });
        let images = keys
            .views
            .iter()
            .map(|(_, key)| image_of(request, key))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let mut perception_us = perception_us;
        if same_task {
            if let Some(task) = &mut self.episode {
                // Appearance only where the association has a choice to make, on the views
                // serve segmented (a robot-segmented request asks nothing of the tracker here).
                if served.contains(&true) {
                    let embedding = Instant::now();
                    let wanted = task.tracker.wants_appearance(&obs, &task.relevance);
                    perception.add_appearance(&mut obs, &images, &wanted, &served)?;
                    perception_us += elapsed_us(embedding);
                }
                let report = task.tracker.update(&obs, &task.relevance)?;
                // The hand holds what the last subtask handled (GraphTracker::identify_held).
                if let Some(x) = handled_object(&task.last_subtask, &task.last_relevant).cloned() {
                    task.tracker.identify_held(&x)?;
                }
                if !report.merged.is_empty() {
                    // Two nodes were one object: the planner's memory follows the survivor.
                    tracing::info!("objects merged (retired, survivor): {:?}", report.merged);
                    task.planner.rename_in_memory(&report.merged)?;
                    for id in &mut task.last_relevant {
                        if let Some((_, survivor)) = report.merged.iter().find(|(r, _)| r == id) {
                            id.clone_from(survivor);
                        }
                    }
                }
                if !report.dropped.is_empty() {
                    // A G_0 object seen once in one view was not seen again: the planner may
                    // have bound a role to it, so it binds its roles again on what remains.
                    tracing::info!(
                        "G_0 objects {:?} were not seen again: dropped, task memory reset",
                        report.dropped
                    );
                    task.planner.reset_memory()?;
                    task.tracker.graph_mut().task_memory.clear();
                    let graph = task.tracker.graph();
                    task.last_relevant.retain(|id| graph.contains(id.as_str()));
                }
            }
        } else {
            self.episode = None;
            let relevance = perception.relevance(&instruction, &mut obs, &images)?;
            // G_0: every relevant object is new, so each gets its appearance.
            let embedding = Instant::now();
            let wanted: Vec<Vec<bool>> = obs
                .views
                .iter()
                .map(|v| {
                    v.detections
                        .iter()
                        .map(|d| relevance.is_relevant(d))
                        .collect()
                })
                .collect();
            perception.add_appearance(&mut obs, &images, &wanted, &served)?;
            perception_us += elapsed_us(embedding);
            // One frame per request: an object seen in one view only must be seen again.
            let tracker = GraphTracker::init_provisional(
                &instruction,
                keys.views.iter().map(|(v, _)| v.clone()).collect(),
                &obs,
                &relevance,
                self.serve.config.tracker.clone(),
            )?;
            tracing::info!(
                "new task {instruction:?}: G_0 has {} relevant objects",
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
            self.started_task = true;
            self.episode = Some(Task {
                planner: PlannerSession::new(backend, &source, None)?,
                episode,
                relevance,
                tracker,
                last_subtask: String::new(),
                last_relevant: Vec::new(),
                planner_file: name,
                planner_source: source,
                raises: RaiseStreak::default(),
                written: None,
            });
        }
        let graph_us = elapsed_us(started);
        let Some(task) = &mut self.episode else {
            return Err(ServeError::Invalid("internal: no task".into()));
        };

        let keep_last = |task: &Task| codegraph_planner::PlanStep {
            subtask: task.last_subtask.clone(),
            relevant: task.last_relevant.clone(),
            done: task.done(),
            task_memory: task.tracker.graph().task_memory.clone(),
            elapsed_us: 0,
            printed: String::new(),
        };
        let plan = if replan || !same_task {
            let outcome = task.planner.step(task.tracker.graph_mut());
            match task.raises.absorb(outcome)? {
                Planned::Plan(plan) => plan,
                // The planner raised on a graph that may still be incomplete: the VLA keeps the
                // last subtask and the planner is asked again at the next frame (RaiseStreak).
                Planned::Hold {
                    error,
                    retries_left,
                } if !task.last_subtask.is_empty() => {
                    tracing::warn!("planner raised ({retries_left} retries left): {error}");
                    keep_last(task)
                }
                // Nothing to keep doing yet: the robot is told, and the next frame retries.
                Planned::Hold { error, .. } => {
                    self.answered_with_error = true;
                    return Err(error.into());
                }
            }
        } else {
            keep_last(task)
        };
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
                let shown = task
                    .tracker
                    .shown_in(view, &task.last_relevant, view.is_wrist());
                let keep = relevant_mask(task.tracker.graph(), view, &shown, keep_robot, w, h)?;
                // A fresh masked copy: the received image stays a slice of the request frame.
                let masked = ImageRef::new(w, h, &image.data)?.masked(&keep)?;
                image.data = masked.into();
            }
        }
        request.insert(&keys.prompt, Value::Str(task.last_subtask.clone()));
        let prompt_us = elapsed_us(started);
        if let Some(store) = &self.serve.state {
            task.persist(store, plan.done)?;
        }
        if let Some(log) = &mut self.log {
            let entry = Entry {
                instruction: &instruction,
                plan: &plan,
                graph: task.tracker.graph(),
                timing_us: [perception_us, graph_us, plan.elapsed_us, prompt_us],
                subtask_changed,
            };
            log.record(&entry, &keys, request);
        }

        let ms = |us: u64| us as f64 / 1e3;
        Ok(ServeEntry {
            step: task.tracker.graph().step.0,
            instruction,
            subtask: plan.subtask.clone(),
            relevant: plan.relevant.clone(),
            done: plan.done,
            resumed,
            timing_ms: ServeTimings {
                perception: ms(perception_us),
                graph: ms(graph_us),
                planner: ms(plan.elapsed_us),
                prompt: ms(prompt_us),
                upstream: None,
            },
        })
    }
}
