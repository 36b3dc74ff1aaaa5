//! What an object rests on, as a cue between identical objects: the node's support in the
//! graph, and whether a detection rests on that support's detection in one view (the relation
//! rules on that pair alone). Per-view matching ([`super::matching`]) and cross-view
//! completion ([`super::completion`]) both ask it.

use super::context::attributes_agree;
use super::GraphTracker;
use crate::association::ViewDetections;
use crate::graph::{Node, Relation};
use crate::ids::ObjectId;
use crate::relations::{induce_relations, SceneObject, ViewScene};

/// The node's support in the graph (`on` or `in`) and its class, when it has exactly one.
pub(super) fn supported_by<'a>(
    tracker: &'a GraphTracker,
    node: &Node,
) -> Option<(&'a ObjectId, &'a str)> {
    let graph = &tracker.graph;
    let mut supports = graph
        .edges()
        .iter()
        .filter(|e| e.src == node.id && matches!(e.rel, Relation::On | Relation::In));
    let (Some(edge), None) = (supports.next(), supports.next()) else {
        return None;
    };
    Some((&edge.dst, graph.node(edge.dst.as_str())?.class.as_str()))
}

/// Whether detection `d` of `view` rests on (or in) detection `ds`, as the relation rules see
/// it in this view alone; `None` when they cannot tell.
fn rests_on(
    tracker: &GraphTracker,
    view: &ViewDetections,
    d: usize,
    ds: usize,
    support_class: &str,
) -> Option<bool> {
    let (subject, support) = (ObjectId::new("subject"), ObjectId::new("support"));
    let det = &view.detections[d];
    let scene = ViewScene {
        view: &view.view,
        objects: vec![
            SceneObject {
                id: &subject,
                class: &det.label,
                mask: &det.mask,
            },
            SceneObject {
                id: &support,
                class: support_class,
                mask: &view.detections[ds].mask,
            },
        ],
        gripper: None,
        geometry: Some(&view.geometry),
        seen: None,
    };
    let induced = induce_relations(&[scene], false, &tracker.config.relations).ok()?;
    // Evidence lists every candidate with a yes-vote or an abstention: none means the rules
    // looked and said no.
    let mut verdict = Some(false);
    for e in &induced.evidence {
        if e.edge.src == subject
            && e.edge.dst == support
            && matches!(e.edge.rel, Relation::On | Relation::In)
        {
            if e.yes_views > 0 && e.no_views == 0 {
                return Some(true);
            }
            if e.abstain_views > 0 {
                verdict = None;
            }
        }
    }
    verdict
}

/// For each of `candidates` (detection indices of `view`): whether it is of `node`'s kind and
/// rests on detection `ds` (a `support_class` object) in this view; `None` where it is of
/// another kind or the rules cannot tell. Asked once per node and view, as both callers need
/// the whole row.
pub(super) fn resting_on(
    tracker: &GraphTracker,
    view: &ViewDetections,
    node: &Node,
    candidates: &[usize],
    (ds, support_class): (usize, &str),
) -> Vec<Option<bool>> {
    candidates
        .iter()
        .map(|&d| {
            let det = &view.detections[d];
            (det.label == node.class && attributes_agree(&node.attributes, &det.attributes))
                .then(|| rests_on(tracker, view, d, ds, support_class))
                .flatten()
        })
        .collect()
}
