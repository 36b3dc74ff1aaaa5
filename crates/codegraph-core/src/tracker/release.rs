//! The object the gripper has just let go of keeps its identity. Released, it drops onto its
//! support while the gripper rises, so its last (held) grounding is above where it lands, and
//! an identical node whose old grounding lies nearer can take the detection. Then the graph
//! shows the moved object still in the air, "on" a copy of itself, and the planner re-picks and
//! re-places it forever. When the released node is seen nowhere this step and an identical
//! node was matched right under its last grounding, having jumped there, that detection is the
//! released object: the two trade this step's groundings back ([`reclaim`]). When no view
//! matched it, in a static view without a pose it takes the free detection of its kind right
//! under where it was let go ([`land`]); with a look-alike it does so before cross-view
//! completion, also when matching gave it a detection beside the landing, and never on a
//! look-alike where it stood ([`land_among_twins`]). A landing no static view matched (the
//! detector missed it) is looked for the same way at the next steps ([`still_landing`]).

use super::context::{fixed_without_pose, may_be};
use super::matching::{Matches, Summaries};
use super::refresh::{drop_gap, spans_below, UNDER_MARGIN};
use super::GraphTracker;
use crate::association::Detection;
use crate::graph::{Grounding, Node, Relation};
use crate::ids::{ObjectId, ViewId};
use crate::mask::{MaskSummary, PixelBox, PixelPoint};

/// Nodes of the released object's class and attributes, as they were before this step's
/// matching (what [`reclaim`] restores the impostor to).
pub(super) fn kin_before(tracker: &GraphTracker, released: Option<&ObjectId>) -> Vec<Node> {
    let Some(x) = released.and_then(|id| tracker.graph.node(id.as_str())) else {
        return Vec::new();
    };
    tracker
        .graph
        .nodes()
        .iter()
        .filter(|n| n.id != x.id && n.class == x.class && n.attributes == x.attributes)
        .cloned()
        .collect()
}

/// Gives the released node `x` the detection an identical node took under it (see the module
/// doc). `kin` are the identical nodes before matching; `diag` the image diagonal. Returns the
/// impostor, if there was one.
pub(super) fn reclaim(
    tracker: &mut GraphTracker,
    x: &ObjectId,
    kin: &[Node],
    diag: f32,
) -> Option<ObjectId> {
    if tracker.seen_now.iter().any(|(id, _)| id == x) {
        return None;
    }
    let released = tracker.graph.node(x.as_str())?.clone();
    let jump = tracker.config.max_motion * diag;
    let margin = UNDER_MARGIN * diag;
    // This step's groundings of `before`'s node, per view it was matched in now.
    let matched_now = |before: &Node| -> Vec<(ViewId, Grounding)> {
        tracker
            .graph
            .node(before.id.as_str())
            .map(|now| {
                now.views
                    .iter()
                    .filter(|(view, _)| {
                        tracker
                            .seen_now
                            .contains(&(now.id.clone(), (*view).clone()))
                    })
                    .map(|(view, g)| (view.clone(), g.clone()))
                    .collect()
            })
            .unwrap_or_default()
    };
    // An identical node that jumped (or was never seen in the view) to right under the
    // released one's last grounding, which it did not keep a top above.
    let (before, now) = kin.iter().find_map(|before| {
        let now = matched_now(before);
        now.iter()
            .any(|(view, g)| {
                let Some(held) = released.views.get(view) else {
                    return false;
                };
                let jumped = before
                    .views
                    .get(view)
                    .is_none_or(|old| old.centroid().distance(&g.centroid()) > jump);
                jumped && lies_under(held.centroid(), g.bbox(), margin)
            })
            .then_some((before, now))
    })?;
    // This step, as apply_match stamped it on the impostor.
    let step = tracker.graph.node(before.id.as_str())?.last_seen_step;
    if let Some(node) = tracker.graph.node_mut(x.as_str()) {
        node.views.extend(now.iter().cloned());
        node.visible = true;
        node.last_seen_step = step;
    }
    if let Some(node) = tracker.graph.node_mut(before.id.as_str()) {
        for (view, _) in &now {
            match before.views.get(view) {
                Some(g) => node.views.insert(view.clone(), g.clone()),
                None => node.views.remove(view),
            };
        }
        node.last_seen_step = before.last_seen_step;
    }
    for (view, _) in now {
        tracker.seen_now.remove(&(before.id.clone(), view.clone()));
        tracker.seen_now.insert((x.clone(), view));
    }
    Some(before.id.clone())
}

