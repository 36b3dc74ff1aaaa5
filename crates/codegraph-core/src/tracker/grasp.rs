//! Every view must agree on what the closed gripper holds, among identical objects.
//!
//! At the step the gripper closed ([`lifted`]): a static view without a pose sees the lifted
//! object rise straight up, so the node lifted is the one whose last grounding stood right
//! under the detection now in the gripper and whose place no look-alike still fills (one
//! behind it, uncovered, often lines up with the lifted one better), most nearly in its
//! column; every view's held detection goes to it ([`give`]). Without this, the lifted cup was matched to the look-alike
//! behind it (it rises towards that one's old place in an oblique image), and in the wrist
//! view, where a held object always shows between the fingers, to whichever look-alike was
//! last seen there: the graph held the wrong cup and the planner asked to pick the held one
//! forever.
//!
//! Otherwise ([`agree_on_held`]: carrying, or no static view could tell), when views' held
//! detections belong to different identical nodes, the views that disagree trade those two
//! nodes' detections, for the node whose trades cost least in the matching's own costs (a
//! trade a gate forbids is never made).

use super::context::{attributes_agree, fixed_without_pose};
use super::matching::{Costs, Matches};
use super::refresh::{spans_below, UNDER_MARGIN};
use super::GraphTracker;
use crate::association::ViewDetections;
use crate::error::Result;
use crate::graph::Node;
use crate::ids::ObjectId;
use crate::relations::{held_in_view, SceneObject, ViewScene};
use std::collections::BTreeSet;

/// Makes every view's held detection belong to one node (see the module doc). `costs` are
/// [`super::matching::match_views`]'s, `matches` its (completed) result.
pub(super) fn agree_on_held(
    tracker: &GraphTracker,
    observed: &[ViewDetections],
    twins: &BTreeSet<ObjectId>,
    costs: &Costs,
    matches: &mut Matches,
) -> Result<()> {
    let nodes = tracker.graph.nodes();
    // Per view: the node whose matched detection the gripper holds, among identical objects.
    let mut held: Vec<(usize, ObjectId)> = Vec::new();
    for (v, view) in observed.iter().enumerate() {
        let matched: Vec<(&ObjectId, usize)> = nodes
            .iter()
            .filter(|n| twins.contains(&n.id))
            .filter_map(|n| Some((&n.id, *matches.get(&(n.id.clone(), v))?)))
            .collect();
        let dets: Vec<usize> = matched.iter().map(|&(_, d)| d).collect();
        if let Some(i) = held_among(tracker, view, &dets)? {
            held.push((v, matched[i].0.clone()));
        }
    }
    let candidates: BTreeSet<&ObjectId> = held.iter().map(|(_, id)| id).collect();
    if candidates.len() < 2 {
        return Ok(());
    }
    let index = |id: &ObjectId| nodes.iter().position(|n| &n.id == id);
    let alike = |a: usize, b: usize| {
        nodes[a].class == nodes[b].class && nodes[a].attributes == nodes[b].attributes
    };
    // The cost of view `v` giving its held detection to `c` instead of `h` (which takes `c`'s
    // detection there, if any); `None` when a gate forbids it.
    let trade = |v: usize, c: usize, h: usize| -> Option<f64> {
        let cost = |n: usize, d: Option<usize>| match d {
            Some(d) => costs.get(v)?.get(n)?.get(d).copied().flatten(),
            None => Some(0.0),
        };
        let dh = matches.get(&(nodes[h].id.clone(), v)).copied();
        let dc = matches.get(&(nodes[c].id.clone(), v)).copied();
        let before = cost(h, dh)? + dc.map_or(Some(0.0), |d| cost(c, Some(d)))?;
        let after = cost(c, dh)? + cost(h, dc)?;
        Some(after - before)
    };
    let mut best: Option<(f64, usize)> = None;
    for c in candidates.iter().filter_map(|id| index(id)) {
        let mut total = 0.0;
        let mut possible = true;
        for (v, id) in &held {
            let Some(h) = index(id) else { continue };
            if h == c {
                continue;
            }
            match trade(*v, c, h).filter(|_| alike(c, h)) {
                Some(delta) => total += delta,
                None => possible = false,
            }
        }
        if possible && best.is_none_or(|(t, _)| total < t) {
            best = Some((total, c));
        }
    }
    let Some((_, c)) = best else {
        return Ok(());
    };
    for (v, id) in &held {
        let Some(h) = index(id).filter(|&h| h != c) else {
            continue;
        };
        let (kc, kh) = ((nodes[c].id.clone(), *v), (nodes[h].id.clone(), *v));
        let (dc, dh) = (matches.remove(&kc), matches.remove(&kh));
        if let Some(d) = dh {
            matches.insert(kc, d);
        }
        if let Some(d) = dc {
            matches.insert(kh, d);
        }
    }
    Ok(())
}

