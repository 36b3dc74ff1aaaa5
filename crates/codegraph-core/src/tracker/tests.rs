use super::*;
use crate::mask::{Mask, PixelBox};
use proptest::prelude::*;

pub(super) fn boxed(x: u32, y: u32, w: u32, h: u32) -> Mask {
    let mut m = Mask::new(160, 120).unwrap();
    m.fill_box(PixelBox::new(x, y, x + w, y + h));
    m
}

fn views() -> Vec<ViewId> {
    vec![ViewId::new("side"), ViewId::new("top")]
}

pub(super) fn obs(detections: Vec<Detection>) -> Observation {
    Observation {
        views: vec![ViewDetections {
            view: ViewId::new("side"),
            detections,
            gripper: None,
            geometry: crate::ViewGeometry::default(),
        }],
        gripper_closed: false,
    }
}

#[test]
fn bad_observations_are_typed_errors() {
    let good = obs(vec![Detection::new("cup", boxed(10, 10, 10, 10))]);
    let mut t =
        GraphTracker::init("t", views(), &good, &AllRelevant, TrackerConfig::default()).unwrap();

    let mut unknown = good.clone();
    unknown.views[0].view = ViewId::new("ceiling");
    assert!(matches!(
        t.update(&unknown, &AllRelevant),
        Err(CoreError::UnknownView { .. })
    ));

    let mut sizes = good.clone();
    sizes.views[0].detections.push(Detection::new(
        "cup",
        Mask::from_fn(10, 10, |_, _| true).unwrap(),
    ));
    assert!(matches!(
        t.update(&sizes, &AllRelevant),
        Err(CoreError::MaskSizeMismatch { .. })
    ));

    let empty = obs(vec![Detection::new("cup", Mask::new(160, 120).unwrap())]);
    assert!(matches!(
        t.update(&empty, &AllRelevant),
        Err(CoreError::EmptyMask(_))
    ));

    let mut nan = good.clone();
    nan.views[0].detections[0].score = f32::NAN;
    assert!(t
        .update(&nan, &AllRelevant)
        .unwrap_err()
        .to_string()
        .contains("score NaN"));

    let mut twice = good.clone();
    twice.views.push(twice.views[0].clone());
    assert!(t
        .update(&twice, &AllRelevant)
        .unwrap_err()
        .to_string()
        .contains("observed twice"));

    let many = obs((0..300)
        .map(|i| Detection::new("cup", boxed(i % 150, 0, 1, 1)))
        .collect());
    assert!(t
        .update(&many, &AllRelevant)
        .unwrap_err()
        .to_string()
        .contains("limit"));

    let config = TrackerConfig {
        max_motion: -1.0,
        ..TrackerConfig::default()
    };
    let err = GraphTracker::init("t", views(), &good, &AllRelevant, config).unwrap_err();
    assert!(
        matches!(
            err,
            CoreError::InvalidThreshold {
                name: "max_motion",
                ..
            }
        ),
        "{err}"
    );

    // The tracker is still usable after every rejected observation.
    assert_eq!(
        t.update(&good, &AllRelevant).unwrap().matched,
        vec![ObjectId::new("cup_1")]
    );
}

#[test]
fn graph_size_is_bounded() {
    let config = TrackerConfig {
        max_nodes: 2,
        confirm_steps: 1,
        ..TrackerConfig::default()
    };
    let three: Vec<Detection> = (0..3)
        .map(|i| Detection::new("cube", boxed(i * 40, 10, 10, 10)))
        .collect();
    let err = GraphTracker::init("t", views(), &obs(three), &AllRelevant, config).unwrap_err();
    assert!(err.to_string().contains("max_nodes"), "{err}");
}

#[test]
fn low_scores_and_irrelevant_detections_are_ignored() {
    let mut weak = Detection::new("cup", boxed(10, 10, 10, 10));
    weak.score = 0.1;
    let plate = Detection::new("plate", boxed(60, 60, 30, 10));
    let only_plates = |d: &Detection| d.label == "plate";
    let t = GraphTracker::init(
        "t",
        views(),
        &obs(vec![weak, plate]),
        &only_plates,
        TrackerConfig::default(),
    )
    .unwrap();
    let ids: Vec<&str> = t.graph().nodes().iter().map(|n| n.id.as_str()).collect();
    assert_eq!(ids, vec!["plate_1"]);
}

