//! What a runtime does when `policy(graph)` raises. A planner written the paper's way raises
//! when the graph lacks what the task needs ("no black cup on a plate"): at the first steps
//! that is usually the graph being incomplete (an object hidden in one view, a detection
//! missed), not the planner being wrong, and the next observation of the same still scene
//! often completes it. So an error that depends on the graph (an exception, an invalid return
//! value, an unknown id) is absorbed for up to [`PLANNER_RETRY_STEPS`] steps in a row: the
//! robot holds (no new subtask; an executor may move its cameras meanwhile, as the
//! simulator's scripted one looks past its own gripper), the scene is observed again and the planner is called on the updated graph. A step that plans resets
//! the streak. Errors of the sandbox (time, memory, recursion, forbidden calls, the worker)
//! and a planner that does not compile end the task at once: more observations cannot help.
//!
//! The budget is small on purpose: a planner that is really wrong fails in a few steps, with
//! its own error, rather than holding until the step cap.

use crate::error::{PlannerError, Result};
use crate::runtime::PlanStep;
use codegraph_core::Streak;
use serde::{Deserialize, Serialize};

/// Most steps in a row a planner may raise (a graph-dependent error) before the task ends.
pub const PLANNER_RETRY_STEPS: u32 = 5;

impl PlannerError {
    /// Whether the error may go away on a later graph (module docs): an exception, an invalid
    /// return value or an unknown object id; not a sandbox limit, the worker or a compile error.
    pub fn depends_on_the_graph(&self) -> bool {
        matches!(
            self,
            Self::Exception { .. } | Self::InvalidOutput { .. } | Self::UnknownId { .. }
        )
    }
}

/// One step's outcome after [`RaiseStreak::absorb`].
#[derive(Clone, Debug, PartialEq)]
pub enum Planned {
    /// The planner planned.
    Plan(PlanStep),
    /// The planner raised a graph-dependent error with retries left: hold this step.
    Hold {
        /// What it raised.
        error: PlannerError,
        /// Further steps in a row it may still raise.
        retries_left: u32,
    },
}

/// The planner's raises in a row (state on the task: persisted with it, reset by a plan).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RaiseStreak {
    /// The steps in a row whose call raised (`None`: the last call planned).
    raised: Option<Streak<()>>,
}

impl RaiseStreak {
    /// Folds one `policy(graph)` outcome into the streak: a plan resets it; a graph-dependent
    /// error within [`PLANNER_RETRY_STEPS`] is a [`Planned::Hold`]; any other error, or one
    /// past the budget, is returned.
    pub fn absorb(&mut self, outcome: Result<PlanStep>) -> Result<Planned> {
        match outcome {
            Ok(plan) => {
                self.raised = None;
                Ok(Planned::Plan(plan))
            }
            Err(error)
                if error.depends_on_the_graph()
                    && !self.raised.is_some_and(|r| r.reached(PLANNER_RETRY_STEPS)) =>
            {
                let raised = Streak::next(self.raised, ());
                self.raised = Some(raised);
                Ok(Planned::Hold {
                    error,
                    retries_left: PLANNER_RETRY_STEPS - raised.steps,
                })
            }
            Err(error) => Err(error),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raised() -> PlannerError {
        PlannerError::Exception {
            kind: "ValueError".into(),
            message: "no black cup on a plate".into(),
            line: Some(3),
            traceback: String::new(),
        }
    }

    fn plan() -> PlanStep {
        PlanStep {
            subtask: "pick up the cube".into(),
            relevant: Vec::new(),
            done: false,
            task_memory: Vec::new(),
            elapsed_us: 0,
            printed: String::new(),
        }
    }

    #[test]
    fn graph_errors_hold_for_the_budget_then_end_the_task() {
        let mut streak = RaiseStreak::default();
        for left in (0..PLANNER_RETRY_STEPS).rev() {
            match streak.absorb(Err(raised())) {
                Ok(Planned::Hold { retries_left, .. }) => assert_eq!(retries_left, left),
                other => panic!("expected a hold, got {other:?}"),
            }
        }
        assert_eq!(streak.absorb(Err(raised())), Err(raised()));
    }

    #[test]
    fn a_plan_resets_the_streak() {
        let mut streak = RaiseStreak::default();
        for _ in 0..PLANNER_RETRY_STEPS {
            assert!(matches!(
                streak.absorb(Err(raised())),
                Ok(Planned::Hold { .. })
            ));
            assert_eq!(streak.absorb(Ok(plan())), Ok(Planned::Plan(plan())));
        }
        assert_eq!(streak, RaiseStreak::default());
    }

    #[test]
    fn the_prelude_states_the_budget() {
        let said = format!("up to {PLANNER_RETRY_STEPS} steps in a row");
        assert!(crate::PRELUDE.contains(&said), "{said}");
    }

    #[test]
    fn sandbox_errors_end_the_task_at_once() {
        let timeout = PlannerError::Timeout {
            limit_ms: 5,
            traceback: String::new(),
        };
        let mut streak = RaiseStreak::default();
        assert_eq!(streak.absorb(Err(timeout.clone())), Err(timeout));
        let worker = PlannerError::Worker {
            reason: "exited".into(),
        };
        assert_eq!(streak.absorb(Err(worker.clone())), Err(worker));
    }
}
