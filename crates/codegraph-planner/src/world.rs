//! A symbolic tabletop for checking planners without a robot: objects rest on or in a parent,
//! the gripper holds at most one object, and subtasks of the executor grammar change that.
//! Contents of a cup are not visible. Used by the verifier and by tests.

use crate::runtime::PlanStep;
use crate::view::{EdgeView, GraphView, ObjView};
use codegraph_core::{Placement, Subtask, SubtaskAction};
use std::collections::BTreeMap;

/// The symbolic state.
#[derive(Clone, Debug, PartialEq)]
pub struct SymbolicWorld {
    /// Instruction.
    pub instruction: String,
    /// Objects (visibility is derived).
    pub objects: Vec<ObjView>,
    /// `object -> (rel, parent)` for `in` / `on`.
    pub parents: BTreeMap<String, (String, String)>,
    /// Symmetric `near` pairs, kept from `G_0`.
    pub near: Vec<(String, String)>,
    /// The held object.
    pub holding: Option<String>,
    /// Step counter.
    pub step: u64,
    /// The planner's memory.
    pub task_memory: Vec<serde_json::Value>,
}

/// Why a subtask could not take effect.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Infeasible {
    /// Picking while holding something.
    HandFull(String),
    /// Placing while holding nothing, or something else.
    NotHeld(String),
    /// Placing onto a plate (or into a cup) that is already occupied.
    Occupied(String),
    /// Not a subtask of the grammar, or missing ids.
    Malformed(String),
}

impl std::fmt::Display for Infeasible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Infeasible::HandFull(s) => write!(f, "the gripper is full: {s}"),
            Infeasible::NotHeld(s) => write!(f, "not holding the object to place: {s}"),
            Infeasible::Occupied(s) => write!(f, "destination occupied: {s}"),
            Infeasible::Malformed(s) => write!(f, "not executable: {s}"),
        }
    }
}

impl SymbolicWorld {
    /// The world described by a planner view (`in`/`on` edges become parents).
    pub fn from_view(view: &GraphView) -> Self {
        let mut parents = BTreeMap::new();
        let mut near = Vec::new();
        for e in &view.edges {
            match e.rel.as_str() {
                "in" | "on" => {
                    parents.insert(e.src.clone(), (e.rel.clone(), e.dst.clone()));
                }
                _ if e.src < e.dst => near.push((e.src.clone(), e.dst.clone())),
                _ => {}
            }
        }
        Self {
            instruction: view.instruction.clone(),
            objects: view.objects.clone(),
            parents,
            near,
            holding: view.holding.clone(),
            step: view.step,
            task_memory: view.task_memory.clone(),
        }
    }

    /// What the planner sees: objects inside a container are invisible.
    pub fn view(&self) -> GraphView {
        let mut edges: Vec<EdgeView> = self
            .parents
            .iter()
            .map(|(o, (r, d))| EdgeView {
                src: o.clone(),
                rel: r.clone(),
                dst: d.clone(),
            })
            .collect();
        for (a, b) in &self.near {
            edges.push(EdgeView {
                src: a.clone(),
                rel: "near".into(),
                dst: b.clone(),
            });
            edges.push(EdgeView {
                src: b.clone(),
                rel: "near".into(),
                dst: a.clone(),
            });
        }
        let objects = self
            .objects
            .iter()
            .map(|o| ObjView {
                visible: self.parents.get(&o.id).is_none_or(|(r, _)| r != "in"),
                ..o.clone()
            })
            .collect();
        GraphView {
            step: self.step,
            instruction: self.instruction.clone(),
            objects,
            edges,
            holding: self.holding.clone(),
            task_memory: self.task_memory.clone(),
            seed: 0,
            history: Vec::new(),
        }
    }

    fn class_of(&self, id: &str) -> &str {
        self.objects
            .iter()
            .find(|o| o.id == id)
            .map_or("", |o| o.cls.as_str())
    }

    /// Whether `obj` rests `rel` on/in `dst`.
    pub fn rests(&self, obj: &str, rel: &str, dst: &str) -> bool {
        self.parents
            .get(obj)
            .is_some_and(|(r, d)| r == rel && d == dst)
    }

    /// Applies a planner step's effect (task memory always comes back; the subtask takes effect
    /// unless `fail`). Returns whether the state changed.
    pub fn apply(&mut self, step: &PlanStep, fail: bool) -> Result<bool, Infeasible> {
        self.task_memory.clone_from(&step.task_memory);
        self.step += 1;
        let changed = self.act(step, fail);
        self.mark_held();
        changed
    }

    fn act(&mut self, step: &PlanStep, fail: bool) -> Result<bool, Infeasible> {
        if step.done || fail {
            return Ok(false);
        }
        let ids: Vec<String> = step.relevant.iter().map(ToString::to_string).collect();
        let first = ids
            .first()
            .cloned()
            .ok_or_else(|| Infeasible::Malformed(step.subtask.clone()))?;
        let action = Subtask::parse_action(&step.subtask)
            .ok()
            .and_then(|s| s.action().cloned())
            .ok_or_else(|| Infeasible::Malformed(step.subtask.clone()))?;
        let (placement, stack) = match action {
            SubtaskAction::Pick(_) => {
                if let Some(h) = &self.holding {
                    if *h == first {
                        return Ok(false);
                    }
                    return Err(Infeasible::HandFull(format!(
                        "`{}` while holding {h}",
                        step.subtask
                    )));
                }
                self.parents.remove(&first);
                self.holding = Some(first);
                return Ok(true);
            }
            SubtaskAction::Place {
                placement, stack, ..
            } => (placement, stack),
            SubtaskAction::PutDown(_) => {
                if self.holding.as_deref() != Some(first.as_str()) {
                    return Err(Infeasible::NotHeld(step.subtask.clone()));
                }
                // Set down on the table.
                self.parents.remove(&first);
                self.holding = None;
                return Ok(true);
            }
        };
        let Some(dst) = ids.get(1).cloned() else {
            return Err(Infeasible::Malformed(step.subtask.clone()));
        };
        if self.holding.as_deref() != Some(first.as_str()) {
            return Err(Infeasible::NotHeld(step.subtask.clone()));
        }
        let rel = match placement {
            Placement::Inside => "in",
            Placement::On => "on",
        };
        let occupied = self
            .parents
            .iter()
            .any(|(o, (r, d))| *d == dst && o != &first && r == rel);
        let stacking_on_cup = stack && self.class_of(&dst) == "cup";
        if occupied && !(stacking_on_cup && rel == "on") {
            return Err(Infeasible::Occupied(step.subtask.clone()));
        }
        self.parents.insert(first, (rel.into(), dst));
        self.holding = None;
        Ok(true)
    }

    /// Marks the held object as held at the current step (after `apply`).
    fn mark_held(&mut self) {
        for o in &mut self.objects {
            if self.holding.as_deref() == Some(o.id.as_str()) {
                let continued = o.held_for > 0 && o.held_at == self.step.checked_sub(1);
                o.held_for = if continued {
                    o.held_for.saturating_add(1)
                } else {
                    1
                };
                o.held_at = Some(self.step);
            } else {
                o.held_for = 0;
            }
        }
    }
}
