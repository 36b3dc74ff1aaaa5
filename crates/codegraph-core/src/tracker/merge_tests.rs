//! Tests of `merge.rs`: a stale node and a live one where it was, and one node per view.
#![allow(clippy::unwrap_used)]
use super::*;
use crate::association::Detection;
use crate::graph::{Edge, Relation};
use crate::tracker::tests::boxed;
use crate::tracker::{AllRelevant, Observation, TrackerConfig};

/// A plate, with an appearance embedding (one per colour, so the views can link a green
/// plate's detections by appearance).
fn plate(colour: &str, x: u32, w: u32) -> Detection {
    let mut d = Detection::new("plate", boxed(x, 60, w, 12));
    d.attributes.insert("color".into(), colour.into());
    d.embedding = Some(if colour == "green" {
        vec![1.0, 0.0]
    } else {
        vec![0.0, 1.0]
    });
    d
}

/// What the side and the top view see (neither is on the gripper).
fn seen(side: Vec<Detection>, top: Vec<Detection>) -> Observation {
    let view = |name: &str, detections| ViewDetections {
        view: ViewId::new(name),
        detections,
        gripper: None,
        geometry: crate::ViewGeometry::default(),
    };
    Observation {
        views: vec![view("side", side), view("top", top)],
        gripper_closed: false,
    }
}

/// `G_0` with one plate split in two: "cyan" in the side view, "green" in the top view
/// (attributes that disagree are never linked across views).
fn split() -> GraphTracker {
    GraphTracker::init(
        "t",
        vec![ViewId::new("side"), ViewId::new("top")],
        &seen(vec![plate("cyan", 20, 40)], vec![plate("green", 90, 40)]),
        &AllRelevant,
        TrackerConfig::default(),
    )
    .unwrap()
}

fn ids(t: &GraphTracker) -> Vec<(String, String)> {
    t.graph()
        .nodes()
        .iter()
        .map(|n| (n.id.to_string(), n.name.clone()))
        .collect()
}

/// From step 1 on both views see the plate green; the side view shows a little less of it
/// (something stands on it).
fn green_now() -> Observation {
    seen(vec![plate("green", 22, 34)], vec![plate("green", 90, 40)])
}

#[test]
fn a_stale_node_where_another_of_its_class_now_stands_is_merged_after_three_steps() {
    let mut t = split();
    assert_eq!(t.graph().nodes().len(), 2, "{:?}", ids(&t));
    t.graph_mut()
        .task_memory
        .push(serde_json::json!({"plan": [["cup_1", "plate_1"]], "plate_2": true}));
    let mut merged = Vec::new();
    for step in 1..=6 {
        let r = t.update(&green_now(), &AllRelevant).unwrap();
        merged.extend(r.merged.clone());
        // The report names the rule that merged them.
        for (retired, survivor) in &r.merged {
            assert!(r.decisions.contains(&crate::RuleDecision {
                rule: crate::TrackerRule::Merge,
                kind: crate::DecisionKind::Merged,
                node: survivor.clone(),
                view: None,
                other: Some(retired.clone()),
            }));
        }
        if step < 3 {
            assert_eq!(t.graph().nodes().len(), 2, "step {step}: {:?}", ids(&t));
        }
    }
    let (plate_1, plate_2) = (ObjectId::new("plate_1"), ObjectId::new("plate_2"));
    assert_eq!(merged, vec![(plate_2, plate_1.clone())]);
    assert_eq!(ids(&t), vec![("plate_1".into(), "green plate".into())]);
    let node = &t.graph().nodes()[0];
    assert!(node.visible);
    assert_eq!(node.views.len(), 2);
    assert!(t.is_seen_in(&plate_1, &ViewId::new("top")));
    assert_eq!(
        t.graph().task_memory,
        vec![serde_json::json!({"plan": [["cup_1", "plate_1"]], "plate_1": true})]
    );
    // And the merged tracker survives a freeze/thaw.
    let thawed = GraphTracker::thaw(t.freeze().unwrap()).unwrap();
    assert_eq!(ids(&thawed), ids(&t));
}

