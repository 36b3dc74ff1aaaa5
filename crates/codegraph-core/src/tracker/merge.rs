//! One object, two nodes. A still object can end up with two: seen in two views at `G_0`
//! without the views linking their detections (a plate named "cyan" in the shoulder view and
//! "green" in the wrist view), or named wrong once and seen in its true colour later by a node
//! that already had that colour. Then one node takes every sighting and the other goes stale
//! at its last grounding; a planner that bound a role to the stale one asks for an object no
//! view will show again (Swap Cups, realistic, clutter 8: 44 of 247 failures at 8 seeds ended
//! with a plan's plate unseen for 8 steps or more, against 2 of 1353 successes).
//! [`recolour`](super::recolour) cannot help there: the other node claims the detection.
//!
//! Here: in a view not on the gripper (its objects stay where they are unless carried), a node
//! seen in no view, and another of its class matched there this step whose mask lies where the
//! first one's last mask was (intersection over the smaller mask >= [`MERGE_MIN_OVERLAP`]), are
//! one object, when neither has ever been carried (an object carried away leaves its last
//! grounding behind, and another may be set down just there) and no support relation joins them
//! (a cup stacked on its twin). Visible masks of two still objects hardly overlap at all: one in
//! front of another hides it, it does not cover where the other's visible part was. Seen so for
//! [`MERGE_STEPS`] steps in a row, one to one, the two become the older node: it takes the
//! other's groundings (the stale one's where the other has none), attributes, name and
//! relations, and the planner's task memory names it wherever it named the other
//! ([`rename_in_memory`]; [`UpdateReport::merged`](super::UpdateReport::merged) tells a caller
//! that keeps its own copy).

use super::matching::overlap_of_smaller;
use super::{GraphTracker, UpdateReport};
use crate::association::ViewDetections;
use crate::error::{CoreError, Result};
use crate::graph::{Edge, Node, Relation};
use crate::ids::{ObjectId, ViewId};
use crate::streak::Streak;
use std::collections::{BTreeMap, BTreeSet};

/// Least overlap (intersection over the smaller mask) of a stale node's last mask and another
/// node's mask now, in a view not on the gripper, for the two to be one object. Not IoU: a
/// plate's visible part grows and shrinks as what stands on it comes and goes.
pub const MERGE_MIN_OVERLAP: f64 = 0.6;

/// Consecutive steps two nodes must look like one object before they are merged (a detector
/// that merges two neighbours into one detection does so in one frame, not three in a row).
pub const MERGE_STEPS: u32 = 3;

/// This step's `(stale, live)` pairs (module docs), one to one. Runs every step: the cheap
/// tests (seen, carried, class) come first, masks are compared only for the pairs left, and
/// edges are looked at only for pairs that overlap.
fn pairs(tracker: &GraphTracker, observed: &[ViewDetections]) -> Vec<(ObjectId, ObjectId)> {
    let nodes = tracker.graph.nodes();
    let seen: BTreeSet<&ObjectId> = tracker.seen_now.iter().map(|(id, _)| id).collect();
    let seen_in: BTreeSet<(&ObjectId, &ViewId)> =
        tracker.seen_now.iter().map(|(id, v)| (id, v)).collect();
    let views: Vec<&ViewId> = observed
        .iter()
        .filter(|v| !v.geometry.wrist)
        .map(|v| &v.view)
        .collect();
    let still = |n: &&Node| !tracker.tracks.carried(&n.id);
    let stale: Vec<&Node> = nodes
        .iter()
        .filter(still)
        .filter(|n| !seen.contains(&n.id))
        .collect();
    if stale.is_empty() {
        return Vec::new();
    }
    let joined = |a: &ObjectId, b: &ObjectId| {
        tracker.graph.edges().iter().any(|e| {
            e.rel != Relation::Near
                && ((&e.src == a && &e.dst == b) || (&e.src == b && &e.dst == a))
        })
    };
    let mut found: Vec<(ObjectId, ObjectId)> = Vec::new();
    for stale in stale {
        for live in nodes.iter().filter(still) {
            if live.class != stale.class || !seen.contains(&live.id) {
                continue;
            }
            let one = views.iter().any(|&view| {
                if !seen_in.contains(&(&live.id, view)) {
                    return false;
                }
                let (Some(a), Some(b)) = (stale.views.get(view), live.views.get(view)) else {
                    return false;
                };
                overlap_of_smaller(a.mask(), &a.summary(), b.mask(), &b.summary())
                    >= MERGE_MIN_OVERLAP
            });
            if one && !joined(&stale.id, &live.id) {
                found.push((stale.id.clone(), live.id.clone()));
            }
        }
    }
    let count = |f: &dyn Fn(&(ObjectId, ObjectId)) -> bool| found.iter().filter(|p| f(p)).count();
    found
        .iter()
        .filter(|(s, l)| count(&|p| &p.0 == s) == 1 && count(&|p| &p.1 == l) == 1)
        .cloned()
        .collect()
}

