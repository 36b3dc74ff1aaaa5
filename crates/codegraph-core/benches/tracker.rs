//! `cargo bench -p codegraph-core --bench tracker`: one full online update step (2 views at
//! 640x480, 10 tracked objects, 12 detections a view: matching, pending candidates, carry,
//! relation refresh), against the tracker's clone: what serve's per-request checkpoint (the
//! rollback of a failed request) costs, as a ratio to the update it guards.

#![allow(missing_docs)]

#[path = "scene/mod.rs"]
mod scene;

use codegraph_core::{Detection, GraphTracker, TrackerConfig, ViewId};

fn main() {
    divan::main();
}

fn relevant(d: &Detection) -> bool {
    d.label != "bottle"
}

/// The scene's tracker at step 0 (10 nodes) and its observation.
fn tracker() -> (GraphTracker, codegraph_core::Observation) {
    let observation = scene::observation();
    let views = vec![ViewId::new("shoulder"), ViewId::new("wrist")];
    let tracker = GraphTracker::init(
        "bench",
        views,
        &observation,
        &relevant,
        TrackerConfig::default(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(tracker.graph().nodes().len(), 10);
    (tracker, observation)
}

#[divan::bench]
fn update_step_2_views_10_objects_12_detections(bencher: divan::Bencher<'_, '_>) {
    let (mut tracker, observation) = tracker();
    bencher.bench_local(|| tracker.update(divan::black_box(&observation), &relevant));
}

#[divan::bench]
fn init_2_views_10_objects(bencher: divan::Bencher<'_, '_>) {
    let observation = scene::observation();
    let views = vec![ViewId::new("shoulder"), ViewId::new("wrist")];
    bencher.bench_local(|| {
        GraphTracker::init(
            "bench",
            views.clone(),
            &observation,
            &relevant,
            TrackerConfig::default(),
        )
    });
}

/// A tracker clone after some updates: serve checkpoints the task this way before each request.
#[divan::bench]
fn clone_2_views_10_objects(bencher: divan::Bencher<'_, '_>) {
    let (mut tracker, observation) = tracker();
    for _ in 0..5 {
        tracker
            .update(&observation, &relevant)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    bencher.bench_local(|| divan::black_box(&tracker).clone());
}
