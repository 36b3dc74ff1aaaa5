//! Hand-made scenes for each relation. Scenes are painted back to front into an instance-id
//! buffer (as a renderer or segmenter would deliver them), so nearer objects occlude farther ones.

use super::*;
use crate::mask::{PixelBox, PixelPoint};

pub(super) const W: u32 = 640;
pub(super) const H: u32 = 480;

pub(super) struct Painter {
    ids: Vec<u32>,
    names: Vec<(u32, ObjectId, &'static str)>,
}

impl Painter {
    pub(super) fn new() -> Self {
        Self {
            ids: vec![0; (W * H) as usize],
            names: Vec::new(),
        }
    }

    pub(super) fn object(&mut self, name: &str, class: &'static str) -> u32 {
        let id = self.names.len() as u32 + 1;
        self.names.push((id, ObjectId::new(name), class));
        id
    }

    fn paint(&mut self, id: u32, shape: &Mask) {
        shape
            .paint_instance_id(&mut self.ids, id)
            .unwrap_or_else(|e| panic!("{e}"));
    }

    pub(super) fn rect(&mut self, id: u32, x0: u32, y0: u32, x1: u32, y1: u32) {
        let mut m = Mask::new(W, H).unwrap_or_else(|e| panic!("{e}"));
        m.fill_box(PixelBox::new(x0, y0, x1, y1));
        self.paint(id, &m);
    }

    pub(super) fn ellipse(&mut self, id: u32, cx: f32, cy: f32, rx: f32, ry: f32) {
        let mut m = Mask::new(W, H).unwrap_or_else(|e| panic!("{e}"));
        m.fill_ellipse(PixelPoint::new(cx, cy), rx, ry);
        self.paint(id, &m);
    }

