//! One episode of the closed loop (BRIEF section 2): observe -> perceive -> graph -> planner ->
//! clutter-free prompt -> executor -> simulate, with per-stage timings and a JSON-lines log.

use crate::config::{EpisodeConfig, GeometryInput, Method, HISTORY_GRAPHS};
use crate::error::Result;
use crate::executor::{Executor, ExecutorInput};
use crate::record::{
    elapsed_us, finish, write_header, write_record, EpisodeResult, KeyFrame, StageTimings,
    StepRecord, StepTruth,
};
use codegraph_core::{
    relevant_mask, CameraModel, DepthMap, GraphTracker, ImageRef, Mask, ObjectId, Observation,
    SemanticGraph, TrackerConfig, ViewDetections, ViewGeometry, ViewId,
};
use codegraph_perception::{InstructionRelevance, Segmented, Segmenter};
use codegraph_planner::{
    GraphView, PastGraph, Planned, PlannerBackend, PlannerLimits, RaiseStreak, WorkerCommand,
};

/// Planner limits inside `eval`: a CPU-time budget of 50 ms decides (machine load cannot
/// change an outcome, so the same seed gives the same table and every log replays); wall time
/// is only a 10 s backstop against a planner that never returns.
pub const EVAL_PLANNER_LIMITS: PlannerLimits = PlannerLimits::OFFLINE;
use codegraph_sim::{
    noisy_depth_m, Action, Frame, GroundTruthSegmenter, Rng, SegmentationNoise, Sim, SimConfig,
    Support, TaskKind,
};
use std::io::Write;
use std::time::Instant;

const VIEWS: [&str; 2] = ["shoulder", ViewId::WRIST];

struct Loop {
    sim: Sim,
    segmenter: GroundTruthSegmenter,
    relevance: InstructionRelevance,
    views: Vec<ViewId>,
    robot_masks: Vec<Mask>,
    frames: Vec<Frame>,
    /// What each view's detections carry besides masks: the cameras of `frames` and, at
    /// `GeometryInput::Depth`, their z-buffers (with the depth camera's noise when the
    /// segmentation is noisy: `depth_noise_seed`).
    geometry: GeometryInput,
    cameras: Vec<CameraModel>,
    depth_noise_seed: Option<u64>,
    /// Whether the gripper was closed on something when `frames` were rendered.
    gripper_closed: bool,
    /// The tracker's configuration (`EpisodeConfig::tracker`).
    tracker: TrackerConfig,
}

impl Loop {
    /// The loop of episode `config`: its world, perception and tracker settings.
    fn of(config: &EpisodeConfig) -> Result<Self> {
        let mut lp = Self::new(
            config.task,
            config.seed,
            config.sim.clone(),
            config.noise.clone(),
            config.geometry,
        )?;
        lp.tracker = config.tracker.clone().unwrap_or_default();
        Ok(lp)
    }

    /// A simulator episode with its segmenter and relevance rule.
    fn new(
        task: TaskKind,
        seed: u64,
        sim: SimConfig,
        noise: Option<SegmentationNoise>,
        geometry: GeometryInput,
    ) -> Result<Self> {
        let sim = Sim::new(task, seed, sim)?;
        Ok(Self {
            geometry,
            cameras: Vec::new(),
            depth_noise_seed: noise.is_some().then_some(seed ^ 0xDE97_4000),
            segmenter: GroundTruthSegmenter::new(&sim, noise, seed),
            relevance: InstructionRelevance::new(task.instruction())
                .distinguishing(codegraph_sim::SIM_CLASSES),
            views: VIEWS.iter().map(|v| ViewId::new(*v)).collect(),
            robot_masks: Vec::new(),
            frames: Vec::new(),
            gripper_closed: false,
            tracker: TrackerConfig::default(),
            sim,
        })
    }