proptest! {
    #[test]
    fn initial_graph_is_invariant_to_detection_order(
        places in prop::collection::btree_set((0u32..7, 0u32..5), 1..8),
        rotation in 0usize..8,
    ) {
        let labels = ["cup", "cube", "plate"];
        let detections: Vec<Detection> = places
            .iter()
            .enumerate()
            .map(|(k, &(gx, gy))| {
                let mut d = Detection::new(labels[k % 3], boxed(gx * 20 + 2, gy * 20 + 2, 12, 12));
                d.embedding = Some(vec![k as f32, 1.0]);
                d
            })
            .collect();
        let mut rotated = detections.clone();
        let len = rotated.len();
        rotated.rotate_left(rotation % len);
        rotated.reverse();
        let a = GraphTracker::init("t", views(), &obs(detections), &AllRelevant, TrackerConfig::default()).unwrap();
        let b = GraphTracker::init("t", views(), &obs(rotated), &AllRelevant, TrackerConfig::default()).unwrap();
        prop_assert_eq!(a.graph().to_json().unwrap(), b.graph().to_json().unwrap());
    }
}

/// A cube; all cubes look alike (one embedding).
fn twin_cube(x: u32, y: u32) -> Detection {
    let mut d = Detection::new("cube", boxed(x, y, 10, 10));
    d.embedding = Some(vec![1.0, 0.0, 0.0]);
    d
}

/// A tracker over the single view of `first`, and its node seen left of x = 60 there.
fn with_left_cube(first: &Observation) -> (GraphTracker, ObjectId) {
    let view = first.views[0].view.clone();
    let t = GraphTracker::init(
        "move the cube",
        vec![view.clone()],
        first,
        &AllRelevant,
        TrackerConfig::default(),
    )
    .unwrap();
    let left = t
        .graph()
        .nodes()
        .iter()
        .find(|n| n.views[&view].centroid().x < 60.0)
        .map(|n| n.id.clone())
        .unwrap();
    (t, left)
}

#[test]
fn a_resting_cube_unseen_for_a_step_keeps_its_id_against_a_look_alike_nearby() {
    // A still side view without a pose (the plate stays where it is): cubes A and B,
    // identical.
    let plate = || Detection::new("plate", boxed(70, 90, 40, 8));
    let (mut t, a) = with_left_cube(&obs(vec![twin_cube(40, 50), twin_cube(120, 50), plate()]));
    // A is hidden (the arm passes in front of it); a look-alike shows just beside it.
    t.update(
        &obs(vec![twin_cube(53, 50), twin_cube(120, 50), plate()]),
        &AllRelevant,
    )
    .unwrap();
    let g = t.graph().node(a.as_str()).unwrap();
    assert!(!g.visible, "A was not seen");
    let c = g.views[&ViewId::new("side")].centroid();
    assert!(
        (c.x - 45.0).abs() < 1.0,
        "A stays where it was, not at the look-alike: {c:?}"
    );
}

/// A wrist view without a pose (a camera on the gripper).
fn wrist_only(detections: Vec<Detection>) -> Observation {
    let mut o = obs(detections);
    o.views[0].view = ViewId::new("wrist");
    o.views[0].geometry.wrist = true;
    o
}

#[test]
fn where_a_wrist_camera_went_unknown_a_look_alike_at_a_cubes_old_place_is_not_that_cube() {
    // The wrist camera sees cubes A and B, identical, and nothing else.
    let (mut t, a) = with_left_cube(&wrist_only(vec![twin_cube(40, 50), twin_cube(120, 50)]));
    // The arm moved: one cube in sight, where A was. Nothing in the image tells how far the
    // camera went, so it may as well be B.
    t.update(&wrist_only(vec![twin_cube(41, 50)]), &AllRelevant)
        .unwrap();
    assert!(
        !t.is_seen_in(&a, &ViewId::new("wrist")),
        "a look-alike's old place is no evidence of which one this is"
    );
}

