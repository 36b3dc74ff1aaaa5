//! Matching detections to nodes: prediction of carried objects and of moving views, and the
//! per-view optimal assignment (IoU, motion, appearance; label, attribute, motion and
//! cross-view metric gates), in two rounds: one-of-a-kind nodes first, then identical objects
//! gated by what they rest on ([`support_gate`]). Cross-view completion is
//! [`super::completion`]. What the update knows before matching is [`super::context`].

use super::completion::{metric_gap, Loci};
use super::context::{diagonal, may_be, StepContext};
use super::support::{resting_on, supported_by};
use super::GraphTracker;
use crate::association::{assign::assign, ViewDetections};
use crate::geometry::CameraModel;
use crate::ids::{ObjectId, ViewId};
use crate::mask::{Mask, MaskSummary, PixelPoint};
use std::collections::{BTreeMap, BTreeSet};

/// `(node, view index) -> detection index`.
pub(super) type Matches = BTreeMap<(ObjectId, usize), usize>;

/// Per view, per node (graph order), per detection: the matching cost, `None` when gated out.
pub(super) type Costs = Vec<Vec<Vec<Option<f64>>>>;

/// A node's expected mask in a view at this step: its last grounding (borrowed, with the
/// geometry the grounding already caches) or, when carried, that grounding moved.
pub(super) struct Predicted<'a> {
    pub(super) mask: std::borrow::Cow<'a, Mask>,
    pub(super) summary: MaskSummary,
    /// The last grounding in an uncalibrated camera on the gripper whose motion since is
    /// unknown: where the object was seen, not where it will be. A node with a look-alike is
    /// not matched by it (the look-alike may show there now); cross-view completion can still
    /// place it.
    pub(super) stale: bool,
}

/// Per view, per detection: area, box and centroid, computed once per update.
pub(super) type Summaries = [Vec<MaskSummary>];

/// Expected masks per `(node, view)`.
pub(super) type Predictions<'a> = BTreeMap<(ObjectId, ViewId), Predicted<'a>>;

/// Expected masks: the last grounding, moved with the gripper for carried objects and with the
/// camera for moving views.
pub(super) fn predict<'a>(
    tracker: &'a GraphTracker,
    observed: &[ViewDetections],
    step: &StepContext,
) -> Predictions<'a> {
    let carried = &step.carried;
    // The gripper's displacement per view since the last step.
    let shifts: BTreeMap<&ViewId, (f32, f32)> = observed
        .iter()
        .filter_map(|v| {
            let now = v.gripper.as_ref()?.centroid()?;
            let before = tracker.gripper_centroids.get(&v.view)?;
            Some((&v.view, (now.x - before.x, now.y - before.y)))
        })
        .collect();
    // Moving calibrated cameras (a wrist camera): the camera's own motion since the last step.
    let moved: BTreeMap<&ViewId, (&CameraModel, &CameraModel)> = observed
        .iter()
        .filter_map(|v| {
            let now = v.geometry.camera.as_ref()?;
            let before = tracker.cameras.get(&v.view)?;
            (before != now).then_some((&v.view, (before, now)))
        })
        .collect();
    // Uncalibrated cameras on the gripper whose motion the image does not tell this step.
    let riding: BTreeSet<&ViewId> = observed
        .iter()
        .filter(|v| v.geometry.wrist && v.geometry.camera.is_none())
        .map(|v| &v.view)
        .filter(|v| !step.image_motion.contains_key(*v))
        .collect();
    let mut out = BTreeMap::new();
    for node in tracker.graph.nodes() {
        for (view, grounding) in &node.views {
            let shift = match shifts.get(view).filter(|_| carried.contains(&node.id)) {
                Some(s) => Some(*s),
                None => match moved.get(view) {
                    Some((before, now)) => ego_shift(before, now, grounding.centroid()),
                    None => step
                        .image_motion
                        .get(view)
                        .and_then(|m| m.shift(grounding.centroid())),
                },
            };
            let predicted = match shift.as_ref() {
                Some(&(dx, dy)) => {
                    let mask = grounding
                        .mask()
                        .translated(dx.round() as i32, dy.round() as i32);
                    mask.summary().map(|summary| Predicted {
                        mask: std::borrow::Cow::Owned(mask),
                        summary,
                        stale: false,
                    })
                }
                None => Some(Predicted {
                    stale: riding.contains(view),
                    mask: std::borrow::Cow::Borrowed(grounding.mask()),
                    summary: grounding.summary(),
                }),
            };
            if let Some(p) = predicted {
                out.insert((node.id.clone(), view.clone()), p);
            }
        }
    }
    out
}