/// Box `b` lies right under point `c` (a released object's last centroid): it spans `c`'s
/// column, within `margin` pixels, and its top is not above `c`.
fn lies_under(c: PixelPoint, b: PixelBox, margin: f32) -> bool {
    spans_below(c, b, margin) && b.y0 as f32 >= c.y - margin
}

/// Whether `det` shows every attribute of `node` (a colour it lacks is not agreement): what
/// re-finds an object just let go of, which may have fallen out of sight (into a cup) beside
/// a blob of unknown colour.
pub(super) fn shows_attributes(node: &Node, det: &Detection) -> bool {
    node.attributes
        .iter()
        .all(|(k, v)| det.attributes.get(k) == Some(v))
}

/// The detections of `view` (with their `summaries`) that may be `node`, show its attributes
/// ([`shows_attributes`]) and lie right under
/// point `c` (its held grounding's centroid) within `margin` pixels: where it may have landed.
fn under<'a>(
    tracker: &'a GraphTracker,
    node: &'a Node,
    view: &'a crate::association::ViewDetections,
    summaries: &'a [MaskSummary],
    (c, margin): (PixelPoint, f32),
) -> impl Iterator<Item = (usize, &'a Detection, &'a MaskSummary)> + 'a {
    view.detections
        .iter()
        .zip(summaries)
        .enumerate()
        .filter(move |(_, (det, s))| {
            may_be(tracker, node, det).is_some()
                && shows_attributes(node, det)
                && lies_under(c, s.bbox, margin)
        })
        .map(|(d, (det, s))| (d, det, s))
}

/// A detection whose area lies by more than this share in a look-alike's last grounding may
/// show that look-alike where it stood, not the object just let go ([`stood_there`]).
const STOOD_THERE: f64 = 0.3;

/// Whether detection `d` of `view` shows one of `kin` (the released object's look-alikes,
/// [`kin_before`]) where it stood at the last step, not where the released object landed: more
/// than [`STOOD_THERE`] of its area lies in that look-alike's last grounding, and of the view's
/// detections of its class it is the one that overlaps that grounding most (IoU). An object
/// set down just in front of its look-alike hides the look-alike's lower part, and both
/// detections lie largely in the look-alike's last, whole grounding; the look-alike is the one
/// that still fills it.
fn stood_there(
    kin: &[Node],
    view: &crate::association::ViewDetections,
    summaries: &[MaskSummary],
    d: usize,
) -> bool {
    let (Some(det), Some(s)) = (view.detections.get(d), summaries.get(d)) else {
        return false;
    };
    // Detections whose boxes miss the grounding's overlap it not at all: no mask pass for them.
    let iou = |g: &Grounding, e: usize| match (view.detections.get(e), summaries.get(e)) {
        (Some(det), Some(se)) if g.bbox().intersect(&se.bbox).is_some() => {
            g.mask().iou(&det.mask).unwrap_or(0.0)
        }
        _ => 0.0,
    };
    kin.iter()
        .filter_map(|n| n.views.get(&view.view).map(|g| (n, g)))
        .any(|(n, g)| {
            let share = g.mask().intersection_area(&det.mask).unwrap_or(0) as f64;
            if share <= STOOD_THERE * s.area as f64 {
                return false;
            }
            let own = iou(g, d);
            // Ties count as the look-alike's (the old rule's answer).
            view.detections
                .iter()
                .enumerate()
                .filter(|(e, other)| *e != d && other.label == n.class)
                .all(|(e, _)| iou(g, e) <= own)
        })
}

