use super::*;
use crate::mask::{PixelBox, PixelPoint};
use proptest::prelude::*;

fn det(label: &str, x: u32, y: u32, embedding: Option<Vec<f32>>) -> Detection {
    let mut m = Mask::new(320, 240).unwrap();
    m.fill_box(PixelBox::new(x, y, x + 12, y + 12));
    Detection {
        embedding,
        ..Detection::new(label, m)
    }
}

fn view(name: &str, detections: Vec<Detection>) -> ViewDetections {
    ViewDetections {
        view: ViewId::new(name),
        detections,
        gripper: None,
        geometry: crate::ViewGeometry::default(),
    }
}

fn members(clusters: &[Cluster]) -> Vec<Vec<(usize, usize)>> {
    let mut out: Vec<Vec<(usize, usize)>> = clusters
        .iter()
        .map(|c| c.members.iter().map(|(&v, &d)| (v, d)).collect())
        .collect();
    out.sort();
    out
}

#[test]
fn semantic_matching_links_by_embedding_and_label() {
    let red = Some(vec![1.0, 0.0, 0.0]);
    let blue = Some(vec![0.0, 1.0, 0.1]);
    let a = view(
        "a",
        vec![
            det("cup", 10, 10, red.clone()),
            det("cup", 100, 10, blue.clone()),
        ],
    );
    // The other view sees them in swapped places and order: only embeddings can tell.
    let b = view(
        "b",
        vec![det("cup", 200, 200, blue), det("cup", 50, 150, red.clone())],
    );
    let clusters = associate_views(&[a, b], &AssociationConfig::default()).unwrap();
    assert_eq!(
        members(&clusters),
        vec![vec![(0, 0), (1, 1)], vec![(0, 1), (1, 0)]]
    );
    // A label mismatch is never linked, whatever the embedding.
    let a = view("a", vec![det("cup", 10, 10, red.clone())]);
    let b = view("b", vec![det("bowl", 10, 10, red)]);
    assert_eq!(
        associate_views(&[a, b], &AssociationConfig::default())
            .unwrap()
            .len(),
        2
    );
}

#[test]
fn geometric_matching_resolves_identical_objects_by_layout() {
    // Two distinct anchors with embeddings; two identical cubes without, left and right.
    let (p, q) = (Some(vec![1.0, 0.0]), Some(vec![0.0, 1.0]));
    let a = view(
        "a",
        vec![
            det("plate", 20, 100, p.clone()),
            det("plate", 280, 100, q.clone()),
            det("cube", 60, 100, None),
            det("cube", 240, 100, None),
        ],
    );
    // View b is mirrored and scaled: left/right swap, distances halve.
    let b = view(
        "b",
        vec![
            det("cube", 200, 50, None),
            det("cube", 120, 50, None),
            det("plate", 220, 50, p),
            det("plate", 100, 50, q),
        ],
    );
    let clusters = associate_views(&[a, b], &AssociationConfig::default()).unwrap();
    let m = members(&clusters);
    assert!(m.contains(&vec![(0, 2), (1, 0)]), "{m:?}");
    assert!(m.contains(&vec![(0, 3), (1, 1)]), "{m:?}");
    assert_eq!(m.len(), 4);
}

#[test]
fn views_with_different_subsets_and_a_single_view() {
    let e = |x: f32| Some(vec![x, 1.0 - x]);
    let a = view(
        "a",
        vec![det("cup", 10, 10, e(0.0)), det("cube", 40, 10, e(1.0))],
    );
    let b = view(
        "b",
        vec![det("cup", 10, 10, e(0.0)), det("plate", 90, 90, e(0.5))],
    );
    let clusters = associate_views(&[a.clone(), b], &AssociationConfig::default()).unwrap();
    assert_eq!(
        members(&clusters),
        vec![vec![(0, 0), (1, 0)], vec![(0, 1)], vec![(1, 1)]]
    );
    let single = associate_views(&[a], &AssociationConfig::default()).unwrap();
    assert_eq!(single.len(), 2);
    assert!(associate_views(&[], &AssociationConfig::default())
        .unwrap()
        .is_empty());
}

