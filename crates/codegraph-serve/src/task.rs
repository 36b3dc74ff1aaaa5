//! One robot task in serve: its tracker, planner session and last subtask, how it is saved
//! to the state directory, and how a failed request is undone (a checkpoint).

use crate::error::Result;
use crate::state::{
    episode_json, fresh_write_id, now_unix_ms, StateStore, TaskFile, TASK_STATE_SCHEMA,
};
use codegraph_core::GraphTracker;
use codegraph_perception::Relevance;
use codegraph_planner::{PlannerSession, RaiseStreak};
use codegraph_policy::Value;

/// One task on one connection.
#[derive(Debug)]
pub(crate) struct Task {
    /// The request's episode id, if it sends one.
    pub(crate) episode: Option<Value>,
    pub(crate) relevance: Relevance,
    pub(crate) tracker: GraphTracker,
    pub(crate) planner: PlannerSession,
    pub(crate) last_subtask: String,
    /// The relevant ids of `last_subtask`.
    pub(crate) last_relevant: Vec<codegraph_core::ObjectId>,
    pub(crate) planner_file: String,
    pub(crate) planner_source: String,
    /// The planner's raises in a row (in memory: a resumed task starts a new streak).
    pub(crate) raises: RaiseStreak,
    /// The write id of this task's last state file (read or written), if it has one.
    pub(crate) written: Option<u64>,
}

/// A task as it was before a request ([`CodeGraphTransform::rewrite_at`]).
pub(crate) struct Checkpoint {
    tracker: GraphTracker,
    planner: codegraph_planner::PlannerSnapshot,
    last_subtask: String,
    last_relevant: Vec<codegraph_core::ObjectId>,
    raises: RaiseStreak,
    episode: Option<Value>,
}

impl Task {
    pub(crate) fn instruction(&self) -> &str {
        &self.tracker.graph().instruction
    }

    pub(crate) fn checkpoint(&self) -> Checkpoint {
        Checkpoint {
            tracker: self.tracker.clone(),
            planner: self.planner.snapshot().clone(),
            last_subtask: self.last_subtask.clone(),
            last_relevant: self.last_relevant.clone(),
            raises: self.raises,
            episode: self.episode.clone(),
        }
    }

    /// Whether `c` is a checkpoint of this task (not of one it replaced).
    pub(crate) fn is(&self, c: &Checkpoint) -> bool {
        self.episode == c.episode
            && self.instruction() == c.tracker.graph().instruction
            && self.planner.snapshot().planner_fingerprint == c.planner.planner_fingerprint
    }

    pub(crate) fn restore(&mut self, c: Checkpoint) -> Result<()> {
        self.planner.rewind(c.planner)?;
        self.tracker = c.tracker;
        self.last_subtask = c.last_subtask;
        self.last_relevant = c.last_relevant;
        self.raises = c.raises;
        Ok(())
    }

    /// Writes this task to the state directory (a finished one is deleted instead).
    pub(crate) fn persist(&mut self, store: &StateStore, done: bool) -> Result<()> {
        let Some(episode) = self.episode.as_ref().and_then(episode_json) else {
            return Ok(()); // without an episode id no reconnect could claim it
        };
        if done {
            store.remove(self.instruction(), &episode);
            return Ok(());
        }
        let write_id = fresh_write_id();
        store.save(&TaskFile {
            schema: TASK_STATE_SCHEMA.to_owned(),
            saved_unix_ms: now_unix_ms(),
            instruction: self.instruction().to_owned(),
            episode,
            planner_file: self.planner_file.clone(),
            planner_source: self.planner_source.clone(),
            tracker: self.tracker.freeze()?,
            planner: self.planner.snapshot().clone(),
            last_subtask: self.last_subtask.clone(),
            last_relevant: self.last_relevant.clone(),
            relevance: Some(self.relevance.clone()),
            write_id,
        })?;
        self.written = Some(write_id);
        Ok(())
    }

    /// The planner said done: the next request starts a new task.
    pub(crate) fn done(&self) -> bool {
        self.planner
            .snapshot()
            .last
            .as_ref()
            .is_some_and(|p| p.done)
    }
}