/// The released object that has a look-alike lands under where it was let go: in each static
/// view without a pose (not on the gripper) it takes the detection of its kind lying right
/// under its last (held) grounding, not where a look-alike stood at the last step (that is the
/// look-alike, seen again), the one most nearly straight below (least horizontal offset: it
/// fell, and a look-alike just behind the support stands higher in the image, nearer the held
/// grounding).
/// Its held grounding moved up with the rising gripper while it dropped, so matching finds it
/// too far from its prediction and may give it a look-alike beside the landing, and the landing
/// to that look-alike. A detection taken by an identical node is traded: that node gets the
/// released one's match, where its costs admit it (`costs`, matching's), else nothing here.
pub(super) fn land_among_twins(
    tracker: &GraphTracker,
    (x, kin): (&ObjectId, &[Node]),
    (observed, summaries): (&[crate::association::ViewDetections], &Summaries),
    matches: &mut Matches,
    costs: &super::matching::Costs,
    diag: f32,
) {
    let Some(node) = tracker.graph.node(x.as_str()) else {
        return;
    };
    if kin.is_empty() {
        return;
    }
    let twin = |id: &ObjectId| kin.iter().any(|n| &n.id == id);
    let nodes = tracker.graph.nodes();
    let margin = UNDER_MARGIN * diag;
    for (v, (view, summaries)) in observed.iter().zip(summaries).enumerate() {
        if !fixed_without_pose(view) {
            continue;
        }
        let Some(held) = node.views.get(&view.view) else {
            continue;
        };
        let owner: std::collections::BTreeMap<usize, ObjectId> = matches
            .iter()
            .filter(|((_, w), _)| *w == v)
            .map(|((id, _), d)| (*d, id.clone()))
            .collect();
        let c = held.centroid();
        let current = matches.get(&(x.clone(), v)).copied();
        let best = under(tracker, node, view, summaries, (c, margin))
            .filter(|(d, _, _)| {
                owner.get(d).is_none_or(|o| o == x || twin(o))
                    && !stood_there(kin, view, summaries, *d)
            })
            .map(|(d, _, s)| {
                // Ties keep the current match.
                (
                    d,
                    ((s.centroid.x - c.x).abs(), u8::from(Some(d) != current)),
                )
            })
            .min_by(|a, b| a.1 .0.total_cmp(&b.1 .0).then(a.1 .1.cmp(&b.1 .1)));
        let Some((d, _)) = best else {
            continue;
        };
        if current == Some(d) {
            continue;
        }
        if let Some(other) = owner.get(&d) {
            let admitted = |c: usize| {
                let n = nodes.iter().position(|n| &n.id == other)?;
                costs.get(v)?.get(n)?.get(c)?.map(|_| c)
            };
            match current.and_then(admitted) {
                Some(c) => matches.insert((other.clone(), v), c),
                None => matches.remove(&(other.clone(), v)),
            };
        }
        matches.insert((x.clone(), v), d);
    }
}

/// The released object fell into the container under it, not in front of it: in each static
/// view without a pose (not on the gripper), a detection matching gave it that lies right
/// under its last (held) grounding but reaches below the front edge of the container there
/// ([`support_front`]) is something standing in front; the match is dropped, and [`land`]
/// looks under the gripper again. Run after matching and again after cross-view completion
/// (which gave it such a detection through the wrist's sighting in the cup). A detection away
/// from that column is not judged: a policy may move and let go within one chunk, so the last
/// held grounding need not be above the landing. A cube let go into a cup is hidden by the
/// cup's wall, and matching gave it a red block standing in front of the cup; the graph then
/// showed the cube on the table and the planner asked to pick it up again until the step cap.
/// Place-and-Stack, realistic, clutter 8, 200 episodes at seeds 111000 / 91000 / 81000:
/// 175 -> 179, 175 -> 177, 181 -> 184 successes.
pub(super) fn fell_straight(
    tracker: &GraphTracker,
    x: &ObjectId,
    (observed, summaries): (&[crate::association::ViewDetections], &Summaries),
    matches: &mut Matches,
    diag: f32,
) {
    let Some(node) = tracker.graph.node(x.as_str()) else {
        return;
    };
    let margin = UNDER_MARGIN * diag;
    for (v, (view, summaries)) in observed.iter().zip(summaries).enumerate() {
        if !fixed_without_pose(view) {
            continue;
        }
        let (Some(held), Some(&d)) = (node.views.get(&view.view), matches.get(&(x.clone(), v)))
        else {
            continue;
        };
        let c = held.centroid();
        let front = support_front(tracker, x, &view.view, c, diag);
        if summaries.get(d).is_some_and(|s| {
            lies_under(c, s.bbox, margin) && front.is_some_and(|y| s.bbox.y1 as f32 > y)
        }) {
            matches.remove(&(x.clone(), v));
        }
    }
}

/// How far below its support's front edge, as a fraction of the image diagonal, an object let
/// go of may reach in a side view ([`support_front`]).
const FRONT_MARGIN: f32 = 0.02;

