//! Identical objects seen by calibrated views: a moving wrist camera that comes over one of
//! two identical cups grounds it on the node the shoulder camera sees there, and a match that
//! disagrees with another calibrated view is refused.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use super::matching::{match_views, Predicted};
use super::*;
use crate::association::{metric, summarize};
use crate::geometry::{CameraIntrinsics, CameraModel, ViewGeometry};
use crate::mask::{Mask, PixelBox};
use std::borrow::Cow;

const W: u32 = 320;
const H: u32 = 240;

fn intrinsics() -> CameraIntrinsics {
    CameraIntrinsics {
        width: W,
        height: H,
        fx: 300.0,
        fy: 300.0,
        cx: 160.0,
        cy: 120.0,
    }
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    a.map(|x| x / n)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// A camera at `eye` looking at `target` (x right, y down, z forward; world z up).
fn look_at(eye: [f64; 3], target: [f64; 3]) -> CameraModel {
    let f = normalize([target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]]);
    let r = normalize(cross(f, [0.0, 0.0, 1.0]));
    let d = cross(f, r);
    CameraModel {
        intrinsics: intrinsics(),
        world_from_camera: [
            [r[0], d[0], f[0], eye[0]],
            [r[1], d[1], f[1], eye[1]],
            [r[2], d[2], f[2], eye[2]],
            [0.0, 0.0, 0.0, 1.0],
        ],
    }
}

/// A camera at `eye` looking straight down (image x = world x, image y = world -y).
fn down(eye: [f64; 3]) -> CameraModel {
    CameraModel {
        intrinsics: intrinsics(),
        world_from_camera: [
            [1.0, 0.0, 0.0, eye[0]],
            [0.0, -1.0, 0.0, eye[1]],
            [0.0, 0.0, -1.0, eye[2]],
            [0.0, 0.0, 0.0, 1.0],
        ],
    }
}

fn shoulder() -> CameraModel {
    look_at([0.0, 0.0, 0.6], [0.6, 0.33, 0.0])
}

/// Two identical black cups, 16 cm apart (their centres, world frame).
const CUPS: [[f64; 3]; 2] = [[0.6, 0.25, 0.04], [0.6, 0.41, 0.04]];

/// A black cup's detection in `camera`: a box around its centre's projection, `None` when that
/// falls outside the image.
fn cup(camera: &CameraModel, at: [f64; 3]) -> Option<Detection> {
    let (u, v) = camera.project(at)?;
    let (u, v) = (u.round() as i64, v.round() as i64);
    if !(6..i64::from(W) - 6).contains(&u) || !(6..i64::from(H) - 6).contains(&v) {
        return None;
    }
    let mut mask = Mask::new(W, H).unwrap();
    let (u, v) = (u as u32, v as u32);
    mask.fill_box(PixelBox::new(u - 6, v - 6, u + 6, v + 6));
    let mut d = Detection::new("cup", mask);
    d.attributes.insert("color".into(), "black".into());
    Some(d)
}

fn view(name: &str, camera: CameraModel, cups: &[[f64; 3]]) -> ViewDetections {
    ViewDetections {
        view: ViewId::new(name),
        detections: cups.iter().filter_map(|&c| cup(&camera, c)).collect(),
        gripper: None,
        geometry: ViewGeometry {
            camera: Some(camera),
            ..ViewGeometry::default()
        },
    }
}

fn tracker() -> GraphTracker {
    let first = Observation {
        views: vec![
            view("shoulder", shoulder(), &CUPS),
            // Far above the table to one side: sees neither cup.
            view("wrist", down([0.2, -0.3, 0.45]), &CUPS),
        ],
        gripper_closed: false,
    };
    assert!(first.views[1].detections.is_empty());
    let views = vec![ViewId::new("shoulder"), ViewId::new("wrist")];
    GraphTracker::init("t", views, &first, &AllRelevant, TrackerConfig::default()).unwrap()
}

/// The node the shoulder view sees at cup `i`.
fn node_at(tracker: &GraphTracker, i: usize) -> ObjectId {
    let (u, v) = shoulder().project(CUPS[i]).unwrap();
    let shoulder = ViewId::new("shoulder");
    tracker
        .graph()
        .nodes()
        .iter()
        .min_by(|a, b| {
            let d = |n: &crate::graph::Node| {
                let c = n.views[&shoulder].centroid();
                (f64::from(c.x) - u).hypot(f64::from(c.y) - v)
            };
            d(a).total_cmp(&d(b))
        })
        .unwrap()
        .id
        .clone()
}

#[test]
fn a_wrist_camera_over_one_of_two_identical_cups_grounds_that_cup() {
    for (i, target) in CUPS.iter().enumerate() {
        let mut tracker = tracker();
        assert_eq!(tracker.graph().nodes().len(), 2);
        let above = [target[0], target[1], 0.4];
        let now = Observation {
            views: vec![
                view("shoulder", shoulder(), &CUPS),
                view("wrist", down(above), &CUPS),
            ],
            gripper_closed: false,
        };
        assert_eq!(
            now.views[1].detections.len(),
            1,
            "the wrist sees cup {i} only"
        );
        tracker.update(&now, &AllRelevant).unwrap();
        let wrist = ViewId::new("wrist");
        let grounded: Vec<&ObjectId> = tracker
            .graph()
            .nodes()
            .iter()
            .filter(|n| n.views.contains_key(&wrist))
            .map(|n| &n.id)
            .collect();
        assert_eq!(grounded, [&node_at(&tracker, i)], "cup {i}");
        assert_eq!(tracker.graph().nodes().len(), 2, "no duplicate node");
    }
}

#[test]
fn a_match_the_other_calibrated_view_contradicts_is_refused() {
    let tracker = tracker();
    let (a, b) = (node_at(&tracker, 0), node_at(&tracker, 1));
    // The wrist over cup 1; a (mis)predicted motion puts cup 0's expected mask right on it.
    let observed = vec![
        view("shoulder", shoulder(), &CUPS),
        view("wrist", down([CUPS[1][0], CUPS[1][1], 0.4]), &CUPS[1..]),
    ];
    let summaries = summarize(&observed).unwrap();
    let loci = metric::loci(&observed, &summaries);
    let wrong = &observed[1].detections[0].mask;
    let mut prediction = BTreeMap::new();
    for node in tracker.graph().nodes() {
        let grounding = &node.views[&ViewId::new("shoulder")];
        prediction.insert(
            (node.id.clone(), ViewId::new("shoulder")),
            Predicted {
                mask: Cow::Borrowed(grounding.mask()),
                summary: grounding.mask().summary().unwrap(),
                stale: false,
            },
        );
    }
    prediction.insert(
        (a.clone(), ViewId::new("wrist")),
        Predicted {
            mask: Cow::Borrowed(wrong),
            summary: wrong.summary().unwrap(),
            stale: false,
        },
    );
    let (matches, _) = match_views(
        &tracker,
        &observed,
        &summaries,
        &loci,
        &prediction,
        &super::context::StepContext::new(&tracker, &observed, false, None),
    );
    assert!(matches.contains_key(&(a.clone(), 0)) && matches.contains_key(&(b, 0)));
    assert_eq!(
        matches.get(&(a, 1)),
        None,
        "the shoulder sees this node 16 cm from the wrist's cup"
    );
}