/// In a camera on the gripper, an object let go of since the last step was last seen between
/// the fingers; the camera has risen from it since, so it now looks smaller, but not by much.
/// With a look-alike, it matches only a detection of at least this fraction of that
/// grounding's area: the corner of a look-alike showing by the fingers, where a cube was held,
/// is not that cube, now lying farther down the view (matched to it, it voted the cube off the
/// plate it had just been set down on).
const LEFT_BEHIND_MIN_AREA: f64 = 0.2;

/// Height of the plane a moving camera's predictions are made on: a tabletop object's middle.
const EGO_PLANE_Z_M: f64 = 0.02;

/// Where a static point seen at `centroid` by camera `before` appears to camera `now`, as a
/// pixel shift, taking the point on the plane `z = EGO_PLANE_Z_M` (exact for points on it,
/// a few pixels off for an object's top or a cup's rim).
fn ego_shift(before: &CameraModel, now: &CameraModel, centroid: PixelPoint) -> Option<(f32, f32)> {
    let world = before.on_plane(f64::from(centroid.x), f64::from(centroid.y), EGO_PLANE_Z_M)?;
    let (u, v) = now.project(world)?;
    let (dx, dy) = (u - f64::from(centroid.x), v - f64::from(centroid.y));
    (dx.is_finite() && dy.is_finite()).then_some((dx as f32, dy as f32))
}

/// The detections of view `v` that `matches` has given to some node.
pub(super) fn taken_in(matches: &Matches, v: usize) -> BTreeSet<usize> {
    matches
        .iter()
        .filter(|((_, w), _)| *w == v)
        .map(|(_, d)| *d)
        .collect()
}

/// Intersection over the smaller of the two masks: 1 when one lies within the other.
pub(super) fn overlap_of_smaller(a: &Mask, sa: &MaskSummary, b: &Mask, sb: &MaskSummary) -> f64 {
    let Some(region) = sa.bbox.intersect(&sb.bbox) else {
        return 0.0;
    };
    let inter = a.intersection_area_within(b, region);
    inter as f64 / sa.area.min(sb.area).max(1) as f64
}

fn iou(a: &Mask, sa: &MaskSummary, b: &Mask, sb: &MaskSummary) -> f64 {
    let Some(region) = sa.bbox.intersect(&sb.bbox) else {
        return 0.0;
    };
    let inter = a.intersection_area_within(b, region);
    inter as f64 / (sa.area + sb.area - inter) as f64
}