    pub(super) fn masks(&self) -> Vec<(ObjectId, &'static str, Mask)> {
        let split = Mask::split_instance_ids(&self.ids, W, H).unwrap_or_else(|e| panic!("{e}"));
        self.names
            .iter()
            .filter_map(|(id, name, class)| {
                split.get(id).map(|m| (name.clone(), *class, m.clone()))
            })
            .collect()
    }
}

pub(super) fn induce(views: &[&Painter], gripper: Option<&Mask>, closed: bool) -> SceneRelations {
    induce_with(views, gripper, closed, &RelationConfig::default())
}

pub(super) fn induce_with(
    views: &[&Painter],
    gripper: Option<&Mask>,
    closed: bool,
    config: &RelationConfig,
) -> SceneRelations {
    let view_ids: Vec<ViewId> = (0..views.len())
        .map(|i| ViewId::new(format!("view{i}")))
        .collect();
    let masks: Vec<_> = views.iter().map(|p| p.masks()).collect();
    let scenes: Vec<ViewScene<'_>> = masks
        .iter()
        .zip(&view_ids)
        .map(|(objects, view)| ViewScene {
            view,
            objects: objects
                .iter()
                .map(|(id, class, mask)| SceneObject { id, class, mask })
                .collect(),
            gripper,
            geometry: None,
            seen: None,
        })
        .collect();
    induce_relations(&scenes, closed, config).unwrap_or_else(|e| panic!("{e}"))
}

/// Induces over views with per-view geometry (no gripper).
fn induce_geometry(views: &[(&Painter, Option<&ViewGeometry>)]) -> SceneRelations {
    let view_ids: Vec<ViewId> = (0..views.len())
        .map(|i| ViewId::new(format!("view{i}")))
        .collect();
    let masks: Vec<_> = views.iter().map(|(p, _)| p.masks()).collect();
    let scenes: Vec<ViewScene<'_>> = masks
        .iter()
        .zip(&view_ids)
        .zip(views)
        .map(|((objects, view), (_, geometry))| ViewScene {
            view,
            objects: objects
                .iter()
                .map(|(id, class, mask)| SceneObject { id, class, mask })
                .collect(),
            gripper: None,
            geometry: *geometry,
            seen: None,
        })
        .collect();
    induce_relations(&scenes, false, &RelationConfig::default()).unwrap_or_else(|e| panic!("{e}"))
}

pub(super) fn has(rel: &SceneRelations, src: &str, r: Relation, dst: &str) -> bool {
    rel.edges.contains(&Edge::new(src, r, dst))
}

/// Side view: a flat plate (ellipse) with a cube standing on it, in front of the plate's back rim.
fn cube_on_plate_side() -> Painter {
    let mut p = Painter::new();
    let plate = p.object("plate", "plate");
    let cube = p.object("cube", "cube");
    p.ellipse(plate, 320.0, 320.0, 90.0, 22.0);
    p.rect(cube, 305, 290, 335, 325);
    p
}

#[test]
fn cube_on_plate_from_the_side() {
    let rel = induce(&[&cube_on_plate_side()], None, false);
    assert!(has(&rel, "cube", Relation::On, "plate"), "{rel:#?}");
    assert!(!has(&rel, "plate", Relation::On, "cube"));
    assert!(
        !has(&rel, "cube", Relation::In, "plate"),
        "a plate is no container"
    );
    assert!(
        !has(&rel, "cube", Relation::Near, "plate"),
        "supported pairs are not also near"
    );
}

#[test]
fn cube_on_plate_from_above() {
    let mut p = Painter::new();
    let plate = p.object("plate", "plate");
    let cube = p.object("cube", "cube");
    p.ellipse(plate, 320.0, 240.0, 80.0, 80.0);
    p.rect(cube, 300, 220, 340, 260);
    let rel = induce(&[&p], None, false);
    assert_eq!(
        rel.edges,
        vec![Edge::new("cube", Relation::On, "plate")],
        "{rel:#?}"
    );
}

/// Top view into a cup: the cup's rim and floor surround the cube.
fn cube_in_cup_above() -> Painter {
    let mut p = Painter::new();
    let cup = p.object("cup", "cup");
    let cube = p.object("cube", "cube");
    p.ellipse(cup, 200.0, 200.0, 50.0, 50.0);
    p.rect(cube, 188, 188, 212, 212);
    p
}

#[test]
fn cube_in_cup_from_above() {
    let rel = induce(&[&cube_in_cup_above()], None, false);
    assert_eq!(
        rel.edges,
        vec![Edge::new("cube", Relation::In, "cup")],
        "{rel:#?}"
    );
}

#[test]
fn cube_in_cup_seen_through_the_opening_from_the_side() {
    // Oblique side view: cup body (box) topped by its elliptic opening; the cube shows through
    // the opening only, so its mask is enclosed by the cup's convex extent, not by its pixels.
    let mut p = Painter::new();
    let cup = p.object("cup", "cup");
    let cube = p.object("cube", "cube");
    p.rect(cup, 270, 200, 370, 300);
    p.ellipse(cup, 320.0, 200.0, 50.0, 14.0);
    p.rect(cube, 308, 193, 332, 204);
    let masks = p.masks();
    let cube_mask = &masks[1].2;
    assert_eq!(cube_mask.containment_in(&masks[0].2).ok(), Some(0.0));
    let rel = induce(&[&p], None, false);
    assert!(has(&rel, "cube", Relation::In, "cup"), "{rel:#?}");
    assert!(
        !has(&rel, "cube", Relation::On, "cup"),
        "in outranks on for one pair"
    );
}

#[test]
fn hidden_cube_does_not_vote_and_top_view_decides() {
    // Side view: the cube is inside, invisible; only the cup is segmented.
    let mut side = Painter::new();
    let cup = side.object("cup", "cup");
    side.object("cube", "cube");
    side.rect(cup, 270, 200, 370, 300);
    let rel = induce(&[&side, &cube_in_cup_above()], None, false);
    assert_eq!(
        rel.edges,
        vec![Edge::new("cube", Relation::In, "cup")],
        "{rel:#?}"
    );
    let ev = rel
        .evidence
        .iter()
        .find(|e| e.edge.rel == Relation::In)
        .unwrap_or_else(|| panic!());
    assert_eq!((ev.yes_views, ev.no_views), (1, 0));
}

#[test]
fn cup_stacked_on_cup() {
    // Side view of two cylinders: the top cup's elliptic bottom hides the lower cup's rim, whose
    // ends still show beside it, above the top cup's lowest pixels.
    let mut p = Painter::new();
    let red = p.object("red_cup", "cup");
    let blue = p.object("blue_cup", "cup");
    p.rect(red, 280, 300, 360, 390);
    p.ellipse(red, 320.0, 390.0, 40.0, 10.0);
    p.ellipse(red, 320.0, 300.0, 40.0, 10.0);
    p.rect(blue, 282, 215, 358, 300);
    p.ellipse(blue, 320.0, 300.0, 38.0, 10.0);
    p.ellipse(blue, 320.0, 215.0, 38.0, 10.0);
    let rel = induce(&[&p], None, false);
    assert_eq!(
        rel.edges,
        vec![Edge::new("blue_cup", Relation::On, "red_cup")],
        "{rel:#?}"
    );
}

#[test]
fn a_box_behind_a_cabinet_is_not_on_it() {
    // Oblique view: a rack stands behind a wider cabinet; the cabinet's top edge cuts the rack,
    // so the rack's visible bottom is the cabinet's top. That view abstains; a top-down view
    // shows them apart and decides.
    let mut side = Painter::new();
    let rack = side.object("rack", "rack");
    let cabinet = side.object("cabinet", "cabinet");
    side.rect(rack, 300, 100, 360, 260);
    side.rect(cabinet, 240, 200, 420, 400);
    let ev = |rel: &SceneRelations| {
        rel.evidence
            .iter()
            .find(|e| e.edge == Edge::new("rack", Relation::On, "cabinet"))
            .map(|e| (e.yes_views, e.no_views, e.abstain_views))
    };
    let alone = induce(&[&side], None, false);
    assert!(!has(&alone, "rack", Relation::On, "cabinet"), "{alone:#?}");
    let mut above = Painter::new();
    let rack = above.object("rack", "rack");
    let cabinet = above.object("cabinet", "cabinet");
    above.rect(rack, 300, 60, 360, 100);
    above.rect(cabinet, 240, 100, 420, 200);
    let top = ViewGeometry {
        top_down: Some(true),
        ..ViewGeometry::default()
    };
    let both = induce_geometry(&[(&side, None), (&above, Some(&top))]);
    assert!(!has(&both, "rack", Relation::On, "cabinet"), "{both:#?}");
    assert_eq!(
        ev(&both).map(|(yes, _, _)| yes),
        Some(0),
        "no view votes yes"
    );
    // The same picture with the rack standing on the cabinet's visible top face votes yes.
    let mut on = Painter::new();
    let rack = on.object("rack", "rack");
    let cabinet = on.object("cabinet", "cabinet");
    on.rect(cabinet, 240, 200, 420, 400);
    on.rect(rack, 300, 100, 360, 240);
    let rel = induce(&[&on], None, false);
    assert!(has(&rel, "rack", Relation::On, "cabinet"), "{rel:#?}");
}

#[test]
fn a_can_in_front_of_a_carton_is_not_on_it() {
    // The can stands on the table in front of the carton: it touches it in the image and is
    // higher (centroid), but its bottom edge is below the carton's.
    let mut p = Painter::new();
    let carton = p.object("carton", "carton");
    let can = p.object("can", "can");
    p.rect(carton, 200, 150, 400, 300);
    p.rect(can, 280, 120, 330, 310);
    let rel = induce(&[&p], None, false);
    assert!(!has(&rel, "can", Relation::On, "carton"), "{rel:#?}");
}

#[test]
fn top_down_views_never_read_image_up_as_above() {
    // From above, a plate overlapping a bowl's far side is "higher in the image" and touches
    // it; read as a side view that is support evidence, from above it is not.
    let mut p = Painter::new();
    let bowl = p.object("bowl", "bowl");
    let plate = p.object("plate", "plate");
    p.ellipse(bowl, 320.0, 300.0, 60.0, 60.0);
    p.ellipse(plate, 320.0, 225.0, 52.0, 52.0);
    let vote = |rel: &SceneRelations| {
        rel.evidence
            .iter()
            .find(|e| e.edge == Edge::new("plate", Relation::On, "bowl"))
            .map(|e| (e.yes_views, e.no_views, e.abstain_views))
    };
    let side = ViewGeometry {
        top_down: Some(false),
        ..ViewGeometry::default()
    };
    let rel = induce_geometry(&[(&p, Some(&side))]);
    assert!(has(&rel, "plate", Relation::On, "bowl"), "{rel:#?}");
    let top = ViewGeometry {
        top_down: Some(true),
        ..ViewGeometry::default()
    };
    let rel = induce_geometry(&[(&p, Some(&top))]);
    assert!(!has(&rel, "plate", Relation::On, "bowl"), "{rel:#?}");
    assert_eq!(vote(&rel), None, "no yes-vote at all");
    // A cube inside the plate's outline from above is still on it.
    let mut q = Painter::new();
    let plate = q.object("plate", "plate");
    let cube = q.object("cube", "cube");
    q.ellipse(plate, 320.0, 240.0, 80.0, 80.0);
    q.rect(cube, 300, 220, 340, 260);
    let rel = induce_geometry(&[(&q, Some(&top))]);
    assert!(has(&rel, "cube", Relation::On, "plate"), "{rel:#?}");
}

#[test]
fn a_cup_covering_another_from_above_is_not_in_it() {
    let mut p = Painter::new();
    let red = p.object("red_cup", "cup");
    let blue = p.object("blue_cup", "cup");
    p.ellipse(red, 320.0, 240.0, 42.0, 42.0);
    p.ellipse(blue, 320.0, 240.0, 40.0, 40.0);
    let rel = induce(&[&p], None, false);
    assert!(!has(&rel, "blue_cup", Relation::In, "red_cup"), "{rel:#?}");
}

#[test]
fn near_versus_far() {
    let mut p = Painter::new();
    let a = p.object("a", "cube");
    let b = p.object("b", "cube");
    let c = p.object("c", "cube");
    p.rect(a, 100, 300, 130, 330);
    p.rect(b, 160, 300, 190, 330);
    p.rect(c, 560, 80, 590, 110);
    let rel = induce(&[&p], None, false);
    assert_eq!(
        rel.edges,
        vec![
            Edge::new("a", Relation::Near, "b"),
            Edge::new("b", Relation::Near, "a")
        ],
        "{rel:#?}"
    );
}

#[test]
fn holding_needs_a_closed_gripper_touching_the_object() {
    let mut p = Painter::new();
    let plate = p.object("plate", "plate");
    let cube = p.object("cube", "cube");
    p.ellipse(plate, 320.0, 320.0, 90.0, 22.0);
    p.rect(cube, 305, 290, 335, 325);
    // Two fingers on either side of the cube.
    let mut gripper = Mask::new(W, H).unwrap_or_else(|e| panic!("{e}"));
    gripper.fill_box(PixelBox::new(296, 270, 304, 320));
    gripper.fill_box(PixelBox::new(336, 270, 344, 320));
    let closed = induce(&[&p], Some(&gripper), true);
    assert_eq!(closed.holding, Some(ObjectId::new("cube")), "{closed:#?}");
    assert!(
        !has(&closed, "cube", Relation::On, "plate"),
        "a held object has no support"
    );
    let open = induce(&[&p], Some(&gripper), false);
    assert_eq!(open.holding, None);
    assert!(has(&open, "cube", Relation::On, "plate"));
}

#[test]
fn the_held_object_is_the_one_between_the_fingers_not_a_support_behind_or_under_it() {
    let fingers = || {
        let mut gripper = Mask::new(W, H).unwrap_or_else(|e| panic!("{e}"));
        gripper.fill_box(PixelBox::new(296, 270, 304, 320));
        gripper.fill_box(PixelBox::new(336, 270, 344, 320));
        gripper
    };
    // A tall cup held between the fingers, a plate behind it showing only a strip between
    // them: every visible plate pixel is in the grasp region (the old fraction rule chose it).
    let mut p = Painter::new();
    let plate = p.object("plate", "plate");
    let cup = p.object("cup", "cup");
    p.rect(plate, 302, 300, 338, 320);
    p.rect(cup, 300, 200, 340, 316);
    let rel = induce(&[&p], Some(&fingers()), true);
    assert_eq!(rel.holding, Some(ObjectId::new("cup")), "{rel:#?}");
    // A small cube held over a big plate that spreads under the fingers.
    let mut p = Painter::new();
    let plate = p.object("plate", "plate");
    let cube = p.object("cube", "cube");
    p.rect(plate, 250, 295, 390, 330);
    p.rect(cube, 305, 290, 335, 318);
    let rel = induce(&[&p], Some(&fingers()), true);
    assert_eq!(rel.holding, Some(ObjectId::new("cube")), "{rel:#?}");
}

#[test]
fn holding_without_finger_masks_comes_from_the_wrist_view() {
    // The wrist camera looks down between the fingers: a held cube fills the lower centre.
    let mut p = Painter::new();
    let cube = p.object("cube", "cube");
    let cup = p.object("cup", "cup");
    p.rect(cube, 250, 260, 390, 480);
    p.rect(cup, 20, 300, 120, 420); // in view, outside the grasp region
    let masks = p.masks();
    let view = ViewId::new("wrist");
    let wrist = ViewGeometry {
        wrist: true,
        ..ViewGeometry::default()
    };
    let scene = |geometry| ViewScene {
        view: &view,
        objects: masks
            .iter()
            .map(|(id, class, mask)| SceneObject { id, class, mask })
            .collect(),
        gripper: None,
        geometry,
        seen: None,
    };
    let config = RelationConfig::default();
    let rel = |geometry, closed| {
        induce_relations(&[scene(geometry)], closed, &config).unwrap_or_else(|e| panic!("{e}"))
    };
    assert_eq!(rel(Some(&wrist), true).holding, Some(ObjectId::new("cube")));
    assert_eq!(
        rel(Some(&wrist), false).holding,
        None,
        "an open gripper holds nothing"
    );
    assert_eq!(
        rel(None, true).holding,
        None,
        "a view not on the gripper says nothing"
    );
    // Nothing between the fingers: nothing held.
    let mut empty = Painter::new();
    let cup = empty.object("cup", "cup");
    empty.rect(cup, 20, 300, 120, 420);
    let masks = empty.masks();
    let scene = ViewScene {
        view: &view,
        objects: masks
            .iter()
            .map(|(id, class, mask)| SceneObject { id, class, mask })
            .collect(),
        gripper: None,
        geometry: Some(&wrist),
        seen: None,
    };
    let rel = induce_relations(&[scene], true, &config).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rel.holding, None);
}