#[test]
fn bad_input_is_a_typed_error() {
    let empty = Detection::new("cup", Mask::new(10, 10).unwrap());
    let err =
        associate_views(&[view("a", vec![empty])], &AssociationConfig::default()).unwrap_err();
    assert!(matches!(err, CoreError::EmptyMask(_)), "{err}");
    let bad = AssociationConfig {
        tau_vis: f32::NAN,
        ..AssociationConfig::default()
    };
    assert!(matches!(
        associate_views(&[], &bad),
        Err(CoreError::InvalidThreshold { .. })
    ));
    assert_eq!(cosine_distance(Some(&[1.0, 0.0]), Some(&[1.0])), None);
    assert_eq!(cosine_distance(Some(&[0.0, 0.0]), Some(&[1.0, 0.0])), None);
}

prop_compose! {
    /// A scene of up to 6 objects at distinct places, seen by two views (the second shifted),
    /// each view missing some objects.
    fn scene()(n in 2usize..6, seed in prop::collection::vec((0u32..40, 0u32..18, any::<bool>(), any::<bool>(), 0u8..3), 6))
        -> (Vec<ViewDetections>, usize) {
        let mut a = Vec::new();
        let mut b = Vec::new();
        let labels = ["cup", "cube", "plate"];
        for (k, &(gx, gy, in_a, in_b, label)) in seed.iter().take(n).enumerate() {
            // Distinct columns per object, so no two objects coincide.
            let (x, y) = (k as u32 * 50 + gx, gy * 12);
            let embedding = Some(vec![k as f32, 1.0, (k * k) as f32 * 0.5]);
            let label = labels[label as usize];
            if in_a || !in_b { a.push(det(label, x, y, embedding.clone())); }
            if in_b { b.push(det(label, x / 2 + 10, y / 2 + 5, embedding)); }
        }
        (vec![view("a", a), view("b", b)], n)
    }
}

proptest! {
    #[test]
    fn association_is_invariant_to_detection_order((views, _n) in scene(), rot_a in 0usize..6, rot_b in 0usize..6) {
        let config = AssociationConfig::default();
        let base = associate_views(&views, &config).unwrap();
        let mut permuted = views.clone();
        let la = permuted[0].detections.len().max(1);
        let lb = permuted[1].detections.len().max(1);
        permuted[0].detections.rotate_left(rot_a % la);
        permuted[1].detections.rotate_left(rot_b % lb);
        permuted[1].detections.reverse();
        let again = associate_views(&permuted, &config).unwrap();
        // Map the permuted clusters back to original detection indices, then compare.
        let back = |v: usize, i: usize| {
            let len = views[v].detections.len();
            if v == 0 { (i + rot_a % la) % len } else { ((len - 1 - i) + rot_b % lb) % len }
        };
        let canon = |cs: &[Cluster], f: &dyn Fn(usize, usize) -> usize| {
            let mut out: Vec<Vec<(usize, usize)>> = cs.iter()
                .map(|c| c.members.iter().map(|(&v, &d)| (v, f(v, d))).collect())
                .collect();
            out.sort();
            out
        };
        prop_assert_eq!(canon(&base, &|_, d| d), canon(&again, &back));
        // Canonical order: the same sequence of clusters, not just the same set.
        let seq = |cs: &[Cluster], f: &dyn Fn(usize, usize) -> usize| -> Vec<Vec<(usize, usize)>> {
            cs.iter().map(|c| c.members.iter().map(|(&v, &d)| (v, f(v, d))).collect()).collect()
        };
        prop_assert_eq!(seq(&base, &|_, d| d), seq(&again, &back));
    }
}

