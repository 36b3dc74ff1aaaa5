//! Freeze/thaw (copper-rs style): everything a [`GraphTracker`] needs to continue, as one
//! serde value, so a task can be snapshotted after every step and resumed after a crash with
//! the same graph and the same next update.

use super::pending::Pending;
use super::track::{Track, Tracks};
use super::{GraphTracker, Lifecycle, TrackerConfig};
use crate::error::{CoreError, Result};
use crate::geometry::CameraModel;
use crate::graph::SemanticGraph;
use crate::ids::{ObjectId, ViewId};
use crate::mask::PixelPoint;
use crate::streak::Streak;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// The `schema` of a frozen tracker this build reads and writes.
pub const TRACKER_STATE_SCHEMA: &str = "codegraph.tracker-state/v1";

/// A frozen [`GraphTracker`]: the graph (as `codegraph.graph/v1`), the configuration, the
/// node embeddings, which nodes each view matched last, the gripper's last centroids, the
/// unconfirmed candidates and the id counters. Made by [`GraphTracker::freeze`], checked by
/// [`GraphTracker::thaw`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerState {
    schema: String,
    graph: serde_json::Value,
    config: TrackerConfig,
    embeddings: BTreeMap<ObjectId, Vec<f32>>,
    seen_now: Vec<(ObjectId, ViewId)>,
    gripper_centroids: BTreeMap<ViewId, PixelPoint>,
    pending: Vec<Pending>,
    next_index: BTreeMap<String, u32>,
    /// Provisional `G_0` nodes and the sightings they still need (absent: none).
    #[serde(default)]
    provisional: BTreeMap<ObjectId, u32>,
    /// Each calibrated view's camera at the latest step (absent: none).
    #[serde(default)]
    cameras: BTreeMap<ViewId, CameraModel>,
    /// The object let go of and not yet found where it landed, with the further steps it is
    /// looked for there (absent: none).
    #[serde(default)]
    landing: Option<(ObjectId, u32)>,
    /// Nodes seen only in another colour at the latest steps, with that colour and the steps
    /// in a row (absent: none).
    #[serde(default)]
    recolour: BTreeMap<ObjectId, (String, u32)>,
    /// Nodes ever carried (absent: none).
    #[serde(default)]
    moved: BTreeSet<ObjectId>,
    /// Stale nodes that look like another node, with it and the steps in a row (absent: none).
    #[serde(default)]
    merging: BTreeMap<ObjectId, (ObjectId, u32)>,
    /// Each node's resting support (absent: none).
    #[serde(default)]
    rest: BTreeMap<ObjectId, ObjectId>,
    /// The object let go that is still settling, with the steps left (absent: none).
    #[serde(default)]
    settling: Option<(ObjectId, u32)>,
}

/// One field of every node's record, as the state file writes it (one table per field, so
/// files written before the records existed still read).
fn table<V>(tracks: &Tracks, field: impl Fn(&Track) -> Option<V>) -> BTreeMap<ObjectId, V> {
    tracks
        .iter()
        .filter_map(|(id, t)| Some((id.clone(), field(t)?)))
        .collect()
}

/// A streak as the state file writes it: `[of, steps]`.
fn wire<K: Clone>(streak: Option<&Streak<K>>) -> Option<(K, u32)> {
    streak.map(|s| (s.of.clone(), s.steps))
}

impl GraphTracker {
    /// Everything needed to continue this tracker elsewhere or later.
    pub fn freeze(&self) -> Result<TrackerState> {
        Ok(TrackerState {
            schema: TRACKER_STATE_SCHEMA.to_owned(),
            graph: self.graph.to_json_value()?,
            config: self.config.clone(),
            embeddings: table(&self.tracks, |t| t.embedding.clone()),
            seen_now: self.seen_now.iter().cloned().collect(),
            gripper_centroids: self.gripper_centroids.clone(),
            pending: self.pending.clone(),
            next_index: self.next_index.clone(),
            provisional: self
                .tracks
                .provisional()
                .map(|(id, n)| (id.clone(), n))
                .collect(),
            cameras: self.cameras.clone(),
            landing: self.landing.clone(),
            recolour: table(&self.tracks, |t| wire(t.recolour.as_ref())),
            moved: table(&self.tracks, |t| t.carried.then_some(()))
                .into_keys()
                .collect(),
            merging: table(&self.tracks, |t| wire(t.merging.as_ref())),
            rest: table(&self.tracks, |t| t.rest.clone()),
            settling: self.settling.clone(),
        })
    }

