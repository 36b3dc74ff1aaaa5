//! Online semantic-graph update (paper section 3.2): initialization from per-view detections,
//! then, each step, matching detections to nodes, persisting occluded objects and their
//! relations, confirming new objects, and refreshing relations. The rules are written out in
//! ARCHITECTURE.md ("Online update").

mod appearance;
mod completion;
mod config;
mod confirm;
mod context;
mod ego;
mod grasp;
mod intent;
mod matching;
mod merge;
mod pending;
mod recolour;
mod refresh;
mod release;
mod rest;
mod rules;
mod state;
mod step;
mod still;
mod support;
mod track;

pub use appearance::TRACKED_MIN_IOU;
pub use config::{AllRelevant, RelevanceFilter, TrackerConfig};
pub use intent::handled_object;
pub use merge::{rename_in_memory, MERGE_MIN_OVERLAP, MERGE_STEPS};
use pending::Pending;
pub use recolour::{RECOLOUR_MIN_OVERLAP, RECOLOUR_STEPS};
pub use rest::SETTLE_STEPS;
pub use rules::{DecisionKind, RuleDecision, TrackerRule};
pub use state::{TrackerState, TRACKER_STATE_SCHEMA};
use track::{Lifecycle, Tracks};

use crate::association::{associate_views, Cluster, Detection, ViewDetections};
use crate::error::{CoreError, Result};
use crate::geometry::CameraModel;
use crate::graph::{Grounding, Node, SemanticGraph};
use crate::ids::{ObjectId, StepIndex, ViewId};
use crate::mask::PixelPoint;
use std::collections::{BTreeMap, BTreeSet};

/// What the robot delivers each step: per-view detections and the gripper state.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// One entry per view (views may be missing; a missing view sees nothing).
    pub views: Vec<ViewDetections>,
    /// Gripper state from proprioception.
    pub gripper_closed: bool,
}

/// What one update did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct UpdateReport {
    /// The step the graph is now at.
    pub step: StepIndex,
    /// Nodes matched by at least one detection.
    pub matched: Vec<ObjectId>,
    /// Nodes created this step.
    pub added: Vec<ObjectId>,
    /// Invisible nodes seen again.
    pub reappeared: Vec<ObjectId>,
    /// Nodes that became invisible this step (kept, with their last grounding and relations).
    pub hidden: Vec<ObjectId>,
    /// Relevant detections not (yet) part of any node.
    pub unmatched_detections: usize,
    /// Provisional `G_0` nodes that were not seen again and are gone (see
    /// [`GraphTracker::init_provisional`]), with their edges.
    pub dropped: Vec<ObjectId>,
    /// `(retired, survivor)`: two nodes found to be one object, now the survivor ([`merge`]);
    /// the graph's task memory already names the survivor, a caller's own copy must follow
    /// ([`rename_in_memory`]).
    pub merged: Vec<(ObjectId, ObjectId)>,
    /// `(a, b)`: two look-alikes that traded ids, each now named where its object rests
    /// ([`rest`]); task memory is unchanged (it names the ids, which now name the right
    /// objects).
    pub reidentified: Vec<(ObjectId, ObjectId)>,
    /// What the named rules decided, in the order they ran (plain matching not listed).
    pub decisions: Vec<RuleDecision>,
}

/// Owns `G_t` and the state needed to update it.
#[derive(Clone, Debug)]
pub struct GraphTracker {
    graph: SemanticGraph,
    config: TrackerConfig,
    /// One record per node: appearance, lifecycle, resting support, evidence streaks
    /// ([`track`]).
    tracks: Tracks,
    /// `(node, view)` pairs matched at the latest step.
    seen_now: BTreeSet<(ObjectId, ViewId)>,
    gripper_centroids: BTreeMap<ViewId, PixelPoint>,
    /// Each calibrated view's camera at the latest step (a moving camera's motion since then
    /// moves every prediction in that view: `matching::predict`).
    cameras: BTreeMap<ViewId, CameraModel>,
    pending: Vec<Pending>,
    next_index: BTreeMap<String, u32>,
    /// The object let go of that no static view has found where it landed yet, with the
    /// further steps it is looked for there ([`release`]).
    landing: Option<(ObjectId, u32)>,
    /// The object let go that is still settling, with the steps it has left ([`rest`]).
    settling: Option<(ObjectId, u32)>,
}