#[test]
fn a_strict_majority_of_voting_views_decides() {
    // View 0 shows the cube on the plate; view 1 shows them apart: a 1-1 tie does not hold.
    let mut apart = Painter::new();
    let plate = apart.object("plate", "plate");
    let cube = apart.object("cube", "cube");
    apart.ellipse(plate, 320.0, 320.0, 90.0, 22.0);
    apart.rect(cube, 40, 100, 70, 130);
    let rel = induce(&[&cube_on_plate_side(), &apart], None, false);
    assert!(!has(&rel, "cube", Relation::On, "plate"), "{rel:#?}");
    let rel = induce(
        &[&cube_on_plate_side(), &cube_on_plate_side(), &apart],
        None,
        false,
    );
    assert!(has(&rel, "cube", Relation::On, "plate"), "2 of 3: {rel:#?}");
    // An abstaining view does not count: yes + abstain holds.
    let mut behind = Painter::new();
    let plate = behind.object("plate", "plate");
    let cube = behind.object("cube", "cube");
    behind.rect(cube, 305, 260, 335, 300);
    behind.ellipse(plate, 320.0, 322.0, 90.0, 22.0);
    let rel = induce(&[&cube_on_plate_side(), &behind], None, false);
    let ev = rel
        .evidence
        .iter()
        .find(|e| e.edge == Edge::new("cube", Relation::On, "plate"));
    assert_eq!(
        ev.map(|e| (e.yes_views, e.no_views, e.abstain_views)),
        Some((1, 0, 1))
    );
    assert!(has(&rel, "cube", Relation::On, "plate"), "{rel:#?}");
}