#[test]
fn signature_normalizes_scale() {
    let anchors = [PixelPoint::new(0.0, 0.0), PixelPoint::new(10.0, 0.0)];
    let big = [PixelPoint::new(0.0, 0.0), PixelPoint::new(20.0, 0.0)];
    let s1 = signature(PixelPoint::new(2.0, 0.0), &anchors).unwrap();
    let s2 = signature(PixelPoint::new(4.0, 0.0), &big).unwrap();
    assert!(signature_distance(&s1, &s2) < 1e-9);
}

/// A camera at `eye` looking at `target` (image down is world `-up` projected), 320x240.
fn look_at(eye: [f64; 3], target: [f64; 3], up: [f64; 3]) -> crate::CameraModel {
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let unit = |a: [f64; 3]| {
        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        a.map(|v| v / n)
    };
    let z = unit(sub(target, eye));
    let x = unit(cross(z, up));
    let y = cross(z, x);
    crate::CameraModel {
        intrinsics: crate::CameraIntrinsics {
            width: 320,
            height: 240,
            fx: 280.0,
            fy: 280.0,
            cx: 160.0,
            cy: 120.0,
        },
        world_from_camera: [
            [x[0], y[0], z[0], eye[0]],
            [x[1], y[1], z[1], eye[1]],
            [x[2], y[2], z[2], eye[2]],
            [0.0, 0.0, 0.0, 1.0],
        ],
    }
}

/// A 10x10 detection around where `camera` sees world point `p`.
fn seen(label: &str, camera: &crate::CameraModel, p: [f64; 3]) -> Detection {
    let (u, v) = camera.project(p).unwrap_or_else(|| panic!("behind"));
    let mut d = det(
        label,
        (u as u32).saturating_sub(5),
        (v as u32).saturating_sub(5),
        Some(vec![1.0, 0.5, 0.2]),
    );
    d.embedding = Some(vec![1.0, 0.5, 0.2]);
    d
}

/// Two identical plates and two identical bowls (same label, same embedding) in two views whose
/// detection orders disagree; `extra` adds two distinct anchors (a cup and a cube).
fn identical_scene(cameras: bool, extra: bool) -> (Vec<ViewDetections>, Vec<&'static str>) {
    let top = look_at([0.62, 0.0, 0.9], [0.62, 0.0, 0.0], [1.0, 0.0, 0.0]);
    let side = look_at([-0.1, -0.7, 0.6], [0.62, 0.0, 0.0], [0.0, 0.0, 1.0]);
    let mut objects: Vec<(&'static str, &'static str, [f64; 3])> = vec![
        ("plate", "plate A", [0.55, -0.12, 0.0]),
        ("plate", "plate B", [0.55, 0.12, 0.0]),
        ("bowl", "bowl A", [0.72, -0.1, 0.02]),
        ("bowl", "bowl B", [0.72, 0.1, 0.02]),
    ];
    if extra {
        objects.push(("cup", "cup", [0.62, 0.0, 0.05]));
        objects.push(("cube", "cube", [0.45, 0.2, 0.02]));
    }
    let make = |name: &str, camera: crate::CameraModel, reverse: bool| {
        let mut order: Vec<usize> = (0..objects.len()).collect();
        if reverse {
            order.reverse();
        }
        let mut v = view(
            name,
            order
                .iter()
                .map(|&i| seen(objects[i].0, &camera, objects[i].2))
                .collect(),
        );
        if cameras {
            v.geometry.camera = Some(camera);
        }
        (v, order)
    };
    let (a, order_a) = make("top", top, false);
    let (b, order_b) = make("side", side, true);
    // Name of each detection, per view, for the check.
    let names: Vec<&'static str> = order_a
        .iter()
        .map(|&i| objects[i].1)
        .chain(order_b.iter().map(|&i| objects[i].1))
        .collect();
    (vec![a, b], names)
}

