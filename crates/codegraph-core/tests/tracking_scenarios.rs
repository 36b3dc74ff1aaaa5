//! Data-driven tracking scenarios: `tests/data/tracking/*.json` hold per-step detections (as
//! painted shapes; later detections occlude earlier ones, the gripper occludes all) and what
//! the graph must look like after each step. `make_scenarios.py` beside them regenerates them.

#![allow(clippy::unwrap_used, clippy::option_option)]

use codegraph_core::{
    Detection, GraphTracker, Mask, Observation, PixelBox, PixelPoint, Relation, TrackerConfig,
    TrackerState, ViewDetections, ViewId,
};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Deserialize)]
struct Scenario {
    description: String,
    width: u32,
    height: u32,
    views: Vec<String>,
    relevant: Vec<String>,
    #[serde(default)]
    config: Option<TrackerConfig>,
    steps: Vec<Step>,
}

impl Scenario {
    /// The tracker's views and configuration for this scenario.
    fn tracker_setup(&self) -> (Vec<ViewId>, TrackerConfig) {
        let views = self.views.iter().map(|v| ViewId::new(v.as_str())).collect();
        (views, self.config.clone().unwrap_or_default())
    }
}

#[derive(Deserialize)]
struct Step {
    #[serde(default)]
    gripper_closed: bool,
    #[serde(default)]
    views: BTreeMap<String, ViewSpec>,
    #[serde(default)]
    expect: Expect,
}

#[derive(Deserialize, Default)]
struct ViewSpec {
    #[serde(default)]
    gripper: Vec<Shape>,
    #[serde(default)]
    detections: Vec<DetectionSpec>,
}

#[derive(Deserialize)]
struct DetectionSpec {
    label: String,
    shapes: Vec<Shape>,
    #[serde(default)]
    embedding: Option<Vec<f32>>,
    #[serde(default)]
    attributes: BTreeMap<String, String>,
    #[serde(default = "one")]
    score: f32,
}

fn one() -> f32 {
    1.0
}

#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum Shape {
    Rect { x0: u32, y0: u32, x1: u32, y1: u32 },
    Ellipse { cx: f32, cy: f32, rx: f32, ry: f32 },
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct Expect {
    nodes: Option<Vec<String>>,
    #[serde(default)]
    visible: BTreeMap<String, bool>,
    #[serde(default)]
    edges: Vec<[String; 3]>,
    #[serde(default)]
    no_edges: Vec<[String; 3]>,
    #[serde(default)]
    holding: Option<Option<String>>,
    #[serde(default)]
    last_seen: BTreeMap<String, u64>,
    /// `id -> [view, x, y, tolerance_px]`: the grounding centroid in that view.
    #[serde(default)]
    centroid: BTreeMap<String, (String, f32, f32, f32)>,
}

fn paint(shapes: &[Shape], width: u32, height: u32) -> Mask {
    let mut m = Mask::new(width, height).unwrap();
    for s in shapes {
        match *s {
            Shape::Rect { x0, y0, x1, y1 } => m.fill_box(PixelBox::new(x0, y0, x1, y1)),
            Shape::Ellipse { cx, cy, rx, ry } => m.fill_ellipse(PixelPoint::new(cx, cy), rx, ry),
        }
    }
    m
}

fn observation(s: &Scenario, step: &Step) -> Observation {
    let views = step
        .views
        .iter()
        .map(|(name, spec)| {
            let gripper =
                (!spec.gripper.is_empty()).then(|| paint(&spec.gripper, s.width, s.height));
            // Paint back to front: a later detection (and the gripper) hides earlier pixels.
            let masks: Vec<Mask> = spec
                .detections
                .iter()
                .map(|d| paint(&d.shapes, s.width, s.height))
                .collect();
            let mut detections = Vec::new();
            for (i, d) in spec.detections.iter().enumerate() {
                let mut visible = masks[i].clone();
                for later in masks[i + 1..].iter().chain(gripper.iter()) {
                    visible = visible.difference(later).unwrap();
                }
                if visible.is_empty() {
                    continue;
                }
                detections.push(Detection {
                    label: d.label.clone(),
                    score: d.score,
                    mask: visible,
                    embedding: d.embedding.clone(),
                    attributes: d.attributes.clone(),
                });
            }
            ViewDetections {
                view: ViewId::new(name.as_str()),
                detections,
                gripper,
                geometry: codegraph_core::ViewGeometry::default(),
            }
        })
        .collect();
    Observation {
        views,
        gripper_closed: step.gripper_closed,
    }
}