/// What [`lifted`] found.
pub(super) struct Lifted {
    /// The node lifted.
    pub(super) node: ObjectId,
    /// `(view index, detection index)`: the detection in the gripper, per view showing one.
    pub(super) held: Vec<(usize, usize)>,
}

/// At the step the gripper closed: the identical object it lifted, per static view (not on the
/// gripper) that sees a detection in the gripper: the node whose last grounding there stood
/// right under that detection (its box spans the detection's column and lies below it) whose
/// old place no other detection now covers (more than the least covered one's, by
/// `STILL_THERE_MARGIN`), the one most nearly in that column (an object is lifted straight
/// up). `None` unless every such view names the same node; static views without a pose only.
pub(super) fn lifted(
    tracker: &GraphTracker,
    observed: &[ViewDetections],
    twins: &BTreeSet<ObjectId>,
) -> Result<Option<Lifted>> {
    let identical: Vec<&Node> = tracker
        .graph
        .nodes()
        .iter()
        .filter(|n| twins.contains(&n.id))
        .collect();
    if identical.is_empty() {
        return Ok(None);
    }
    let mut held: Vec<(usize, usize)> = Vec::new();
    let mut named: Option<ObjectId> = None;
    for (v, view) in observed.iter().enumerate() {
        let kind: Vec<usize> = (0..view.detections.len())
            .filter(|&d| {
                identical
                    .iter()
                    .any(|n| n.class == view.detections[d].label)
            })
            .collect();
        let Some(i) = held_among(tracker, view, &kind)? else {
            continue;
        };
        let d = kind[i];
        held.push((v, d));
        if !fixed_without_pose(view) {
            continue;
        }
        let det = &view.detections[d];
        let Some(c) = det.mask.centroid() else {
            continue;
        };
        let margin = UNDER_MARGIN * view.diagonal_px() as f32;
        // (|dx| to the held detection's column, how much of the old grounding another
        // detection of the kind covers now, id) per node standing under it.
        let under: Vec<(f32, f32, &ObjectId)> = identical
            .iter()
            .filter(|n| n.class == det.label && attributes_agree(&n.attributes, &det.attributes))
            .filter_map(|n| {
                let g = n.views.get(&view.view)?;
                (spans_below(c, g.bbox(), margin) && g.centroid().y > c.y).then(|| {
                    let still_there = kind
                        .iter()
                        .filter(|&&o| o != d)
                        .map(|&o| {
                            let now = &view.detections[o].mask;
                            g.mask().containment_in(now).map_or(0.0, |x| x as f32)
                        })
                        .fold(0.0, f32::max);
                    ((g.centroid().x - c.x).abs(), still_there, &n.id)
                })
            })
            .collect();
        // The one lifted left its place: a look-alike still seen where it stood (often more
        // of it, no longer hidden by the lifted one) stayed, however well it lines up.
        let least = under.iter().map(|u| u.1).fold(f32::INFINITY, f32::min);
        let below = under
            .iter()
            .filter(|u| u.1 <= least + STILL_THERE_MARGIN)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|u| u.2.clone());
        match (below, &named) {
            (Some(b), Some(n)) if &b != n => return Ok(None),
            (Some(b), _) => named = Some(b),
            (None, _) => {}
        }
    }
    Ok(named.map(|node| Lifted { node, held }))
}

/// How much more of a candidate's old place a detection may still cover than the least
/// covered candidate's, and the candidate still count as the one lifted (mask jitter).
const STILL_THERE_MARGIN: f32 = 0.25;

/// Which of `view`'s detections `dets` the closed gripper holds, by the relation rules'
/// `holding` vote in this view alone ([`held_in_view`]): an index into `dets`.
fn held_among(
    tracker: &GraphTracker,
    view: &ViewDetections,
    dets: &[usize],
) -> Result<Option<usize>> {
    if dets.is_empty() {
        return Ok(None);
    }
    // The rules name their objects; detections have no ids yet.
    let names: Vec<ObjectId> = (0..dets.len())
        .map(|i| ObjectId::new(format!("d{i}")))
        .collect();
    let scene = ViewScene {
        view: &view.view,
        objects: dets
            .iter()
            .zip(&names)
            .map(|(&d, id)| SceneObject {
                id,
                class: &view.detections[d].label,
                mask: &view.detections[d].mask,
            })
            .collect(),
        gripper: view.gripper.as_ref(),
        geometry: Some(&view.geometry),
        seen: None,
    };
    held_in_view(&scene, &tracker.config.relations)
}

