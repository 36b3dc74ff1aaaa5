use super::*;
use crate::mask::PixelBox;

fn mask(x0: u32, y0: u32, x1: u32, y1: u32) -> Mask {
    let mut m = Mask::new(64, 48).unwrap_or_else(|e| panic!("{e}"));
    m.fill_box(PixelBox::new(x0, y0, x1, y1));
    m
}

fn grounding(x0: u32, y0: u32, x1: u32, y1: u32) -> Grounding {
    Grounding::new(mask(x0, y0, x1, y1)).unwrap_or_else(|e| panic!("{e}"))
}

pub(crate) fn swap_scene() -> SemanticGraph {
    let mut g = SemanticGraph::new(
        "swap the black cup and the blue cup",
        vec![ViewId::new("shoulder"), ViewId::new("wrist")],
    );
    g.step = StepIndex(12);
    let nodes = [
        Node::new("cup_1", "black cup", "cup")
            .with_attribute("color", "black")
            .with_grounding("shoulder", grounding(10, 10, 20, 22))
            .with_grounding("wrist", grounding(30, 5, 50, 30)),
        Node::new("cup_2", "blue cup", "cup").with_attribute("color", "blue"),
        Node::new("plate_1", "plate", "plate").with_grounding("shoulder", grounding(5, 20, 30, 26)),
        Node::new("plate_2", "plate", "plate"),
    ];
    for mut n in nodes {
        n.last_seen_step = StepIndex(12);
        g.add_node(n).unwrap_or_else(|e| panic!("{e}"));
    }
    if let Some(n) = g.node_mut("cup_2") {
        n.visible = false;
        n.last_seen_step = StepIndex(9);
    }
    g.set_edges(vec![
        Edge::new("cup_1", Relation::On, "plate_1"),
        Edge::new("cup_2", Relation::On, "plate_2"),
    ])
    .unwrap_or_else(|e| panic!("{e}"));
    g.set_robot(RobotState {
        gripper_closed: true,
        holding: None,
    })
    .unwrap_or_else(|e| panic!("{e}"));
    g.task_memory
        .push(serde_json::json!("pick up the black cup"));
    g
}

#[test]
fn json_round_trip_is_identity() {
    let g = swap_scene();
    let text = g.to_json().unwrap_or_else(|e| panic!("{e}"));
    let back = SemanticGraph::from_json(&text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back, g);
    assert_eq!(back.to_json().ok(), Some(text));
    // And through serde directly.
    let value = serde_json::to_value(&g).unwrap_or_else(|e| panic!("{e}"));
    let again: SemanticGraph = serde_json::from_value(value).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(again, g);
}

#[test]
fn json_layout_is_the_contract() {
    let v = swap_scene()
        .to_json_value()
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(v["schema"], "codegraph.graph/v1");
    let shoulder = &v["nodes"][0]["views"]["shoulder"];
    assert_eq!(shoulder["bbox"], serde_json::json!([10, 10, 20, 22]));
    assert_eq!(shoulder["area"], 120);
    assert_eq!(shoulder["centroid"], serde_json::json!([15.0, 16.0]));
    assert_eq!(shoulder["mask_rle"]["size"], serde_json::json!([48, 64]));
    // Column-major, background first: 10 full columns + 10 rows of column 10.
    assert_eq!(shoulder["mask_rle"]["counts"][0], 10 * 48 + 10);
    assert_eq!(shoulder["mask_rle"]["counts"][1], 12);
    assert_eq!(
        v["edges"][0],
        serde_json::json!({"src": "cup_1", "rel": "on", "dst": "plate_1"})
    );
    assert_eq!(
        v["robot"],
        serde_json::json!({"gripper_closed": true, "holding": null})
    );
}

fn mutate(f: impl FnOnce(&mut serde_json::Value)) -> Result<SemanticGraph> {
    let mut v = swap_scene()
        .to_json_value()
        .unwrap_or_else(|e| panic!("{e}"));
    f(&mut v);
    SemanticGraph::from_json_value(v)
}

