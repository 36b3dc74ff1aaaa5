//! A confirmed `G_0` (issue: noisy segmentation at step 0): built from the first k frames of
//! the still scene, before the first action, so one frame's phantom detection or missed object
//! does not decide which nodes and edges the planner binds its roles to.

use super::{GraphTracker, Lifecycle, Observation, RelevanceFilter, TrackerConfig};
use crate::error::{CoreError, Result};
use crate::graph::Edge;
use crate::ids::{ObjectId, StepIndex, ViewId};
use std::collections::BTreeMap;

impl GraphTracker {
    /// `G_0` from `frames`, the first k frames of a scene that has not moved yet (k >= 1):
    /// each view's detections are linked across the frames by where they are and labelled by
    /// vote (objects seen in a minority of frames are left out; see `still`), the frames are
    /// tracked in order, then a node is kept when it was seen in a strict
    /// majority of the k frames, and an edge when it held in a strict majority of the frames in
    /// which both its ends were seen. The result is at step 0. With one frame this is
    /// [`GraphTracker::init`].
    pub fn init_confirmed(
        instruction: impl Into<String>,
        views: Vec<ViewId>,
        frames: &[Observation],
        relevance: &dyn RelevanceFilter,
        config: TrackerConfig,
    ) -> Result<Self> {
        // Nothing moves yet: each view's detections are first linked across the frames by
        // where they are, and labelled by vote (`still`).
        let frames = super::still::consensus(frames, config.max_detections_per_view);
        let Some((first, rest)) = frames.split_first() else {
            return Err(CoreError::InvalidGraph(
                "a confirmed G_0 needs at least one frame".into(),
            ));
        };
        let mut tracker = Self::init(instruction, views, first, relevance, config)?;
        if rest.is_empty() {
            return Ok(tracker);
        }
        let mut seen: BTreeMap<ObjectId, usize> = BTreeMap::new();
        // Edge -> (frames it held with both ends seen by one view, frames they were).
        let mut edges: BTreeMap<Edge, (usize, usize)> = BTreeMap::new();
        let tally = |tracker: &GraphTracker,
                     seen: &mut BTreeMap<ObjectId, usize>,
                     edges: &mut BTreeMap<Edge, (usize, usize)>| {
            let graph = tracker.graph();
            for n in graph.nodes().iter().filter(|n| n.visible) {
                *seen.entry(n.id.clone()).or_default() += 1;
            }
            // Both ends seen by one view: only such a view can induce (or deny) the edge.
            let together = |a: &ObjectId, b: &ObjectId| {
                tracker
                    .seen_now
                    .iter()
                    .any(|(n, v)| n == a && tracker.seen_now.contains(&(b.clone(), v.clone())))
            };
            for e in graph.edges() {
                edges.entry(e.clone()).or_default();
            }
            for (edge, (held, both)) in edges.iter_mut() {
                if together(&edge.src, &edge.dst) {
                    *both += 1;
                    if graph.edges().contains(edge) {
                        *held += 1;
                    }
                }
            }
        };
        tally(&tracker, &mut seen, &mut edges);
        // Within the still scene a new object becomes a node at once (the majority below is
        // the confirmation), so its edges are counted from the first frame that shows it.
        let confirm_steps = tracker.config.confirm_steps;
        tracker.config.confirm_steps = 1;
        for frame in rest {
            tracker.update(frame, relevance)?;
            tally(&tracker, &mut seen, &mut edges);
        }
        let k = frames.len();
        let unconfirmed: Vec<ObjectId> = tracker
            .graph
            .nodes()
            .iter()
            .map(|n| n.id.clone())
            .filter(|id| seen.get(id).copied().unwrap_or(0) * 2 <= k)
            .collect();
        // (core does no IO, so no log line: the caller sees the dropped nodes by their absence.)
        for id in &unconfirmed {
            tracker.forget(id);
        }
        let kept: Vec<Edge> = edges
            .into_iter()
            .filter(|(e, (held, both))| {
                held * 2 > *both
                    && tracker.graph.contains(e.src.as_str())
                    && tracker.graph.contains(e.dst.as_str())
            })
            .map(|(e, _)| e)
            .collect();
        tracker.graph.set_edges(kept)?;
        if tracker.config.is_on(super::TrackerRule::MergeAcrossViews) {
            // One object, one node per view, on one support in every frame: one node now.
            for (a, b) in super::merge::across_views(&tracker) {
                tracker.merge(&a, &b)?;
            }
        }
        tracker.graph.step = StepIndex(0);
        tracker.config.confirm_steps = confirm_steps;
        let ids: Vec<ObjectId> = tracker.graph.nodes().iter().map(|n| n.id.clone()).collect();
        for id in ids {
            if let Some(n) = tracker.graph.node_mut(id.as_str()) {
                n.last_seen_step = StepIndex(0);
            }
        }
        Ok(tracker)
    }

