//! Supports seen only in part: a tall object leaning out over its plate from above, a plate
//! hidden by something standing in front of it, and the objects beside or behind a plate
//! that must stay off it.

use super::tests::{has, induce, induce_with, Painter, H, W};
use super::*;

/// From above (orientation unknown), a tall cup near the image edge covers its plate's centre
/// and leans out over the plate's left rim: the plate shows on three sides, around the cup's
/// centre. It stands on the plate.
#[test]
fn a_cup_leaning_out_over_its_plate_from_above_stands_on_it() {
    let mut p = Painter::new();
    let plate = p.object("plate", "plate");
    let cup = p.object("cup", "cup");
    p.ellipse(plate, 320.0, 240.0, 90.0, 90.0);
    p.ellipse(cup, 275.0, 235.0, 60.0, 60.0);
    let rel = induce(&[&p], None, false);
    assert!(has(&rel, "cup", Relation::On, "plate"), "{rel:#?}");
}

/// From above, a cup beside a plate that overlaps its rim: the plate is on one side of the cup
/// only, and the cup's centre is off it. Not on.
#[test]
fn a_cup_overlapping_a_plate_rim_from_above_is_not_on_it() {
    let mut p = Painter::new();
    let plate = p.object("plate", "plate");
    let cup = p.object("cup", "cup");
    p.ellipse(plate, 320.0, 240.0, 80.0, 80.0);
    p.ellipse(cup, 430.0, 240.0, 45.0, 45.0);
    let rel = induce(&[&p], None, false);
    assert!(!has(&rel, "cup", Relation::On, "plate"), "{rel:#?}");
}

/// From the side, a cup behind a plate: its base meets the plate's far edge. The plate shows
/// below and beside it, never above: not on.
#[test]
fn a_cup_behind_a_plate_from_the_side_is_not_on_it() {
    let mut p = Painter::new();
    let cup = p.object("cup", "cup");
    let plate = p.object("plate", "plate");
    p.rect(cup, 300, 230, 340, 300);
    p.ellipse(plate, 320.0, 320.0, 90.0, 22.0);
    let rel = induce(&[&p], None, false);
    assert!(!has(&rel, "cup", Relation::On, "plate"), "{rel:#?}");
}

/// The scene's objects of `masks`, the front object only when `known_front`.
fn objects<'m>(
    masks: &'m [(ObjectId, &'static str, Mask)],
    known_front: bool,
) -> Vec<SceneObject<'m>> {
    masks
        .iter()
        .filter(|(id, _, _)| known_front || id.as_str() != "front")
        .map(|(id, class, mask)| SceneObject { id, class, mask })
        .collect()
}

