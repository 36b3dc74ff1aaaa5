//! The still scene's consensus, for a confirmed `G_0`: before the first action nothing moves,
//! so each view's detections in the k frames are linked by where they are (mask overlap),
//! whatever their labels say, and each object seen in a strict majority of the frames gets one
//! label and one set of attributes by vote.
//!
//! Tracking the frames one after another instead let one frame's noise decide identities: a
//! look-alike labelled "bowl" in frame 0, then the cup beside it dropped in frame 1, and the
//! look-alike, now "cup", took the dropped cup's node (their masks overlap a little, and no
//! other cup was in sight); in frame 2 the real cup came back as a new node, seen in one frame
//! of three, and `G_0` lost it.

use super::Observation;
use crate::association::assign::assign;
use crate::association::Detection;
use std::collections::{BTreeMap, BTreeSet};

/// Least mask IoU for two frames' detections to be one object of the still scene. Masks of one
/// object differ by the segmenter's jitter (a 16 x 25 px cup eroded by 2 px in one frame and
/// dilated by 2 px in another overlaps itself by 0.43); two objects' visible parts hardly
/// overlap at all.
pub(crate) const STILL_MIN_IOU: f64 = 0.3;

/// `frames` rewritten so that every view lists the same objects in every frame: one detection
/// per object seen in a strict majority of the frames (its own detection of that frame, or, in
/// a frame that missed it, the one of the earliest frame that has it), with the label and the
/// attributes most of its detections carry (a tie goes to the earliest frame's). Objects seen
/// in too few frames are left out. Frames whose views differ (names or order), or with a view
/// of more than `max_detections` detections (the tracker refuses those anyway, and the
/// assignment must stay bounded), are returned unchanged.
pub(crate) fn consensus(frames: &[Observation], max_detections: usize) -> Vec<Observation> {
    if !votes_apply(frames, max_detections) {
        return frames.to_vec();
    }
    let mut out = frames.to_vec();
    for v in 0..frames[0].views.len() {
        let per_frame = of_view(frames, v);
        let objects = link(&per_frame);
        for (f, frame) in out.iter_mut().enumerate() {
            frame.views[v].detections = objects
                .iter()
                .filter_map(|members| agreed(&per_frame, members, f))
                .collect();
        }
    }
    out
}

/// Whether the votes over `frames` are settled: no object of any view was seen in exactly half
/// of the frames, and every object kept (seen in a strict majority) has a label, and a value of
/// each attribute, that a strict majority of its detections carry. A tie means the frames do
/// not yet say what the object is (a cup read as a bowl in one frame and missed in another:
/// one vote each), and the tie-break (the earliest frame) would decide it; the caller can
/// observe the still scene once more instead. Frames [`consensus`] leaves unchanged (one
/// frame, views that differ, crowded views) are settled: there is no vote to settle.
pub(crate) fn settled(frames: &[Observation], max_detections: usize) -> bool {
    if !votes_apply(frames, max_detections) {
        return true;
    }
    let k = frames.len();
    (0..frames[0].views.len()).all(|v| {
        let per_frame = of_view(frames, v);
        linked(&per_frame).iter().all(|members| {
            let seen = members.iter().flatten().count();
            if seen * 2 == k {
                return false;
            }
            if seen * 2 < k {
                return true;
            }
            let all: Vec<&Detection> = members
                .iter()
                .enumerate()
                .filter_map(|(g, d)| d.map(|d| &per_frame[g][d]))
                .collect();
            let majority = |values: Vec<&str>| {
                let n = values.len();
                vote(values.iter().copied())
                    .is_none_or(|top| values.iter().filter(|v| **v == top).count() * 2 > n)
            };
            let keys: BTreeSet<&String> = all.iter().flat_map(|d| d.attributes.keys()).collect();
            majority(all.iter().map(|d| d.label.as_str()).collect())
                && keys.into_iter().all(|key| {
                    majority(
                        all.iter()
                            .filter_map(|d| d.attributes.get(key).map(String::as_str))
                            .collect(),
                    )
                })
        })
    })
}

/// Whether [`consensus`] votes over `frames` at all: two or more frames, the same views (names
/// and order) in each, none with more than `max_detections` detections.
fn votes_apply(frames: &[Observation], max_detections: usize) -> bool {
    let Some(first) = frames.first() else {
        return false;
    };
    frames.len() >= 2
        && frames.iter().all(|f| {
            f.views.len() == first.views.len()
                && f.views
                    .iter()
                    .zip(&first.views)
                    .all(|(a, b)| a.view == b.view)
                && f.views.iter().all(|v| v.detections.len() <= max_detections)
        })
}

