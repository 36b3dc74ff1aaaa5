//! Every view must agree on what the closed gripper holds. Picking up one of two identical
//! cups, the lifted cup can land nearer the other one's old place in an oblique view (it rises
//! towards the back of the image) than its own, so that view's matching trades the two ids,
//! while the wrist camera, which saw the cup it closed on right below it, keeps them. The
//! graph then holds the wrong cup and the planner asks to pick the held one forever. When the
//! views' matched detections in the gripper belong to different identical nodes, the views
//! that disagree trade those two nodes' detections, choosing the node whose trades cost least
//! (the matching's own costs): a trade a view's gates forbid is never made.

use super::matching::{Costs, Matches};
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
    costs: &Costs,
    matches: &mut Matches,
) -> Result<()> {
    let nodes = tracker.graph.nodes();
    let identical_to_another = |n: &Node| {
        nodes
            .iter()
            .any(|m| m.id != n.id && m.class == n.class && m.attributes == n.attributes)
    };
    // Per view: the node whose matched detection the gripper holds, among identical objects.
    let mut held: Vec<(usize, ObjectId)> = Vec::new();
    for (v, view) in observed.iter().enumerate() {
        let matched: Vec<(&ObjectId, usize)> = nodes
            .iter()
            .filter(|n| identical_to_another(n))
            .filter_map(|n| Some((&n.id, *matches.get(&(n.id.clone(), v))?)))
            .collect();
        if matched.is_empty() {
            continue;
        }
        let scene = ViewScene {
            view: &view.view,
            objects: matched
                .iter()
                .map(|&(id, d)| SceneObject {
                    id,
                    class: &view.detections[d].label,
                    mask: &view.detections[d].mask,
                })
                .collect(),
            gripper: view.gripper.as_ref(),
            geometry: Some(&view.geometry),
            seen: None,
        };
        if let Some(i) = held_in_view(&scene, &tracker.config.relations)? {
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

#[cfg(test)]
mod tests {
    use super::super::{AllRelevant, GraphTracker, Observation, TrackerConfig};
    use crate::association::{Detection, ViewDetections};
    use crate::ids::{ObjectId, ViewId};
    use crate::mask::{Mask, PixelBox};

    /// A cup; both cups look alike (one embedding).
    fn cup(b: PixelBox) -> Detection {
        let mut m = Mask::new(160, 120).unwrap();
        m.fill_box(b);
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

    fn view(name: &str, detections: Vec<Detection>, gripper: Mask) -> ViewDetections {
        ViewDetections {
            view: ViewId::new(name),
            detections,
            gripper: Some(gripper),
            geometry: crate::ViewGeometry::default(),
        }
    }

    #[test]
    fn a_lifted_cup_is_the_one_the_wrist_saw_below_it_in_every_view() {
        // Side view: cup A in front (lower in the image), identical cup B right behind it,
        // partly hidden. Wrist view (on the gripper, right above A): A in the middle, B beyond.
        let before = Observation {
            views: vec![
                view(
                    "side",
                    vec![
                        cup(PixelBox::new(60, 62, 72, 78)),
                        cup(PixelBox::new(62, 50, 74, 62)),
                    ],
                    fingers(PixelBox::new(58, 0, 60, 14), PixelBox::new(74, 0, 76, 14)),
                ),
                view(
                    "wrist",
                    vec![
                        cup(PixelBox::new(60, 50, 84, 74)),
                        cup(PixelBox::new(64, 8, 84, 28)),
                    ],
                    fingers(
                        PixelBox::new(40, 90, 46, 120),
                        PixelBox::new(98, 90, 104, 120),
                    ),
                ),
            ],
            gripper_closed: false,
        };
        let views = vec![ViewId::new("side"), ViewId::new("wrist")];
        let mut t = GraphTracker::init(
            "swap the cups",
            views,
            &before,
            &AllRelevant,
            TrackerConfig::default(),
        )
        .unwrap();
        let at = |t: &GraphTracker, v: &str, y: f32| -> ObjectId {
            t.graph()
                .nodes()
                .iter()
                .filter(|n| n.class == "cup")
                .min_by(|a, b| {
                    let d =
                        |n: &crate::graph::Node| (n.views[&ViewId::new(v)].centroid().y - y).abs();
                    d(a).total_cmp(&d(b))
                })
                .map(|n| n.id.clone())
                .unwrap()
        };
        let (a, b) = (at(&t, "side", 70.0), at(&t, "side", 56.0));
        assert_eq!(
            at(&t, "wrist", 62.0),
            a,
            "set-up: the wrist sees A in the middle"
        );
        // Grasped and lifted: in the side view A rises towards B's old place while B, no longer
        // hidden, shows whole; in the wrist view A fills the space between the fingers.
        let after = Observation {
            views: vec![
                view(
                    "side",
                    vec![
                        cup(PixelBox::new(61, 38, 73, 54)),
                        cup(PixelBox::new(62, 50, 74, 70)),
                    ],
                    fingers(PixelBox::new(58, 36, 60, 50), PixelBox::new(74, 36, 76, 50)),
                ),
                view(
                    "wrist",
                    vec![
                        cup(PixelBox::new(46, 60, 98, 118)),
                        cup(PixelBox::new(64, 4, 84, 22)),
                    ],
                    fingers(
                        PixelBox::new(40, 90, 46, 120),
                        PixelBox::new(98, 90, 104, 120),
                    ),
                ),
            ],
            gripper_closed: true,
        };
        t.update(&after, &AllRelevant).unwrap();
        let g = t.graph();
        assert_eq!(g.robot().holding.as_ref(), Some(&a), "the lifted cup is A");
        let side =
            |id: &ObjectId| g.node(id.as_str()).unwrap().views[&ViewId::new("side")].centroid();
        assert!(
            side(&a).y < 50.0,
            "A is grounded in the air in the side view: {:?}",
            side(&a)
        );
        assert!(side(&b).y > 55.0, "B stays where it stood: {:?}", side(&b));
    }
}