    /// `G_0`, confirmed over `frames` frames of the still scene (and up to `settle` more, one
    /// at a time, while their votes are tied): rendered once, segmented once per frame with
    /// that frame's own noise; the step-0 segmentation (its robot masks serve the step-0
    /// prompt) is the first frame.
    ///
    /// Returns the tracker and the perception, render and graph times (all frames).
    fn initial_tracker(
        &mut self,
        frames: usize,
        settle: usize,
    ) -> Result<(GraphTracker, [u64; 3])> {
        let render_us = self.render();
        let mut perception_us = 0;
        let mut extra = Vec::new();
        for i in 1..frames.max(1) {
            let (obs, us) = self.segment(INIT_FRAME_STEP_BASE + i as u64)?;
            extra.push(obs);
            perception_us += us;
        }
        let (obs, us) = self.segment(0)?;
        perception_us += us;
        let mut all = vec![obs];
        all.extend(extra);
        for i in frames.max(1)..frames.max(1) + settle {
            if GraphTracker::still_frames_settled(&all, &self.tracker) {
                break;
            }
            let (obs, us) = self.segment(INIT_FRAME_STEP_BASE + i as u64)?;
            all.push(obs);
            perception_us += us;
        }
        let started = Instant::now();
        let tracker = GraphTracker::init_confirmed(
            self.sim.task().instruction(),
            self.views.clone(),
            &all,
            &self.relevance,
            self.tracker.clone(),
        )?;
        Ok((tracker, [perception_us, render_us, elapsed_us(started)]))
    }

    /// A graph built from `obs` alone (the Markovian baseline's every step after the first).
    fn fresh_graph(&self, obs: &Observation) -> Result<GraphTracker> {
        Ok(GraphTracker::init(
            self.sim.task().instruction(),
            self.views.clone(),
            obs,
            &self.relevance,
            self.tracker.clone(),
        )?)
    }

    /// Renders and segments both views; returns the observation, perception and render time.
    fn perceive(&mut self, step: u64) -> Result<(Observation, u64, u64)> {
        let render_us = self.render();
        let (obs, perception_us) = self.segment(step)?;
        Ok((obs, perception_us, render_us))
    }