#[test]
fn bad_input_is_a_typed_error() {
    let (a, b) = (ObjectId::new("a"), ObjectId::new("b"));
    let view = ViewId::new("v");
    let small = Mask::from_fn(10, 10, |x, _| x < 5).unwrap_or_else(|e| panic!("{e}"));
    let big = Mask::from_fn(10, 12, |x, _| x < 5).unwrap_or_else(|e| panic!("{e}"));
    let empty = Mask::new(10, 10).unwrap_or_else(|e| panic!("{e}"));
    let scene = |m1: &Mask, m2: &Mask| -> Result<SceneRelations> {
        let scene = ViewScene {
            view: &view,
            objects: vec![
                SceneObject {
                    id: &a,
                    class: "cube",
                    mask: m1,
                },
                SceneObject {
                    id: &b,
                    class: "cube",
                    mask: m2,
                },
            ],
            gripper: None,
            geometry: None,
            seen: None,
        };
        induce_relations(&[scene], false, &RelationConfig::default())
    };
    assert!(matches!(
        scene(&small, &big),
        Err(CoreError::MaskSizeMismatch { .. })
    ));
    let err = scene(&small, &empty).map(|_| ()).unwrap_err();
    assert!(
        matches!(err, CoreError::EmptyMask(_)) && err.to_string().contains("`b`"),
        "{err}"
    );

    let dup = ViewScene {
        view: &view,
        objects: vec![
            SceneObject {
                id: &a,
                class: "cube",
                mask: &small,
            },
            SceneObject {
                id: &a,
                class: "cube",
                mask: &small,
            },
        ],
        gripper: None,
        geometry: None,
        seen: None,
    };
    assert!(matches!(
        induce_relations(&[dup], false, &RelationConfig::default()),
        Err(CoreError::DuplicateObject(_))
    ));

    for config in [
        RelationConfig {
            near_max_distance: f32::NAN,
            ..RelationConfig::default()
        },
        RelationConfig {
            in_min_containment: -0.5,
            ..RelationConfig::default()
        },
        RelationConfig {
            on_min_contact: 3.0,
            ..RelationConfig::default()
        },
        RelationConfig {
            contact_tolerance_px: 0,
            ..RelationConfig::default()
        },
    ] {
        let err = config.validate().unwrap_err();
        assert!(matches!(err, CoreError::InvalidThreshold { .. }), "{err}");
        assert!(induce_relations(&[], false, &config).is_err());
    }
    let err = RelationConfig {
        near_max_distance: f32::NAN,
        ..RelationConfig::default()
    }
    .validate()
    .unwrap_err();
    assert!(err.to_string().contains("near_max_distance"), "{err}");
}

