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
        for (_, track) in self.tracks.iter_mut() {
            track.rest = None;
        }
        for id in ids {
            if let Some(s) = self.support_of(&id) {
                self.tracks.entry(&id).rest = Some(s);
            }
        }
    }

    /// Keeps the resting supports up to date after a step (`released`: the object let go at
    /// this step), then trades ids where a node is away from its rest (module docs). Returns
    /// the `(a, b)` pairs that traded.
    pub(super) fn keep_rest(
        &mut self,
        released: Option<&ObjectId>,
    ) -> Result<Vec<(ObjectId, ObjectId)>> {
        if let Some(held) = self.graph.robot().holding.clone() {
            self.tracks.entry(&held).rest = None;
            self.settling = None;
        }
        if let Some(r) = released {
            self.settling = Some((r.clone(), SETTLE_STEPS));
        }
        if let Some((r, left)) = self.settling.take() {
            if let Some(s) = self.support_of(&r) {
                self.tracks.entry(&r).rest = Some(s);
            }
            if left > 1 {
                self.settling = Some((r, left - 1));
            }
        }
        let graph = &self.graph;
        for (id, track) in self.tracks.iter_mut() {
            let gone = |s: &ObjectId| !graph.contains(id.as_str()) || !graph.contains(s.as_str());
            if track.rest.as_ref().is_some_and(gone) {
                track.rest = None;
            }
        }
        if !self.config.is_on(super::TrackerRule::IdentifyBySupport) {
            return Ok(Vec::new());
        }
        let mut traded = Vec::new();
        let rests: Vec<(ObjectId, ObjectId)> = self
            .tracks
            .iter()
            .filter_map(|(a, t)| Some((a.clone(), t.rest.clone()?)))
            .collect();
        for (x, s) in rests {
            // Read after every trade: a trade moves two ids' supports.
            let supports = self.supports();
            if let Some(y) = self.look_alike_resting(&x, &s, &supports) {
                self.graph.swap_ids(&x, &y)?;
                self.swap_tables(&x, &y);
                traded.push((x, y));
            }
        }
        Ok(traded)
    }

    /// Every node's support now, when it has exactly one ([`Self::support_of`] for all, from
    /// one pass over the edges).
    pub(super) fn supports(&self) -> std::collections::BTreeMap<&ObjectId, Option<&ObjectId>> {
        let mut map = std::collections::BTreeMap::new();
        for e in self.graph.edges() {
            if matches!(e.rel, Relation::On | Relation::In) {
                map.entry(&e.src)
                    .and_modify(|s| *s = None)
                    .or_insert(Some(&e.dst));
            }
        }
        map
    }

    /// The one visible look-alike of `x` on `x`'s resting support `s` that is not known to
    /// rest there itself, when `x` is not seen there (not visible, or visible elsewhere).
    fn look_alike_resting(
        &self,
        x: &ObjectId,
        s: &ObjectId,
        supports: &std::collections::BTreeMap<&ObjectId, Option<&ObjectId>>,
    ) -> Option<ObjectId> {
        let graph = &self.graph;
        let node = graph.node(x.as_str())?;
        let held = graph.robot().holding.as_ref();
        let on_s = |id: &ObjectId| supports.get(id).copied().flatten() == Some(s);
        if held == Some(x) || (node.visible && on_s(x)) {
            return None;
        }
        let mut alike = graph.nodes().iter().filter(|n| {
            &n.id != x
                && n.visible
                && Some(&n.id) != held
                && n.class == node.class
                && n.attributes == node.attributes
                && on_s(&n.id)
                && self.tracks.rest(&n.id) != Some(s)
        });
        match (alike.next(), alike.next()) {
            (Some(y), None) => Some(y.id.clone()),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::association::Detection;
    use crate::graph::{Edge, RobotState};
    use crate::tracker::tests::{boxed, obs};
    use crate::tracker::{AllRelevant, TrackerConfig};

    fn det(class: &str, colour: &str, x: u32) -> Detection {
        let mut d = Detection::new(class, boxed(x, 60, 16, 20));
        d.attributes.insert("color".into(), colour.into());
        d
    }

    /// Three black cups and two plates; returns the tracker and the ids (cups, plates).
    fn scene() -> (GraphTracker, Vec<ObjectId>, Vec<ObjectId>) {
        let first = obs(vec![
            det("cup", "black", 10),
            det("cup", "black", 40),
            det("cup", "black", 70),
            det("plate", "green", 100),
            det("plate", "red", 130),
        ]);
        let views = vec![crate::ids::ViewId::new("side")];
        let t =
            GraphTracker::init("t", views, &first, &AllRelevant, TrackerConfig::default()).unwrap();
        let of = |class: &str| -> Vec<ObjectId> {
            t.graph()
                .nodes()
                .iter()
                .filter(|n| n.class == class)
                .map(|n| n.id.clone())
                .collect()
        };
        let (cups, plates) = (of("cup"), of("plate"));
        assert_eq!((cups.len(), plates.len()), (3, 2));
        (t, cups, plates)
    }

    fn on(t: &mut GraphTracker, pairs: &[(&ObjectId, &ObjectId)]) {
        let edges = pairs
            .iter()
            .map(|(a, b)| Edge::new((*a).clone(), Relation::On, (*b).clone()))
            .collect();
        t.graph_mut().set_edges(edges).unwrap();
    }

    fn left_px(t: &GraphTracker, id: &ObjectId) -> u32 {
        let node = t.graph().node(id.as_str()).unwrap();
        node.views.values().next().unwrap().bbox().x0
    }

    #[test]
    fn a_node_away_from_its_rest_trades_with_the_one_look_alike_there() {
        let (mut t, c, p) = scene();
        on(&mut t, &[(&c[0], &p[0])]);
        t.rest_from_graph();
        assert_eq!(t.tracks.rest(&c[0]), Some(&p[0]));
        // The track of c0 drifted: c1's node now stands on the plate, c0's does not.
        on(&mut t, &[(&c[1], &p[0])]);
        let before = left_px(&t, &c[1]);
        assert_eq!(
            t.keep_rest(None).unwrap(),
            vec![(c[0].clone(), c[1].clone())]
        );
        // c0 names the object on the plate again.
        assert_eq!(t.support_of(&c[0]), Some(p[0].clone()));
        assert_eq!(left_px(&t, &c[0]), before);
        // Nothing left to trade.
        assert!(t.keep_rest(None).unwrap().is_empty());
    }

    #[test]
    fn twins_on_the_support_or_a_resting_look_alike_never_trade() {
        let (mut t, c, p) = scene();
        on(&mut t, &[(&c[0], &p[0])]);
        t.rest_from_graph();
        on(&mut t, &[(&c[1], &p[0]), (&c[2], &p[0])]);
        assert!(t.keep_rest(None).unwrap().is_empty());

        // A look-alike known to rest on the plate is itself, not the lost one.
        let (mut t, c, p) = scene();
        on(&mut t, &[(&c[0], &p[0]), (&c[1], &p[0])]);
        t.rest_from_graph();
        on(&mut t, &[(&c[1], &p[0])]);
        assert!(t.keep_rest(None).unwrap().is_empty());

        // Objects that differ never trade: the cup's rest is a plate, not the other plate.
        let (mut t, c, p) = scene();
        on(&mut t, &[(&c[0], &p[0])]);
        t.rest_from_graph();
        on(&mut t, &[(&p[1], &p[0])]);
        assert!(t.keep_rest(None).unwrap().is_empty());
    }

    #[test]
    fn a_grasp_ends_the_rest_and_a_release_settles_a_new_one() {
        let (mut t, c, p) = scene();
        on(&mut t, &[(&c[0], &p[0])]);
        t.rest_from_graph();
        let hold = |t: &mut GraphTracker, id: Option<&ObjectId>| {
            let robot = RobotState {
                gripper_closed: id.is_some(),
                holding: id.cloned(),
            };
            t.graph_mut().set_robot(robot).unwrap();
        };
        // Picked up: it rests nowhere, and a look-alike left on the plate stays itself.
        hold(&mut t, Some(&c[0]));
        on(&mut t, &[(&c[1], &p[0])]);
        assert!(t.keep_rest(None).unwrap().is_empty());
        assert_eq!(t.tracks.rest(&c[0]), None);
        // Let go on the other plate: it lands a step late, and rests there.
        hold(&mut t, None);
        on(&mut t, &[]);
        assert!(t.keep_rest(Some(&c[0])).unwrap().is_empty());
        assert_eq!(t.tracks.rest(&c[0]), None);
        on(&mut t, &[(&c[0], &p[1])]);
        t.keep_rest(None).unwrap();
        assert_eq!(t.tracks.rest(&c[0]), Some(&p[1]));
        // The release step and the SETTLE_STEPS - 1 after it read the support; then the
        // rest is kept, whatever the relations read.
        for _ in 2..SETTLE_STEPS {
            t.keep_rest(None).unwrap();
        }
        assert_eq!(t.settling, None);
        on(&mut t, &[(&c[0], &p[0])]);
        assert!(t.keep_rest(None).unwrap().is_empty());
        assert_eq!(t.tracks.rest(&c[0]), Some(&p[1]));
    }

    #[test]
    fn the_rule_can_be_switched_off_and_still_keeps_the_rests() {
        let (mut t, c, p) = scene();
        t.config.rules_off = vec![crate::TrackerRule::IdentifyBySupport];
        on(&mut t, &[(&c[0], &p[0])]);
        t.rest_from_graph();
        on(&mut t, &[(&c[1], &p[0])]);
        assert!(t.keep_rest(None).unwrap().is_empty());
        assert_eq!(t.tracks.rest(&c[0]), Some(&p[0]));
    }
}
