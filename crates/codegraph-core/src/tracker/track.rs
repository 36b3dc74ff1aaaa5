//! One record per node: what the tracker knows of a node beside the graph. Its appearance,
//! where it is in its life (provisional or confirmed), whether the hand ever carried it, its
//! resting support, and the streaks of evidence that may recolour or merge it.
//!
//! Invariant: every record names a node of the graph, and every id a record points at (a merge
//! partner, a resting support) is one. [`Tracks::remove`], [`Tracks::merge`] and
//! [`Tracks::swap`] are the only ways a node leaves or changes name, so no fact outlives its node
//! or stays behind under an old id.

use crate::ids::ObjectId;
use crate::streak::Streak;
use std::collections::BTreeMap;

/// `id` after `a` and `b` traded names: the other of the two, else itself.
pub(crate) fn swapped(id: &ObjectId, a: &ObjectId, b: &ObjectId) -> ObjectId {
    if id == a {
        b.clone()
    } else if id == b {
        a.clone()
    } else {
        id.clone()
    }
}

/// Where a node is in its life.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) enum Lifecycle {
    /// A `G_0` node seen in one view only: it must be seen in each of the next `sightings`
    /// updates, else it is dropped ([`GraphTracker::init_provisional`](super::GraphTracker::init_provisional)).
    Provisional {
        /// Further consecutive sightings needed (at least 1).
        sightings: u32,
    },
    /// Seen enough: kept (hidden or not) until merged into another node.
    #[default]
    Confirmed,
}

/// What the tracker knows of one node besides the graph's own fields.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Track {
    /// Provisional or confirmed.
    pub(crate) lifecycle: Lifecycle,
    /// The appearance embedding, a running mean over the matches (`embedding_momentum`).
    pub(crate) embedding: Option<Vec<f32>>,
    /// The hand carried it at some step (a carried object is never [`merge`](super::merge)d).
    pub(crate) carried: bool,
    /// The support it rests on when it is where it was put ([`rest`](super::rest)). This is a
    /// fact about the *name*: where the object called so must be. A swap of two ids leaves it
    /// with the id, which is how the rest rule re-identifies look-alikes.
    pub(crate) rest: Option<ObjectId>,
    /// Seen only in another colour at the latest steps ([`recolour`](super::recolour)).
    pub(crate) recolour: Option<Streak<String>>,
    /// Stale and looking like this live node at the latest steps ([`merge`](super::merge)).
    pub(crate) merging: Option<Streak<ObjectId>>,
}

/// The records, by node id (a node without one has the default record).
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Tracks(BTreeMap<ObjectId, Track>);

impl Tracks {
    /// The record of `id`, if it has one.
    pub(crate) fn get(&self, id: &ObjectId) -> Option<&Track> {
        self.0.get(id)
    }

    /// The record of `id`, made if it has none.
    pub(crate) fn entry(&mut self, id: &ObjectId) -> &mut Track {
        self.0.entry(id.clone()).or_default()
    }

    /// Every record, by id.
    pub(crate) fn iter(&self) -> impl Iterator<Item = (&ObjectId, &Track)> {
        self.0.iter()
    }

    /// Every record, by id, to edit.
    pub(crate) fn iter_mut(&mut self) -> impl Iterator<Item = (&ObjectId, &mut Track)> {
        self.0.iter_mut()
    }

    /// The appearance of `id`.
    pub(crate) fn embedding(&self, id: &ObjectId) -> Option<&[f32]> {
        self.get(id).and_then(|t| t.embedding.as_deref())
    }

    /// The resting support of `id`.
    pub(crate) fn rest(&self, id: &ObjectId) -> Option<&ObjectId> {
        self.get(id).and_then(|t| t.rest.as_ref())
    }

    /// Whether `id` was ever carried.
    pub(crate) fn carried(&self, id: &ObjectId) -> bool {
        self.get(id).is_some_and(|t| t.carried)
    }

    /// The provisional nodes with the sightings each still needs, by id.
    pub(crate) fn provisional(&self) -> impl Iterator<Item = (&ObjectId, u32)> {
        self.0.iter().filter_map(|(id, t)| match t.lifecycle {
            Lifecycle::Provisional { sightings } => Some((id, sightings)),
            Lifecycle::Confirmed => None,
        })
    }

    /// Removes the record of `id` (a node that is gone) and every pointer at it: a streak
    /// towards it ends, a rest on it is forgotten.
    pub(crate) fn remove(&mut self, id: &ObjectId) -> Option<Track> {
        let removed = self.0.remove(id);
        for track in self.0.values_mut() {
            if track.merging.as_ref().is_some_and(|s| &s.of == id) {
                track.merging = None;
            }
            if track.rest.as_ref() == Some(id) {
                track.rest = None;
            }
        }
        removed
    }