    /// Renders both views into `frames`; returns the render time.
    /// Simulates `actions`, each control tick shown to `ticks` first.
    fn play(
        &mut self,
        actions: &[Action],
        mut ticks: Option<&mut (dyn TickSink + '_)>,
    ) -> Result<()> {
        for action in actions {
            if let Some(sink) = ticks.as_deref_mut() {
                sink.tick(&self.sim, action)?;
            }
            self.sim.step(action);
        }
        Ok(())
    }

    /// What `executor` does to look from elsewhere while the planner raises
    /// ([`Executor::look`]). A look is told where its cameras are, not what they see: the
    /// images it gets are blank.
    fn look(&self, executor: &mut dyn Executor) -> std::result::Result<Vec<Action>, String> {
        let blank: Vec<Vec<u8>> = self
            .frames
            .iter()
            .take(2)
            .map(|f| vec![0u8; (f.width * f.height * 3) as usize])
            .collect();
        let cameras = [self.sim.shoulder_camera(), self.sim.wrist_camera()];
        let views = self
            .frames
            .iter()
            .zip(&blank)
            .zip(cameras)
            .map(|((f, pixels), camera)| {
                Ok(ExecutorInput {
                    image: ImageRef::new(f.width, f.height, pixels)?,
                    camera,
                })
            })
            .collect::<std::result::Result<Vec<_>, codegraph_core::CoreError>>()
            .map_err(|e| e.to_string())?;
        executor
            .look(&views, &self.sim.proprio())
            .map_err(|e| e.to_string())
    }

    fn render(&mut self) -> u64 {
        let started = Instant::now();
        let obs = self.sim.observe();
        self.gripper_closed = obs.proprio.grasping();
        self.cameras = vec![obs.shoulder_camera.model(), obs.wrist_camera.model()];
        self.frames = vec![obs.shoulder, obs.wrist];
        elapsed_us(started)
    }

    /// Segments the rendered `frames` (noise seeded by `step`); returns the observation and
    /// the perception time.
    fn segment(&mut self, step: u64) -> Result<(Observation, u64)> {
        let started = Instant::now();
        let mut views: Vec<ViewDetections> = Vec::new();
        self.robot_masks.clear();
        for (view, frame) in self.views.iter().zip(&self.frames) {
            let input = GroundTruthSegmenter::input(view, frame, step)?;
            let Segmented {
                mut detections,
                robot,
            } = self.segmenter.segment(&input)?;
            detections.geometry = self.view_geometry(views.len(), frame, step)?;
            views.push(detections);
            self.robot_masks.push(robot);
        }
        let obs = Observation {
            views,
            gripper_closed: self.gripper_closed,
        };
        Ok((obs, elapsed_us(started)))
    }

    /// View `v`'s geometry at `step`, as `self.geometry` asks (depth noise seeded by the step and
    /// the view, like the segmentation's).
    fn view_geometry(&self, v: usize, frame: &Frame, step: u64) -> Result<ViewGeometry> {
        let mut g = ViewGeometry {
            wrist: self.views.get(v).is_some_and(ViewId::is_wrist),
            ..ViewGeometry::default()
        };
        if self.geometry == GeometryInput::None {
            return Ok(g);
        }
        g.camera = self.cameras.get(v).copied();
        if self.geometry == GeometryInput::Depth {
            let metres = match self.depth_noise_seed {
                Some(seed) => {
                    let stream = step.wrapping_mul(0x9E37_79B9) ^ (v as u64) << 56;
                    noisy_depth_m(&frame.depth_m, &mut Rng::new(seed ^ stream))
                }
                None => frame.depth_m.clone(),
            };
            let depth = DepthMap::from_metres(frame.width, frame.height, metres)?;
            g.depth = Some(std::sync::Arc::new(depth));
        }
        Ok(g)
    }

    /// The simulator's ground truth for `graph` (`EpisodeConfig::truth`): what `frames`
    /// show under each node's groundings, and what the gripper holds.
    fn truth(&self, graph: &SemanticGraph) -> StepTruth {
        let objects = self.sim.objects();
        let held = objects
            .iter()
            .find(|o| o.support == Support::Held)
            .map(|o| o.name.clone());
        let nodes = graph
            .nodes()
            .iter()
            .map(|n| {
                let seen = n
                    .views
                    .iter()
                    .map(|(view, g)| {
                        let who = self
                            .views
                            .iter()
                            .position(|v| v == view)
                            .and_then(|v| self.frames[v].object_under(g.mask()))
                            .and_then(|i| objects.get(i))
                            .map(|o| o.name.clone());
                        (view.to_string(), who)
                    })
                    .collect();
                (n.id.clone(), seen)
            })
            .collect();
        let name = |i: usize| objects.get(i).map_or("?", |o| o.name.as_str());
        let supports = objects
            .iter()
            .map(|o| {
                let on = match o.support {
                    Support::Table => "table".to_owned(),
                    Support::Held => "held".to_owned(),
                    Support::On(i) => format!("on {}", name(i)),
                    Support::In(i) => format!("in {}", name(i)),
                };
                (o.name.clone(), on)
            })
            .collect();
        StepTruth {
            held,
            supports,
            nodes,
        }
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
        let robot = keep_robot.then_some(&self.robot_masks[v]);
        let keep = relevant_mask(
            graph,
            &self.views[v],
            relevant,
            robot,
            frame.width,
            frame.height,
        )?;
        Ok(frame.image()?.masked(&keep)?)
    }
}

/// Runs one episode in process with `executor`; writes a JSON-lines log (header line, then one
/// line per step, then the end) when `log` is given, and collects key frames (every subtask
/// change, and the final state) when `key_frames` is.
///
/// The planner runs in process, or in the sandbox `worker` when given (untrusted planners:
/// replayed logs, LLM-written files).
pub fn run_loop(
    config: &EpisodeConfig,
    worker: Option<WorkerCommand>,
    executor: &mut dyn Executor,
    log: Option<&mut dyn Write>,
    key_frames: Option<&mut Vec<KeyFrame>>,
) -> Result<EpisodeResult> {
    run_loop_observed(config, worker, executor, log, key_frames, None)
}

/// Sees every control tick of an episode: the simulator before the action, and the action
/// (what a demonstration recorder stores per frame).
pub trait TickSink {
    /// Called before `sim.step(action)`.
    fn tick(&mut self, sim: &codegraph_sim::Sim, action: &codegraph_sim::Action) -> Result<()>;
}

/// [`run_loop`] with every control tick shown to `ticks`.
pub fn run_loop_observed(
    config: &EpisodeConfig,
    worker: Option<WorkerCommand>,
    executor: &mut dyn Executor,
    mut log: Option<&mut dyn Write>,
    mut key_frames: Option<&mut Vec<KeyFrame>>,
    mut ticks: Option<&mut dyn TickSink>,
) -> Result<EpisodeResult> {
    write_header(&mut log, config)?;
    let mut lp = Loop::of(config)?;
    let (file, source) = if let Some((f, s)) = &config.planner {
        (f.clone(), s.clone())
    } else {
        let p = config.task.reference_planner();
        (p.file.to_owned(), p.source.to_owned())
    };
    // The planner code, or (vlm-loop) the VLM in its place: only one of them is started.
    let mut planner = match (config.method, &config.vlm) {
        (Method::VlmLoop, Some(spec)) => StepPlanner::Vlm(crate::VlmLoopPlanner::http(spec)?),
        (Method::VlmLoop, None) => {
            return Err(crate::EvalError::Invalid(
                "the vlm-loop method needs a VLM: pass --base-url URL (an OpenAI-compatible endpoint) and --model".into(),
            ))
        }
        _ => StepPlanner::Code(PlannerBackend::start(
            worker,
            &source,
            &file,
            EVAL_PLANNER_LIMITS,
        )?),
    };
    let (mut tracker, [perception_us, render_us, mut graph_us]) =
        lp.initial_tracker(config.init_frames, config.settle_frames)?;
    let mut perception_us = perception_us;
    let mut sim_us = render_us;
    let mut records = Vec::new();
    let mut failure = None;
    let mut done = false;
    let mut last_subtask = String::new();
    let mut raises = RaiseStreak::default();
    // The tracker rules' decisions in the update that made the next step's graph.
    let mut decisions: Vec<codegraph_core::RuleDecision> = Vec::new();
    // The history baseline's earlier graphs, oldest first.
    let mut history: std::collections::VecDeque<PastGraph> = std::collections::VecDeque::new();
    for step in 0..config.max_steps as u64 {
        // Task memory lives in the graph: it persists with it, and the Markovian baseline's
        // graph, rebuilt every step, starts with none.
        let mut view = GraphView::of(tracker.graph());
        view.seed = config.seed; // symmetric tie-breaks in planners' present-only fallbacks
        if config.method == Method::History {
            view.history = history.iter().cloned().collect();
            if history.len() == HISTORY_GRAPHS {
                history.pop_front();
            }
            history.push_back(PastGraph::of(&view));
        }
        let planned = match &mut planner {
            StepPlanner::Vlm(vlm) => {
                let frames = lp
                    .views
                    .iter()
                    .zip(&lp.frames)
                    .map(|(v, f)| Ok((v.clone(), f.image()?)))
                    .collect::<Result<Vec<_>>>()?;
                vlm.step(tracker.graph(), &frames, lp.gripper_closed)
                    .map_err(|e| ("vlm_error", e.to_string()))
            }
            StepPlanner::Code(planner) => match raises.absorb(planner.step(&view)) {
                Ok(Planned::Plan(p)) => Ok(p),
                Ok(Planned::Hold { error, .. }) => {
                    // The robot looks from elsewhere where its executor can (else it holds),
                    // and the planner is called on the next graph (RaiseStreak).
                    let record = StepRecord {
                        step,
                        subtask: String::new(),
                        relevant: Vec::new(),
                        done: false,
                        task_memory: tracker.graph().task_memory.clone(),
                        graph: tracker.graph().to_json_value()?,
                        timings: StageTimings {
                            perception_us,
                            graph_us,
                            sim_us,
                            ..StageTimings::default()
                        },
                        planner_error: Some(first_line(&error.to_string())),
                        truth: config.truth.then(|| lp.truth(tracker.graph())),
                        decisions: std::mem::take(&mut decisions),
                    };
                    write_record(&mut log, &record)?;
                    records.push(record);
                    let started = Instant::now();
                    if config.look {
                        match lp.look(executor) {
                            Ok(actions) => lp.play(&actions, ticks.as_deref_mut())?,
                            Err(e) => {
                                failure = Some(format!("executor_error: {e}"));
                                break;
                            }
                        }
                    }
                    let chunk_us = elapsed_us(started);
                    ([perception_us, sim_us, graph_us], decisions) =
                        observe_next(&mut lp, &mut tracker, config, (step, None), chunk_us)?;
                    continue;
                }
                Err(e) => Err(("planner_error", e.to_string())),
            },
        };
        let plan = match planned {
            Ok(p) => p,
            Err((kind, e)) => {
                failure = Some(format!("{kind}: {}", first_line(&e)));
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
            planner_error: None,
            truth: config.truth.then(|| lp.truth(tracker.graph())),
            decisions: std::mem::take(&mut decisions),
        };
        if plan.done {
            done = true;
            write_record(&mut log, &record)?;
            records.push(record);
            break;
        }
        let started = Instant::now();
        let given: Vec<Vec<u8>> = (0..lp.views.len())
            .map(|v| {
                if config.method == Method::NoMask {
                    return Ok(lp.frames[v].rgb.clone());
                }
                let view = &lp.views[v];
                let shown = tracker.shown_in(view, &plan.relevant, view.is_wrist());
                lp.prompt(tracker.graph(), &shown, v, config.keep_robot_visible)
            })
            .collect::<Result<_>>()?;
        timings.prompt_us = elapsed_us(started);
        if let Some(frames) = key_frames.as_deref_mut() {
            if plan.subtask != last_subtask {
                frames.push(KeyFrame {
                    step,
                    subtask: plan.subtask.clone(),
                    raw: lp.frames[0].clone(),
                    wrist: lp.frames.get(1).cloned(),
                    given: Some(given[0].clone()),
                    graph: tracker.graph().clone(),
                });
            }
        }
        last_subtask.clone_from(&plan.subtask);
        let started = Instant::now();
        let (shoulder, wrist, proprio) = (
            lp.sim.shoulder_camera(),
            lp.sim.wrist_camera(),
            lp.sim.proprio(),
        );
        let (w, h) = (lp.frames[0].width, lp.frames[0].height);
        let (ww, wh) = (lp.frames[1].width, lp.frames[1].height);
        let views = [
            ExecutorInput {
                image: ImageRef::new(w, h, &given[0])?,
                camera: shoulder,
            },
            ExecutorInput {
                image: ImageRef::new(ww, wh, &given[1])?,
                camera: wrist,
            },
        ];
        let chunk = executor.act(&plan.subtask, &views, &proprio);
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
        lp.play(&actions, ticks.as_deref_mut())?;
        let chunk_us = elapsed_us(started);
        let handled = codegraph_core::handled_object(&plan.subtask, &plan.relevant);
        ([perception_us, sim_us, graph_us], decisions) =
            observe_next(&mut lp, &mut tracker, config, (step, handled), chunk_us)?;
    }
    if let Some(frames) = key_frames {
        // The final state, so a contact sheet ends where the episode ended.
        frames.push(KeyFrame {
            step: records.len() as u64,
            subtask: if done { "done" } else { "(episode ended)" }.into(),
            raw: lp.frames[0].clone(),
            wrist: lp.frames.get(1).cloned(),
            given: None,
            graph: tracker.graph().clone(),
        });
    }
    finish(config, &lp.sim, records, failure, done, log)
}

/// The observation after `step` and the graph it gives (`G_{step+1}`): updated, or rebuilt
/// for the baselines without memory. A kept graph follows the hand when the step's subtask
/// `handled` an object ([`GraphTracker::identify_held`]). Returns `[perception_us, sim_us,
/// graph_us]`, `sim_us` with the `chunk_us` the action chunk took.
fn observe_next(
    lp: &mut Loop,
    tracker: &mut GraphTracker,
    config: &EpisodeConfig,
    (step, handled): (u64, Option<&ObjectId>),
    chunk_us: u64,
) -> Result<([u64; 3], Vec<codegraph_core::RuleDecision>)> {
    let (obs, perception_us, render_us) = lp.perceive(step + 1)?;
    let started = Instant::now();
    let mut decisions = Vec::new();
    match config.method {
        Method::Markovian | Method::History => {
            *tracker = lp.fresh_graph(&obs)?;
            let graph = tracker.graph_mut();
            graph.step = codegraph_core::StepIndex(step + 1);
            // A graph of one observation knows only that the hand holds something now.
            let holding = graph.robot().holding.clone();
            if let Some(n) = holding.and_then(|h| graph.node_mut(h.as_str())) {
                n.held = Some(codegraph_core::Held::at(
                    None,
                    codegraph_core::StepIndex(step + 1),
                ));
            }
        }
        _ => {
            decisions = tracker.update(&obs, &lp.relevance)?.decisions;
            if let Some(x) = handled {
                if let Some(other) = tracker.identify_held(x)? {
                    decisions.push(codegraph_core::RuleDecision {
                        rule: codegraph_core::TrackerRule::IdentifyHeld,
                        kind: codegraph_core::DecisionKind::Traded,
                        node: x.clone(),
                        view: None,
                        other: Some(other),
                    });
                }
            }
        }
    }
    Ok((
        [perception_us, chunk_us + render_us, elapsed_us(started)],
        decisions,
    ))
}

fn first_line(text: &str) -> String {
    text.lines().next().unwrap_or_default().to_owned()
}

/// `G_0` of a task as the loop would build it: the first frame of a seeded episode, segmented
/// (exactly), filtered by the instruction and associated across views.
pub fn initial_graph(task: TaskKind, seed: u64, sim: SimConfig) -> Result<SemanticGraph> {
    let mut lp = Loop::new(task, seed, sim, None, GeometryInput::None)?;
    Ok(lp.initial_tracker(1, 0)?.0.graph().clone())
}

/// `G_0` exactly as the episode `config` starts from it: its world, perception (noise and
/// geometry) and confirmation frames (what `eval --synth` writes a planner from).
pub fn initial_graph_of(config: &EpisodeConfig) -> Result<SemanticGraph> {
    let mut lp = Loop::of(config)?;
    Ok(lp
        .initial_tracker(config.init_frames, config.settle_frames)?
        .0
        .graph()
        .clone())
}

/// What decides each step's subtask: the planner code (every method but one), or the
/// `vlm-loop` baseline's VLM.
enum StepPlanner {
    Code(PlannerBackend),
    Vlm(crate::VlmLoopPlanner),
}

/// The noise steps of the extra frames `G_0` is confirmed over (far from any episode step).
const INIT_FRAME_STEP_BASE: u64 = 1 << 32;