/// A black cup with an embedding of its own per view (so the views do not link the two).
fn cup(x: u32, look: [f32; 2]) -> Detection {
    let mut d = Detection::new("cup", boxed(x, 50, 10, 16));
    d.attributes.insert("color".into(), "black".into());
    d.embedding = Some(look.to_vec());
    d
}

/// One black cup on the green plate, a node per view (`cup_1` side, `cup_2` top), and
/// `extra` more black cups seen by the side view.
fn cup_per_view(extra: u32) -> (GraphTracker, Observation) {
    // A plate seen from above its rim: the cup stands inside its outline.
    let dish = |x: u32| {
        let mut d = plate("green", x, 50);
        d.mask = boxed(x, 50, 50, 24);
        d
    };
    let mut side = vec![cup(30, [1.0, 0.0]), dish(20)];
    side.extend((0..extra).map(|i| cup(45 + 12 * i, [1.0, 0.0])));
    let frame = seen(side, vec![cup(110, [0.0, 1.0]), dish(100)]);
    let t = GraphTracker::init(
        "t",
        vec![ViewId::new("side"), ViewId::new("top")],
        &frame,
        &AllRelevant,
        TrackerConfig::default(),
    )
    .unwrap();
    (t, frame)
}

/// Every cup on the plate (what relations would read), set before each update: the rule
/// reads the supports the graph holds.
fn all_on_the_plate(t: &mut GraphTracker) {
    let plate = t
        .graph()
        .nodes()
        .iter()
        .find(|n| n.class == "plate")
        .unwrap()
        .id
        .clone();
    let edges = t
        .graph()
        .nodes()
        .iter()
        .filter(|n| n.class == "cup")
        .map(|n| Edge::new(n.id.clone(), Relation::On, plate.clone()))
        .collect();
    t.graph_mut().set_edges(edges).unwrap();
}

fn cups(t: &GraphTracker) -> usize {
    t.graph()
        .nodes()
        .iter()
        .filter(|n| n.class == "cup")
        .count()
}

#[test]
fn one_node_per_view_on_one_support_becomes_one_node_after_three_steps() {
    let (mut t, frame) = cup_per_view(0);
    assert_eq!(cups(&t), 2, "{:?}", ids(&t));
    t.graph_mut()
        .task_memory
        .push(serde_json::json!({"plan": [["cup_2", "plate_1"]]}));
    for step in 1..=3 {
        all_on_the_plate(&mut t);
        let r = t.update(&frame, &AllRelevant).unwrap();
        if step < 3 {
            assert!(r.merged.is_empty(), "step {step}: {:?}", r.merged);
            continue;
        }
        let (cup_1, cup_2) = (ObjectId::new("cup_1"), ObjectId::new("cup_2"));
        assert_eq!(r.merged, vec![(cup_2.clone(), cup_1.clone())]);
        assert!(r
            .decisions
            .iter()
            .any(|d| d.rule == TrackerRule::MergeAcrossViews
                && d.node == cup_1
                && d.other.as_ref() == Some(&cup_2)));
    }
    assert_eq!(cups(&t), 1, "{:?}", ids(&t));
    let cup = t.graph().node("cup_1").unwrap();
    assert_eq!(cup.views.len(), 2, "it is grounded in both views");
    assert_eq!(
        t.graph().task_memory,
        vec![serde_json::json!({"plan": [["cup_1", "plate_1"]]})]
    );
}

#[test]
fn a_g0_confirmed_over_still_frames_merges_one_node_per_view_at_once() {
    let (t, frame) = cup_per_view(0);
    let on_plate = |t: &GraphTracker| {
        t.graph()
            .edges()
            .iter()
            .filter(|e| e.rel == Relation::On)
            .count()
    };
    assert_eq!((cups(&t), on_plate(&t)), (2, 2), "{:?}", t.graph().edges());
    let views = vec![ViewId::new("side"), ViewId::new("top")];
    let frames = vec![frame.clone(), frame.clone(), frame];
    let confirmed = GraphTracker::init_confirmed(
        "t",
        views.clone(),
        &frames,
        &AllRelevant,
        TrackerConfig::default(),
    )
    .unwrap();
    assert_eq!(cups(&confirmed), 1, "{:?}", ids(&confirmed));
    assert_eq!(confirmed.graph().node("cup_1").unwrap().views.len(), 2);
    let off = TrackerConfig {
        rules_off: vec![TrackerRule::MergeAcrossViews],
        ..TrackerConfig::default()
    };
    let kept = GraphTracker::init_confirmed("t", views, &frames, &AllRelevant, off).unwrap();
    assert_eq!(cups(&kept), 2, "{:?}", ids(&kept));
}