    /// `retired` and `survivor` became one node, the survivor, with `live`'s (the one seen now)
    /// appearance when it has one. It is provisional only if both were; its colour count starts
    /// over; it was carried if either was.
    pub(crate) fn merge(&mut self, retired: &ObjectId, survivor: &ObjectId, live: &ObjectId) {
        let gone = self.remove(retired).unwrap_or_default();
        let live_embedding = if live == retired {
            gone.embedding
        } else {
            self.embedding(live).map(<[f32]>::to_vec)
        };
        let track = self.entry(survivor);
        track.embedding = live_embedding.or(track.embedding.take());
        if gone.lifecycle == Lifecycle::Confirmed {
            track.lifecycle = Lifecycle::Confirmed;
        }
        track.recolour = None;
        track.carried |= gone.carried;
    }

    /// `a` and `b` traded names: each record follows its object (so does every merge partner
    /// naming one of them), except the resting supports, which are facts about names (see
    /// [`Track::rest`]): `a`'s rest stays `a`'s, and a rest on `a` stays on `a`.
    pub(crate) fn swap(&mut self, a: &ObjectId, b: &ObjectId) {
        let (mut ta, mut tb) = (
            self.0.remove(a).unwrap_or_default(),
            self.0.remove(b).unwrap_or_default(),
        );
        std::mem::swap(&mut ta.rest, &mut tb.rest);
        for (id, track) in [(b, ta), (a, tb)] {
            if track != Track::default() {
                self.0.insert(id.clone(), track);
            }
        }
        for track in self.0.values_mut() {
            if let Some(s) = &mut track.merging {
                s.of = swapped(&s.of, a, b);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(s: &str) -> ObjectId {
        ObjectId::new(s)
    }

    #[test]
    fn a_removed_node_leaves_no_pointer_behind() {
        let mut t = Tracks::default();
        t.entry(&id("cup_1")).merging = Some(Streak {
            of: id("cup_2"),
            steps: 2,
        });
        t.entry(&id("cube_1")).rest = Some(id("cup_2"));
        t.entry(&id("cup_2")).embedding = Some(vec![1.0]);
        assert!(t.remove(&id("cup_2")).is_some());
        assert_eq!(t.get(&id("cup_1")).and_then(|x| x.merging.clone()), None);
        assert_eq!(t.rest(&id("cube_1")), None);
        assert_eq!(t.embedding(&id("cup_2")), None);
    }

    #[test]
    fn a_merge_keeps_the_live_appearance_and_confirms_unless_both_were_provisional() {
        let mut t = Tracks::default();
        let provisional = Lifecycle::Provisional { sightings: 2 };
        t.entry(&id("cup_1")).embedding = Some(vec![1.0]);
        t.entry(&id("cup_1")).lifecycle = provisional;
        t.entry(&id("cup_3")).embedding = Some(vec![3.0]);
        t.entry(&id("cup_3")).recolour = Some(Streak {
            of: "red".into(),
            steps: 1,
        });
        // cup_1 (stale, older) survives; cup_3 is the one seen now and confirmed.
        t.merge(&id("cup_3"), &id("cup_1"), &id("cup_3"));
        let survivor = t.get(&id("cup_1")).cloned().unwrap_or_default();
        assert_eq!(survivor.embedding, Some(vec![3.0]));
        assert_eq!(survivor.lifecycle, Lifecycle::Confirmed);
        assert!(t.get(&id("cup_3")).is_none());
        // Both provisional: the survivor stays provisional.
        t.entry(&id("cup_1")).lifecycle = provisional;
        t.entry(&id("cup_4")).lifecycle = provisional;
        t.merge(&id("cup_4"), &id("cup_1"), &id("cup_1"));
        assert_eq!(t.get(&id("cup_1")).map(|x| x.lifecycle), Some(provisional));
    }

    #[test]
    fn a_swap_moves_each_record_with_its_object_and_each_rest_stays_with_its_name() {
        let mut t = Tracks::default();
        t.entry(&id("cup_1")).embedding = Some(vec![1.0]);
        t.entry(&id("cup_1")).rest = Some(id("plate_1"));
        t.entry(&id("cup_2")).carried = true;
        t.entry(&id("cube_1")).merging = Some(Streak {
            of: id("cup_1"),
            steps: 1,
        });
        t.swap(&id("cup_1"), &id("cup_2"));
        assert_eq!(t.embedding(&id("cup_2")), Some(&[1.0][..]));
        assert!(t.carried(&id("cup_1")) && !t.carried(&id("cup_2")));
        assert_eq!(t.rest(&id("cup_1")), Some(&id("plate_1")));
        assert_eq!(
            t.get(&id("cube_1"))
                .and_then(|x| x.merging.clone())
                .map(|s| s.of),
            Some(id("cup_2"))
        );
    }
}