#[test]
fn a_prompt_of_the_gripper_camera_shows_only_what_it_sees_now() {
    // A cup seen by both views; then the wrist camera moves on and no longer sees it.
    let wrist = |detections: Vec<Detection>| ViewDetections {
        view: ViewId::new("top"),
        detections,
        gripper: None,
        geometry: crate::ViewGeometry {
            wrist: true,
            ..crate::ViewGeometry::default()
        },
    };
    let cup = || {
        let mut d = Detection::new("cup", boxed(10, 10, 10, 10));
        d.embedding = Some(vec![1.0, 0.0]);
        d
    };
    let mut both = obs(vec![cup()]);
    both.views.push(wrist(vec![cup()]));
    let mut t =
        GraphTracker::init("t", views(), &both, &AllRelevant, TrackerConfig::default()).unwrap();
    assert_eq!(t.graph().nodes().len(), 1, "one cup, seen by both views");
    let relevant = vec![t.graph().nodes()[0].id.clone()];
    let top = ViewId::new("top");
    assert_eq!(t.shown_in(&top, &relevant, true), relevant);
    let mut side_only = obs(vec![cup()]);
    side_only.views.push(wrist(vec![]));
    t.update(&side_only, &AllRelevant).unwrap();
    assert!(
        t.graph().nodes()[0].views.contains_key(&top),
        "grounding kept"
    );
    assert!(t.shown_in(&top, &relevant, true).is_empty());
    // A still camera keeps showing where it last saw an object it does not see now.
    assert_eq!(t.shown_in(&top, &relevant, false), relevant);
    assert_eq!(t.shown_in(&ViewId::new("side"), &relevant, true), relevant);
}

#[test]
fn a_support_claim_the_claimant_cannot_take_up_does_not_keep_its_look_alike_off_it() {
    // Plate A with cube X on it (its base inset into the plate's top); cube Y, identical, on
    // the table far to the right.
    let cube = |x: u32, y: u32| {
        let mut d = Detection::new("cube", boxed(x, y, 10, 10));
        d.embedding = Some(vec![1.0, 0.0, 0.0]);
        d
    };
    let scene = || {
        obs(vec![
            Detection::new("plate", boxed(20, 70, 40, 8)),
            cube(35, 66),
            cube(135, 70),
        ])
    };
    let side = ViewId::new("side");
    let t = GraphTracker::init(
        "t",
        vec![side.clone()],
        &scene(),
        &AllRelevant,
        TrackerConfig::default(),
    )
    .unwrap();
    let at = |t: &GraphTracker, x: f32| {
        let d = |n: &Node| (n.views[&side].centroid().x - x).abs();
        let cubes = t.graph().nodes().iter().filter(|n| n.class == "cube");
        cubes
            .min_by(|a, b| d(a).total_cmp(&d(b)))
            .unwrap()
            .id
            .clone()
    };
    let (x, y) = (at(&t, 40.0), at(&t, 140.0));
    let plate = t
        .graph()
        .nodes()
        .iter()
        .find(|n| n.class == "plate")
        .unwrap()
        .id
        .clone();
    // The graph says Y rests on plate A (read wrongly at the last step, by another view).
    let mut state = serde_json::to_value(t.freeze().unwrap()).unwrap();
    state["graph"]["edges"] = serde_json::json!([
        {"src": y.as_str(), "rel": "on", "dst": plate.as_str()}
    ]);
    let mut t = GraphTracker::thaw(serde_json::from_value(state).unwrap()).unwrap();
    // Nothing moved. Y cannot take the cube on the plate (beyond its motion gate); claiming it
    // anyway kept X, the cube that stands there, off its own detection.
    t.update(&scene(), &AllRelevant).unwrap();
    assert!(t.is_seen_in(&x, &side), "X is seen where it stands");
    assert!(t.is_seen_in(&y, &side), "Y is seen where it stands");
    let c = t.graph().node(x.as_str()).unwrap().views[&side].centroid();
    assert!((c.x - 40.0).abs() < 1.0, "X stays on its plate: {c:?}");
    assert!(
        t.graph()
            .edges()
            .iter()
            .any(|e| e.src == x && e.rel == crate::graph::Relation::On && e.dst == plate),
        "X rests on the plate again: {:?}",
        t.graph().edges()
    );
}

#[test]
fn a_view_that_changes_resolution_is_refused_not_matched() {
    let mut first = obs(vec![Detection::new("cup", boxed(10, 10, 20, 20))]);
    let t = GraphTracker::init(
        "t",
        vec![ViewId::new("side")],
        &first,
        &AllRelevant,
        TrackerConfig::default(),
    );
    let mut t = t.unwrap();
    let mut small = Mask::new(80, 60).unwrap();
    small.fill_box(PixelBox::new(5, 5, 15, 15));
    first.views[0].detections = vec![Detection::new("cup", small)];
    let err = t.update(&first, &AllRelevant).unwrap_err();
    assert!(matches!(err, CoreError::MaskSizeMismatch { .. }), "{err}");
    assert_eq!(t.graph().step.0, 0, "the step did not happen");
}
