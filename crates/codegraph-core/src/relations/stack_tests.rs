//! In 3D, a container nested in a container of its own class is a stack (`on`), anything
//! else nested in a container is `in` it; in an enclosure (a cabinet, a shelf) only what is
//! below its top as a whole.

use super::*;
use crate::geometry::{CameraIntrinsics, CameraModel, DepthMap};
use std::sync::Arc;

const W: u32 = 320;
const H: u32 = 240;

/// A camera 1 m above the table looking straight down; the table at z = 0.
fn camera() -> CameraModel {
    CameraModel {
        intrinsics: CameraIntrinsics {
            width: W,
            height: H,
            fx: 500.0,
            fy: 500.0,
            cx: 160.0,
            cy: 120.0,
        },
        world_from_camera: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, -1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, 1.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
    }
}

fn radius(x: u32, y: u32) -> f32 {
    (x as f32 + 0.5 - 160.0).hypot(y as f32 + 0.5 - 120.0)
}

/// The lower object's rim seen as a ring (50-60 px, 7 cm up) around the upper one (a disc of
/// 50 px, 6 cm up, its base inside the lower one): `upper` in or on `lower` by class.
fn nested(upper: &str, lower: &str) -> SceneRelations {
    nested_at(upper, lower, &|_, _| 0.06, &|_, _| 0.07)
}

/// [`nested`] with the upper object's surface at `upper_z(x, y)` and the ring's at
/// `lower_z(x, y)`, metres above the table.
fn nested_at(
    upper: &str,
    lower: &str,
    upper_z: &dyn Fn(u32, u32) -> f32,
    lower_z: &dyn Fn(u32, u32) -> f32,
) -> SceneRelations {
    let ring = Mask::from_fn(W, H, |x, y| (50.0..60.0).contains(&radius(x, y)));
    let disc = Mask::from_fn(W, H, |x, y| radius(x, y) < 50.0);
    let (ring, disc) = (
        ring.unwrap_or_else(|e| panic!("{e}")),
        disc.unwrap_or_else(|e| panic!("{e}")),
    );
    let metres: Vec<f32> = (0..H)
        .flat_map(|y| (0..W).map(move |x| (x, y)))
        .map(|(x, y)| match radius(x, y) {
            r if r < 50.0 => 1.0 - upper_z(x, y),
            r if r < 60.0 => 1.0 - lower_z(x, y),
            _ => 1.0,
        })
        .collect();
    let geometry = ViewGeometry {
        camera: Some(camera()),
        depth: Some(Arc::new(
            DepthMap::from_metres(W, H, metres).unwrap_or_else(|e| panic!("{e}")),
        )),
        ..ViewGeometry::default()
    };
    let (a, b, view) = (
        ObjectId::new("upper"),
        ObjectId::new("lower"),
        ViewId::new("top"),
    );
    let scene = ViewScene {
        view: &view,
        objects: vec![
            SceneObject {
                id: &a,
                class: upper,
                mask: &disc,
            },
            SceneObject {
                id: &b,
                class: lower,
                mask: &ring,
            },
        ],
        gripper: None,
        geometry: Some(&geometry),
        seen: None,
    };
    induce_relations(&[scene], false, &RelationConfig::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn has(rel: &SceneRelations, r: Relation) -> bool {
    rel.edges
        .iter()
        .any(|e| e.src.as_str() == "upper" && e.rel == r && e.dst.as_str() == "lower")
}

#[test]
fn a_bowl_nested_in_a_bowl_is_stacked_on_it_and_a_cube_in_a_bowl_is_in_it() {
    let stack = nested("black bowl", "akita black bowl");
    assert!(
        has(&stack, Relation::On) && !has(&stack, Relation::In),
        "{stack:#?}"
    );
    let contents = nested("cube", "bowl");
    assert!(
        has(&contents, Relation::In) && !has(&contents, Relation::On),
        "{contents:#?}"
    );
}

#[test]
fn in_an_enclosure_is_what_lies_below_its_top_and_on_it_what_stands_on_its_top() {
    // A cabinet seen from its 30 cm top (the ring's inner half) down its sides to 22 cm (the
    // outer half; a view's points more than `MAX_DEPTH_SPREAD_M` from its median depth are
    // dropped).
    let cabinet = |x: u32, y: u32| if radius(x, y) < 55.0 { 0.30 } else { 0.22 };
    // A drawer's contents, 6 cm under the cabinet's top: in it.
    let drawer = nested_at("bowl", "wooden cabinet", &|_, _| 0.24, &cabinet);
    assert!(
        has(&drawer, Relation::In) && !has(&drawer, Relation::On),
        "{drawer:#?}"
    );
    // A flat box lying on the top, depth noise putting half its points 5 mm under it: its
    // middle is above the top, so not in.
    let noisy = |x: u32, y: u32| {
        if (x + y).is_multiple_of(2) {
            0.295
        } else {
            0.315
        }
    };
    let on_top = nested_at("butter", "wooden cabinet", &noisy, &cabinet);
    assert!(!has(&on_top, Relation::In), "{on_top:#?}");
    // The same as a plain support (not an enclosure class): never in.
    let plain = nested_at("bowl", "table", &|_, _| 0.24, &cabinet);
    assert!(!has(&plain, Relation::In), "{plain:#?}");
}

#[test]
fn a_fixture_rests_on_no_movable_object() {
    // The geometry that puts a cube in a pan says nothing of a stove and a pan.
    let cube = nested("cube", "pan");
    assert!(has(&cube, Relation::In), "{cube:#?}");
    let stove = nested("flat stove", "pan");
    assert!(
        !has(&stove, Relation::In) && !has(&stove, Relation::On),
        "{stove:#?}"
    );
    // Labels are read by their last word.
    let config = RelationConfig::default();
    assert!(config.is_fixture("wooden cabinet") && config.is_fixture("flat stove"));
    assert!(!config.is_fixture("frying pan"));
}