/// Gives `node` the held detection `d` of view `v`; the node that had it takes `node`'s
/// detection there, if any.
pub(super) fn give(matches: &mut Matches, node: &ObjectId, v: usize, d: usize) {
    let holder = matches
        .iter()
        .find(|(k, &e)| k.1 == v && e == d)
        .map(|(k, _)| k.0.clone());
    if holder.as_ref() == Some(node) {
        return;
    }
    let mine = matches.remove(&(node.clone(), v));
    if let Some(h) = holder {
        matches.remove(&(h.clone(), v));
        if let Some(m) = mine {
            matches.insert((h, v), m);
        }
    }
    matches.insert((node.clone(), v), d);
}

#[cfg(test)]
mod tests {
    use super::super::{AllRelevant, GraphTracker, Observation, TrackerConfig};
    use crate::association::{Detection, ViewDetections};
    use crate::graph::Node;
    use crate::ids::{ObjectId, ViewId};
    use crate::mask::{Mask, PixelBox, PixelPoint};

    /// A cup; both cups look alike (one embedding).
    fn cup(x0: u32, y0: u32, x1: u32, y1: u32) -> Detection {
        let mut m = Mask::new(160, 120).unwrap();
        m.fill_box(PixelBox::new(x0, y0, x1, y1));
        let mut d = Detection::new("cup", m);
        d.embedding = Some(vec![1.0, 0.0, 0.0]);
        d
    }

    fn fingers(left: PixelBox, right: PixelBox) -> Mask {
        let mut m = Mask::new(160, 120).unwrap();
        m.fill_box(left);
        m.fill_box(right);
        m
    }

    /// A static side view without a pose, fingers at `fingers_y`.
    fn side(detections: Vec<Detection>, fingers_y: u32) -> ViewDetections {
        let (y0, y1) = (fingers_y, fingers_y + 14);
        ViewDetections {
            view: ViewId::new("side"),
            detections,
            gripper: Some(fingers(
                PixelBox::new(57, y0, 59, y1),
                PixelBox::new(73, y0, 75, y1),
            )),
            geometry: crate::ViewGeometry::default(),
        }
    }

    /// A camera on the gripper, its fingers at the bottom of the image.
    fn wrist(detections: Vec<Detection>) -> ViewDetections {
        ViewDetections {
            view: ViewId::new("wrist"),
            detections,
            gripper: Some(fingers(
                PixelBox::new(40, 90, 46, 120),
                PixelBox::new(98, 90, 104, 120),
            )),
            geometry: crate::ViewGeometry {
                wrist: true,
                ..crate::ViewGeometry::default()
            },
        }
    }

    fn both(side: ViewDetections, wrist: ViewDetections, gripper_closed: bool) -> Observation {
        Observation {
            views: vec![side, wrist],
            gripper_closed,
        }
    }

    fn tracker(before: &Observation) -> GraphTracker {
        let views = vec![ViewId::new("side"), ViewId::new("wrist")];
        GraphTracker::init(
            "swap the cups",
            views,
            before,
            &AllRelevant,
            TrackerConfig::default(),
        )
        .unwrap()
    }

    /// The cup nearest `y` (image row) in `view`.
    fn at(t: &GraphTracker, view: &str, x: f32, y: f32) -> ObjectId {
        let d = |n: &Node| {
            let c = n.views[&ViewId::new(view)].centroid();
            c.distance(&PixelPoint::new(x, y))
        };
        t.graph()
            .nodes()
            .iter()
            .filter(|n| n.class == "cup" && n.views.contains_key(&ViewId::new(view)))
            .min_by(|a, b| d(a).total_cmp(&d(b)))
            .map(|n| n.id.clone())
            .unwrap()
    }

    fn centroid(t: &GraphTracker, id: &ObjectId, view: &str) -> PixelPoint {
        t.graph().node(id.as_str()).unwrap().views[&ViewId::new(view)].centroid()
    }

    /// Side view: cup A, and B well to its right. Wrist view (right above A): A up in the
    /// image, B by the fingers. Returns the tracker, A and B.
    fn cups_apart() -> (GraphTracker, ObjectId, ObjectId) {
        let before = both(
            side(vec![cup(60, 62, 72, 78), cup(90, 62, 102, 78)], 0),
            wrist(vec![cup(110, 20, 130, 40), cup(40, 90, 56, 106)]),
            false,
        );
        let t = tracker(&before);
        let (a, b) = (at(&t, "side", 66.0, 70.0), at(&t, "side", 96.0, 70.0));
        (t, a, b)
    }

    /// The graph holds A, seen between the wrist view's fingers; B is not seen there.
    fn held_between_the_wrists_fingers(t: &GraphTracker, a: &ObjectId, b: &ObjectId) {
        assert_eq!(
            t.graph().robot().holding.as_ref(),
            Some(a),
            "the lifted cup is A"
        );
        let held = centroid(t, a, "wrist");
        assert!(
            held.distance(&PixelPoint::new(72.0, 89.0)) < 2.0,
            "A is between the fingers: {held:?}"
        );
        assert!(!t.is_seen_in(b, &ViewId::new("wrist")), "B is not");
    }