fn check(name: &str, index: usize, tracker: &GraphTracker, expect: &Expect) -> Vec<String> {
    let g = tracker.graph();
    let mut problems = Vec::new();
    let at = |msg: String| format!("{name} step {index}: {msg}");
    if let Some(nodes) = &expect.nodes {
        let ids: Vec<String> = g.nodes().iter().map(|n| n.id.to_string()).collect();
        if &ids != nodes {
            problems.push(at(format!("nodes {ids:?}, expected {nodes:?}")));
        }
    }
    for (id, visible) in &expect.visible {
        match g.node(id) {
            Some(n) if n.visible == *visible => {}
            Some(n) => problems.push(at(format!(
                "{id} visible = {}, expected {visible}",
                n.visible
            ))),
            None => problems.push(at(format!("{id} missing"))),
        }
    }
    for (id, step) in &expect.last_seen {
        if g.node(id).map(|n| n.last_seen_step.0) != Some(*step) {
            problems.push(at(format!(
                "{id} last_seen_step {:?}, expected {step}",
                g.node(id).map(|n| n.last_seen_step)
            )));
        }
    }
    let has = |[s, r, d]: &[String; 3]| {
        g.edges()
            .iter()
            .any(|e| e.src.as_str() == s && e.rel.as_str() == r && e.dst.as_str() == d)
    };
    let listed = || {
        g.edges()
            .iter()
            .map(|e| format!("{} {} {}", e.src, e.rel, e.dst))
            .filter(|e| !e.contains("near"))
            .collect::<Vec<_>>()
    };
    for e in &expect.edges {
        if !has(e) {
            problems.push(at(format!(
                "missing edge {e:?}; support edges: {:?}",
                listed()
            )));
        }
    }
    for e in &expect.no_edges {
        if has(e) {
            problems.push(at(format!("unexpected edge {e:?}")));
        }
    }
    if let Some(holding) = &expect.holding {
        let actual = g.robot().holding.as_ref().map(ToString::to_string);
        if &actual != holding {
            problems.push(at(format!("holding {actual:?}, expected {holding:?}")));
        }
    }
    for (id, (view, x, y, tol)) in &expect.centroid {
        let c = g
            .node(id)
            .and_then(|n| n.views.get(&ViewId::new(view.as_str())))
            .map(codegraph_core::Grounding::centroid);
        match c {
            Some(c) if c.distance(&PixelPoint::new(*x, *y)) <= *tol => {}
            other => problems.push(at(format!(
                "{id} centroid in {view} = {other:?}, expected ({x}, {y}) +- {tol}"
            ))),
        }
    }
    problems
}

fn run(path: &Path) -> Vec<String> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let text = std::fs::read_to_string(path).unwrap();
    let scenario: Scenario = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert!(!scenario.description.is_empty());
    let relevant = |d: &Detection| scenario.relevant.contains(&d.label);
    let (views, config) = scenario.tracker_setup();
    let mut problems = Vec::new();
    let mut tracker = None;
    for (i, step) in scenario.steps.iter().enumerate() {
        let obs = observation(&scenario, step);
        match tracker.as_mut() {
            None => {
                tracker = Some(
                    GraphTracker::init("scenario", views.clone(), &obs, &relevant, config.clone())
                        .unwrap(),
                );
            }
            Some(t) => {
                t.update(&obs, &relevant)
                    .unwrap_or_else(|e| panic!("{name} step {i}: {e}"));
            }
        }
        if let Some(t) = &tracker {
            problems.extend(check(&name, i, t, &step.expect));
            // A Relation check that must hold at every step: no object rests on two things.
            let mut parents = BTreeMap::new();
            for e in t.graph().edges().iter().filter(|e| e.rel != Relation::Near) {
                if let Some(other) = parents.insert(e.src.clone(), e.dst.clone()) {
                    problems.push(format!(
                        "{name} step {i}: {} has two parents ({other}, {})",
                        e.src, e.dst
                    ));
                }
            }
        }
    }
    problems
}