#[test]
fn a_third_look_alike_on_the_support_or_the_rule_off_keeps_every_node() {
    let (mut t, frame) = cup_per_view(1);
    assert_eq!(cups(&t), 3, "{:?}", ids(&t));
    let (mut off, frame_off) = cup_per_view(0);
    off.config.rules_off = vec![TrackerRule::MergeAcrossViews];
    for _ in 0..5 {
        all_on_the_plate(&mut t);
        assert!(t.update(&frame, &AllRelevant).unwrap().merged.is_empty());
        all_on_the_plate(&mut off);
        assert!(off
            .update(&frame_off, &AllRelevant)
            .unwrap()
            .merged
            .is_empty());
    }
    assert_eq!((cups(&t), cups(&off)), (3, 2));
}

#[test]
fn with_the_rule_off_nothing_is_merged() {
    let mut t = split();
    t.config.rules_off = vec![crate::TrackerRule::Merge];
    for _ in 0..6 {
        let r = t.update(&green_now(), &AllRelevant).unwrap();
        assert!(r.merged.is_empty(), "{:?}", r.merged);
    }
    assert_eq!(t.graph().nodes().len(), 2, "{:?}", ids(&t));
}

#[test]
fn a_count_survives_a_freeze_and_thaw() {
    let mut t = split();
    t.update(&green_now(), &AllRelevant).unwrap();
    t.update(&green_now(), &AllRelevant).unwrap();
    let mut t = GraphTracker::thaw(t.freeze().unwrap()).unwrap();
    let r = t.update(&green_now(), &AllRelevant).unwrap();
    assert_eq!(r.merged.len(), 1, "{:?}", ids(&t));
}

#[test]
fn memory_is_rewritten_wherever_it_named_the_retired_node() {
    let mut memory = vec![
        serde_json::json!({"starts": {"plate_2": "x", "cup_1": "plate_2"}, "l": ["plate_2", 3]}),
        serde_json::json!("plate_2"),
        serde_json::json!({"plate_1": 1, "plate_2": 2}),
    ];
    rename_in_memory(
        &mut memory,
        &ObjectId::new("plate_2"),
        &ObjectId::new("plate_1"),
    );
    assert_eq!(
        memory,
        vec![
            serde_json::json!({"starts": {"plate_1": "x", "cup_1": "plate_1"}, "l": ["plate_1", 3]}),
            serde_json::json!("plate_1"),
            serde_json::json!({"plate_1": 1}),
        ]
    );
}

#[test]
fn the_stale_node_seen_again_in_between_starts_the_count_over() {
    let mut t = split();
    for k in 0..8 {
        let side = if k % 3 == 2 {
            plate("cyan", 20, 40)
        } else {
            plate("green", 22, 34)
        };
        let r = t
            .update(
                &seen(vec![side], vec![plate("green", 90, 40)]),
                &AllRelevant,
            )
            .unwrap();
        assert!(r.merged.is_empty(), "step {k}");
    }
    assert_eq!(t.graph().nodes().len(), 2);
}

#[test]
fn an_object_seen_elsewhere_is_another_object() {
    let mut t = split();
    for _ in 0..6 {
        let o = seen(vec![plate("green", 100, 40)], vec![plate("green", 90, 40)]);
        assert!(t.update(&o, &AllRelevant).unwrap().merged.is_empty());
    }
    assert_eq!(t.graph().nodes().len(), 2);
}

#[test]
fn an_object_once_carried_is_never_merged() {
    let mut t = split();
    t.tracks.entry(&ObjectId::new("plate_1")).carried = true;
    for _ in 0..6 {
        assert!(t
            .update(&green_now(), &AllRelevant)
            .unwrap()
            .merged
            .is_empty());
    }
    assert_eq!(t.graph().nodes().len(), 2);
}