    #[test]
    fn a_lifted_cup_is_the_one_under_it_not_the_one_behind() {
        // Side view: cup A in front (lower in the image), identical cup B right behind it,
        // partly hidden. Wrist view (right above A): A in the middle, B beyond.
        let before = both(
            side(vec![cup(60, 62, 72, 78), cup(62, 50, 74, 62)], 0),
            wrist(vec![cup(60, 50, 84, 74), cup(64, 8, 84, 28)]),
            false,
        );
        let mut t = tracker(&before);
        let (a, b) = (at(&t, "side", 66.0, 70.0), at(&t, "side", 68.0, 56.0));
        // Lifted straight up: in the side view A rises towards B's old place while B, no
        // longer hidden, shows whole (nearer A's old place than the lifted A is); in the wrist
        // view A fills the space between the fingers.
        let after = both(
            side(vec![cup(60, 38, 72, 54), cup(62, 50, 74, 70)], 36),
            wrist(vec![cup(46, 60, 98, 118), cup(64, 4, 84, 22)]),
            true,
        );
        t.update(&after, &AllRelevant).unwrap();
        assert_lifted_and_stayed(&t, &a, &b, 55.0);
    }

    /// The gripper holds `a`, in the air in the side view (centroid above row 50), and `b`
    /// stayed on the table (centroid below row `b_below_y`).
    fn assert_lifted_and_stayed(t: &GraphTracker, a: &ObjectId, b: &ObjectId, b_below_y: f32) {
        assert_eq!(
            t.graph().robot().holding.as_ref(),
            Some(a),
            "the lifted cup is A"
        );
        let (ca, cb) = (centroid(t, a, "side"), centroid(t, b, "side"));
        assert!(ca.y < 50.0, "A is in the air: {ca:?}");
        assert!(cb.y > b_below_y, "B stays: {cb:?}");
    }

    #[test]
    fn a_lifted_cup_is_the_one_that_left_its_place_not_the_look_alike_in_its_column() {
        // Side view: A in front, B right behind it, mostly hidden: B's visible sliver lines
        // up with A's column better than A's own box does.
        let before = both(
            side(vec![cup(60, 62, 72, 78), cup(63, 52, 71, 62)], 0),
            wrist(vec![cup(60, 50, 84, 74), cup(64, 8, 84, 28)]),
            false,
        );
        let mut t = tracker(&before);
        let (a, b) = (at(&t, "side", 66.0, 70.0), at(&t, "side", 67.0, 57.0));
        // A lifted a little off-centre, right over B's sliver; B, uncovered, still stands
        // where it stood.
        let after = both(
            side(vec![cup(61, 30, 73, 46), cup(63, 52, 71, 66)], 30),
            wrist(vec![cup(46, 60, 98, 118), cup(64, 4, 84, 22)]),
            true,
        );
        t.update(&after, &AllRelevant).unwrap();
        assert_lifted_and_stayed(&t, &a, &b, 50.0);
    }

    #[test]
    fn a_cup_held_by_its_rim_with_the_far_finger_hidden_is_still_the_lifted_one() {
        // As `cups_apart`, lifted, but the side view shows one finger (the far one hides behind the cup) and
        // the cup, grasped at its rim, hangs below the fingertips: 12 % of it lies in the
        // fingers' hull, under the relation rule's 20 %.
        let (mut t, a, b) = cups_apart();
        let mut lifted = side(vec![cup(60, 40, 72, 60), cup(90, 62, 102, 78)], 0);
        let mut one_finger = Mask::new(160, 120).unwrap();
        one_finger.fill_box(PixelBox::new(58, 30, 61, 44));
        lifted.gripper = Some(one_finger);
        let after = both(lifted, wrist(vec![cup(46, 60, 98, 118)]), true);
        t.update(&after, &AllRelevant).unwrap();
        held_between_the_wrists_fingers(&t, &a, &b);
    }

    #[test]
    fn the_wrist_view_holds_the_cup_the_side_view_saw_lifted() {
        let (mut t, a, b) = cups_apart();
        assert_eq!(
            at(&t, "wrist", 120.0, 30.0),
            a,
            "set-up: A is up in the wrist view"
        );
        // A lifted: it shows between the fingers in the wrist view, where B's last sighting
        // was nearest; B is out of the wrist's sight.
        let after = both(
            side(vec![cup(60, 42, 72, 58), cup(90, 62, 102, 78)], 40),
            wrist(vec![cup(46, 60, 98, 118)]),
            true,
        );
        t.update(&after, &AllRelevant).unwrap();
        held_between_the_wrists_fingers(&t, &a, &b);
    }
}
