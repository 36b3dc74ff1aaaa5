//! What one update knows before matching, computed once: what the gripper carries, which
//! nodes have a look-alike, how each uncalibrated view moved (from its unambiguous objects),
//! and which views show a still camera, where what rests stays put.

use super::{ego, GraphTracker};
use crate::association::{cosine_distance, ViewDetections};
use crate::graph::{Relation, SemanticGraph};
use crate::ids::{ObjectId, ViewId};
use crate::mask::{Mask, PixelPoint};
use std::collections::{BTreeMap, BTreeSet};

/// Anchors of an uncalibrated view's motion disagree beyond this fraction of its diagonal:
/// no estimate.
const IMAGE_MOTION_TOLERANCE: f64 = 0.04;

/// The facts of one update (see the module doc).
///
/// **What rests stays put** ([`StepContext::stays_put`]). A still camera (not on the gripper,
/// no pose, its unambiguous objects where they were) sees an object at rest (not carried)
/// where it was: when its own detection is missing (the arm hides it, the detector dropped it)
/// a look-alike nearby must not take its id, nor may it take a look-alike's that landed or
/// stood elsewhere. Such a node matches only a detection overlapping its prediction, and
/// cross-view completion does not place it; except at the step the gripper closed, when it may
/// just have been lifted ([`super::grasp::lifted`] decides). Calibrated views have their
/// metric gates instead.
pub(super) struct StepContext {
    /// The held object and everything resting in or on it ([`carried`]).
    pub(super) carried: BTreeSet<ObjectId>,
    /// Nodes with a look-alike ([`twins`]).
    pub(super) twins: BTreeSet<ObjectId>,
    /// Uncalibrated views' image motion since the last step, where their anchors tell it.
    pub(super) image_motion: BTreeMap<ViewId, ego::ImageMotion>,
    /// The object the gripper let go of since the last step, if any.
    pub(super) released: Option<ObjectId>,
    /// Views showing a still camera this step (none at a grasp).
    still: BTreeSet<ViewId>,
}

impl StepContext {
    /// `grasped`: the gripper closed since the last step; `released`: what it let go of since.
    pub(super) fn new(
        tracker: &GraphTracker,
        observed: &[ViewDetections],
        grasped: bool,
        released: Option<&ObjectId>,
    ) -> Self {
        let carried = carried(&tracker.graph);
        let twins = twins(&tracker.graph);
        let (mut image_motion, mut still) = (BTreeMap::new(), BTreeSet::new());
        for view in observed.iter().filter(|v| v.geometry.camera.is_none()) {
            let (before, now) = anchors(tracker, view, &carried, &twins);
            let diag = f64::from(diagonal(std::slice::from_ref(view)));
            let tolerance = IMAGE_MOTION_TOLERANCE * diag;
            if let Some(m) = ego::estimate(&before, &now, tolerance) {
                image_motion.insert(view.view.clone(), m);
            }
            // One moved anchor (a plate pushed, or the camera moving) is enough to doubt it.
            let in_place = !before.is_empty()
                && before
                    .iter()
                    .zip(&now)
                    .all(|(b, n)| f64::from(b.distance(n)) <= tolerance);
            if !grasped && fixed_without_pose(view) && in_place {
                still.insert(view.view.clone());
            }
        }
        Self {
            carried,
            twins,
            image_motion,
            released: released.cloned(),
            still,
        }
    }

    /// Whether `node`, grounded in `view` before, may only be found where it was there.
    pub(super) fn stays_put(&self, node: &ObjectId, view: &ViewDetections) -> bool {
        self.still.contains(&view.view) && self.twins.contains(node) && !self.carried.contains(node)
    }
}

/// A view neither on the gripper nor with a camera pose: a fixed camera, as far as anyone
/// declared, where up in the image is up in the world (a lifted object rises, a released one
/// drops).
pub(super) fn fixed_without_pose(view: &ViewDetections) -> bool {
    !view.geometry.wrist && view.geometry.camera.is_none()
}

/// Nodes that have a look-alike in the graph (same class and attributes): their ids are what
/// matching can trade.
fn twins(graph: &SemanticGraph) -> BTreeSet<ObjectId> {
    let nodes = graph.nodes();
    nodes
        .iter()
        .filter(|n| {
            nodes
                .iter()
                .any(|m| m.id != n.id && m.class == n.class && m.attributes == n.attributes)
        })
        .map(|n| n.id.clone())
        .collect()
}

/// The nodes that are unambiguous in `view`: not carried, grounded there, without a
/// look-alike, and matching exactly one detection ([`may_be`]); as (last centroid, centroid
/// now) pairs.
fn anchors(
    tracker: &GraphTracker,
    view: &ViewDetections,
    carried: &BTreeSet<ObjectId>,
    twins: &BTreeSet<ObjectId>,
) -> (Vec<PixelPoint>, Vec<PixelPoint>) {
    let (mut before, mut now) = (Vec::new(), Vec::new());
    for node in tracker.graph.nodes() {
        let Some(grounding) = node.views.get(&view.view) else {
            continue;
        };
        if carried.contains(&node.id) || twins.contains(&node.id) {
            continue;
        }
        let mut candidates = view
            .detections
            .iter()
            .filter(|d| may_be(tracker, node, d).is_some());
        if let (Some(d), None) = (candidates.next(), candidates.next()) {
            if let Some(c) = d.mask.centroid() {
                before.push(grounding.centroid());
                now.push(c);
            }
        }
    }
    (before, now)
}

/// The held object and everything resting in or on it, transitively.
fn carried(graph: &SemanticGraph) -> BTreeSet<ObjectId> {
    let mut carried: BTreeSet<ObjectId> = graph.robot().holding.iter().cloned().collect();
    loop {
        let before = carried.len();
        for e in graph.edges() {
            if e.rel != Relation::Near && carried.contains(&e.dst) {
                carried.insert(e.src.clone());
            }
        }
        if carried.len() == before {
            return carried;
        }
    }
}

/// The image diagonal of the first mask found (1 when there is none).
pub(super) fn diagonal(views: &[ViewDetections]) -> f32 {
    views
        .iter()
        .flat_map(|v| {
            v.detections
                .iter()
                .map(|d| d.mask.size())
                .chain(v.gripper.iter().map(Mask::size))
        })
        .next()
        .map_or(1.0, |(w, h)| (w as f32).hypot(h as f32).max(1.0))
}

/// A detection that may be a node ([`may_be`]).
pub(super) struct Plausible {
    /// Their appearance distance, when both have embeddings.
    pub(super) appearance: Option<f64>,
}

/// Whether `det` may be `node` at all: same class, no disagreeing attribute, and an appearance
/// distance within twice `tau_vis`.
pub(super) fn may_be(
    tracker: &GraphTracker,
    node: &crate::graph::Node,
    det: &crate::association::Detection,
) -> Option<Plausible> {
    if node.class != det.label || !attributes_agree(&node.attributes, &det.attributes) {
        return None;
    }
    let tau = f64::from(tracker.config.association.tau_vis);
    let appearance = cosine_distance(tracker.tracks.embedding(&node.id), det.embedding.as_deref());
    (!appearance.is_some_and(|x| x > 2.0 * tau)).then_some(Plausible { appearance })
}

/// Attributes present on both sides must agree (`color = black` never matches `blue`).
pub(super) fn attributes_agree(a: &BTreeMap<String, String>, b: &BTreeMap<String, String>) -> bool {
    a.iter().all(|(k, v)| b.get(k).is_none_or(|w| w == v))
}
