//! A tiny symbolic tabletop for driving planners in tests: objects rest on or in a parent,
//! the gripper holds at most one, and subtasks (the executor grammar) change that.

#![allow(dead_code, clippy::unwrap_used)]

use codegraph_planner::{EdgeView, GraphView, ObjView, PlanStep};
use std::collections::BTreeMap;

#[derive(Clone, Debug)]
pub(crate) struct World {
    pub(crate) instruction: String,
    pub(crate) objects: Vec<ObjView>,
    /// `obj -> (rel, parent)`.
    pub(crate) parents: BTreeMap<String, (String, String)>,
    pub(crate) near: Vec<(String, String)>,
    pub(crate) holding: Option<String>,
    pub(crate) step: u64,
    pub(crate) task_memory: Vec<serde_json::Value>,
}

pub(crate) fn obj(id: &str, name: &str, cls: &str, color: Option<&str>) -> ObjView {
    let mut attrs = BTreeMap::new();
    if let Some(c) = color {
        attrs.insert("color".to_owned(), c.to_owned());
    }
    ObjView {
        id: id.into(),
        name: name.into(),
        cls: cls.into(),
        attrs,
        visible: true,
    }
}

impl World {
    pub(crate) fn new(instruction: &str, objects: Vec<ObjView>) -> Self {
        Self {
            instruction: instruction.into(),
            objects,
            parents: BTreeMap::new(),
            near: Vec::new(),
            holding: None,
            step: 0,
            task_memory: Vec::new(),
        }
    }

    pub(crate) fn place(mut self, obj: &str, rel: &str, dst: &str) -> Self {
        self.parents.insert(obj.into(), (rel.into(), dst.into()));
        self
    }

    pub(crate) fn view(&self) -> GraphView {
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
        // What is inside a cup cannot be seen.
        let objects = self
            .objects
            .iter()
            .map(|o| {
                let hidden = self.parents.get(&o.id).is_some_and(|(r, _)| r == "in");
                ObjView {
                    visible: !hidden,
                    ..o.clone()
                }
            })
            .collect();
        GraphView {
            step: self.step,
            instruction: self.instruction.clone(),
            objects,
            edges,
            holding: self.holding.clone(),
            task_memory: self.task_memory.clone(),
        }
    }

    /// Applies a planner step: task memory comes back; the subtask takes effect unless `fail`.
    pub(crate) fn apply(&mut self, step: &PlanStep, fail: bool) {
        self.task_memory.clone_from(&step.task_memory);
        self.step += 1;
        if fail || step.done {
            return;
        }
        let ids: Vec<String> = step.relevant.iter().map(ToString::to_string).collect();
        if step.subtask.starts_with("pick up") {
            let target = ids[0].clone();
            if self.holding.is_none() {
                self.parents.remove(&target);
                // Whatever is in or on it comes along.
                self.holding = Some(target);
            }
        } else if let Some(holding) = self.holding.clone() {
            let rel = if step.subtask.contains(" inside ") {
                "in"
            } else {
                "on"
            };
            assert_eq!(ids[0], holding, "placing something not held: {step:?}");
            self.parents.insert(holding, (rel.into(), ids[1].clone()));
            self.holding = None;
        } else {
            panic!("place issued while holding nothing: {step:?}");
        }
    }

    pub(crate) fn rests(&self, obj: &str, rel: &str, dst: &str) -> bool {
        self.parents.get(obj) == Some(&(rel.to_owned(), dst.to_owned()))
    }
}