impl GraphTracker {
    /// Counts this step's pairs and merges those seen for [`MERGE_STEPS`] steps in a row;
    /// records the merges in `report` (its lists name the surviving ids). Any other pair's
    /// count starts over.
    pub(super) fn merge_split(
        &mut self,
        observed: &[ViewDetections],
        report: &mut UpdateReport,
    ) -> Result<()> {
        let streaks: BTreeMap<ObjectId, Streak<ObjectId>> = self
            .tracks
            .iter_mut()
            .filter_map(|(id, t)| Some((id.clone(), t.merging.take()?)))
            .collect();
        for (stale, live) in pairs(self, observed) {
            let streak = Streak::next(streaks.get(&stale).cloned(), live);
            if !streak.reached(MERGE_STEPS) {
                self.tracks.entry(&stale).merging = Some(streak);
                continue;
            }
            let (retired, survivor) = self.merge(&stale, &streak.of)?;
            for list in [
                &mut report.matched,
                &mut report.added,
                &mut report.reappeared,
            ] {
                for id in list.iter_mut() {
                    if *id == retired {
                        id.clone_from(&survivor);
                    }
                }
                list.sort();
                list.dedup();
            }
            report.merged.push((retired, survivor));
        }
        Ok(())
    }

    /// Makes `stale` and `live` one node, the older of the two; returns `(retired, survivor)`.
    fn merge(&mut self, stale: &ObjectId, live: &ObjectId) -> Result<(ObjectId, ObjectId)> {
        let unknown = |id: &ObjectId| CoreError::UnknownObject {
            id: id.to_string(),
            context: "merge".into(),
        };
        let position = |id: &ObjectId| self.graph.nodes().iter().position(|n| &n.id == id);
        let (s, l) = (
            position(stale).ok_or_else(|| unknown(stale))?,
            position(live).ok_or_else(|| unknown(live))?,
        );
        let (survivor, retired) = if s < l {
            (stale.clone(), live.clone())
        } else {
            (live.clone(), stale.clone())
        };
        let (stale_node, live_node) =
            (self.graph.nodes()[s].clone(), self.graph.nodes()[l].clone());
        let mut views = stale_node.views;
        views.extend(live_node.views);
        let rename = |id: &ObjectId| {
            if *id == retired {
                survivor.clone()
            } else {
                id.clone()
            }
        };
        let edges: Vec<Edge> = self
            .graph
            .edges()
            .iter()
            .map(|e| Edge::new(rename(&e.src), e.rel, rename(&e.dst)))
            .filter(|e| e.src != e.dst)
            .collect();
        self.graph.remove_node(retired.as_str());
        let node = self
            .graph
            .node_mut(survivor.as_str())
            .ok_or_else(|| unknown(&survivor))?;
        node.views = views;
        node.attributes = live_node.attributes;
        node.name = live_node.name;
        node.visible = live_node.visible;
        node.last_seen_step = live_node.last_seen_step;
        self.graph.set_edges(edges)?;
        self.tracks.merge(&retired, &survivor, live);
        self.seen_now = std::mem::take(&mut self.seen_now)
            .into_iter()
            .map(|(id, v)| (rename(&id), v))
            .collect();
        if let Some((id, _)) = &mut self.landing {
            *id = rename(id);
        }
        rename_in_memory(&mut self.graph.task_memory, &retired, &survivor);
        Ok((retired, survivor))
    }
}

