//! The hand holds what it was told to handle. After a subtask that acts on an object X (a
//! pick, or a place of the held X), a gripper that holds a node H other than X, where H looks
//! exactly like X (same class and attributes), holds X: the two nodes trade ids, so X names
//! the object in the hand and H the one the tracker had confused with it (a look-alike X's
//! node drifted onto, or the one left where X was lifted while X came back under a new id).
//!
//! Why this is sound on a robot: the executor was shown X's mask and told to handle X; the
//! gripper closed on an object indistinguishable from X. Either the tracker swapped the two
//! look-alikes (the common case: a lifted object rises towards a twin's old place, a wrist
//! view shows the held one where a twin was last seen) or the policy grasped the twin. In the
//! first case the trade repairs identity; in the second the task cannot tell the two apart by
//! any observation, and following the hand keeps the plan consistent with the world (the
//! object in the hand is carried to X's destination). Without it a plan waits forever for X
//! to be held while the hand carries its twin.
//!
//! Task memory is untouched: it goes on naming X, which is now the held node. Objects that
//! differ in any attribute (a black and a blue cup) never trade.

use super::GraphTracker;
use crate::error::Result;
use crate::ids::ObjectId;
use crate::subtask::{Subtask, SubtaskAction};

/// The object a subtask handles: the first relevant object of a pick or a place (the held
/// object); `None` for `put down`, `done`, free-form subtasks and an empty relevant list.
pub fn handled_object<'a>(subtask: &str, relevant: &'a [ObjectId]) -> Option<&'a ObjectId> {
    let parsed = Subtask::parse(subtask).ok()?;
    match parsed.action()? {
        SubtaskAction::Pick(_) | SubtaskAction::Place { .. } => relevant.first(),
        SubtaskAction::PutDown(_) => None,
    }
}

impl GraphTracker {
    /// After a subtask that handled `handled` ([`handled_object`]): when the gripper holds a
    /// look-alike of it (module docs), the two trade ids. Returns the id the other object now
    /// has, or `None` when nothing changed (the rule is off, nothing or `handled` itself is
    /// held, `handled` is gone, or the held node differs from it).
    pub fn identify_held(&mut self, handled: &ObjectId) -> Result<Option<ObjectId>> {
        if !self.config.is_on(super::TrackerRule::IdentifyHeld) {
            return Ok(None);
        }
        let Some(held) = self.graph.robot().holding.clone() else {
            return Ok(None);
        };
        let (Some(h), Some(x)) = (
            self.graph.node(held.as_str()),
            self.graph.node(handled.as_str()),
        ) else {
            return Ok(None);
        };
        if held == *handled || h.class != x.class || h.attributes != x.attributes {
            return Ok(None);
        }
        self.graph.swap_ids(&held, handled)?;
        self.swap_tables(&held, handled);
        Ok(Some(held))
    }

    /// Swaps the two ids in the tracker's own state (the nodes' records, this step's matches,
    /// the object looked for where it landed), so each stays with its object
    /// ([`Tracks::swap`](super::Tracks::swap) says what stays with the name).
    pub(super) fn swap_tables(&mut self, a: &ObjectId, b: &ObjectId) {
        let other = |id: &ObjectId| super::track::swapped(id, a, b);
        self.tracks.swap(a, b);
        self.seen_now = std::mem::take(&mut self.seen_now)
            .into_iter()
            .map(|(id, v)| (other(&id), v))
            .collect();
        if let Some((id, _)) = &mut self.landing {
            *id = other(id);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::association::Detection;
    use crate::graph::RobotState;
    use crate::tracker::tests::{boxed, obs};
    use crate::tracker::{AllRelevant, TrackerConfig};

    fn cup(colour: &str, x: u32) -> Detection {
        let mut d = Detection::new("cup", boxed(x, 60, 16, 20));
        d.attributes.insert("color".into(), colour.into());
        d
    }

    fn tracker(second: &str) -> GraphTracker {
        let first = obs(vec![cup("black", 20), cup(second, 100)]);
        let views = vec![crate::ids::ViewId::new("side")];
        GraphTracker::init("t", views, &first, &AllRelevant, TrackerConfig::default()).unwrap()
    }

    fn hold(t: &mut GraphTracker, id: &str) {
        let robot = RobotState {
            gripper_closed: true,
            holding: Some(ObjectId::new(id)),
        };
        t.graph_mut().set_robot(robot).unwrap();
    }

    fn left_px(t: &GraphTracker, id: &str) -> u32 {
        let node = t.graph().node(id).unwrap();
        node.views.values().next().unwrap().bbox().x0
    }

    #[test]
    fn the_held_look_alike_takes_the_handled_id() {
        let mut t = tracker("black");
        let ids: Vec<ObjectId> = t.graph().nodes().iter().map(|n| n.id.clone()).collect();
        let (x, h) = (ids[0].clone(), ids[1].clone());
        assert_eq!(
            (left_px(&t, x.as_str()), left_px(&t, h.as_str())),
            (20, 100)
        );
        hold(&mut t, h.as_str());
        assert_eq!(t.identify_held(&x).unwrap(), Some(h.clone()));
        // X now names the object in the hand (the one at 100 px); H the other.
        assert_eq!(t.graph().robot().holding.as_ref(), Some(&x));
        assert_eq!(
            (left_px(&t, x.as_str()), left_px(&t, h.as_str())),
            (100, 20)
        );
        // Holding what it was told to: nothing more to do.
        assert_eq!(t.identify_held(&x).unwrap(), None);
    }

    #[test]
    fn objects_that_differ_never_trade() {
        let mut t = tracker("blue");
        let ids: Vec<ObjectId> = t.graph().nodes().iter().map(|n| n.id.clone()).collect();
        hold(&mut t, ids[1].as_str());
        assert_eq!(t.identify_held(&ids[0]).unwrap(), None);
        assert_eq!(t.graph().robot().holding.as_ref(), Some(&ids[1]));
        // And nothing held, or an unknown id, changes nothing.
        let mut t = tracker("black");
        let first = t.graph().nodes()[0].id.clone();
        assert_eq!(t.identify_held(&first).unwrap(), None);
        hold(&mut t, first.as_str());
        assert_eq!(t.identify_held(&ObjectId::new("cup_9")).unwrap(), None);
    }

    #[test]
    fn the_rule_can_be_switched_off() {
        let mut t = tracker("black");
        let ids: Vec<ObjectId> = t.graph().nodes().iter().map(|n| n.id.clone()).collect();
        t.config.rules_off = vec![crate::TrackerRule::IdentifyHeld];
        hold(&mut t, ids[1].as_str());
        assert_eq!(t.identify_held(&ids[0]).unwrap(), None);
    }

    #[test]
    fn only_picks_and_places_handle_an_object() {
        let ids = [ObjectId::new("cup_1"), ObjectId::new("plate_1")];
        assert_eq!(handled_object("pick up the black cup", &ids), Some(&ids[0]));
        assert_eq!(
            handled_object("put the black cup on the green plate", &ids),
            Some(&ids[0])
        );
        assert_eq!(handled_object("put down the black cup", &ids), None);
        assert_eq!(handled_object("done", &ids), None);
        assert_eq!(handled_object("open the drawer", &ids), None);
        assert_eq!(handled_object("pick up the black cup", &[]), None);
    }
}