/// The side view of a cup on a plate whose front is hidden by a tall object standing in front
/// (`front`, painted last), and the top view that shows the cup on the plate. `known_front`
/// makes the front object one of the scene's objects; `with_seen` passes every detection's
/// union and declares the side view a side view.
fn occluded(known_front: bool, with_seen: bool) -> SceneRelations {
    let mut side = Painter::new();
    let plate = side.object("plate", "plate");
    let cup = side.object("cup", "cup");
    let front = side.object("front", "block");
    side.ellipse(plate, 320.0, 320.0, 90.0, 22.0);
    side.rect(cup, 300, 240, 340, 318);
    side.rect(front, 240, 300, 400, 420);
    let mut top = Painter::new();
    let plate_t = top.object("plate", "plate");
    let cup_t = top.object("cup", "cup");
    top.ellipse(plate_t, 320.0, 240.0, 80.0, 80.0);
    top.ellipse(cup_t, 320.0, 240.0, 35.0, 35.0);
    let side_masks = side.masks();
    let top_masks = top.masks();
    let mut seen = Mask::new(W, H).unwrap_or_else(|e| panic!("{e}"));
    for (_, _, m) in &side_masks {
        seen.union_in_place(m).unwrap_or_else(|e| panic!("{e}"));
    }
    let (v0, v1) = (ViewId::new("side"), ViewId::new("top"));
    // Known as a side view: the segmenter's other pixels under the cup count only there.
    let side_view = crate::ViewGeometry {
        top_down: Some(false),
        ..crate::ViewGeometry::default()
    };
    let scenes = [
        ViewScene {
            view: &v0,
            objects: objects(&side_masks, known_front),
            gripper: None,
            geometry: with_seen.then_some(&side_view),
            seen: with_seen.then_some(&seen),
        },
        ViewScene {
            view: &v1,
            objects: objects(&top_masks, known_front),
            gripper: None,
            geometry: None,
            seen: None,
        },
    ];
    induce_relations(&scenes, false, &RelationConfig::default()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_plate_hidden_by_an_object_in_front_is_no_evidence_against() {
    // The front object unknown to the scene: the side view sees the cup's base below the
    // plate's visible part and votes no, against the top view's yes: no majority.
    assert!(!has(&occluded(false, false), "cup", Relation::On, "plate"));
    // Known as an object of the scene, or only as something the segmenter found in a view
    // known to be a side view: the side view abstains and the top view decides.
    assert!(has(&occluded(true, false), "cup", Relation::On, "plate"));
    assert!(has(&occluded(false, true), "cup", Relation::On, "plate"));
}

/// From the side, a cup standing on its plate right behind an identical cup: the front cup
/// hides the back one's base but for a sliver beside it, where the back cup's base meets the
/// plate. The back cup's visible bottom lies deep in the front cup's box, far below its rim:
/// it stands behind that cup, not on it, and on the plate.
#[test]
fn a_cup_behind_its_look_alike_stands_on_its_plate_not_on_the_cup() {
    let mut p = Painter::new();
    let plate = p.object("plate", "plate");
    let back = p.object("back", "cup");
    let front = p.object("front", "cup");
    p.ellipse(plate, 320.0, 300.0, 70.0, 16.0);
    p.rect(back, 290, 200, 350, 300);
    p.rect(front, 280, 240, 345, 380);
    p.ellipse(front, 312.0, 240.0, 32.0, 10.0);
    let rel = induce(&[&p], None, false);
    assert!(!has(&rel, "back", Relation::On, "front"), "{rel:#?}");
    assert!(has(&rel, "back", Relation::On, "plate"), "{rel:#?}");
}

/// From the side, a cube whose base shows 4 px below a plate's far edge: as much as two
/// masks' jitter (2 px each) makes of a cube standing just behind the plate. Not on it
/// (`on_min_flat_inset_px`); 6 px below, it stands on the plate's far part.
#[test]
fn a_base_just_over_a_plates_far_edge_is_not_on_the_plate() {
    let scene = |bottom: u32| {
        let mut p = Painter::new();
        let plate = p.object("plate", "plate");
        let cube = p.object("cube", "cube");
        p.ellipse(plate, 320.0, 320.0, 90.0, 22.0);
        p.rect(cube, 305, bottom - 40, 335, bottom);
        p
    };
    let edge = scene(302);
    assert!(!has(
        &induce(&[&edge], None, false),
        "cube",
        Relation::On,
        "plate"
    ));
    let before = RelationConfig {
        on_min_flat_inset_px: 0.0,
        ..RelationConfig::default()
    };
    let rel = induce_with(&[&edge], None, false, &before);
    assert!(has(&rel, "cube", Relation::On, "plate"), "{rel:#?}");
    let rel = induce(&[&scene(304)], None, false);
    assert!(has(&rel, "cube", Relation::On, "plate"), "{rel:#?}");
}

/// From the side, a cup just behind its look-alike: the front cup's rim hides the back cup's
/// base, so the back cup's lowest edge follows that rim's arc, rising in the middle, and it
/// looks stacked on the front one. Its own base would sag: not on (`on_max_base_bulge`; with
/// the rule off, it is).
#[test]
fn a_cup_just_behind_its_look_alike_from_the_side_is_not_stacked_on_it() {
    let mut p = Painter::new();
    let back = p.object("back", "cup");
    let front = p.object("front", "cup");
    p.rect(back, 300, 190, 340, 300);
    p.rect(front, 295, 260, 345, 360);
    p.ellipse(front, 320.0, 260.0, 25.0, 14.0);
    let rel = induce(&[&p], None, false);
    assert!(!has(&rel, "back", Relation::On, "front"), "{rel:#?}");
    let off = RelationConfig {
        on_max_base_bulge: 1.0,
        ..RelationConfig::default()
    };
    let rel = induce_with(&[&p], None, false, &off);
    assert!(has(&rel, "back", Relation::On, "front"), "{rel:#?}");
}

/// From the side, a cup stacked on a cup: its base is its own arc, sagging in the middle over
/// the lower cup's rim. On.
#[test]
fn a_cup_stacked_on_a_cup_from_the_side_is_on_it() {
    let mut p = Painter::new();
    let lower = p.object("lower", "cup");
    let upper = p.object("upper", "cup");
    p.rect(lower, 295, 250, 345, 350);
    p.ellipse(lower, 320.0, 250.0, 25.0, 8.0);
    p.rect(upper, 300, 180, 340, 252);
    p.ellipse(upper, 320.0, 252.0, 20.0, 7.0);
    let rel = induce(&[&p], None, false);
    assert!(has(&rel, "upper", Relation::On, "lower"), "{rel:#?}");
}

proptest::proptest! {
    /// The bulge of any mask is finite and at most its box's height over its width in size.
    #[test]
    fn the_base_bulge_is_bounded(
        boxes in proptest::collection::vec((0u32..60, 0u32..60, 1u32..30, 1u32..30), 1..5)
    ) {
        let mut m = Mask::new(64, 64).unwrap_or_else(|e| panic!("{e}"));
        for (x, y, w, h) in boxes {
            m.fill_box(crate::mask::PixelBox::new(x, y, (x + w).min(64), (y + h).min(64)));
        }
        let bbox = m.bbox().unwrap_or_else(|| panic!("non-empty"));
        let b = rules::base_bulge(&m, bbox);
        proptest::prop_assert!(b.is_finite());
        proptest::prop_assert!(b.abs() <= bbox.height() as f32 / bbox.width() as f32 + 1e-6);
    }
}

/// A side view of a plate under a cup (its base at row 300) that the objects standing left
/// and right of the cup hide but for a sliver: `front` makes the sliver a piece of the plate's
/// front rim at the cup's right corner, below and beside its base (the plate under it, too
/// little of it seen for the side rule); otherwise the plate lies behind the cup and
/// shows only beside it, above its base.
fn sliver(front: bool, config: &RelationConfig) -> SceneRelations {
    let mut p = Painter::new();
    let plate = p.object("plate", "plate");
    let cup = p.object("cup", "cup");
    let left = p.object("left", "block");
    let right = p.object("right", "block");
    let cy = if front { 300.0 } else { 270.0 };
    p.ellipse(plate, 320.0, cy, 70.0, 16.0);
    p.rect(cup, 290, 200, 350, 300);
    p.rect(left, 230, 250, if front { 335 } else { 280 }, 420);
    p.rect(right, if front { 362 } else { 350 }, 250, 420, 420);
    induce_with(&[&p], None, false, config)
}

/// A plate under a cup, hidden by what stands beside the cup but for its front rim right
/// below the cup's base: the cup stands on it, by the sliver rule alone (not with no flat
/// support classes). A plate behind the cup that shows only beside it, above its base, is
/// not under it.
#[test]
fn a_plate_seen_only_as_a_sliver_at_a_cups_base_is_under_it() {
    // Only plates support: the cup stands on nothing else here.
    let config = RelationConfig {
        support_classes: vec!["plate".into()],
        ..RelationConfig::default()
    };
    let rel = sliver(true, &config);
    assert!(has(&rel, "cup", Relation::On, "plate"), "{rel:#?}");
    let no_flat = RelationConfig {
        flat_support_classes: Vec::new(),
        ..config.clone()
    };
    assert!(!has(&sliver(true, &no_flat), "cup", Relation::On, "plate"));
    assert!(!has(&sliver(false, &config), "cup", Relation::On, "plate"));
}

/// From the side, a bottle standing right behind a can (LIBERO's ketchup behind its soup can):
/// the can's round top hides the bottle's base, so the bottle's lowest pixels follow the can's
/// outline, higher in the middle than at the sides, a few pixels into the can's box. Not on
/// the can. The same bottle standing on a book in front of the book's top face shows its own
/// base, lower in the middle: on it.
#[test]
fn a_bottle_cut_off_by_the_top_of_a_can_in_front_is_not_on_the_can() {
    let mut behind = Painter::new();
    let bottle = behind.object("bottle", "ketchup");
    let can = behind.object("can", "alphabet soup");
    behind.rect(bottle, 290, 250, 345, 400);
    behind.rect(can, 278, 395, 357, 440);
    behind.ellipse(can, 317.5, 395.0, 39.0, 20.0);
    let rel = induce(&[&behind], None, false);
    assert!(!has(&rel, "bottle", Relation::On, "can"), "{rel:#?}");

    let mut resting = Painter::new();
    let book = resting.object("book", "black book");
    let bottle = resting.object("bottle", "ketchup");
    resting.rect(book, 250, 360, 380, 430);
    resting.rect(bottle, 284, 250, 347, 390);
    resting.ellipse(bottle, 315.5, 390.0, 31.5, 8.0);
    let rel = induce(&[&resting], None, false);
    assert!(has(&rel, "bottle", Relation::On, "book"), "{rel:#?}");
}