/// The scenario files, sorted, and their folder.
fn scenario_files() -> (std::path::PathBuf, Vec<std::path::PathBuf>) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tracking");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    (dir, files)
}

#[test]
fn tracking_scenarios() {
    let (dir, files) = scenario_files();
    assert!(
        files.len() >= 6,
        "scenario files missing in {}",
        dir.display()
    );
    let problems: Vec<String> = files.iter().flat_map(|f| run(f)).collect();
    assert!(problems.is_empty(), "\n{}", problems.join("\n"));
}

/// Every scenario twice: uninterrupted, and frozen to JSON text and thawed after every step
/// (what `codegraph serve --state-dir` does). Both must be in the same state at every step.
#[test]
fn a_tracker_thawed_after_every_step_continues_exactly() {
    let (_, files) = scenario_files();
    let mut steps = 0;
    for path in &files {
        let scenario: Scenario =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let relevant = |d: &Detection| scenario.relevant.contains(&d.label);
        let (views, config) = scenario.tracker_setup();
        let mut pair: Option<(GraphTracker, GraphTracker)> = None;
        for (i, step) in scenario.steps.iter().enumerate() {
            let obs = observation(&scenario, step);
            let (straight, thawed) = match pair.take() {
                None => {
                    let t = GraphTracker::init(
                        "scenario",
                        views.clone(),
                        &obs,
                        &relevant,
                        config.clone(),
                    )
                    .unwrap();
                    (t.clone(), t)
                }
                Some((mut straight, thawed)) => {
                    let text = serde_json::to_string(&thawed.freeze().unwrap()).unwrap();
                    let mut thawed =
                        GraphTracker::thaw(serde_json::from_str::<TrackerState>(&text).unwrap())
                            .unwrap();
                    straight.update(&obs, &relevant).unwrap();
                    thawed.update(&obs, &relevant).unwrap();
                    (straight, thawed)
                }
            };
            assert_eq!(
                straight.freeze().unwrap(),
                thawed.freeze().unwrap(),
                "{} step {i}",
                path.display()
            );
            steps += 1;
            pair = Some((straight, thawed));
        }
    }
    assert!(steps > 20, "only {steps} steps checked");
}

#[test]
fn a_damaged_frozen_tracker_is_refused() {
    let obs = Observation {
        views: vec![ViewDetections {
            view: ViewId::new("v"),
            detections: vec![Detection {
                label: "cup".into(),
                mask: paint(
                    &[Shape::Rect {
                        x0: 1,
                        y0: 1,
                        x1: 4,
                        y1: 4,
                    }],
                    8,
                    8,
                ),
                embedding: Some(vec![1.0, 0.0]),
                attributes: BTreeMap::new(),
                score: 1.0,
            }],
            gripper: None,
            geometry: codegraph_core::ViewGeometry::default(),
        }],
        gripper_closed: false,
    };
    let t = GraphTracker::init(
        "t",
        vec![ViewId::new("v")],
        &obs,
        &|_: &Detection| true,
        TrackerConfig::default(),
    )
    .unwrap();
    let good = serde_json::to_value(t.freeze().unwrap()).unwrap();
    assert_eq!(good["seen_now"], serde_json::json!([["cup_1", "v"]]));
    assert!(GraphTracker::thaw(serde_json::from_value(good.clone()).unwrap()).is_ok());
    let edits = [
        (
            "schema",
            "/schema",
            serde_json::json!("codegraph.tracker-state/v0"),
        ),
        (
            "unknown node",
            "/embeddings",
            serde_json::json!({"ghost_0": [1.0]}),
        ),
        (
            "unknown view",
            "/seen_now",
            serde_json::json!([["cup_1", "elsewhere"]]),
        ),
    ];
    for (what, pointer, value) in edits {
        let mut bad = good.clone();
        *bad.pointer_mut(pointer).unwrap() = value;
        let state: TrackerState = serde_json::from_value(bad).unwrap();
        assert!(GraphTracker::thaw(state).is_err(), "{what} accepted");
    }
}
