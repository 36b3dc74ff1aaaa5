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
//!
//! Across views ([`across_views`]): association leaves identical objects that no geometry pairs
//! unlinked rather than swap them, so one cup can stand as one node per view. Two still nodes
//! of one class and attributes, each matched this step only in views the other is not
//! matched in, both on (or in) one support, which is matched this step in all of those views,
//! with no third node of their kind seen on it, are one object: each view that sees the
//! support sees one such object on it. The same [`MERGE_STEPS`] streak, then the same merge;
//! in a `G_0` confirmed over still frames the frames are the streak, and such a pair there is
//! merged at once ([`GraphTracker::init_confirmed`]), before a planner binds a role to half
//! of it.

use super::matching::overlap_of_smaller;
use super::{GraphTracker, TrackerRule, UpdateReport};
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

/// This step's `(older, younger)` pairs of nodes that are one object seen as one node per view
/// (module docs), one to one.
pub(super) fn across_views(tracker: &GraphTracker) -> Vec<(ObjectId, ObjectId)> {
    let graph = &tracker.graph;
    let mut seen_in: BTreeMap<&ObjectId, BTreeSet<&ViewId>> = BTreeMap::new();
    for (id, view) in &tracker.seen_now {
        seen_in.entry(id).or_default().insert(view);
    }
    let supports = tracker.supports();
    let held = graph.robot().holding.as_ref();
    let still = |n: &Node| !tracker.tracks.carried(&n.id) && Some(&n.id) != held;
    let support = |n: &Node| supports.get(&n.id).copied().flatten();
    let nodes = graph.nodes();
    let mut found = Vec::new();
    for (i, a) in nodes.iter().enumerate() {
        let (Some(va), Some(s)) = (seen_in.get(&a.id), support(a)) else {
            continue;
        };
        if !still(a) {
            continue;
        }
        for b in &nodes[i + 1..] {
            let Some(vb) = seen_in.get(&b.id) else {
                continue;
            };
            if b.class != a.class
                || b.attributes != a.attributes
                || !still(b)
                || support(b) != Some(s)
                || !va.is_disjoint(vb)
            {
                continue;
            }
            let support_seen = seen_in
                .get(s)
                .is_some_and(|vs| va.is_subset(vs) && vb.is_subset(vs));
            // A third one seen on it (a node only remembered there is no sighting).
            let third = nodes.iter().any(|c| {
                c.id != a.id
                    && c.id != b.id
                    && seen_in.contains_key(&c.id)
                    && c.class == a.class
                    && c.attributes == a.attributes
                    && support(c) == Some(s)
            });
            if support_seen && !third {
                found.push((a.id.clone(), b.id.clone()));
            }
        }
    }
    let count = |f: &dyn Fn(&(ObjectId, ObjectId)) -> bool| found.iter().filter(|p| f(p)).count();
    let once = |id: &ObjectId| count(&|p| &p.0 == id || &p.1 == id) == 1;
    found
        .iter()
        .filter(|(a, b)| once(a) && once(b))
        .cloned()
        .collect()
}

impl GraphTracker {
    /// Counts this step's pairs (a stale node and a live one where it was, when `Merge` is on;
    /// one node per view, when `MergeAcrossViews` is) and merges those seen for
    /// [`MERGE_STEPS`] steps in a row; records the merges in `report` (its lists name the
    /// surviving ids) and returns the rule of each. Any other pair's count starts over.
    pub(super) fn merge_split(
        &mut self,
        observed: &[ViewDetections],
        report: &mut UpdateReport,
    ) -> Result<Vec<TrackerRule>> {
        let streaks: BTreeMap<ObjectId, Streak<ObjectId>> = self
            .tracks
            .iter_mut()
            .filter_map(|(id, t)| Some((id.clone(), t.merging.take()?)))
            .collect();
        let mut candidates = Vec::new();
        if self.config.is_on(TrackerRule::Merge) {
            candidates.extend(
                pairs(self, observed)
                    .into_iter()
                    .map(|p| (p, TrackerRule::Merge)),
            );
        }
        if self.config.is_on(TrackerRule::MergeAcrossViews) {
            let across = across_views(self).into_iter();
            candidates.extend(across.map(|p| (p, TrackerRule::MergeAcrossViews)));
        }
        let mut rules = Vec::new();
        for ((stale, live), rule) in candidates {
            if !self.graph.contains(stale.as_str()) || !self.graph.contains(live.as_str()) {
                continue; // one of them was merged into a third node just now
            }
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
            rules.push(rule);
        }
        Ok(rules)
    }

    /// Makes `stale` and `live` one node, the older of the two; returns `(retired, survivor)`.
    pub(super) fn merge(
        &mut self,
        stale: &ObjectId,
        live: &ObjectId,
    ) -> Result<(ObjectId, ObjectId)> {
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
#[path = "merge_tests.rs"]
mod tests;