/// View `v`'s detections in each frame (the frames have the same views: [`votes_apply`]).
fn of_view(frames: &[Observation], v: usize) -> Vec<&[Detection]> {
    frames
        .iter()
        .map(|f| f.views[v].detections.as_slice())
        .collect()
}

/// Per object of the still scene: its detection index in each frame, if any. Each frame's
/// detections are assigned to the objects found so far (optimally, by mask IoU of at least
/// [`STILL_MIN_IOU`] with the object's earliest detection); the rest are new objects. Only
/// objects seen in a strict majority of the frames are returned.
fn link(per_frame: &[&[Detection]]) -> Vec<Vec<Option<usize>>> {
    let k = per_frame.len();
    let mut objects = linked(per_frame);
    objects.retain(|members| members.iter().flatten().count() * 2 > k);
    objects
}

/// Every object of the still scene, however few frames saw it ([`link`]'s linking).
fn linked(per_frame: &[&[Detection]]) -> Vec<Vec<Option<usize>>> {
    let k = per_frame.len();
    let mut objects: Vec<Vec<Option<usize>>> = Vec::new();
    for (f, detections) in per_frame.iter().enumerate() {
        let earliest = |members: &[Option<usize>]| {
            members
                .iter()
                .enumerate()
                .find_map(|(g, d)| d.map(|d| &per_frame[g][d]))
        };
        let costs: Vec<Vec<Option<f64>>> = objects
            .iter()
            .map(|members| {
                let Some(reference) = earliest(members) else {
                    return vec![None; detections.len()];
                };
                detections
                    .iter()
                    .map(|d| reference.mask.iou(&d.mask).ok().map(|iou| 1.0 - iou))
                    .collect()
            })
            .collect();
        let pairs = assign(&costs, detections.len(), 1.0 - STILL_MIN_IOU);
        let mut taken = vec![false; detections.len()];
        for (object, d) in pairs {
            objects[object][f] = Some(d);
            taken[d] = true;
        }
        for (d, _) in taken.iter().enumerate().filter(|(_, t)| !**t) {
            let mut members = vec![None; k];
            members[f] = Some(d);
            objects.push(members);
        }
    }
    objects
}

/// The object's detection for frame `f`: that frame's own (or the earliest frame's), with the
/// label and attributes voted over all its detections.
fn agreed(per_frame: &[&[Detection]], members: &[Option<usize>], f: usize) -> Option<Detection> {
    let all: Vec<&Detection> = members
        .iter()
        .enumerate()
        .filter_map(|(g, d)| d.map(|d| &per_frame[g][d]))
        .collect();
    let own = members[f].map(|d| &per_frame[f][d]);
    let mut out = own.or_else(|| all.first().copied())?.clone();
    if let Some(label) = vote(all.iter().map(|d| d.label.as_str())) {
        out.label = label.to_string();
    }
    let keys: BTreeSet<&String> = all.iter().flat_map(|d| d.attributes.keys()).collect();
    let mut attributes = BTreeMap::new();
    for key in keys {
        if let Some(value) = vote(
            all.iter()
                .filter_map(|d| d.attributes.get(key).map(String::as_str)),
        ) {
            attributes.insert(key.clone(), value.to_string());
        }
    }
    out.attributes = attributes;
    Some(out)
}