/// Per-view optimal assignment of detections to nodes.
pub(super) fn match_views(
    tracker: &GraphTracker,
    observed: &[ViewDetections],
    summaries: &Summaries,
    loci: &Loci,
    prediction: &Predictions<'_>,
    step: &StepContext,
) -> (Matches, Costs) {
    let config = &tracker.config;
    let tau = f64::from(config.association.tau_vis);
    let tau_metric = f64::from(config.association.tau_metric_m);
    let diag = f64::from(diagonal(observed));
    let nodes = tracker.graph.nodes();
    let unique: Vec<bool> = nodes.iter().map(|n| !step.twins.contains(&n.id)).collect();
    let mut matches = Matches::new();
    let mut all_costs = Costs::with_capacity(observed.len());
    for (v, view) in observed.iter().enumerate() {
        let costs: Vec<Vec<Option<f64>>> = nodes
            .iter()
            .enumerate()
            .map(|(n, node)| {
                view.detections
                    .iter()
                    .zip(&summaries[v])
                    .enumerate()
                    .map(|(d, (det, s))| {
                        let appearance = may_be(tracker, node, det)?.appearance;
                        // The object just let go of, in a static view: only a detection that
                        // shows its attributes (it may have fallen out of sight, into a cup; an
                        // uncoloured blob nearby is something else).
                        if step.released.as_ref() == Some(&node.id)
                            && super::context::fixed_without_pose(view)
                            && !super::release::shows_attributes(node, det)
                        {
                            return None;
                        }
                        // Calibrated views must agree: a node matched in an earlier view is
                        // where that view's detection is (identical objects cannot trade
                        // places in a moving camera that way).
                        let elsewhere = (0..v).filter_map(|u| {
                            let du = *matches.get(&(node.id.clone(), u))?;
                            metric_gap(loci, (u, du), (v, d))
                        });
                        if elsewhere.into_iter().any(|gap| gap > tau_metric) {
                            return None;
                        }
                        let mut terms: Vec<f64> =
                            appearance.map(|x| x / (2.0 * tau)).into_iter().collect();
                        match prediction.get(&(node.id.clone(), view.view.clone())) {
                            Some(p) => {
                                let seen_before = tracker
                                    .seen_now
                                    .contains(&(node.id.clone(), view.view.clone()));
                                let gate = f64::from(if seen_before {
                                    config.max_motion
                                } else {
                                    config.max_motion_unseen
                                });
                                let motion =
                                    f64::from(p.summary.centroid.distance(&s.centroid)) / diag;
                                if motion > gate || (p.stale && !unique[n]) {
                                    return None;
                                }
                                let overlap = iou(&p.mask, &p.summary, &det.mask, s);
                                if overlap <= 0.0 && step.stays_put(&node.id, view) {
                                    return None;
                                }
                                let left_behind =
                                    view.geometry.wrist && step.released.as_ref() == Some(&node.id);
                                if left_behind
                                    && !unique[n]
                                    && (s.area as f64)
                                        < LEFT_BEHIND_MIN_AREA * p.summary.area as f64
                                {
                                    return None;
                                }
                                terms.push(1.0 - overlap);
                                terms.push(motion / gate);
                            }
                            // Never grounded in this view: appearance alone decides, at a premium,
                            // for the only node of its kind (identical objects look alike: the
                            // embedding would pick one at random); cross-view completion may
                            // still place the others, by geometry.
                            None if appearance.is_some() && unique[n] => terms.push(0.5),
                            None => return None,
                        }
                        Some(terms.iter().sum::<f64>() / terms.len() as f64)
                    })
                    .collect()
            })
            .collect();
        // One of a kind first; then identical objects, where what they rest on tells them apart.
        let first: Vec<Vec<Option<f64>>> = costs
            .iter()
            .zip(&unique)
            .map(|(row, &u)| {
                if u {
                    row.clone()
                } else {
                    vec![None; row.len()]
                }
            })
            .collect();
        let max_cost = f64::from(config.max_match_cost);
        for (n, d) in assign(&first, view.detections.len(), max_cost) {
            matches.insert((nodes[n].id.clone(), v), d);
        }
        if unique.iter().all(|&u| u) {
            all_costs.push(costs);
            continue;
        }
        let taken = taken_in(&matches, v);
        let allowed = support_gate(tracker, view, v, (&matches, &taken), (&unique, &costs));
        let second: Vec<Vec<Option<f64>>> = costs
            .iter()
            .enumerate()
            .map(|(n, row)| {
                row.iter()
                    .enumerate()
                    .map(|(d, c)| {
                        c.filter(|_| !unique[n] && !taken.contains(&d) && allowed(&nodes[n], d))
                    })
                    .collect()
            })
            .collect();
        for (n, d) in assign(&second, view.detections.len(), max_cost) {
            matches.insert((nodes[n].id.clone(), v), d);
        }
        all_costs.push(costs);
    }
    (matches, all_costs)
}

