//! Which detections of an observation need an appearance embedding before the update.
//!
//! An image encoder (CLIP, EfficientNet) costs several times the segmenter per crop, and the
//! association uses appearance only where geometry leaves a choice (look-alikes, an object
//! that moved far, a new object). A detection is *tracked* when it is, beyond doubt, the node
//! it continues: exactly one node of its class and attributes, holding an embedding, was seen
//! in this view at the last step with a mask overlapping it by IoU
//! [`TRACKED_MIN_IOU`], and no other detection of the class overlaps that node's mask so much.
//! A tracked detection keeps the node's embedding (the tracker leaves a node's embedding as it
//! is when its detection brings none); every other relevant detection is embedded.

use super::context::attributes_agree;
use super::{GraphTracker, Observation, RelevanceFilter};
use crate::association::Detection;
use crate::ids::ViewId;

/// The mask IoU with a node's last grounding at which a detection is that node, so its
/// appearance decides nothing. Consecutive frames at 10 Hz overlap far more; crossing
/// look-alikes and a grasped object moved by the arm fall under it and are embedded.
pub const TRACKED_MIN_IOU: f64 = 0.5;

impl GraphTracker {
    /// Per view of `observation` and per detection, whether it needs an appearance embedding:
    /// relevant (`relevance`) and not tracked (module docs). Before the first update every
    /// relevant detection needs one.
    pub fn wants_appearance(
        &self,
        observation: &Observation,
        relevance: &dyn RelevanceFilter,
    ) -> Vec<Vec<bool>> {
        observation
            .views
            .iter()
            .map(|view| {
                view.detections
                    .iter()
                    .map(|d| {
                        relevance.is_relevant(d) && !self.tracked(&view.view, d, &view.detections)
                    })
                    .collect()
            })
            .collect()
    }

    /// Whether `detection` of `view` is tracked (module docs) among that view's `detections`.
    fn tracked(&self, view: &ViewId, detection: &Detection, detections: &[Detection]) -> bool {
        let overlaps = |a: &Detection, mask: &crate::mask::Mask| {
            a.mask.iou(mask).is_ok_and(|iou| iou >= TRACKED_MIN_IOU)
        };
        let mut nodes = self.graph.nodes().iter().filter(|n| {
            n.class == detection.label
                && attributes_agree(&n.attributes, &detection.attributes)
                && self.is_seen_in(&n.id, view)
                && n.views
                    .get(view)
                    .is_some_and(|g| overlaps(detection, g.mask()))
        });
        let (Some(node), None) = (nodes.next(), nodes.next()) else {
            return false;
        };
        let Some(grounding) = node.views.get(view) else {
            return false;
        };
        self.tracks.embedding(&node.id).is_some()
            && detections
                .iter()
                .filter(|d| d.label == detection.label && overlaps(d, grounding.mask()))
                .count()
                == 1
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{boxed, obs};
    use super::*;
    use crate::association::Detection;
    use crate::tracker::{AllRelevant, TrackerConfig};

    fn cup(x: u32, y: u32) -> Detection {
        let mut d = Detection::new("cup", boxed(x, y, 20, 20));
        d.embedding = Some(vec![1.0, 0.0, 0.0]);
        d
    }

    fn tracker(detections: Vec<Detection>) -> GraphTracker {
        GraphTracker::init(
            "t",
            vec![ViewId::new("side")],
            &obs(detections),
            &AllRelevant,
            TrackerConfig::default(),
        )
        .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn a_tracked_detection_needs_no_appearance_and_the_rest_do() {
        let t = tracker(vec![cup(10, 10)]);
        // The cup where it was (moved 2 px): tracked. A new plate, a cup far away: embedded.
        let next = obs(vec![
            cup(12, 10),
            Detection::new("plate", boxed(100, 60, 30, 30)),
        ]);
        assert_eq!(t.wants_appearance(&next, &AllRelevant), [[false, true]]);
        let far = obs(vec![cup(120, 90)]);
        assert_eq!(t.wants_appearance(&far, &AllRelevant), [[true]]);
        // Irrelevant detections never need one.
        let only_plates = |d: &Detection| d.label == "plate";
        assert_eq!(t.wants_appearance(&next, &only_plates), [[false, true]]);
        assert_eq!(t.wants_appearance(&far, &only_plates), [[false]]);
    }

    #[test]
    fn look_alikes_overlapping_one_node_are_embedded() {
        let t = tracker(vec![cup(10, 10), cup(80, 60)]);
        // Apart, each continues its own node.
        let apart = obs(vec![cup(11, 10), cup(80, 61)]);
        assert_eq!(t.wants_appearance(&apart, &AllRelevant), [[false, false]]);
        // Two detections over the first cup's mask: neither is beyond doubt.
        let crossing = obs(vec![cup(12, 10), cup(8, 12), cup(80, 61)]);
        assert_eq!(
            t.wants_appearance(&crossing, &AllRelevant),
            [[true, true, false]]
        );
    }

    #[test]
    fn a_node_without_embedding_or_not_seen_last_step_is_not_tracked() {
        let t = tracker(vec![Detection::new("cup", boxed(10, 10, 20, 20))]);
        assert_eq!(
            t.wants_appearance(&obs(vec![cup(10, 10)]), &AllRelevant),
            [[true]]
        );
        let mut t = tracker(vec![cup(10, 10)]);
        t.update(&obs(Vec::new()), &AllRelevant)
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            t.wants_appearance(&obs(vec![cup(10, 10)]), &AllRelevant),
            [[true]]
        );
    }
}
