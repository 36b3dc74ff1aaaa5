//! Tests of [`super`]: the released object keeps its identity and lands where it was let go.

use super::super::tests::boxed;
use super::super::{AllRelevant, GraphTracker, Observation, TrackerConfig};
use crate::association::{Detection, ViewDetections};
use crate::ids::ViewId;
use crate::mask::{Mask, PixelBox};

/// One side view: plates A (x 20-60) and B (x 70-110) on the table, the detections given,
/// and the fingers at `fingers_y` (closed around x 80-90, or open).
fn side(detections: Vec<Detection>, fingers_y: u32, closed: bool) -> Observation {
    let mut all = vec![
        Detection::new("plate", boxed(20, 70, 40, 8)),
        Detection::new("plate", boxed(70, 70, 40, 8)),
    ];
    all.extend(detections);
    let mut gripper = Mask::new(160, 120).unwrap();
    let (l, r) = if closed { (77, 90) } else { (73, 94) };
    gripper.fill_box(PixelBox::new(l, fingers_y, l + 3, fingers_y + 14));
    gripper.fill_box(PixelBox::new(r, fingers_y, r + 3, fingers_y + 14));
    Observation {
        views: vec![ViewDetections {
            view: ViewId::new("side"),
            detections: all,
            gripper: Some(gripper),
            geometry: crate::ViewGeometry::default(),
        }],
        gripper_closed: closed,
    }
}

fn tracker(g0: &Observation) -> GraphTracker {
    GraphTracker::init(
        "move the cube",
        vec![ViewId::new("side")],
        g0,
        &AllRelevant,
        TrackerConfig::default(),
    )
    .unwrap()
}

/// The cube whose side-view centroid is nearest column `x`.
fn id_at(t: &GraphTracker, x: f32) -> crate::ids::ObjectId {
    let d = |n: &crate::graph::Node| (n.views[&ViewId::new("side")].centroid().x - x).abs();
    t.graph()
        .nodes()
        .iter()
        .filter(|n| n.class == "cube")
        .min_by(|a, b| d(a).total_cmp(&d(b)))
        .map(|n| n.id.clone())
        .unwrap()
}

/// A cube; all cubes look alike (one embedding).
fn cube(x: u32, y: u32) -> Detection {
    let mut d = Detection::new("cube", boxed(x, y, 10, 10));
    d.embedding = Some(vec![1.0, 0.0, 0.0]);
    d
}

#[test]
fn a_released_cube_keeps_its_identity_against_an_identical_one() {
    // A cube on plate A, an identical cube on the table at the right.
    let g0 = side(vec![cube(35, 61), cube(135, 70)], 0, false);
    let mut t = tracker(&g0);
    let (moved, other) = (id_at(&t, 40.0), id_at(&t, 140.0));
    // Lifted and carried over plate B (the other cube hidden by the arm meanwhile).
    for y in [40, 28] {
        t.update(&side(vec![cube(80, y + 2)], y, true), &AllRelevant)
            .unwrap();
    }
    assert_eq!(t.graph().robot().holding.as_ref(), Some(&moved));
    // Released: it lands on plate B while the gripper rises; the other cube is still hidden.
    let report = t
        .update(&side(vec![cube(82, 63)], 0, false), &AllRelevant)
        .unwrap();
    assert!(
        report.matched.contains(&moved) && !report.matched.contains(&other),
        "the report names the released cube as seen: {report:?}"
    );
    assert!(!report.reappeared.contains(&other), "{report:?}");
    let g = t.graph();
    let landed = &g.node(moved.as_str()).unwrap().views[&ViewId::new("side")];
    assert!(
        (landed.centroid().x - 87.0).abs() < 2.0 && (landed.centroid().y - 68.0).abs() < 2.0,
        "the moved cube is grounded at {:?}, not where it landed",
        landed.centroid()
    );
    assert!(
        g.edges().iter().any(|e| e.src == moved
            && e.rel == crate::graph::Relation::On
            && g.node(e.dst.as_str())
                .is_some_and(|p| p.views[&ViewId::new("side")].centroid().x > 80.0)),
        "the moved cube rests on plate B: {:?}",
        g.edges()
    );
    let kept = &g.node(other.as_str()).unwrap().views[&ViewId::new("side")];
    assert!(
        (kept.centroid().x - 140.0).abs() < 2.0,
        "the other cube moved to {:?}",
        kept.centroid()
    );
}

