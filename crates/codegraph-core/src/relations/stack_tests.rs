//! In 3D, a container nested in a container of its own class is a stack (`on`), anything
//! else nested in a container is `in` it.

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
    let ring = Mask::from_fn(W, H, |x, y| (50.0..60.0).contains(&radius(x, y)));
    let disc = Mask::from_fn(W, H, |x, y| radius(x, y) < 50.0);
    let (ring, disc) = (
        ring.unwrap_or_else(|e| panic!("{e}")),
        disc.unwrap_or_else(|e| panic!("{e}")),
    );
    let metres: Vec<f32> = (0..H)
        .flat_map(|y| (0..W).map(move |x| (x, y)))
        .map(|(x, y)| match radius(x, y) {
            r if r < 50.0 => 0.94,
            r if r < 60.0 => 0.93,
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
