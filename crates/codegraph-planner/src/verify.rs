//! The symbolic verifier: run a planner against an abstract world from `G_0` and check that it
//! ends with `done` within a step budget, names only existing objects, issues only executable
//! subtasks, reaches the task's goal, never repeats a completed subtask, recovers from injected
//! executor failures, and is deterministic. No planner reaches a robot unchecked.

use crate::runtime::{GoalCheck, PlanStep};
use crate::session::PolicyStep;
use crate::view::GraphView;
use crate::world::SymbolicWorld;
use codegraph_core::Subtask;
use codegraph_tasks::TaskFamily;
use serde::Serialize;

/// The symbolic goal of a known task family (the registry's [`TaskFamily`]).
trait FamilyGoal {
    /// Whether `world` (reached from `g0` through `history` of effective subtasks) is solved.
    fn reached(
        self,
        g0: &SymbolicWorld,
        world: &SymbolicWorld,
        history: &[String],
    ) -> Result<(), String>;
}

impl FamilyGoal for TaskFamily {
    fn reached(
        self,
        g0: &SymbolicWorld,
        world: &SymbolicWorld,
        history: &[String],
    ) -> Result<(), String> {
        let class = |c: &str| {
            g0.objects
                .iter()
                .filter(|o| o.cls == c)
                .map(|o| o.id.clone())
                .collect::<Vec<_>>()
        };
        if world.holding.is_some() {
            return Err("the gripper still holds something".into());
        }
        match self {
            TaskFamily::PickPlaceTwice => {
                let cube = class("cube").into_iter().next().ok_or("no cube in G0")?;
                let (_, start) = g0
                    .parents
                    .get(&cube)
                    .ok_or("the cube rests on nothing in G0")?;
                let visited_other = history
                    .iter()
                    .any(|h| h.starts_with("put") && !h.ends_with(&format!(" {start}")));
                if !world.rests(&cube, "on", start) {
                    return Err(format!("the cube is not back on {start}"));
                }
                if !visited_other {
                    return Err("the cube never went to the other plate".into());
                }
                Ok(())
            }
            TaskFamily::PlaceAndStack => {
                let cube = class("cube").into_iter().next().ok_or("no cube in G0")?;
                let cups = class("cup");
                let near = cups.iter().find(|c| {
                    g0.near
                        .iter()
                        .any(|(a, b)| (a == &cube && b == *c) || (b == &cube && a == *c))
                });
                let target = near.or(cups.first()).ok_or("no cup in G0")?;
                let other = cups
                    .iter()
                    .find(|c| *c != target)
                    .ok_or("only one cup in G0")?;
                if !world.rests(&cube, "in", target) {
                    return Err(format!(
                        "the cube is not in {target}, the cup it started near"
                    ));
                }
                if !world.rests(other, "on", target) {
                    return Err(format!("{other} is not stacked on {target}"));
                }
                Ok(())
            }
            TaskFamily::SwapCups => {
                let cups = class("cup");
                let (Some(a), Some(b)) = (cups.first(), cups.get(1)) else {
                    return Err("G0 needs two cups".into());
                };
                let start = |c: &str| g0.parents.get(c).map(|(_, p)| p.clone());
                let (Some(pa), Some(pb)) = (start(a), start(b)) else {
                    return Err("a cup rests on nothing in G0".into());
                };
                if !world.rests(a, "on", &pb) || !world.rests(b, "on", &pa) {
                    return Err(format!("not swapped: {a} should be on {pb}, {b} on {pa}"));
                }
                let colour = |c: &str| {
                    g0.objects
                        .iter()
                        .find(|o| o.id == c)
                        .and_then(|o| o.attrs.get("color").cloned())
                        .unwrap_or_default()
                };
                let text = g0.instruction.to_lowercase();
                let first_named = text
                    .find("start with")
                    .map(|i| &text[i..])
                    .and_then(|rest| {
                        let ca = rest.find(&colour(a)).filter(|_| !colour(a).is_empty());
                        let cb = rest.find(&colour(b)).filter(|_| !colour(b).is_empty());
                        match (ca, cb) {
                            (Some(x), Some(y)) => Some(if x < y { a.clone() } else { b.clone() }),
                            (Some(_), None) => Some(a.clone()),
                            (None, Some(_)) => Some(b.clone()),
                            _ => None,
                        }
                    });
                let first_moved = history
                    .iter()
                    .find(|h| h.starts_with("pick up"))
                    .map(|h| h.trim_start_matches("pick up ").to_owned());
                if let (Some(want), Some(got)) = (first_named, first_moved) {
                    if want != got {
                        return Err(format!(
                            "moved {got} first; the instruction says to start with {want}"
                        ));
                    }
                }
                Ok(())
            }
        }
    }
}