/// The support edges of the cube nearest column `x`, as the x of their supports' centroids.
fn supports_of(t: &GraphTracker, x: f32) -> Vec<f32> {
    let (g, id) = (t.graph(), id_at(t, x));
    g.edges()
        .iter()
        .filter(|e| e.src == id && e.rel != crate::graph::Relation::Near)
        .filter_map(|e| {
            Some(
                g.node(e.dst.as_str())?.views[&ViewId::new("side")]
                    .centroid()
                    .x,
            )
        })
        .collect()
}

#[test]
fn a_cube_set_down_where_the_view_cannot_tell_rests_on_what_was_under_the_gripper() {
    for (landing, on_b) in [
        // Its base at plate B's top edge: the view abstains (it might stand behind it).
        (cube(82, 61), true),
        // On the table in front of plate B, touching it: the view says it is not on it.
        (cube(82, 79), false),
    ] {
        let mut t = tracker(&side(vec![cube(35, 61)], 0, false));
        for y in [40, 28] {
            t.update(&side(vec![cube(80, y + 2)], y, true), &AllRelevant)
                .unwrap();
        }
        assert!(t.graph().robot().holding.is_some());
        t.update(&side(vec![landing], 0, false), &AllRelevant)
            .unwrap();
        let supports = supports_of(&t, 87.0);
        if on_b {
            assert!(
                supports.len() == 1 && supports[0] > 80.0,
                "let go over plate B, nothing against it: on plate B, not {supports:?}"
            );
        } else {
            assert!(supports.is_empty(), "seen off the plate: {supports:?}");
        }
    }
}

#[test]
fn a_released_cube_lands_under_where_it_was_let_go() {
    // A cube on plate A, an identical cube on the table at the right, in sight throughout.
    let g0 = side(vec![cube(35, 61), cube(135, 70)], 0, false);
    let mut t = tracker(&g0);
    let moved = id_at(&t, 40.0);
    // Lifted and carried high over plate B.
    let mut holding = Vec::new();
    for y in [30, 10] {
        t.update(
            &side(vec![cube(80, y + 2), cube(135, 70)], y, true),
            &AllRelevant,
        )
        .unwrap();
        holding.push(t.graph().robot().holding.clone());
    }
    assert_eq!(t.graph().robot().holding.as_ref(), Some(&moved));
    // Released from there: it lands on plate B, far below its held grounding, while the
    // gripper stays up.
    let report = t
        .update(
            &side(vec![cube(82, 63), cube(135, 70)], 10, false),
            &AllRelevant,
        )
        .unwrap();
    assert!(report.matched.contains(&moved), "{report:?}");
    let landed = t.graph().node(moved.as_str()).unwrap().views[&ViewId::new("side")].centroid();
    assert!(
        (landed.x - 87.0).abs() < 2.0 && (landed.y - 68.0).abs() < 2.0,
        "the moved cube is grounded at {landed:?}, not where it landed"
    );
    assert!(report.added.is_empty(), "no new cube: {report:?}");
    // The node remembers when the graph last showed it held, and for how many steps in a row;
    // the other cube never was.
    let held = t.graph().node(moved.as_str()).unwrap().held;
    let in_a_row = holding
        .iter()
        .filter(|h| h.as_ref() == Some(&moved))
        .count();
    assert_eq!(holding.last(), Some(&Some(moved.clone())), "{holding:?}");
    assert_eq!(
        held,
        Some(crate::graph::Held {
            last_step: crate::ids::StepIndex(2),
            steps: u32::try_from(in_a_row).unwrap()
        }),
        "held at steps 1-2: {holding:?}"
    );
    let other = id_at(&t, 140.0);
    assert_eq!(t.graph().node(other.as_str()).unwrap().held, None);
    // ... through a freeze and thaw, and in the graph's JSON.
    let thawed = GraphTracker::thaw(t.freeze().unwrap()).unwrap();
    assert_eq!(thawed.graph().node(moved.as_str()).unwrap().held, held);
    let json = t.graph().to_json().unwrap();
    let back = crate::graph::SemanticGraph::from_json(&json).unwrap();
    assert_eq!(back.node(moved.as_str()).unwrap().held, held);
}

