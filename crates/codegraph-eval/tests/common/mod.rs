//! Helpers shared by the serve-transform test files.

#![allow(dead_code)] // each test file uses its own subset

use codegraph_eval::ground_truth_request;
use codegraph_policy::Value;
use codegraph_serve::{
    CodeGraphServe, CodeGraphTransform, PlannerSource, ServeConfig, SEGMENTATION_KEY,
};
use codegraph_sim::{Sim, SimConfig, TaskKind};

pub(crate) fn reference_planner(task: TaskKind) -> (&'static str, &'static str) {
    let p = task.reference_planner();
    (p.file, p.source)
}

pub(crate) fn request(task: TaskKind) -> Value {
    let sim = Sim::new(task, 1, SimConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    ground_truth_request(&sim, task.instruction())
}

pub(crate) fn transform() -> CodeGraphTransform {
    let (name, source) = reference_planner(TaskKind::PickPlaceTwice);
    CodeGraphServe::new(ServeConfig::new(
        PlannerSource::File(name.into(), source.into()),
        None,
    ))
    .transform()
}

/// The shoulder image's entry of the request's segmentation, to edit.
pub(crate) fn shoulder_segmentation(r: &mut Value) -> Option<&mut Value> {
    r.get_mut(SEGMENTATION_KEY)
        .and_then(|s| s.get_mut("observation/image"))
}

pub(crate) fn error(t: &mut CodeGraphTransform, mut r: Value) -> String {
    match t.rewrite(&mut r) {
        Ok(_) => panic!("accepted"),
        Err(e) => e.to_string(),
    }
}