/// Checks no cluster holds two objects; with `paired`, also that each holds both views.
fn every_cluster_is_one_object(
    views: &[ViewDetections],
    names: &[&str],
    paired: bool,
) -> Result<(), String> {
    let clusters =
        associate_views(views, &AssociationConfig::default()).map_err(|e| e.to_string())?;
    let first_view = views[0].detections.len();
    for c in &clusters {
        let seen: std::collections::BTreeSet<&str> = c
            .members
            .iter()
            .map(|(&v, &d)| names[if v == 0 { d } else { first_view + d }])
            .collect();
        if seen.len() != 1 || (paired && c.members.len() != 2) {
            return Err(format!("cluster {:?} holds {seen:?}", c.members));
        }
    }
    Ok(())
}

#[test]
fn identical_objects_stay_apart_with_cameras_or_anchors() {
    // Calibrated views: the rays through the centroids decide, no anchor needed; every object
    // is one cluster seen in both views.
    let (views, names) = identical_scene(true, false);
    every_cluster_is_one_object(&views, &names, true).unwrap_or_else(|e| panic!("{e}"));
    // No cameras, two distinct anchors, a top-down and an oblique view: the signatures are
    // distorted by perspective; what matters is that no cluster mixes two objects.
    let (views, names) = identical_scene(false, true);
    every_cluster_is_one_object(&views, &names, false).unwrap_or_else(|e| panic!("{e}"));
}

/// No cameras, a top-down and an oblique view, and five distinct objects on the table that
/// the embedding links (anchors): the anchors' plane homography maps each identical plate and
/// bowl onto its own detection in the other view, so all are linked, none swapped (distance
/// signatures, distorted by perspective, left such pairs unlinked).
#[test]
fn anchors_on_the_table_link_identical_objects_through_a_homography() {
    let top = look_at([0.62, 0.0, 0.9], [0.62, 0.0, 0.0], [1.0, 0.0, 0.0]);
    let side = look_at([-0.1, -0.7, 0.6], [0.62, 0.0, 0.0], [0.0, 0.0, 1.0]);
    let objects: Vec<(&str, &str, [f64; 3], [f32; 3])> = vec![
        ("plate", "plate A", [0.55, -0.12, 0.0], [1.0, 0.5, 0.2]),
        ("plate", "plate B", [0.55, 0.12, 0.0], [1.0, 0.5, 0.2]),
        ("bowl", "bowl A", [0.72, -0.1, 0.01], [0.2, 0.5, 1.0]),
        ("bowl", "bowl B", [0.72, 0.1, 0.01], [0.2, 0.5, 1.0]),
        ("cube", "red cube", [0.45, 0.2, 0.01], [1.0, 0.0, 0.0]),
        ("cube", "green cube", [0.8, 0.2, 0.01], [0.0, 1.0, 0.0]),
        ("cube", "blue cube", [0.45, -0.22, 0.01], [0.0, 0.0, 1.0]),
        ("cube", "yellow cube", [0.82, -0.18, 0.01], [1.0, 1.0, 0.0]),
        ("cube", "magenta cube", [0.63, 0.0, 0.01], [1.0, 0.0, 1.0]),
    ];
    let make = |name: &str, camera: &crate::CameraModel, reverse: bool| {
        let mut order: Vec<usize> = (0..objects.len()).collect();
        if reverse {
            order.reverse();
        }
        let dets = order
            .iter()
            .map(|&i| {
                let mut d = seen(objects[i].0, camera, objects[i].2);
                d.embedding = Some(objects[i].3.to_vec());
                d
            })
            .collect();
        (view(name, dets), order)
    };
    let (a, order_a) = make("top", &top, false);
    let (b, order_b) = make("side", &side, true);
    let names: Vec<&str> = order_a
        .iter()
        .chain(&order_b)
        .map(|&i| objects[i].1)
        .collect();
    every_cluster_is_one_object(&[a, b], &names, true).unwrap_or_else(|e| panic!("{e}"));
}