/// [`side`] with plate A green and plate B yellow (told apart, so matched first).
fn coloured_side(cubes: Vec<Detection>, fingers_y: u32, closed: bool) -> Observation {
    let mut o = side(cubes, fingers_y, closed);
    for (plate, colour) in o.views[0].detections.iter_mut().zip(["green", "yellow"]) {
        plate.attributes.insert("color".into(), colour.into());
    }
    o
}

/// Cube Y on plate B's right half and an identical cube X held above its left half:
/// the tracker, X and Y.
fn held_beside_a_look_alike() -> (GraphTracker, crate::ids::ObjectId, crate::ids::ObjectId) {
    let still = coloured_side(vec![cube(80, 32), cube(95, 62)], 30, true);
    let mut t = tracker(&still);
    let (moved, y) = (id_at(&t, 85.0), id_at(&t, 100.0));
    t.update(&still, &AllRelevant).unwrap();
    assert_eq!(t.graph().robot().holding.as_ref(), Some(&moved));
    (t, moved, y)
}

#[test]
fn a_look_alike_read_off_its_plate_is_not_the_cube_just_let_go() {
    let (mut t, moved, y) = held_beside_a_look_alike();
    // Let go, the gripper still: X lands straight below, just beyond the motion gate from
    // its held grounding, while Y's detection rides up a few pixels (no longer reading as
    // on the plate) within the gate. Matching alone gives Y the landing (Y rests on plate
    // B, and the landing is the one cube seen on it) and X Y's detection.
    t.update(
        &coloured_side(vec![cube(80, 63), cube(95, 57)], 30, false),
        &AllRelevant,
    )
    .unwrap();
    let at = |id: &crate::ids::ObjectId| {
        t.graph().node(id.as_str()).unwrap().views[&ViewId::new("side")].centroid()
    };
    assert!(
        (at(&moved).x - 85.0).abs() < 1.0 && (at(&moved).y - 68.0).abs() < 1.0,
        "X is where it landed: {:?}",
        at(&moved)
    );
    assert!(
        (at(&y).x - 100.0).abs() < 1.0,
        "Y is where it stands: {:?}",
        at(&y)
    );
}

#[test]
fn a_look_alike_where_it_stood_is_not_taken_for_a_landing_no_view_shows() {
    let (mut t, moved, y) = held_beside_a_look_alike();
    // As above, but the landing is not detected: under the held cube there is only Y, a few
    // pixels up from where it stood. It is Y; the released cube stays unseen.
    t.update(&coloured_side(vec![cube(95, 57)], 30, false), &AllRelevant)
        .unwrap();
    let side_view = ViewId::new("side");
    assert!(t.is_seen_in(&y, &side_view), "Y is seen where it stands");
    assert!(
        !t.is_seen_in(&moved, &side_view),
        "the released cube is not Y"
    );
}

#[test]
fn a_landing_the_detector_missed_at_the_release_is_found_at_the_next_step() {
    let (mut t, moved, y) = held_beside_a_look_alike();
    // Let go, and the detector misses the landing: only Y is seen.
    t.update(&coloured_side(vec![cube(95, 62)], 30, false), &AllRelevant)
        .unwrap();
    let side_view = ViewId::new("side");
    assert!(!t.is_seen_in(&moved, &side_view));
    // A frozen tracker goes on looking for it too.
    let mut t = GraphTracker::thaw(t.freeze().unwrap()).unwrap();
    // The next step shows it straight under where it was let go. Without looking there
    // still, the released cube (a look-alike, in a still view) may only match where its
    // held grounding was, and the landing waits to be confirmed as a new cube.
    t.update(
        &coloured_side(vec![cube(80, 63), cube(95, 62)], 30, false),
        &AllRelevant,
    )
    .unwrap();
    assert!(
        t.is_seen_in(&moved, &side_view),
        "the released cube is found"
    );
    let c = t.graph().node(moved.as_str()).unwrap().views[&side_view].centroid();
    assert!(
        (c.x - 85.0).abs() < 1.0 && (c.y - 68.0).abs() < 1.0,
        "{c:?}"
    );
    assert!(t.is_seen_in(&y, &side_view), "Y is where it stands");
}