/// In `view`, the lowest image row an object let go of at `c` (its held grounding's centroid)
/// over a container can reach: the front (bottom) edge of the node right under `c` (the
/// nearest whose box spans below it, as [`super::refresh`] finds where an unseen one went),
/// plus [`FRONT_MARGIN`], when that node is a container. Dropped into it, the object is hidden
/// by its wall or seen within it; a detection farther down is something standing in front.
/// `None` with no container under `c`, or with something else in that column that the
/// container does not stand on: a cube that misses a plate may rest on the table just in front
/// of it, and the relation rules must see that; one set down on a plate in front of a cup is
/// not in that cup (a cube that misses a cup and rests that far in front of it is taken for
/// being in it).
fn support_front(
    tracker: &GraphTracker,
    x: &ObjectId,
    view: &ViewId,
    c: PixelPoint,
    diag: f32,
) -> Option<f32> {
    let graph = &tracker.graph;
    let margin = UNDER_MARGIN * diag;
    let below: Vec<(PixelBox, f32, &Node)> = graph
        .nodes()
        .iter()
        .filter(|n| &n.id != x)
        .filter_map(|n| Some((n.views.get(view)?.bbox(), n)))
        .filter(|(b, _)| spans_below(c, *b, margin))
        .map(|(b, n)| (b, drop_gap(c, b), n))
        .collect();
    let is_container = |n: &Node| tracker.config.relations.is_container(&n.class);
    let (best, _, container) = below
        .iter()
        .filter(|(_, _, n)| is_container(n))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    // Anything else in that column (a plate) may be where it went, unless the container
    // stands on it: then nothing is judged. (Any support edge counts, not only the first one
    // `refresh::parent_of` reads: perception may give a cup two.)
    let stands_on = |n: &Node| {
        graph
            .edges()
            .iter()
            .any(|e| e.src == container.id && e.dst == n.id && e.rel != Relation::Near)
    };
    if below
        .iter()
        .any(|(_, _, n)| !is_container(n) && !stands_on(n))
    {
        return None;
    }
    Some(best.y1 as f32 + FRONT_MARGIN * diag)
}

/// The released object lands under where it was let go: in each static view without a pose
/// (not on the gripper) that matched it nowhere this step, it takes the nearest free detection
/// of its kind lying right under its last (held) grounding. Its held grounding moved up with
/// the rising gripper while it dropped, so matching finds it too far from its prediction. An
/// object with look-alikes (`kin`) was placed by [`land_among_twins`] already, which offered
/// it every such detection.
pub(super) fn land(
    tracker: &GraphTracker,
    (x, kin): (&ObjectId, &[Node]),
    (observed, summaries): (&[crate::association::ViewDetections], &Summaries),
    matches: &mut Matches,
    diag: f32,
) {
    let Some(node) = tracker.graph.node(x.as_str()) else {
        return;
    };
    if !kin.is_empty() {
        return;
    }
    let margin = UNDER_MARGIN * diag;
    for (v, (view, summaries)) in observed.iter().zip(summaries).enumerate() {
        if !fixed_without_pose(view) || matches.contains_key(&(x.clone(), v)) {
            continue;
        }
        let Some(held) = node.views.get(&view.view) else {
            continue;
        };
        let taken: std::collections::BTreeSet<usize> = matches
            .iter()
            .filter(|((_, w), _)| *w == v)
            .map(|(_, d)| *d)
            .collect();
        let c = held.centroid();
        let front = support_front(tracker, x, &view.view, c, diag);
        let best = under(tracker, node, view, summaries, (c, margin))
            .filter(|(d, _, s)| !taken.contains(d) && front.is_none_or(|y| s.bbox.y1 as f32 <= y))
            .map(|(d, _, s)| (d, s.centroid.distance(&c)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((d, _)) = best {
            matches.insert((x.clone(), v), d);
        }
    }
}

/// Steps after the release during which an object let go of that no static view has found is
/// still looked for where it was let go: the detector may miss it at the release step.
pub(super) const LANDING_STEPS: u32 = 3;

/// What is still looked for where it was let go after this step: `landing` (the object looked
/// for this step; `just_released` when let go of since the last step), unless some static view
/// without a pose matched it this step or its steps are used up.
pub(super) fn still_landing(
    tracker: &GraphTracker,
    landing: Option<ObjectId>,
    just_released: bool,
    observed: &[crate::association::ViewDetections],
) -> Option<(ObjectId, u32)> {
    let x = landing?;
    let left = if just_released {
        LANDING_STEPS
    } else {
        tracker.landing.as_ref().map_or(0, |(_, n)| *n)
    };
    let found = observed
        .iter()
        .filter(|v| fixed_without_pose(v))
        .any(|v| tracker.seen_now.contains(&(x.clone(), v.view.clone())));
    (!found && left > 1).then(|| (x, left - 1))
}

#[cfg(test)]
#[path = "release_tests.rs"]
mod tests;