impl GraphTracker {
    /// Builds `G_0` from the first observation: relevant detections, associated across views.
    pub fn init(
        instruction: impl Into<String>,
        views: Vec<ViewId>,
        observation: &Observation,
        relevance: &dyn RelevanceFilter,
        config: TrackerConfig,
    ) -> Result<Self> {
        config.validate()?;
        let mut tracker = Self {
            graph: SemanticGraph::new(instruction, views),
            config,
            tracks: Tracks::default(),
            seen_now: BTreeSet::new(),
            gripper_centroids: BTreeMap::new(),
            cameras: BTreeMap::new(),
            pending: Vec::new(),
            next_index: BTreeMap::new(),
            landing: None,
            settling: None,
        };
        let observed = tracker.accept(observation)?;
        // Every detection takes part in association, so the irrelevant objects anchor the
        // geometric step (two identical cups are told apart by where they stand among all the
        // other objects, not only among the few the task names); a cluster becomes a node when
        // one of its members is relevant.
        for cluster in associate_views(&observed, &tracker.config.association)? {
            let relevant = cluster
                .members
                .iter()
                .any(|(&v, &d)| relevance.is_relevant(&observed[v].detections[d]));
            if relevant {
                tracker.add_node(&observed, &cluster, StepIndex(0))?;
            }
        }
        tracker.finish_step(&observed, observation.gripper_closed, &BTreeMap::new())?;
        tracker.rest_from_graph();
        Ok(tracker)
    }

    /// The current graph.
    pub fn graph(&self) -> &SemanticGraph {
        &self.graph
    }

    /// Mutable access to the graph (the planner writes `task_memory` back through it).
    pub fn graph_mut(&mut self) -> &mut SemanticGraph {
        &mut self.graph
    }

    /// The configuration.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// Whether `id` was matched in `view` at the latest step.
    pub fn is_seen_in(&self, id: &ObjectId, view: &ViewId) -> bool {
        self.seen_now.contains(&(id.clone(), view.clone()))
    }

    /// Which of `relevant` a prompt's image of `view` shows (for
    /// [`relevant_mask`](crate::relevant_mask)): all of them in a still camera, where an object
    /// not seen now is most likely where it was last seen; in a camera on the gripper
    /// (`on_gripper`), only those it saw at the latest step. Its last grounding of an object it
    /// no longer sees was taken from another pose and would show whatever is there now (a
    /// look-alike, the table), which the policy would take for the object.
    pub fn shown_in(
        &self,
        view: &ViewId,
        relevant: &[ObjectId],
        on_gripper: bool,
    ) -> Vec<ObjectId> {
        relevant
            .iter()
            .filter(|id| !on_gripper || self.is_seen_in(id, view))
            .cloned()
            .collect()
    }

    /// Advances the graph by one observation: the step's frame, the assignment (matching and
    /// the rules), applying it, new objects, closing the step (`step.rs`).
    pub fn update(
        &mut self,
        observation: &Observation,
        relevance: &dyn RelevanceFilter,
    ) -> Result<UpdateReport> {
        let observed = self.accept(observation)?;
        let frame = self.frame(&observed, observation.gripper_closed)?;
        for id in &frame.context.carried {
            self.tracks.entry(id).carried = true;
        }
        let assignment = self.assign(&frame, &observed, relevance)?;
        let (mut report, matches) = self.apply_assignment(&frame, &observed, assignment)?;
        self.add_new_objects(&frame, &observed, &matches, relevance, &mut report)?;
        self.close_step(frame, &observed, &mut report)?;
        Ok(report)
    }

    /// Validates an observation and keeps the detections that score high enough.
    fn accept(&self, observation: &Observation) -> Result<Vec<ViewDetections>> {
        let mut out: Vec<ViewDetections> = Vec::new();
        for view in &observation.views {
            if !self.graph.views().contains(&view.view) {
                return Err(CoreError::UnknownView {
                    view: view.view.to_string(),
                    context: "observation".into(),
                });
            }
            if out.iter().any(|v| v.view == view.view) {
                return Err(CoreError::InvalidGraph(format!(
                    "view `{}` observed twice",
                    view.view
                )));
            }
            if view.detections.len() > self.config.max_detections_per_view {
                return Err(CoreError::InvalidGraph(format!(
                    "view `{}` has {} detections (limit {})",
                    view.view,
                    view.detections.len(),
                    self.config.max_detections_per_view
                )));
            }
            // One mask size per view, and a view keeps its resolution: the nodes' groundings
            // there give it (a camera that changes it mid-task is a new task, not a step).
            let size = self
                .graph
                .nodes()
                .iter()
                .find_map(|n| n.views.get(&view.view))
                .map(|g| g.mask().size())
                .or_else(|| view.detections.first().map(|d| d.mask.size()));
            for d in &view.detections {
                if let Some(expected) = size {
                    let actual = d.mask.size();
                    if actual != expected {
                        return Err(CoreError::MaskSizeMismatch {
                            left_width: actual.0,
                            left_height: actual.1,
                            right_width: expected.0,
                            right_height: expected.1,
                        });
                    }
                }
                if d.mask.is_empty() {
                    return Err(CoreError::EmptyMask(format!(
                        "`{}` detection in view `{}`",
                        d.label, view.view
                    )));
                }
                if !d.score.is_finite() {
                    return Err(CoreError::InvalidGraph(format!(
                        "`{}` detection in view `{}` has score {}",
                        d.label, view.view, d.score
                    )));
                }
            }
            if let (Some(g), Some(expected)) = (&view.gripper, size) {
                if g.size() != expected {
                    return Err(CoreError::MaskSizeMismatch {
                        left_width: g.width(),
                        left_height: g.height(),
                        right_width: expected.0,
                        right_height: expected.1,
                    });
                }
            }
            out.push(view.filtered(|_, d| d.score >= self.config.min_score));
        }
        Ok(out)
    }