#[test]
fn a_cube_landing_beside_its_look_alike_on_a_plate_takes_the_landing_not_its_place() {
    // Plate B with cube Y on its right half; an identical cube held above its left half.
    let g0 = side(vec![cube(80, 32), cube(95, 61)], 30, true);
    let mut t = tracker(&g0);
    let (moved, y) = (id_at(&t, 85.0), id_at(&t, 100.0));
    t.update(
        &side(vec![cube(80, 30), cube(95, 61)], 28, true),
        &AllRelevant,
    )
    .unwrap();
    assert_eq!(t.graph().robot().holding.as_ref(), Some(&moved));
    // Released onto the plate's left half while the arm hides its right half: there Y no
    // longer looks as if it rested on the plate, the landed cube does.
    let mut landing = side(vec![cube(72, 61), cube(95, 61)], 28, false);
    let plate_b = &mut landing.views[0].detections[1];
    plate_b.mask = crate::tracker::tests::boxed(70, 70, 20, 8);
    t.update(&landing, &AllRelevant).unwrap();
    assert!(
        t.is_seen_in(&y, &ViewId::new("side")),
        "Y is seen where it stands"
    );
    let c = t.graph().node(y.as_str()).unwrap().views[&ViewId::new("side")].centroid();
    assert!((c.x - 100.0).abs() < 1.0, "Y stays at its place: {c:?}");
    let c = t.graph().node(moved.as_str()).unwrap().views[&ViewId::new("side")].centroid();
    assert!(
        (c.x - 77.0).abs() < 1.0,
        "the moved cube is where it landed: {c:?}"
    );
}

/// A side view as [`side`] and a wrist camera (160 x 120, fingers at its left edge) looking
/// down at plate A (green, left) and plate B (yellow, under it), with `wrist` detections too.
fn side_and_wrist(
    detections: Vec<Detection>,
    wrist: Vec<Detection>,
    fingers_y: u32,
    closed: bool,
) -> Observation {
    let colour = |d: &mut Detection, colour: &str| {
        d.attributes.insert("color".into(), colour.into());
        let green = colour == "green";
        d.embedding = Some(vec![
            0.0,
            f32::from(u8::from(green)),
            f32::from(u8::from(!green)),
        ]);
    };
    let mut o = side(detections, fingers_y, closed);
    let mut all = vec![
        Detection::new("plate", boxed(0, 20, 30, 30)),
        Detection::new("plate", boxed(60, 30, 60, 60)),
    ];
    for plates in [&mut o.views[0].detections, &mut all] {
        for (d, c) in plates.iter_mut().zip(["green", "yellow"]) {
            colour(d, c);
        }
    }
    all.extend(wrist);
    let mut fingers = Mask::new(160, 120).unwrap();
    fingers.fill_box(PixelBox::new(0, 52, 40, 60));
    fingers.fill_box(PixelBox::new(0, 102, 40, 110));
    o.views.push(ViewDetections {
        view: ViewId::new("wrist"),
        detections: all,
        gripper: Some(fingers),
        geometry: crate::ViewGeometry {
            wrist: true,
            ..crate::ViewGeometry::default()
        },
    });
    o
}