/// The most frequent value, ties going to the one that came first.
fn vote<'a>(values: impl Iterator<Item = &'a str>) -> Option<&'a str> {
    let mut counts: Vec<(&str, usize)> = Vec::new();
    for value in values {
        match counts.iter_mut().find(|(v, _)| *v == value) {
            Some((_, n)) => *n += 1,
            None => counts.push((value, 1)),
        }
    }
    // `max_by_key` keeps the last maximum; the first one seen must win a tie.
    counts.iter().rev().max_by_key(|(_, n)| *n).map(|(v, _)| *v)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::tracker::tests::{boxed, obs};

    fn det(label: &str, x: u32, y: u32, colour: Option<&str>) -> Detection {
        let mut d = Detection::new(label, boxed(x, y, 16, 24));
        if let Some(c) = colour {
            d.attributes.insert("color".into(), c.into());
        }
        d
    }

    fn labels(o: &Observation) -> Vec<(String, Option<String>, u32)> {
        o.views[0]
            .detections
            .iter()
            .map(|d| {
                (
                    d.label.clone(),
                    d.attributes.get("color").cloned(),
                    d.mask.bbox().unwrap().x0,
                )
            })
            .collect()
    }

    #[test]
    fn votes_labels_and_colours_and_fills_a_missed_frame() {
        let frames = [
            obs(vec![
                det("cup", 40, 40, Some("black")),
                det("bowl", 30, 36, Some("black")),
            ]),
            obs(vec![det("cup", 31, 37, Some("black"))]),
            obs(vec![
                det("cup", 41, 40, Some("blue")),
                det("cup", 29, 36, None),
            ]),
        ];
        let out = consensus(&frames, 256);
        assert_eq!(out.len(), 3);
        for (f, o) in out.iter().enumerate() {
            let l = labels(o);
            assert_eq!(l.len(), 2, "frame {f}: {l:?}");
            // The cup at x 40: black by 2 votes to 1; missed in frame 1, it keeps frame 0's mask.
            assert_eq!(l[0].0, "cup");
            assert_eq!(l[0].1.as_deref(), Some("black"));
            assert_eq!(l[0].2, if f == 2 { 41 } else { 40 });
            // The look-alike at x 30: "bowl" once, "cup" twice; black (one frame says nothing).
            assert_eq!(l[1].0, "cup");
            assert_eq!(l[1].1.as_deref(), Some("black"));
        }
    }

    #[test]
    fn drops_what_a_minority_of_frames_shows() {
        let frames = [
            obs(vec![det("cup", 40, 40, None), det("plate", 100, 80, None)]),
            obs(vec![det("cup", 40, 40, None)]),
            obs(vec![det("cup", 40, 40, None)]),
        ];
        for o in consensus(&frames, 256) {
            assert_eq!(labels(&o).len(), 1);
        }
        // A tie of labels goes to the earliest frame's.
        let frames = [
            obs(vec![det("cup", 40, 40, None)]),
            obs(vec![det("mug", 40, 40, None)]),
        ];
        assert!(consensus(&frames, 256)
            .iter()
            .all(|o| labels(o)[0].0 == "cup"));
    }

    #[test]
    fn a_tie_is_unsettled_until_a_further_frame_breaks_it() {
        // A cup read as a bowl in frame 0 and missed in frame 2: one vote each.
        let mut frames = vec![
            obs(vec![det("bowl", 40, 40, None), det("plate", 100, 80, None)]),
            obs(vec![det("cup", 40, 40, None), det("plate", 100, 80, None)]),
            obs(vec![det("plate", 100, 80, None)]),
        ];
        assert!(!settled(&frames, 256));
        frames.push(obs(vec![
            det("cup", 41, 40, None),
            det("plate", 100, 80, None),
        ]));
        assert!(settled(&frames, 256));
        assert_eq!(labels(&consensus(&frames, 256)[0])[0].0, "cup");
        // A colour tie is unsettled too; an object seen in half the frames as well.
        let colours = [
            obs(vec![det("cup", 40, 40, Some("black"))]),
            obs(vec![det("cup", 40, 40, Some("blue"))]),
            obs(vec![]),
        ];
        assert!(!settled(&colours, 256));
        let half = [obs(vec![det("cup", 40, 40, None)]), obs(vec![])];
        assert!(!settled(&half, 256));
        // A phantom seen once in three frames is no tie; nor is one frame.
        let phantom = [
            obs(vec![det("cup", 40, 40, None), det("cup", 90, 40, None)]),
            obs(vec![det("cup", 40, 40, None)]),
            obs(vec![det("cup", 40, 40, None)]),
        ];
        assert!(settled(&phantom, 256));
        assert!(settled(&frames[..1], 256));
        assert!(settled(&[], 256));
    }

    #[test]
    fn frames_of_different_views_are_left_alone() {
        let mut other = obs(vec![det("cup", 40, 40, None)]);
        other.views[0].view = crate::ids::ViewId::new("top");
        let frames = [obs(vec![]), other];
        assert_eq!(consensus(&frames, 256), frames.to_vec());
        assert!(consensus(&[], 256).is_empty());
        // More detections in a view than the tracker accepts: left for it to refuse.
        let crowded = [
            obs(vec![det("cup", 40, 40, None), det("cup", 80, 40, None)]),
            obs(vec![det("cup", 40, 40, None)]),
        ];
        assert_eq!(consensus(&crowded, 1), crowded.to_vec());
    }
}