/// What "done" means: a built-in task goal, or the planner's own `goal(g0, g)`.
#[derive(Clone, Copy, Debug)]
pub enum Goal<'a> {
    /// A known task.
    Known(TaskFamily),
    /// A goal function written with the planner (new instructions).
    Custom(&'a GoalCheck),
}

impl Goal<'_> {
    fn name(&self) -> String {
        match self {
            Goal::Known(t) => t.name().to_owned(),
            Goal::Custom(_) => "custom goal(g0, g)".into(),
        }
    }

    fn reached(
        &self,
        g0: &GraphView,
        start: &SymbolicWorld,
        world: &SymbolicWorld,
        history: &[String],
    ) -> Result<(), String> {
        match self {
            Goal::Known(t) => t.reached(start, world, history),
            Goal::Custom(check) => match check.holds(g0, &world.view()) {
                Ok(true) => Ok(()),
                Ok(false) => Err("goal(g0, g) is false for the final state".into()),
                Err(e) => Err(format!("goal(g0, g) failed: {e}")),
            },
        }
    }
}

/// One check's outcome.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Check {
    /// Check name.
    pub name: &'static str,
    /// Whether it passed.
    pub passed: bool,
    /// What went wrong (or what was checked).
    pub detail: String,
    /// The subtasks of the failing run (`step: subtask [ids]`).
    pub trace: Vec<String>,
}

/// The verifier's report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VerifyReport {
    /// The goal verified against.
    pub task: String,
    /// Every check.
    pub checks: Vec<Check>,
}

impl VerifyReport {
    /// Whether every check passed.
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.passed)
    }
}

/// An injected executor failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Fault {
    /// The subtask at `at` has no effect for `len` steps.
    NoEffect { at: usize, len: usize },
    /// The object picked at step `at` drops back where it was right after.
    DropBack { at: usize },
}

/// Why a run of the planner stopped early.
#[derive(Debug)]
enum RunError {
    /// The planner itself failed (exception, timeout, bad output, unknown id...).
    Planner(crate::error::PlannerError),
    /// A subtask could not take effect in the symbolic world.
    Infeasible {
        /// The step.
        step: usize,
        /// Why.
        why: crate::world::Infeasible,
    },
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Planner(e) => write!(f, "{e}"),
            RunError::Infeasible { step, why } => write!(f, "step {step}: {why}"),
        }
    }
}

/// A run of the planner in the symbolic world.
struct Run {
    steps: Vec<PlanStep>,
    /// Subtasks that changed the world, as `kind ids` (e.g. `pick up cup_1`, `put cup_1 plate_3`).
    effective: Vec<String>,
    world: SymbolicWorld,
    done: bool,
    error: Option<RunError>,
    /// Whether a world state (with task memory) recurred after an effective subtask: a cycle.
    cycled: bool,
}

fn trace(steps: &[PlanStep]) -> Vec<String> {
    steps
        .iter()
        .enumerate()
        .map(|(i, s)| {
            format!(
                "{i}: {} {:?}",
                s.subtask,
                s.relevant
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
            )
        })
        .collect()
}