#[test]
fn container_and_support_classes_are_an_open_vocabulary() {
    let config = RelationConfig::default();
    for label in [
        "basket",
        "tray",
        "drawer",
        "caddy",
        "pan",
        "Bowl",
        "storage bin",
        "coffee mug",
        "crate",
        "plastic crate",
        "trash can",
        "wastebasket",
    ] {
        assert!(config.is_container(label), "{label}");
    }
    for label in ["plate", "cube", "orange juice", "table"] {
        assert!(!config.is_container(label), "{label}");
    }
    assert_eq!(
        config.class_of("plastic tote", &config.container_classes),
        Some("bin")
    );
    // Every class supports by default; a configured list restricts `on`.
    assert!(config.is_support("anything"));
    let only_plates = RelationConfig {
        support_classes: vec!["plate".into()],
        ..RelationConfig::default()
    };
    assert!(only_plates.is_support("dinner plate") && !only_plates.is_support("cube"));
}

/// The same scene with every object of class `from` labelled `to`.
fn relabel(p: &Painter, from: &str, to: &'static str) -> Painter {
    let mut out = Painter::new();
    out.ids.clone_from(&p.ids);
    out.names = p
        .names
        .iter()
        .map(|(id, name, class)| (*id, name.clone(), if *class == from { to } else { *class }))
        .collect();
    out
}

