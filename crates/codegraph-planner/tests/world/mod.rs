//! Builders over the library's symbolic world for the tests.

#![allow(dead_code, clippy::unwrap_used)]

pub(crate) use codegraph_planner::SymbolicWorld as World;
use codegraph_planner::{ObjView, PlanStep};
use std::collections::BTreeMap;

pub(crate) fn obj(id: &str, name: &str, cls: &str, color: Option<&str>) -> ObjView {
    let mut attrs = BTreeMap::new();
    if let Some(c) = color {
        attrs.insert("color".to_owned(), c.to_owned());
    }
    ObjView::new(id, name, cls, attrs)
}

pub(crate) trait WorldExt: Sized {
    fn new(instruction: &str, objects: Vec<ObjView>) -> Self;
    fn place(self, obj: &str, rel: &str, dst: &str) -> Self;
    /// Applies a step, panicking if it cannot take effect.
    fn apply_ok(&mut self, step: &PlanStep, fail: bool);
}

impl WorldExt for World {
    fn new(instruction: &str, objects: Vec<ObjView>) -> Self {
        World {
            instruction: instruction.into(),
            objects,
            parents: BTreeMap::new(),
            near: Vec::new(),
            holding: None,
            step: 0,
            task_memory: Vec::new(),
        }
    }

    fn place(mut self, obj: &str, rel: &str, dst: &str) -> Self {
        self.parents.insert(obj.into(), (rel.into(), dst.into()));
        self
    }

    fn apply_ok(&mut self, step: &PlanStep, fail: bool) {
        self.apply(step, fail)
            .unwrap_or_else(|e| panic!("{e}: {step:?}"));
    }
}