    /// A tracker that continues exactly where the frozen one stopped. Everything is checked
    /// (it may come from a file): the schema, the graph, the configuration, that embeddings and
    /// matches name known nodes and views, and that numbers are finite.
    pub fn thaw(state: TrackerState) -> Result<Self> {
        let bad = |what: String| CoreError::InvalidGraph(format!("frozen tracker: {what}"));
        if state.schema != TRACKER_STATE_SCHEMA {
            return Err(bad(format!(
                "schema `{}`, this build reads `{TRACKER_STATE_SCHEMA}`",
                state.schema
            )));
        }
        state.config.validate()?;
        let graph = SemanticGraph::from_json_value(state.graph)?;
        for (id, embedding) in &state.embeddings {
            if graph.node(id.as_str()).is_none() {
                return Err(bad(format!("an embedding for the unknown node `{id}`")));
            }
            if embedding.iter().any(|x| !x.is_finite()) {
                return Err(bad(format!("the embedding of `{id}` is not finite")));
            }
        }
        let known_view = |v: &ViewId| graph.views().contains(v);
        for (id, view) in &state.seen_now {
            if graph.node(id.as_str()).is_none() || !known_view(view) {
                return Err(bad(format!("a match of `{id}` in `{view}`, unknown")));
            }
        }
        let finite = |p: &PixelPoint| p.x.is_finite() && p.y.is_finite();
        for (view, p) in &state.gripper_centroids {
            if !known_view(view) || !finite(p) {
                return Err(bad(format!("the gripper centroid in `{view}`")));
            }
        }
        for p in &state.pending {
            let embedding_ok = p
                .embedding
                .as_ref()
                .is_none_or(|e| e.iter().all(|x| x.is_finite()));
            if !embedding_ok || !p.centroids.iter().all(|(v, c)| known_view(v) && finite(c)) {
                return Err(bad(format!("a `{}` candidate", p.label)));
            }
        }
        if let Some(id) = state
            .provisional
            .iter()
            .find(|(id, n)| graph.node(id.as_str()).is_none() || **n == 0)
            .map(|(id, _)| id)
        {
            return Err(bad(format!(
                "the provisional node `{id}`, unknown or seen enough"
            )));
        }
        for (view, camera) in &state.cameras {
            if !known_view(view) {
                return Err(bad(format!("a camera for the unknown view `{view}`")));
            }
            camera.validate()?;
        }
        if let Some((id, _)) = state
            .landing
            .as_ref()
            .filter(|(id, _)| graph.node(id.as_str()).is_none())
        {
            return Err(bad(format!("the unknown landing node `{id}`")));
        }
        if let Some(id) = state
            .recolour
            .keys()
            .find(|id| graph.node(id.as_str()).is_none())
        {
            return Err(bad(format!("a colour count for the unknown node `{id}`")));
        }
        let known = |id: &ObjectId| graph.node(id.as_str()).is_some();
        if let Some(id) = state.moved.iter().find(|id| !known(id)) {
            return Err(bad(format!("the unknown carried node `{id}`")));
        }
        if let Some((a, (b, _))) = state
            .merging
            .iter()
            .find(|(a, (b, _))| !known(a) || !known(b) || a.as_str() == b.as_str())
        {
            return Err(bad(format!("a merge count for `{a}` and `{b}`")));
        }
        if let Some((a, b)) = state.rest.iter().find(|(a, b)| !known(a) || !known(b)) {
            return Err(bad(format!("the resting support `{b}` of `{a}`")));
        }
        if let Some((id, _)) = state.settling.as_ref().filter(|(id, _)| !known(id)) {
            return Err(bad(format!("the unknown settling node `{id}`")));
        }
        let mut tracks = Tracks::default();
        for (id, e) in state.embeddings {
            tracks.entry(&id).embedding = Some(e);
        }
        for (id, sightings) in state.provisional {
            tracks.entry(&id).lifecycle = Lifecycle::Provisional { sightings };
        }
        for (id, (of, steps)) in state.recolour {
            tracks.entry(&id).recolour = Some(Streak { of, steps });
        }
        for id in state.moved {
            tracks.entry(&id).carried = true;
        }
        for (id, (of, steps)) in state.merging {
            tracks.entry(&id).merging = Some(Streak { of, steps });
        }
        for (id, s) in state.rest {
            tracks.entry(&id).rest = Some(s);
        }
        Ok(Self {
            graph,
            config: state.config,
            tracks,
            seen_now: state.seen_now.into_iter().collect(),
            gripper_centroids: state.gripper_centroids,
            pending: state.pending,
            next_index: state.next_index,
            cameras: state.cameras,
            landing: state.landing,
            settling: state.settling,
        })
    }
}