fn run(planner: &mut dyn PolicyStep, g0: &GraphView, budget: usize, fault: Option<Fault>) -> Run {
    let mut world = SymbolicWorld::from_view(g0);
    let mut out = Run {
        steps: Vec::new(),
        effective: Vec::new(),
        world: world.clone(),
        done: false,
        error: None,
        cycled: false,
    };
    let mut states = vec![format!(
        "{:?}{:?}{:?}",
        world.parents, world.holding, world.task_memory
    )];
    for i in 0..budget {
        let step = match planner.policy_step(&world.view()) {
            Ok(s) => s,
            Err(e) => {
                out.error = Some(RunError::Planner(e));
                break;
            }
        };
        let fail = matches!(fault, Some(Fault::NoEffect { at, len }) if i >= at && i < at + len);
        let before = world.clone();
        match world.apply(&step, fail) {
            Ok(true) => {
                let ids: Vec<String> = step.relevant.iter().map(ToString::to_string).collect();
                let kind = if Subtask::parse(&step.subtask).is_ok_and(|s| s.is_pick()) {
                    "pick up"
                } else {
                    "put"
                };
                // A pick acts on its first id; the rest are context (what it stands on).
                let acted = if kind == "pick up" {
                    &ids[..1]
                } else {
                    &ids[..]
                };
                out.effective.push(format!("{kind} {}", acted.join(" ")));
                if matches!(fault, Some(Fault::DropBack { at }) if at == i) && kind == "pick up" {
                    // The grasp slips: the object falls back where it was.
                    world.holding = None;
                    if let Some(p) = before.parents.get(&ids[0]) {
                        world.parents.insert(ids[0].clone(), p.clone());
                    }
                    out.effective.pop();
                }
                let state = format!(
                    "{:?}{:?}{:?}",
                    world.parents, world.holding, world.task_memory
                );
                out.cycled |= states.contains(&state);
                states.push(state);
            }
            Ok(false) => {}
            Err(e) => {
                out.error = Some(RunError::Infeasible { step: i, why: e });
                out.steps.push(step);
                break;
            }
        }
        let done = step.done;
        out.steps.push(step);
        if done {
            out.done = true;
            break;
        }
    }
    out.world = world;
    out
}

