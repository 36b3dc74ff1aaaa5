//! A node whose colour was read wrong: the colour head (or a colour read from its pixels) named
//! it once and the name stuck, because matching
//! never lets a detection of another colour join a node. Every later detection of the object,
//! in its true colour, was then turned away, the node went stale at its first grounding, and
//! the true colour became a second node (a pink plate named "purple" in `G_0`, seen "pink"
//! from then on). Here such a detection is the node seen again when nothing else can be: in a
//! view not on the gripper it lies where the node's mask was (a still view's objects do not
//! overlap; a moving one's predictions can land on anything), it is relevant (a distractor of
//! another colour is not a node, so no node would claim it), no other node has its colour, and
//! the node is neither carried nor matched in that view. A node seen only so for
//! [`RECOLOUR_STEPS`] steps in a row takes the colour seen.

use super::context::{attributes_agree, StepContext};
use super::matching::{overlap_of_smaller, taken_in, Matches, Predictions, Summaries};
use super::{GraphTracker, RelevanceFilter};
use crate::association::ViewDetections;
use crate::ids::ObjectId;
use crate::streak::Streak;
use std::collections::{BTreeMap, BTreeSet};

/// Least overlap (intersection over the smaller mask) between a node's expected mask and a
/// detection of another colour for the detection to be that node. Not IoU: what stood on the
/// object may have left since (a plate's visible part grows from a crescent round a cup to
/// the whole plate). Two objects' visible parts in a still view hardly overlap at all.
pub const RECOLOUR_MIN_OVERLAP: f64 = 0.6;

/// Consecutive steps a node is seen only in one other colour before it takes that colour (one
/// frame's confusion changes nothing).
pub const RECOLOUR_STEPS: u32 = 2;

/// The attribute this applies to.
const COLOUR: &str = "color";

/// Adds to `matches` the detections of another colour that can only be an unmatched node seen
/// again (see the module docs); returns those nodes with the colour they were seen in, for
/// [`GraphTracker::settle_colours`]. A node matched in its own colour in some view this step
/// is not listed.
pub(super) fn rematch(
    tracker: &GraphTracker,
    observed: &[ViewDetections],
    summaries: &Summaries,
    prediction: &Predictions<'_>,
    step: &StepContext,
    relevance: &dyn RelevanceFilter,
    matches: &mut Matches,
) -> BTreeMap<ObjectId, String> {
    let nodes = tracker.graph.nodes();
    let agreeing: BTreeSet<ObjectId> = matches.keys().map(|(id, _)| id.clone()).collect();
    let mut seen: BTreeMap<ObjectId, String> = BTreeMap::new();
    for (v, view) in observed.iter().enumerate() {
        if view.geometry.wrist {
            continue;
        }
        let taken = taken_in(matches, v);
        // (overlap, node index, detection index), best first.
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (n, node) in nodes.iter().enumerate() {
            let Some(colour) = node.attributes.get(COLOUR) else {
                continue;
            };
            if step.carried.contains(&node.id) || matches.contains_key(&(node.id.clone(), v)) {
                continue;
            }
            // (Views off the gripper are never `Predicted::stale`.)
            let Some(p) = prediction.get(&(node.id.clone(), view.view.clone())) else {
                continue;
            };
            for (d, (det, s)) in view.detections.iter().zip(&summaries[v]).enumerate() {
                let other = det.attributes.get(COLOUR).filter(|c| *c != colour);
                if taken.contains(&d)
                    || det.label != node.class
                    || other.is_none()
                    || !relevance.is_relevant(det)
                {
                    continue;
                }
                // Another node may be this detection's object: then it is not this one.
                let claimed = nodes.iter().any(|m| {
                    m.id != node.id
                        && m.class == det.label
                        && attributes_agree(&m.attributes, &det.attributes)
                });
                if claimed {
                    continue;
                }
                let overlap = overlap_of_smaller(&p.mask, &p.summary, &det.mask, s);
                if overlap >= RECOLOUR_MIN_OVERLAP {
                    pairs.push((overlap, n, d));
                }
            }
        }
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let (mut used_n, mut used_d) = (BTreeSet::new(), BTreeSet::new());
        for (_, n, d) in pairs {
            if !used_n.insert(n) || !used_d.insert(d) {
                continue;
            }
            let node = &nodes[n];
            matches.insert((node.id.clone(), v), d);
            if let Some(c) = view.detections[d].attributes.get(COLOUR) {
                if !agreeing.contains(&node.id) {
                    seen.insert(node.id.clone(), c.clone());
                }
            }
        }
    }
    seen
}