#[test]
fn a_cube_in_a_basket_and_the_support_list_decides_on() {
    let scene = cube_in_cup_above();
    let basket = relabel(&scene, "cup", "wicker basket");
    let r = induce(&[&basket], None, false);
    assert!(has(&r, "cube", Relation::In, "cup"), "{:?}", r.edges);
    // Not a container class: no `in`.
    let plant = relabel(&scene, "cup", "plant");
    let r = induce(&[&plant], None, false);
    assert!(!has(&r, "cube", Relation::In, "cup"), "{:?}", r.edges);
    // The support list: a cube on a plate only counts when plates may support.
    let side = cube_on_plate_side();
    let mut config = RelationConfig {
        support_classes: vec!["table".into()],
        ..RelationConfig::default()
    };
    let r = induce_with(&[&side], None, false, &config);
    assert!(!has(&r, "cube", Relation::On, "plate"), "{:?}", r.edges);
    config.support_classes.push("plate".into());
    let r = induce_with(&[&side], None, false, &config);
    assert!(has(&r, "cube", Relation::On, "plate"), "{:?}", r.edges);
}

#[test]
fn a_view_that_cuts_an_object_at_the_border_abstains() {
    // The second view sees the cup and the plate cut by its left border: part of a picture
    // is no evidence against the first view's clear yes.
    let mut cut = Painter::new();
    let plate = cut.object("plate", "plate");
    let cube = cut.object("cube", "cube");
    cut.ellipse(plate, 20.0, 320.0, 40.0, 22.0);
    cut.rect(cube, 0, 300, 30, 350);
    let rel = induce(&[&cube_on_plate_side(), &cut], None, false);
    let ev = rel
        .evidence
        .iter()
        .find(|e| e.edge == Edge::new("cube", Relation::On, "plate"))
        .map(|e| (e.yes_views, e.no_views, e.abstain_views));
    assert_eq!(ev, Some((1, 0, 1)), "{rel:#?}");
    assert!(has(&rel, "cube", Relation::On, "plate"));
}