    /// Whether the first frames of a still scene agree enough for [`Self::init_confirmed`]: no
    /// object seen in exactly half of them, and each object's label and attributes carried by
    /// a strict majority of its detections. Where they are tied, the caller may observe the
    /// still scene once more (a frame costs nothing while nothing moves) rather than let the
    /// tie-break decide what an object is.
    pub fn still_frames_settled(frames: &[Observation], config: &TrackerConfig) -> bool {
        super::still::settled(frames, config.max_detections_per_view)
    }

    /// `G_0` from one frame where no more frames are at hand (a server sees one per request): a
    /// node seen in two or more views is confirmed; one seen in a single view is provisional
    /// and must be seen again in each of the next `confirm_steps - 1` updates, else it is
    /// removed with its edges and listed in [`UpdateReport::dropped`](super::UpdateReport::dropped) (its caller decides what a
    /// planner bound to it does; serve starts the planner's task memory over). With a single
    /// view every node is provisional.
    pub fn init_provisional(
        instruction: impl Into<String>,
        views: Vec<ViewId>,
        observation: &Observation,
        relevance: &dyn RelevanceFilter,
        config: TrackerConfig,
    ) -> Result<Self> {
        let mut tracker = Self::init(instruction, views, observation, relevance, config)?;
        let needed = tracker.config.confirm_steps.saturating_sub(1);
        if needed > 0 {
            let single: Vec<ObjectId> = tracker
                .graph
                .nodes()
                .iter()
                .filter(|n| n.views.len() < 2)
                .map(|n| n.id.clone())
                .collect();
            for id in &single {
                tracker.tracks.entry(id).lifecycle = Lifecycle::Provisional { sightings: needed };
            }
        }
        Ok(tracker)
    }

    /// Provisional nodes: the ones matched now count down, the others are removed.
    pub(super) fn settle_provisional(&mut self, matched: &[ObjectId]) -> Vec<ObjectId> {
        let mut dropped = Vec::new();
        let provisional: Vec<(ObjectId, u32)> = self
            .tracks
            .provisional()
            .map(|(id, n)| (id.clone(), n))
            .collect();
        for (id, needed) in provisional {
            if matched.binary_search(&id).is_err() {
                self.forget(&id);
                dropped.push(id);
            } else {
                self.tracks.entry(&id).lifecycle = if needed > 1 {
                    Lifecycle::Provisional {
                        sightings: needed - 1,
                    }
                } else {
                    Lifecycle::Confirmed
                };
            }
        }
        dropped
    }

    /// The `G_0` nodes still waiting to be seen again.
    pub fn provisional(&self) -> impl Iterator<Item = &ObjectId> {
        self.tracks.provisional().map(|(id, _)| id)
    }