/// Which detections of `view` (index `v`) an identical object's node (`unique[n]` false) may
/// take: a detection of its kind resting on the detection of a support some such node rests on
/// (matched in `v` already) is reserved for such nodes, and such a node may take only those
/// when there are any (a red cube on its plate is never the identical one on the table, and
/// vice versa). A node claims a support only when its `costs` admit one of the detections
/// resting there: a claim it cannot take up (an edge read wrongly at the last step, its
/// detection far from where the object stands now) reserves nothing, else the look-alike
/// that does stand there is kept off it and takes the claimant's place elsewhere.
fn support_gate<'a>(
    tracker: &'a GraphTracker,
    view: &'a ViewDetections,
    v: usize,
    (matches, taken): (&Matches, &BTreeSet<usize>),
    (unique, costs): (&[bool], &[Vec<Option<f64>>]),
) -> impl Fn(&crate::graph::Node, usize) -> bool + 'a {
    // Support detection -> free detections of a claimant's kind resting on it.
    let mut reserved: BTreeMap<usize, BTreeSet<usize>> = BTreeMap::new();
    let mut claims: BTreeMap<ObjectId, usize> = BTreeMap::new();
    let free: Vec<usize> = (0..view.detections.len())
        .filter(|d| !taken.contains(d))
        .collect();
    for (n, node) in tracker
        .graph
        .nodes()
        .iter()
        .enumerate()
        .filter(|(n, _)| unique.get(*n) == Some(&false))
    {
        let Some((p, class)) = supported_by(tracker, node) else {
            continue;
        };
        let Some(&dp) = matches.get(&(p.clone(), v)) else {
            continue;
        };
        let verdicts = resting_on(tracker, view, node, &free, (dp, class));
        let resting: BTreeSet<usize> = free
            .iter()
            .zip(verdicts)
            .filter(|(_, r)| *r == Some(true))
            .map(|(&d, _)| d)
            .collect();
        let reachable = resting.iter().any(|&d| {
            costs
                .get(n)
                .and_then(|row| row.get(d))
                .is_some_and(Option::is_some)
        });
        if reachable {
            reserved.entry(dp).or_default().extend(&resting);
            claims.insert(node.id.clone(), dp);
        }
    }
    move |node: &crate::graph::Node, d: usize| match claims.get(&node.id) {
        Some(dp) => reserved[dp].contains(&d),
        None => !reserved.values().any(|r| r.contains(&d)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::CameraIntrinsics;

    /// A camera at `eye` looking straight down (image x = world x, image y = world -y).
    fn down_camera(eye: [f64; 3]) -> CameraModel {
        CameraModel {
            intrinsics: CameraIntrinsics {
                width: 320,
                height: 240,
                fx: 300.0,
                fy: 300.0,
                cx: 160.0,
                cy: 120.0,
            },
            world_from_camera: [
                [1.0, 0.0, 0.0, eye[0]],
                [0.0, -1.0, 0.0, eye[1]],
                [0.0, 0.0, -1.0, eye[2]],
                [0.0, 0.0, 0.0, 1.0],
            ],
        }
    }

    #[test]
    fn a_moving_camera_predicts_where_a_still_object_now_appears() {
        let before = down_camera([0.6, 0.0, 0.5]);
        let now = down_camera([0.65, 0.02, 0.4]);
        // An object standing still on the prediction plane.
        let world = [0.62, -0.05, EGO_PLANE_Z_M];
        let (u0, v0) = before.project(world).unwrap_or_default();
        let (u1, v1) = now.project(world).unwrap_or_default();
        let at = PixelPoint::new(u0 as f32, v0 as f32);
        let (dx, dy) = ego_shift(&before, &now, at).unwrap_or_default();
        assert!(
            (u0 + f64::from(dx) - u1).abs() < 0.01,
            "{dx} vs {}",
            u1 - u0
        );
        assert!(
            (v0 + f64::from(dy) - v1).abs() < 0.01,
            "{dy} vs {}",
            v1 - v0
        );
        assert!(
            dx.abs() + dy.abs() > 5.0,
            "the camera's motion moves the object"
        );
        // A camera that did not move predicts no motion.
        assert_eq!(
            ego_shift(&before, &before, at).map(|(x, y)| (x.abs() < 1e-3, y.abs() < 1e-3)),
            Some((true, true))
        );
    }
}