#[test]
fn a_look_alikes_corner_by_the_fingers_is_not_the_cube_just_let_go() {
    // A cube on plate B, an identical one on the table at the right, out of the wrist
    // camera's sight.
    let wrist = ViewId::new("wrist");
    let g0 = side_and_wrist(
        vec![cube(82, 61), cube(135, 70)],
        vec![cube(80, 55)],
        0,
        false,
    );
    let mut t = GraphTracker::init(
        "move the cube",
        vec![ViewId::new("side"), wrist.clone()],
        &g0,
        &AllRelevant,
        TrackerConfig::default(),
    )
    .unwrap();
    let moved = id_at(&t, 87.0);
    // Lifted straight up: in the wrist camera it hangs between the fingers.
    let held = || {
        let mut d = Detection::new("cube", boxed(8, 62, 30, 38));
        d.embedding = Some(vec![1.0, 0.0, 0.0]);
        d
    };
    for y in [40, 28] {
        t.update(
            &side_and_wrist(vec![cube(80, y + 2), cube(135, 70)], vec![held()], y, true),
            &AllRelevant,
        )
        .unwrap();
    }
    assert_eq!(t.graph().robot().holding.as_ref(), Some(&moved));
    assert!(t.is_seen_in(&moved, &wrist));
    // Set down on plate B again; the camera rose: the cube lies in the middle of the view,
    // and a corner of some look-alike shows by the fingers, where the cube was held.
    let mut corner = Detection::new("cube", boxed(30, 84, 6, 8));
    corner.embedding = Some(vec![1.0, 0.0, 0.0]);
    t.update(
        &side_and_wrist(
            vec![cube(82, 61), cube(135, 70)],
            vec![cube(80, 60), corner],
            0,
            false,
        ),
        &AllRelevant,
    )
    .unwrap();
    let in_wrist = t.graph().node(moved.as_str()).unwrap().views[&wrist].bbox();
    assert_ne!(
        in_wrist,
        PixelBox::new(30, 84, 36, 92),
        "the released cube took the look-alike's corner by the fingers"
    );
    let supports = supports_of(&t, 87.0);
    assert!(
        supports.len() == 1 && supports[0] > 80.0,
        "the released cube rests on plate B, not {supports:?}"
    );
}

#[test]
fn an_uncoloured_blob_below_is_not_the_cube_just_let_go() {
    // A red cube held above plate B; let go, it falls out of sight (into a cup, say), and the
    // detector reports a cube of unknown colour just below, within the motion gate: something
    // else. The released cube is not re-found in it (it stays unseen where the relation rules
    // place it), though a cube of its colour there would be.
    let red = |x: u32, y: u32| {
        let mut d = cube(x, y);
        d.attributes.insert("color".into(), "red".into());
        d
    };
    let held = coloured_side(vec![red(80, 32)], 30, true);
    let mut t = tracker(&held);
    t.update(&held, &AllRelevant).unwrap();
    let x = id_at(&t, 85.0);
    assert_eq!(t.graph().robot().holding.as_ref(), Some(&x));
    let side_view = ViewId::new("side");
    let mut uncoloured = t.clone();
    uncoloured
        .update(&coloured_side(vec![cube(80, 44)], 30, false), &AllRelevant)
        .unwrap();
    assert!(
        !uncoloured.is_seen_in(&x, &side_view),
        "an uncoloured cube is not it"
    );
    t.update(&coloured_side(vec![red(80, 44)], 30, false), &AllRelevant)
        .unwrap();
    assert!(t.is_seen_in(&x, &side_view), "a red cube there is");
}

/// A tall cup-like object (`w` x `h` box at `x`, `y`); all of them look alike.
fn tall(x: u32, y: u32, w: u32, h: u32) -> Detection {
    let mut d = Detection::new("cube", boxed(x, y, w, h));
    d.embedding = Some(vec![1.0, 0.0, 0.0]);
    d
}

