//! Where an object was set down, it stays until it is lifted again. Each node's resting
//! support (what it stood on or in at `G_0`, or where it settled after it was let go) is kept
//! with its id; while the node is not held, its id belongs on that support. When the node is
//! seen elsewhere (its track drifted onto a look-alike) or not at all (its track went stale and
//! the object came back under a new id), and exactly one visible look-alike (same class and
//! attributes) not itself known to rest there stands on that support, that one is the object:
//! the two nodes trade ids ([`SemanticGraph::swap_ids`](crate::SemanticGraph::swap_ids)), so
//! a plan bound to the id finds its object where it left it.
//!
//! The invariant is physical: objects on a table do not move unless carried, and a carry
//! begins with a grasp the tracker sees (the gripper closing). A grasp ends the rest (whatever
//! the hand holds rests nowhere); a release starts [`SETTLE_STEPS`] steps in which the object's
//! support is read again (where it landed). Two look-alikes on one support, or one already
//! known to rest there, leave the ids as they are: the rule never guesses between twins.

use super::GraphTracker;
use crate::error::Result;
use crate::graph::Relation;
use crate::ids::ObjectId;

/// Steps after a release in which the released object's resting support is (re)read from its
/// relations (it may land a step late, or be read on a neighbour first).
pub const SETTLE_STEPS: u32 = 3;

impl GraphTracker {
    /// The node's support now (`on` or `in`), when it has exactly one.
    fn support_of(&self, id: &ObjectId) -> Option<ObjectId> {
        let mut supports = self
            .graph
            .edges()
            .iter()
            .filter(|e| &e.src == id && matches!(e.rel, Relation::On | Relation::In));
        match (supports.next(), supports.next()) {
            (Some(e), None) => Some(e.dst.clone()),
            _ => None,
        }
    }

    /// Every node's resting support as the graph shows it now (`G_0`).
    pub(super) fn rest_from_graph(&mut self) {
        let ids: Vec<ObjectId> = self.graph.nodes().iter().map(|n| n.id.clone()).collect();
        self.rest = ids
            .into_iter()
            .filter_map(|id| Some((id.clone(), self.support_of(&id)?)))
            .collect();
    }

    /// Keeps the resting supports up to date after a step (`released`: the object let go at
    /// this step), then trades ids where a node is away from its rest (module docs). Returns
    /// the `(a, b)` pairs that traded.
    pub(super) fn keep_rest(
        &mut self,
        released: Option<&ObjectId>,
    ) -> Result<Vec<(ObjectId, ObjectId)>> {
        if let Some(held) = self.graph.robot().holding.clone() {
            self.rest.remove(&held);
            self.settling = None;
        }
        if let Some(r) = released {
            self.settling = Some((r.clone(), SETTLE_STEPS));
        }
        if let Some((r, left)) = self.settling.take() {
            if let Some(s) = self.support_of(&r) {
                self.rest.insert(r.clone(), s);
            }
            if left > 1 {
                self.settling = Some((r, left - 1));
            }
        }
        self.rest
            .retain(|id, s| self.graph.contains(id.as_str()) && self.graph.contains(s.as_str()));
        if !self.config.identify_by_support {
            return Ok(Vec::new());
        }
        let mut traded = Vec::new();
        let rests: Vec<(ObjectId, ObjectId)> = self
            .rest
            .iter()
            .map(|(a, b)| (a.clone(), b.clone()))
            .collect();
        for (x, s) in rests {
            if let Some(y) = self.look_alike_resting(&x, &s) {
                self.graph.swap_ids(&x, &y)?;
                self.swap_tables(&x, &y);
                traded.push((x, y));
            }
        }
        Ok(traded)
    }

    /// The one visible look-alike of `x` on `x`'s resting support `s` that is not known to
    /// rest there itself, when `x` is not seen there (not visible, or visible elsewhere).
    fn look_alike_resting(&self, x: &ObjectId, s: &ObjectId) -> Option<ObjectId> {
        let graph = &self.graph;
        let node = graph.node(x.as_str())?;
        let held = graph.robot().holding.as_ref();
        if held == Some(x) || (node.visible && self.support_of(x).as_ref() == Some(s)) {
            return None;
        }
        let mut alike = graph.nodes().iter().filter(|n| {
            &n.id != x
                && n.visible
                && Some(&n.id) != held
                && n.class == node.class
                && n.attributes == node.attributes
                && self.support_of(&n.id).as_ref() == Some(s)
                && self.rest.get(&n.id) != Some(s)
        });
        match (alike.next(), alike.next()) {
            (Some(y), None) => Some(y.id.clone()),
            _ => None,
        }
    }
}
