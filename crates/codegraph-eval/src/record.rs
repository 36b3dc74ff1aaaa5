//! What an episode leaves behind: per-step records, key frames, the result, and the JSON-lines
//! episode log (`schemas/episode-log.v1.schema.json`): a header line with the config, one line
//! per step, an end line.

use crate::config::EpisodeConfig;
use crate::error::{EvalError, Result};
use codegraph_core::{ObjectId, SemanticGraph};
use codegraph_sim::{progress, Frame, Sim};
use serde::{Deserialize, Serialize};
use std::io::Write;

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
#[serde(deny_unknown_fields)]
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
    /// The planner raised at this step (its error's first line) and the robot held: no
    /// subtask, no action; the scene was observed again ([`codegraph_planner::RaiseStreak`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planner_error: Option<String>,
    /// What the simulator knows of the step, for auditing a run (`eval --truth`); the method
    /// never sees it. Absent unless asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<StepTruth>,
    /// What the tracker's named rules decided in the update that made this step's graph
    /// (`codegraph_core::RuleDecision`; absent: none, plain matching only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub decisions: Vec<codegraph_core::RuleDecision>,
}

/// The simulator's ground truth at one step (`EpisodeConfig::truth`): who the graph's nodes
/// really are, what the gripper really holds and what rests on what.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepTruth {
    /// The object in the gripper (its unique simulator name, e.g. `black cup 2`), if any.
    pub held: Option<String>,
    /// What each object rests on: `table`, `held`, `on <name>` or `in <name>`.
    pub supports: std::collections::BTreeMap<String, String>,
    /// Per node, per view it is grounded in: the object most of its grounding's pixels show in
    /// the frame the graph was updated from (`None`: the table, the robot or nothing). For a
    /// node not seen at this step that is its last grounding, so whatever stands there now.
    pub nodes:
        std::collections::BTreeMap<ObjectId, std::collections::BTreeMap<String, Option<String>>>,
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
    /// Raw wrist view, when the step has one.
    pub wrist: Option<Frame>,
    /// What the executor was given of the shoulder view (`None` for the final state).
    pub given: Option<Vec<u8>>,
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

impl EpisodeResult {
    /// The result without what each step's log line already holds in full (the graph, task
    /// memory, ground truth, rule decisions): what tables and reports read (outcome, steps,
    /// subtasks, timings, planner errors) stays.
    #[must_use]
    pub fn without_step_detail(mut self) -> Self {
        for r in &mut self.records {
            r.graph = serde_json::Value::Null;
            r.task_memory = Vec::new();
            r.truth = None;
            r.decisions = Vec::new();
        }
        self
    }
}

/// The header line of an episode log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogHeader {
    /// Log format version (1).
    pub codegraph_episode: u32,
    /// The episode's configuration.
    pub config: EpisodeConfig,
    /// The planner it runs, by file and content hash (absent in logs older than the field,
    /// and in `vlm-loop` episodes, which run none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planner: Option<crate::PlannerName>,
}

/// How an episode ended, as its log's last line says.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndRecord {
    /// Task success.
    pub success: bool,
    /// The milestone.
    pub milestone: bool,
    /// Planner steps.
    pub steps: usize,
    /// Why it failed.
    pub failure: Option<String>,
}

/// One line of an episode log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum EpisodeLogLine {
    /// The first line.
    Header(Box<LogHeader>),
    /// The last line: `{"end": ...}`.
    End {
        /// The outcome.
        end: EndRecord,
    },
    /// A step.
    Step(Box<StepRecord>),
}

impl EpisodeResult {
    /// The end record of this result.
    pub fn end_record(&self) -> EndRecord {
        EndRecord {
            success: self.success,
            milestone: self.milestone,
            steps: self.steps,
            failure: self.failure.clone(),
        }
    }
}

/// Microseconds since `t` (saturating).
pub(crate) fn elapsed_us(t: std::time::Instant) -> u64 {
    u64::try_from(t.elapsed().as_micros()).unwrap_or(u64::MAX)
}

fn log_io(e: std::io::Error) -> EvalError {
    EvalError::Io {
        path: "episode log".into(),
        source: e,
    }
}

/// The log's header line.
pub(crate) fn write_header(log: &mut Option<&mut dyn Write>, config: &EpisodeConfig) -> Result<()> {
    if let Some(w) = log.as_deref_mut() {
        let header = EpisodeLogLine::Header(Box::new(LogHeader {
            codegraph_episode: 1,
            config: config.clone(),
            planner: crate::runs_a_planner(config.method).then(|| crate::PlannerName::of(config)),
        }));
        let line = serde_json::to_string(&header).map_err(|e| log_io(std::io::Error::other(e)))?;
        writeln!(w, "{line}").map_err(log_io)?;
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
        let end = EpisodeLogLine::End {
            end: result.end_record(),
        };
        let line = serde_json::to_string(&end).map_err(|e| log_io(std::io::Error::other(e)))?;
        writeln!(w, "{line}").map_err(log_io)?;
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