/// Verifies `planner` on `g0` for `task`, with `trials` injected-failure runs.
pub fn verify(
    planner: &mut dyn PolicyStep,
    g0: &GraphView,
    goal: Goal<'_>,
    trials: usize,
    budget: usize,
) -> VerifyReport {
    let start = SymbolicWorld::from_view(g0);
    let nominal = run(planner, g0, budget, None);
    let mut checks = Vec::new();
    let t = trace(&nominal.steps);
    let check = |name, passed, detail: String, trace: &[String]| Check {
        name,
        passed,
        detail,
        trace: if passed { Vec::new() } else { trace.to_vec() },
    };

    let error = nominal.error.as_ref().map(ToString::to_string);
    // A planner that fails (times out, raises) before the run ends leaves these checks unproven:
    // they fail, saying why, rather than pass on the steps that did run.
    let unproven = match &nominal.error {
        Some(
            RunError::Planner(crate::error::PlannerError::UnknownId { .. })
            | RunError::Infeasible { .. },
        )
        | None => None,
        Some(RunError::Planner(e)) => Some(format!(
            "not proven: the planner failed at step {}: {}",
            nominal.steps.len(),
            e.to_string().lines().next().unwrap_or_default()
        )),
    };
    let ids_ok = unproven.is_none()
        && !matches!(
            nominal.error,
            Some(RunError::Planner(
                crate::error::PlannerError::UnknownId { .. }
            ))
        );
    checks.push(check(
        "relevant_ids_exist",
        ids_ok,
        unproven
            .clone()
            .or_else(|| error.clone())
            .filter(|_| !ids_ok)
            .unwrap_or_else(|| "every relevant id names a G0 object".into()),
        &t,
    ));
    let executable =
        unproven.is_none() && !matches!(nominal.error, Some(RunError::Infeasible { .. }));
    checks.push(check(
        "subtasks_executable",
        executable,
        unproven
            .clone()
            .or_else(|| error.clone())
            .filter(|_| !executable)
            .unwrap_or_else(|| "every subtask could take effect".into()),
        &t,
    ));
    let terminates = nominal.done && nominal.error.is_none();
    let detail = match (&nominal.error, nominal.done) {
        (Some(e), _) => format!("stopped by an error: {e}"),
        (None, false) => format!("not done after {budget} steps"),
        (None, true) => format!("done after {} steps", nominal.steps.len()),
    };
    checks.push(check("terminates", terminates, detail, &t));
    let reached = if terminates {
        goal.reached(g0, &start, &nominal.world, &nominal.effective)
    } else {
        Err("did not terminate".into())
    };
    checks.push(check(
        "goal_reached",
        reached.is_ok(),
        reached
            .err()
            .unwrap_or_else(|| "the final state satisfies the goal".into()),
        &t,
    ));
    match goal {
        Goal::Known(task) => {
            let no_repeat = terminates && nominal.effective.len() <= task.minimal_subtasks();
            checks.push(check(
                "no_repeated_subtask",
                no_repeat,
                format!(
                    "{} effective subtasks, {} needed: {:?}",
                    nominal.effective.len(),
                    task.minimal_subtasks(),
                    nominal.effective
                ),
                &t,
            ));
        }
        Goal::Custom(g) => {
            let no_repeat = terminates && !nominal.cycled;
            checks.push(check(
                "no_repeated_subtask",
                no_repeat,
                format!("no state revisited by {:?}", nominal.effective),
                &t,
            ));
            let trivial = g.holds(g0, &start.view());
            let consistent = matches!(trivial, Ok(false));
            let detail = match trivial {
                Ok(false) => "goal(g0, g0) is false: the task is not done at the start".to_owned(),
                Ok(true) => {
                    "goal(g0, g0) is true: the goal holds before anything is done".to_owned()
                }
                Err(e) => format!("goal(g0, g0) failed: {e}"),
            };
            checks.push(check("goal_consistent", consistent, detail, &[]));
        }
    }

    // Recovery: failures injected at different steps.
    let mut failed_trial = None;
    for k in 0..trials {
        let at = k % nominal.steps.len().max(1);
        let fault = match k % 3 {
            0 => Fault::NoEffect { at, len: 1 },
            1 => Fault::DropBack { at },
            _ => Fault::NoEffect { at, len: 3 },
        };
        let r = run(planner, g0, budget + 6, Some(fault));
        let ok =
            r.done && r.error.is_none() && goal.reached(g0, &start, &r.world, &r.effective).is_ok();
        if !ok {
            failed_trial = Some((fault, r));
            break;
        }
    }
    match failed_trial {
        None => checks.push(check(
            "recovers_from_failures",
            true,
            format!("{trials} trials with failed grasps, slips and stalled subtasks"),
            &[],
        )),
        Some((fault, r)) => checks.push(check(
            "recovers_from_failures",
            false,
            format!(
                "{fault:?}: {}",
                r.error
                    .map_or_else(|| "did not reach the goal".into(), |e| e.to_string())
            ),
            &trace(&r.steps),
        )),
    }

    let again = run(planner, g0, budget, None);
    let same = again
        .steps
        .iter()
        .map(|s| (&s.subtask, &s.relevant, &s.task_memory))
        .eq(nominal
            .steps
            .iter()
            .map(|s| (&s.subtask, &s.relevant, &s.task_memory)));
    let failed = |r: &Run| matches!(r.error, Some(RunError::Planner(_)));
    let deterministic = same && !failed(&nominal) && !failed(&again);
    checks.push(check(
        "deterministic",
        deterministic,
        if deterministic || same {
            unproven.unwrap_or_else(|| "identical input gives identical output".into())
        } else {
            "two runs from the same G0 diverged".into()
        },
        &t,
    ));
    VerifyReport {
        task: goal.name(),
        checks,
    }
}