/// Rewrites planner task memory after the node `from` was merged into `to`: every string equal
/// to `from` (in lists and as an object's value) and every object key equal to it becomes `to`.
/// Where an object already has the key `to`, that entry is kept and `from`'s dropped (the two
/// described one object; the survivor's is the older). Iterative, so any nesting is safe.
pub fn rename_in_memory(memory: &mut [serde_json::Value], from: &ObjectId, to: &ObjectId) {
    use serde_json::Value;
    let (from, to) = (from.as_str(), to.as_str());
    let mut stack: Vec<&mut Value> = memory.iter_mut().collect();
    while let Some(value) = stack.pop() {
        match value {
            Value::String(s) if s == from => to.clone_into(s),
            Value::Array(items) => stack.extend(items.iter_mut()),
            Value::Object(map) => {
                if let Some(v) = map.remove(from) {
                    map.entry(to.to_owned()).or_insert(v);
                }
                stack.extend(map.values_mut());
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::association::Detection;
    use crate::tracker::tests::boxed;
    use crate::tracker::{AllRelevant, Observation, TrackerConfig};

    /// A plate, with an appearance embedding (one per colour, so the views can link a green
    /// plate's detections by appearance).
    fn plate(colour: &str, x: u32, w: u32) -> Detection {
        let mut d = Detection::new("plate", boxed(x, 60, w, 12));
        d.attributes.insert("color".into(), colour.into());
        d.embedding = Some(if colour == "green" {
            vec![1.0, 0.0]
        } else {
            vec![0.0, 1.0]
        });
        d
    }

    /// What the side and the top view see (neither is on the gripper).
    fn seen(side: Vec<Detection>, top: Vec<Detection>) -> Observation {
        let view = |name: &str, detections| ViewDetections {
            view: ViewId::new(name),
            detections,
            gripper: None,
            geometry: crate::ViewGeometry::default(),
        };
        Observation {
            views: vec![view("side", side), view("top", top)],
            gripper_closed: false,
        }
    }

    /// `G_0` with one plate split in two: "cyan" in the side view, "green" in the top view
    /// (attributes that disagree are never linked across views).
    fn split() -> GraphTracker {
        GraphTracker::init(
            "t",
            vec![ViewId::new("side"), ViewId::new("top")],
            &seen(vec![plate("cyan", 20, 40)], vec![plate("green", 90, 40)]),
            &AllRelevant,
            TrackerConfig::default(),
        )
        .unwrap()
    }

    fn ids(t: &GraphTracker) -> Vec<(String, String)> {
        t.graph()
            .nodes()
            .iter()
            .map(|n| (n.id.to_string(), n.name.clone()))
            .collect()
    }

    /// From step 1 on both views see the plate green; the side view shows a little less of it
    /// (something stands on it).
    fn green_now() -> Observation {
        seen(vec![plate("green", 22, 34)], vec![plate("green", 90, 40)])
    }

    #[test]
    fn a_stale_node_where_another_of_its_class_now_stands_is_merged_after_three_steps() {
        let mut t = split();
        assert_eq!(t.graph().nodes().len(), 2, "{:?}", ids(&t));
        t.graph_mut()
            .task_memory
            .push(serde_json::json!({"plan": [["cup_1", "plate_1"]], "plate_2": true}));
        let mut merged = Vec::new();
        for step in 1..=6 {
            let r = t.update(&green_now(), &AllRelevant).unwrap();
            merged.extend(r.merged.clone());
            // The report names the rule that merged them.
            for (retired, survivor) in &r.merged {
                assert!(r.decisions.contains(&crate::RuleDecision {
                    rule: crate::TrackerRule::Merge,
                    kind: crate::DecisionKind::Merged,
                    node: survivor.clone(),
                    view: None,
                    other: Some(retired.clone()),
                }));
            }
            if step < 3 {
                assert_eq!(t.graph().nodes().len(), 2, "step {step}: {:?}", ids(&t));
            }
        }
        let (plate_1, plate_2) = (ObjectId::new("plate_1"), ObjectId::new("plate_2"));
        assert_eq!(merged, vec![(plate_2, plate_1.clone())]);
        assert_eq!(ids(&t), vec![("plate_1".into(), "green plate".into())]);
        let node = &t.graph().nodes()[0];
        assert!(node.visible);
        assert_eq!(node.views.len(), 2);
        assert!(t.is_seen_in(&plate_1, &ViewId::new("top")));
        assert_eq!(
            t.graph().task_memory,
            vec![serde_json::json!({"plan": [["cup_1", "plate_1"]], "plate_1": true})]
        );
        // And the merged tracker survives a freeze/thaw.
        let thawed = GraphTracker::thaw(t.freeze().unwrap()).unwrap();
        assert_eq!(ids(&thawed), ids(&t));
    }

    #[test]
    fn with_the_rule_off_nothing_is_merged() {
        let mut t = split();
        t.config.rules_off = vec![crate::TrackerRule::Merge];
        for _ in 0..6 {
            let r = t.update(&green_now(), &AllRelevant).unwrap();
            assert!(r.merged.is_empty(), "{:?}", r.merged);
        }
        assert_eq!(t.graph().nodes().len(), 2, "{:?}", ids(&t));
    }

    #[test]
    fn a_count_survives_a_freeze_and_thaw() {
        let mut t = split();
        t.update(&green_now(), &AllRelevant).unwrap();
        t.update(&green_now(), &AllRelevant).unwrap();
        let mut t = GraphTracker::thaw(t.freeze().unwrap()).unwrap();
        let r = t.update(&green_now(), &AllRelevant).unwrap();
        assert_eq!(r.merged.len(), 1, "{:?}", ids(&t));
    }

    #[test]
    fn memory_is_rewritten_wherever_it_named_the_retired_node() {
        let mut memory = vec![
            serde_json::json!({"starts": {"plate_2": "x", "cup_1": "plate_2"}, "l": ["plate_2", 3]}),
            serde_json::json!("plate_2"),
            serde_json::json!({"plate_1": 1, "plate_2": 2}),
        ];
        rename_in_memory(
            &mut memory,
            &ObjectId::new("plate_2"),
            &ObjectId::new("plate_1"),
        );
        assert_eq!(
            memory,
            vec![
                serde_json::json!({"starts": {"plate_1": "x", "cup_1": "plate_1"}, "l": ["plate_1", 3]}),
                serde_json::json!("plate_1"),
                serde_json::json!({"plate_1": 1}),
            ]
        );
    }

    #[test]
    fn the_stale_node_seen_again_in_between_starts_the_count_over() {
        let mut t = split();
        for k in 0..8 {
            let side = if k % 3 == 2 {
                plate("cyan", 20, 40)
            } else {
                plate("green", 22, 34)
            };
            let r = t
                .update(
                    &seen(vec![side], vec![plate("green", 90, 40)]),
                    &AllRelevant,
                )
                .unwrap();
            assert!(r.merged.is_empty(), "step {k}");
        }
        assert_eq!(t.graph().nodes().len(), 2);
    }

    #[test]
    fn an_object_seen_elsewhere_is_another_object() {
        let mut t = split();
        for _ in 0..6 {
            let o = seen(vec![plate("green", 100, 40)], vec![plate("green", 90, 40)]);
            assert!(t.update(&o, &AllRelevant).unwrap().merged.is_empty());
        }
        assert_eq!(t.graph().nodes().len(), 2);
    }

    #[test]
    fn an_object_once_carried_is_never_merged() {
        let mut t = split();
        t.tracks.entry(&ObjectId::new("plate_1")).carried = true;
        for _ in 0..6 {
            assert!(t
                .update(&green_now(), &AllRelevant)
                .unwrap()
                .merged
                .is_empty());
        }
        assert_eq!(t.graph().nodes().len(), 2);
    }
}