    /// Removes a node and everything the tracker knows of it.
    fn forget(&mut self, id: &ObjectId) {
        self.graph.remove_node(id.as_str());
        self.tracks.remove(id);
        self.seen_now.retain(|(n, _)| n != id);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::association::Detection;
    use crate::graph::Relation;
    use crate::tracker::tests::{boxed, obs};
    use crate::tracker::AllRelevant;

    /// A cube on a plate (side view: the plate's surface shows behind the cube's base), plus
    /// whatever the flags say.
    fn frame(cube: bool, plate: bool, phantom: bool) -> Observation {
        let mut detections = Vec::new();
        if cube {
            detections.push(Detection::new("cube", boxed(40, 40, 20, 20)));
        }
        if plate {
            detections.push(Detection::new("plate", boxed(30, 55, 40, 11)));
        }
        if phantom {
            detections.push(Detection::new("plate", boxed(120, 100, 30, 6)));
        }
        obs(detections)
    }

    fn g0(frames: &[Observation]) -> GraphTracker {
        GraphTracker::init_confirmed(
            "put the cube on the plate",
            vec![ViewId::new("side")],
            frames,
            &AllRelevant,
            TrackerConfig::default(),
        )
        .unwrap()
    }

    fn summary(t: &GraphTracker) -> (Vec<String>, Vec<String>) {
        let g = t.graph();
        (
            g.nodes().iter().map(|n| n.id.to_string()).collect(),
            g.edges()
                .iter()
                .filter(|e| e.rel != Relation::Near)
                .map(|e| format!("{} {} {}", e.src, e.rel, e.dst))
                .collect(),
        )
    }

    #[test]
    fn one_frame_is_plain_init() {
        let f = frame(true, true, false);
        let plain = GraphTracker::init(
            "put the cube on the plate",
            vec![ViewId::new("side")],
            &f,
            &AllRelevant,
            TrackerConfig::default(),
        )
        .unwrap();
        assert_eq!(
            g0(std::slice::from_ref(&f)).freeze().unwrap(),
            plain.freeze().unwrap()
        );
        assert!(GraphTracker::init_confirmed(
            "x",
            vec![],
            &[],
            &AllRelevant,
            TrackerConfig::default()
        )
        .is_err());
    }

    #[test]
    fn a_phantom_of_one_frame_is_dropped_and_a_miss_of_one_frame_is_kept() {
        // Frame 0 has a phantom plate and misses the cube; frames 1 and 2 are right.
        let frames = [
            frame(false, true, true),
            frame(true, true, false),
            frame(true, true, false),
        ];
        let (nodes, edges) = summary(&g0(&frames));
        assert_eq!(nodes.len(), 2, "{nodes:?}");
        assert!(nodes.iter().any(|n| n.starts_with("cube")), "{nodes:?}");
        assert_eq!(edges.len(), 1, "{edges:?}");
        assert!(
            edges[0].starts_with("cube") && edges[0].contains(" on plate"),
            "{edges:?}"
        );
        let t = g0(&frames);
        assert_eq!(t.graph().step, StepIndex(0));
        assert!(t
            .graph()
            .nodes()
            .iter()
            .all(|n| n.last_seen_step == StepIndex(0)));
        // A single frame would have bound the phantom and missed the cube.
        let (nodes, _) = summary(&g0(&frames[..1]));
        assert_eq!(nodes.len(), 2);
        assert!(nodes.iter().all(|n| n.starts_with("plate")), "{nodes:?}");
    }

    #[test]
    fn an_edge_needs_a_majority_of_the_frames_that_see_both_ends() {
        // The cube floats above the plate in two of three frames: no `on`.
        let floating = |f: Observation| {
            let mut f = f;
            f.views[0].detections[0].mask = boxed(40, 20, 20, 20);
            f
        };
        let frames = [
            frame(true, true, false),
            floating(frame(true, true, false)),
            floating(frame(true, true, false)),
        ];
        let (nodes, edges) = summary(&g0(&frames));
        assert_eq!(nodes.len(), 2);
        assert!(edges.is_empty(), "{edges:?}");
    }

    #[test]
    fn a_provisional_node_not_seen_again_is_dropped_with_its_edges() {
        let provisional = |f: &Observation| {
            GraphTracker::init_provisional(
                "put the cube on the plate",
                vec![ViewId::new("side")],
                f,
                &AllRelevant,
                TrackerConfig::default(),
            )
            .unwrap()
        };
        // One view: every G_0 node is provisional; the phantom plate is not seen again.
        let mut t = provisional(&frame(true, true, true));
        assert_eq!(t.provisional().count(), 3);
        let report = t.update(&frame(true, true, false), &AllRelevant).unwrap();
        assert_eq!(report.dropped.len(), 1, "{report:?}");
        let phantom = &report.dropped[0];
        assert!(t.graph().node(phantom.as_str()).is_none());
        assert!(t
            .graph()
            .edges()
            .iter()
            .all(|e| &e.src != phantom && &e.dst != phantom));
        assert_eq!(t.provisional().count(), 0, "the others are confirmed");
        let (nodes, edges) = summary(&t);
        assert_eq!(nodes.len(), 2, "{nodes:?}");
        assert_eq!(edges.len(), 1, "{edges:?}");
        // Confirmed nodes are kept (occluded, not dropped) when unseen later.
        let report = t.update(&frame(false, true, false), &AllRelevant).unwrap();
        assert!(report.dropped.is_empty());
        assert_eq!(t.graph().nodes().len(), 2);
        // A frozen tracker keeps what is still provisional.
        let t = provisional(&frame(true, true, false));
        let back = GraphTracker::thaw(t.freeze().unwrap()).unwrap();
        assert_eq!(back.provisional().count(), 2);
    }
}