#[test]
fn a_cup_set_down_in_front_of_its_look_alike_is_the_landing_not_the_look_alike() {
    // Look-alike Y stands behind plate B (its base above the plate's top edge); X, identical,
    // is held above it.
    let still = coloured_side(vec![tall(80, 6, 10, 24), tall(81, 40, 10, 24)], 10, true);
    let mut t = tracker(&still);
    let nearest_row = |t: &GraphTracker, row: f32| {
        let d = |n: &crate::graph::Node| (n.views[&ViewId::new("side")].centroid().y - row).abs();
        let cubes = t.graph().nodes().iter().filter(|n| n.class == "cube");
        cubes
            .min_by(|a, b| d(a).total_cmp(&d(b)))
            .map(|n| n.id.clone())
            .unwrap()
    };
    let (moved, y) = (nearest_row(&t, 18.0), nearest_row(&t, 52.0));
    assert_ne!(moved, y);
    t.update(&still, &AllRelevant).unwrap();
    assert_eq!(t.graph().robot().holding.as_ref(), Some(&moved));
    // Let go: X lands on plate B in front of Y and hides Y's lower part. Both detections lie
    // largely in Y's last grounding; by distance alone X takes what is left of Y (nearer its
    // held grounding) and Y the landing (nearer Y's centroid of old). Y is the detection that
    // still fills Y's place.
    t.update(
        &coloured_side(vec![tall(81, 50, 10, 24), tall(81, 40, 10, 10)], 10, false),
        &AllRelevant,
    )
    .unwrap();
    let side_view = ViewId::new("side");
    let at = |id: &crate::ids::ObjectId| {
        t.graph().node(id.as_str()).unwrap().views[&side_view].centroid()
    };
    assert!(
        (at(&moved).y - 62.0).abs() < 1.0,
        "X is where it landed: {:?}",
        at(&moved)
    );
    assert!(
        (at(&y).y - 45.0).abs() < 1.0,
        "Y is what is left of it: {:?}",
        at(&y)
    );
}

/// The cube on plate A lifted and carried over plate B, with `cup` (a detection) in every
/// frame: the tracker and the cube's id.
fn carried_past(cup: fn() -> Detection) -> (GraphTracker, crate::ids::ObjectId) {
    let mut t = tracker(&side(vec![cup(), cube(35, 61)], 0, false));
    let moved = id_at(&t, 40.0);
    for y in [30, 20] {
        t.update(&side(vec![cup(), cube(80, y + 2)], y, true), &AllRelevant)
            .unwrap();
    }
    assert_eq!(t.graph().robot().holding.as_ref(), Some(&moved));
    (t, moved)
}

#[test]
fn a_cube_let_go_into_a_cup_is_in_it_not_the_cube_standing_in_front() {
    // A cup on plate B (x 78-98, its base at row 78).
    let cup = || Detection::new("cup", boxed(78, 48, 20, 30));
    let (mut t, moved) = carried_past(cup);
    // Let go: it drops into the cup, whose wall hides it. Another cube, hidden by the arm
    // until now, stands on the table in front of the cup, in the column under the gripper.
    t.update(&side(vec![cup(), cube(83, 84)], 0, false), &AllRelevant)
        .unwrap();
    let g = t.graph();
    let cup_id = g
        .nodes()
        .iter()
        .find(|n| n.class == "cup")
        .map(|n| n.id.clone())
        .unwrap();
    assert!(
        g.edges_from(moved.as_str(), crate::graph::Relation::In)
            .any(|e| e.dst == cup_id),
        "the released cube is in the cup: {:?}",
        g.edges()
    );
    let grounded = g.node(moved.as_str()).unwrap().views[&ViewId::new("side")].centroid();
    assert!(
        grounded.y < 60.0,
        "the released cube took the one in front, at {grounded:?}"
    );
}

#[test]
fn a_cube_set_down_on_a_plate_in_front_of_a_cup_is_on_the_plate_not_in_the_cup() {
    // A cup standing behind plate B (its base at row 66, the plate's top edge at 70): in the
    // side view it is the first box under the gripper, before the plate.
    let cup = || Detection::new("cup", boxed(80, 40, 14, 26));
    let (mut t, moved) = carried_past(cup);
    // Set down on plate B, in front of the cup (hiding its base).
    t.update(&side(vec![cup(), cube(82, 63)], 0, false), &AllRelevant)
        .unwrap();
    let g = t.graph();
    let landed = g.node(moved.as_str()).unwrap().views[&ViewId::new("side")].centroid();
    assert!(
        (landed.y - 68.0).abs() < 2.0,
        "the cube is grounded at {landed:?}, not where it was set down"
    );
    assert!(
        g.edges_from(moved.as_str(), crate::graph::Relation::In)
            .next()
            .is_none(),
        "the cube set down in front of the cup is not in it: {:?}",
        g.edges()
    );
}