    /// Creates a node from a cluster of detections.
    fn add_node(
        &mut self,
        views: &[ViewDetections],
        cluster: &Cluster,
        step: StepIndex,
    ) -> Result<ObjectId> {
        if self.graph.nodes().len() >= self.config.max_nodes {
            return Err(CoreError::InvalidGraph(format!(
                "the graph already holds {} nodes (limit max_nodes)",
                self.config.max_nodes
            )));
        }
        let (&v0, &d0) = cluster
            .members
            .iter()
            .next()
            .ok_or_else(|| CoreError::InvalidGraph("empty cluster".into()))?;
        let first = &views[v0].detections[d0];
        let index = self.next_index.entry(first.label.clone()).or_insert(0);
        *index += 1;
        let id = ObjectId::new(format!("{}_{}", first.label.replace(' ', "_"), index));
        let mut attributes = BTreeMap::new();
        for (&v, &d) in &cluster.members {
            for (k, val) in &views[v].detections[d].attributes {
                attributes.entry(k.clone()).or_insert_with(|| val.clone());
            }
        }
        let name = match attributes.get("color") {
            Some(color) => format!("{color} {}", first.label),
            None => first.label.clone(),
        };
        let mut node = Node::new(id.clone(), name, first.label.clone());
        node.attributes = attributes;
        node.last_seen_step = step;
        self.graph.add_node(node)?;
        for (&v, &d) in &cluster.members {
            self.apply_match(&id, &views[v].view, &views[v].detections[d], step)?;
        }
        Ok(id)
    }

    /// Writes a matched detection into its node.
    fn apply_match(
        &mut self,
        id: &ObjectId,
        view: &ViewId,
        detection: &Detection,
        step: StepIndex,
    ) -> Result<()> {
        self.graph
            .set_grounding(id.as_str(), view, Grounding::new(detection.mask.clone())?)?;
        if let Some(node) = self.graph.node_mut(id.as_str()) {
            node.visible = true;
            node.last_seen_step = step;
        }
        if let Some(new) = &detection.embedding {
            let momentum = self.config.embedding_momentum;
            let track = self.tracks.entry(id);
            match &mut track.embedding {
                Some(old) if old.len() == new.len() => {
                    for (o, n) in old.iter_mut().zip(new) {
                        *o = momentum * *o + (1.0 - momentum) * n;
                    }
                }
                _ => track.embedding = Some(new.clone()),
            }
        }
        self.seen_now.insert((id.clone(), view.clone()));
        Ok(())
    }

    /// Carries unseen contents with their containers, refreshes relations and the robot state,
    /// and remembers the gripper positions.
    fn finish_step(
        &mut self,
        observed: &[ViewDetections],
        gripper_closed: bool,
        previous: &BTreeMap<(ObjectId, ViewId), PixelPoint>,
    ) -> Result<()> {
        let gripper_now: BTreeMap<ViewId, PixelPoint> = observed
            .iter()
            .filter_map(|v| Some((v.view.clone(), v.gripper.as_ref()?.centroid()?)))
            .collect();
        refresh::carry_contents(self, previous, &gripper_now)?;
        refresh::refresh_relations(self, observed, gripper_closed)?;
        self.gripper_centroids = gripper_now;
        self.cameras = observed
            .iter()
            .filter_map(|v| Some((v.view.clone(), v.geometry.camera?)))
            .collect();
        Ok(())
    }
}

#[cfg(test)]
mod calibrated_tests;
#[cfg(test)]
mod tests;