impl GraphTracker {
    /// Counts this step's sightings in another colour ([`rematch`]): a node seen so for
    /// [`RECOLOUR_STEPS`] steps in a row, always in the same colour, takes it (and its name, when
    /// that was its colour and class). Any other node's count starts over.
    pub(super) fn settle_colours(&mut self, seen: &BTreeMap<ObjectId, String>) {
        let streaks: BTreeMap<ObjectId, Streak<String>> = self
            .tracks
            .iter_mut()
            .filter_map(|(id, t)| Some((id.clone(), t.recolour.take()?)))
            .collect();
        for (id, colour) in seen {
            let streak = Streak::next(streaks.get(id).cloned(), colour.clone());
            if !streak.reached(RECOLOUR_STEPS) {
                self.tracks.entry(id).recolour = Some(streak);
                continue;
            }
            if let Some(node) = self.graph.node_mut(id.as_str()) {
                let old = node.attributes.insert(COLOUR.into(), colour.clone());
                if old.is_some_and(|o| node.name == format!("{o} {}", node.class)) {
                    node.name = format!("{colour} {}", node.class);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use crate::association::Detection;
    use crate::ids::ViewId;
    use crate::tracker::tests::{boxed, obs};
    use crate::tracker::{AllRelevant, GraphTracker, TrackerConfig};

    fn plate(colour: &str, x: u32) -> Detection {
        let mut d = Detection::new("plate", boxed(x, 60, 40, 12));
        d.attributes.insert("color".into(), colour.into());
        d
    }

    fn tracker(first: Vec<Detection>) -> GraphTracker {
        GraphTracker::init(
            "t",
            vec![ViewId::new("side")],
            &obs(first),
            &AllRelevant,
            TrackerConfig::default(),
        )
        .unwrap()
    }

    fn names(t: &GraphTracker) -> Vec<(String, String)> {
        t.graph()
            .nodes()
            .iter()
            .map(|n| (n.id.to_string(), n.name.clone()))
            .collect()
    }

    #[test]
    fn a_plate_named_wrong_at_the_start_is_seen_again_and_renamed() {
        let mut t = tracker(vec![plate("purple", 20)]);
        // One step in its true colour: the same node, seen, still named as before.
        let report = t
            .update(&obs(vec![plate("pink", 21)]), &AllRelevant)
            .unwrap();
        assert!(report.added.is_empty(), "{report:?}");
        assert_eq!(names(&t), [("plate_1".into(), "purple plate".into())]);
        assert!(t.graph().node("plate_1").unwrap().visible);
        // The second in a row: renamed; later steps match it as usual.
        t.update(&obs(vec![plate("pink", 20)]), &AllRelevant)
            .unwrap();
        assert_eq!(names(&t), [("plate_1".into(), "pink plate".into())]);
        for _ in 0..3 {
            let report = t
                .update(&obs(vec![plate("pink", 20)]), &AllRelevant)
                .unwrap();
            assert_eq!(report.matched.len(), 1);
            assert!(report.added.is_empty());
        }
        assert_eq!(names(&t), [("plate_1".into(), "pink plate".into())]);
        // It survives a freeze and thaw.
        let thawed = GraphTracker::thaw(t.freeze().unwrap()).unwrap();
        assert_eq!(names(&thawed), names(&t));
    }

    #[test]
    fn a_plate_that_shows_more_of_itself_once_uncovered_is_still_itself() {
        // At the start a cup hides most of the plate: its mask is the left end alone.
        let mut left = Detection::new("plate", boxed(20, 60, 10, 12));
        left.attributes.insert("color".into(), "purple".into());
        let mut t = tracker(vec![left]);
        for _ in 0..2 {
            t.update(&obs(vec![plate("pink", 20)]), &AllRelevant)
                .unwrap();
        }
        assert_eq!(names(&t), [("plate_1".into(), "pink plate".into())]);
    }

    #[test]
    fn one_frame_in_another_colour_changes_nothing() {
        let mut t = tracker(vec![plate("pink", 20)]);
        for colour in ["purple", "pink", "purple", "pink"] {
            t.update(&obs(vec![plate(colour, 20)]), &AllRelevant)
                .unwrap();
        }
        assert_eq!(names(&t), [("plate_1".into(), "pink plate".into())]);
    }

    #[test]
    fn a_detection_another_node_could_be_is_left_to_it() {
        // A pink plate elsewhere: a pink detection where the purple one was may be it (moved),
        // so it is not taken for the purple one.
        let mut t = tracker(vec![plate("purple", 20), plate("pink", 100)]);
        for _ in 0..3 {
            t.update(&obs(vec![plate("pink", 20)]), &AllRelevant)
                .unwrap();
        }
        let names = names(&t);
        assert!(
            names.contains(&("plate_1".into(), "purple plate".into())),
            "{names:?}"
        );
    }

    #[test]
    fn far_from_the_node_a_detection_of_another_colour_is_a_new_object() {
        let mut t = tracker(vec![plate("purple", 20)]);
        for _ in 0..3 {
            t.update(&obs(vec![plate("pink", 100)]), &AllRelevant)
                .unwrap();
        }
        let names = names(&t);
        assert_eq!(names.len(), 2, "{names:?}");
        assert!(names.contains(&("plate_1".into(), "purple plate".into())));
    }
}