#[test]
fn bad_documents_are_typed_errors() {
    let err = mutate(|v| v["schema"] = "codegraph.graph/v2".into()).unwrap_err();
    assert!(matches!(err, CoreError::SchemaVersion { .. }), "{err}");
    let err = mutate(|v| v["edges"][0]["dst"] = "plate_9".into()).unwrap_err();
    assert!(
        matches!(&err, CoreError::UnknownObject { id, .. } if id == "plate_9"),
        "{err}"
    );
    let err = mutate(|v| v["robot"]["holding"] = "ghost".into()).unwrap_err();
    assert!(
        matches!(&err, CoreError::UnknownObject { id, .. } if id == "ghost"),
        "{err}"
    );
    let err = mutate(|v| v["nodes"][1]["id"] = "cup_1".into()).unwrap_err();
    assert!(matches!(err, CoreError::DuplicateObject(_)), "{err}");
    let err = mutate(|v| v["nodes"][0]["views"]["shoulder"]["area"] = 7.into()).unwrap_err();
    assert!(err.to_string().contains("disagree"), "{err}");
    let err = mutate(|v| v["nodes"][0]["views"]["shoulder"]["mask_rle"]["counts"][0] = 1.into())
        .unwrap_err();
    assert!(err.to_string().contains("counts sum"), "{err}");
    let err = mutate(|v| v["views"] = serde_json::json!(["shoulder"])).unwrap_err();
    assert!(matches!(err, CoreError::UnknownView { .. }), "{err}");
    let err = mutate(|v| v["edges"][0]["rel"] = "under".into()).unwrap_err();
    assert!(matches!(err, CoreError::Json(_)), "{err}");
    let err = mutate(|v| v["nodes"][0]["colour"] = "x".into()).unwrap_err();
    assert!(err.to_string().contains("unknown field"), "{err}");
    assert!(matches!(
        SemanticGraph::from_json("{"),
        Err(CoreError::Json(_))
    ));
}

#[test]
fn graph_invariants_hold_for_programmatic_edits() {
    let mut g = swap_scene();
    assert!(matches!(
        g.set_edges(vec![Edge::new("cup_1", Relation::In, "nope")]),
        Err(CoreError::UnknownObject { .. })
    ));
    assert!(matches!(
        g.set_edges(vec![Edge::new("cup_1", Relation::In, "cup_1")]),
        Err(CoreError::InvalidGraph(_))
    ));
    let wrong_size =
        Grounding::new(Mask::from_fn(10, 10, |_, _| true).unwrap_or_else(|e| panic!("{e}")))
            .unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(
        g.set_grounding("cup_2", &ViewId::new("shoulder"), wrong_size),
        Err(CoreError::MaskSizeMismatch { .. })
    ));
    assert!(matches!(
        Grounding::new(Mask::new(4, 4).unwrap_or_else(|e| panic!("{e}"))),
        Err(CoreError::EmptyMask(_))
    ));
    assert_eq!(g.edges_from("cup_1", Relation::On).count(), 1);
}

#[test]
fn lookups_stay_right_when_node_mut_renames_and_large_graphs_read_back() {
    let mut g = SemanticGraph::new("x", vec![ViewId::new("shoulder")]);
    for i in 0..2000 {
        g.add_node(Node::new(format!("cube_{i}"), "cube", "cube"))
            .unwrap_or_else(|e| panic!("{e}"));
    }
    assert!(g.contains("cube_1999") && !g.contains("cube_2000"));
    if let Some(n) = g.node_mut("cube_7") {
        n.id = ObjectId::new("renamed");
    }
    assert!(g.contains("renamed") && !g.contains("cube_7"));
    assert!(matches!(
        g.add_node(Node::new("renamed", "cube", "cube")),
        Err(CoreError::DuplicateObject(_))
    ));
    g.add_node(Node::new("cube_7", "cube", "cube"))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(
        g.add_node(Node::new("", "cube", "cube")),
        Err(CoreError::InvalidGraph(_))
    ));
    let back = SemanticGraph::from_json(&g.to_json().unwrap_or_else(|e| panic!("{e}")))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back, g);
    assert_eq!(
        back.node("cube_1999").map(|n| n.id.as_str()),
        Some("cube_1999")
    );
}

#[test]
fn a_hold_run_goes_on_step_by_step_and_restarts_after_a_gap() {
    use crate::graph::Held;
    let at = |previous, step| Held::at(previous, StepIndex(step));
    let first = at(None, 3);
    assert_eq!((first.last_step, first.steps), (StepIndex(3), 1));
    let next = at(Some(first), 4);
    assert_eq!((next.last_step, next.steps), (StepIndex(4), 2));
    assert_eq!(at(Some(next), 4), next, "the same step twice is one step");
    let later = at(Some(next), 9);
    assert_eq!((later.last_step, later.steps), (StepIndex(9), 1));
}
