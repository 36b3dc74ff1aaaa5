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

/// An LLM's answer for "put the red cube on the other plate": a fenced planner with its goal.
pub(crate) const MOVE_ONCE: &str = "```python
def policy(graph):
    cube = graph.find('cube')[0]
    start = None
    for e in graph.task_memory:
        if 'start' in e:
            start = e['start']
    if start is None:
        start = graph.parent(cube.id).id
        graph.task_memory.append({'start': start})
    other = [p for p in graph.find('plate') if p.id != start][0]
    if graph.has(cube.id, 'on', other.id) and graph.holding is None:
        return ('done', [])
    if graph.holding is not None:
        return ('put the ' + cube.name + ' on the ' + other.name, [cube.id, other.id])
    return ('pick up the ' + cube.name, [cube.id])


def goal(g0, g):
    c = g0.find('cube')[0]
    start = g0.parent(c.id)
    if start is None or g.holding is not None:
        return False
    for p in g.find('plate'):
        if p.id != start.id and g.has(c.id, 'on', p.id):
            return True
    return False
```
";

/// The endpoint of a scripted chat server at `url` (fast timeouts, one retry).
pub(crate) fn fake_endpoint(url: &str) -> codegraph_planner::Endpoint {
    codegraph_planner::Endpoint {
        base_url: url.to_owned(),
        model: "test-model".into(),
        api_key: None,
        timeout_secs: 5,
        max_retries: 1,
        backoff_ms: 10,
    }
}