/// `camera`'s view of an upright cylinder (a cup, or a plate when flat) standing at `base`:
/// its side and top, sampled densely and projected, as a mask.
fn cylinder(
    label: &str,
    camera: &crate::CameraModel,
    base: [f64; 2],
    radius_m: f64,
    height_m: f64,
) -> Detection {
    let mut mask = Mask::new(320, 240).unwrap();
    let mut put = |p: [f64; 3]| {
        if let Some((u, v)) = camera.project(p) {
            if (0.0..320.0).contains(&u) && (0.0..240.0).contains(&v) {
                mask.set(u as u32, v as u32, true).unwrap();
            }
        }
    };
    for i in 0..720 {
        let a = f64::from(i) / 720.0 * std::f64::consts::TAU;
        for k in 0..=60 {
            let f = f64::from(k) / 60.0;
            // The side, and the top disc (rings).
            put([
                base[0] + radius_m * a.cos(),
                base[1] + radius_m * a.sin(),
                height_m * f,
            ]);
            put([
                base[0] + f * radius_m * a.cos(),
                base[1] + f * radius_m * a.sin(),
                height_m,
            ]);
        }
    }
    Detection::new(label, mask)
}

/// An upright cylinder: label, colour, name, base centre (m), radius (m), height (m).
type Upright = (&'static str, &'static str, &'static str, [f64; 2], f64, f64);

/// No cameras; an oblique view and a top-down wrist view; three distinct plates (the only
/// anchors, too few for a homography of their own) and two pairs of identical tall cups. The
/// cups' centroids sit off the table plane by different amounts in the two views; their
/// footprints do not, and the one plane map that the anchors and the right pairing of the cups
/// agree on links every cup to itself.
#[test]
fn identical_tall_objects_are_paired_by_the_plane_their_footprints_and_the_anchors_share() {
    let top = look_at([0.62, 0.0, 0.65], [0.62, 0.0, 0.0], [1.0, 0.0, 0.0]);
    let side = look_at([-0.1, -0.5, 0.6], [0.62, 0.0, 0.0], [0.0, 0.0, 1.0]);
    let objects: Vec<Upright> = vec![
        ("plate", "green", "green plate", [0.5, -0.15], 0.08, 0.015),
        ("plate", "white", "white plate", [0.55, 0.15], 0.08, 0.015),
        ("plate", "yellow", "yellow plate", [0.75, 0.02], 0.08, 0.015),
        ("cup", "black", "black cup A", [0.5, -0.15], 0.04, 0.12),
        ("cup", "black", "black cup B", [0.66, -0.2], 0.04, 0.12),
        ("cup", "blue", "blue cup A", [0.55, 0.15], 0.04, 0.12),
        ("cup", "blue", "blue cup B", [0.72, 0.2], 0.04, 0.12),
    ];
    let make = |name: &str, camera: &crate::CameraModel, wrist: bool, reverse: bool| {
        let mut order: Vec<usize> = (0..objects.len()).collect();
        if reverse {
            order.reverse();
        }
        let dets = order
            .iter()
            .map(|&i| {
                let (label, colour, _, base, r, h) = objects[i];
                let mut d = cylinder(label, camera, base, r, h);
                d.attributes.insert("color".into(), colour.into());
                // A crop embedding: its colour (identical cups look alike).
                d.embedding = Some(match colour {
                    "green" => vec![0.1, 1.0, 0.1],
                    "white" => vec![1.0, 1.0, 1.0],
                    "yellow" => vec![1.0, 1.0, 0.1],
                    "black" => vec![0.1, 0.1, 0.2],
                    _ => vec![0.1, 0.1, 1.0],
                });
                d
            })
            .collect();
        let mut v = view(name, dets);
        v.geometry.wrist = wrist;
        (v, order)
    };
    let (a, order_a) = make("side", &side, false, false);
    let (b, order_b) = make("wrist", &top, true, true);
    let names: Vec<&str> = order_a
        .iter()
        .chain(&order_b)
        .map(|&i| objects[i].2)
        .collect();
    every_cluster_is_one_object(&[a, b], &names, true).unwrap_or_else(|e| panic!("{e}"));
}
