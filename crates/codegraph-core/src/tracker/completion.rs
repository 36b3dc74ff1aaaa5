//! Cross-view completion: nodes matched in some view but not in view `v` are placed onto the
//! leftover detections of `v` (a wrist camera coming over an object the shoulder camera
//! tracks). The best geometry available judges each pair, and a pair it rejects is never
//! rescued by a weaker cue:
//! 1. both views calibrated: the rays through the two centroids pass within `tau_metric_m`
//!    (3D centroids with depth), and where they pass closest is between the tabletop and an
//!    object's height (not in the air above a nearer object);
//! 2. at least [`MIN_HOMOGRAPHY_ANCHORS`] nodes matched in both views: their homography maps
//!    the node's centroid within `tau_homography` of the detection's;
//! 3. the node's support (its one `on`/`in` edge) matched in `v` with a free detection of the
//!    node's kind resting on it (the relation rules, in `v` alone): only such detections;
//! 4. otherwise, distance signatures to the shared anchors (the paper's geometric step), or,
//!    with too few anchors, the only node and detection of a kind that look alike.

use super::matching::{attributes_agree, Matches, Summaries};
use super::GraphTracker;
use crate::association::homography::{self, MIN_HOMOGRAPHY_ANCHORS};
use crate::association::ViewDetections;
use crate::association::{assign::assign, cosine_distance, metric, signature, signature_distance};
use crate::graph::{Node, Relation};
use crate::ids::ObjectId;
use crate::mask::PixelPoint;
use crate::relations::{induce_relations, SceneObject, ViewScene};
use std::collections::BTreeSet;

/// Places nodes matched in some view but not in view `v` onto leftover detections of `v` (see
/// the module docs).
pub(super) fn complete_across_views(
    tracker: &GraphTracker,
    observed: &[ViewDetections],
    summaries: &Summaries,
    loci: &Loci,
    matches: &mut Matches,
) {
    let config = &tracker.config.association;
    let centroid = |v: usize, d: usize| summaries[v][d].centroid;
    for v in 0..observed.len() {
        let taken: BTreeSet<usize> = matches
            .iter()
            .filter(|((_, w), _)| *w == v)
            .map(|(_, d)| *d)
            .collect();
        let free: Vec<usize> = (0..observed[v].detections.len())
            .filter(|d| !taken.contains(d))
            .collect();
        // Each open node with the other view it is matched in, preferring a calibrated one
        // when `v` is calibrated.
        let open: Vec<(&Node, usize)> = tracker
            .graph
            .nodes()
            .iter()
            .filter(|n| !matches.contains_key(&(n.id.clone(), v)))
            .filter_map(|n| {
                let mut seen = (0..observed.len())
                    .filter(|&u| u != v && matches.contains_key(&(n.id.clone(), u)));
                let first = seen.clone().next()?;
                let calibrated = seen.find(|&u| {
                    observed[u].geometry.camera.is_some() && observed[v].geometry.camera.is_some()
                });
                Some((n, calibrated.unwrap_or(first)))
            })
            .collect();
        if free.is_empty() || open.is_empty() {
            continue;
        }
        let diagonal_px = observed[v]
            .detections
            .first()
            .map_or(1.0, |d| {
                f64::from(d.mask.width()).hypot(f64::from(d.mask.height()))
            })
            .max(1.0);
        // Without enough shared anchors, a node and a detection that are each the only one of
        // their class and attributes on their side still match when they look alike.
        let unique_node = |node: &Node| {
            open.iter()
                .filter(|(o, _)| o.class == node.class && o.attributes == node.attributes)
                .count()
                == 1
        };
        let unique_detection = |d: usize| {
            let det = &observed[v].detections[d];
            free.iter()
                .filter(|&&f| {
                    let other = &observed[v].detections[f];
                    other.label == det.label && other.attributes == det.attributes
                })
                .count()
                == 1
        };
        let costs: Vec<Vec<Option<f64>>> = open
            .iter()
            .map(|&(node, u)| {
                let du = matches[&(node.id.clone(), u)];
                // Nodes matched in both views, as (centroid in u, centroid in v).
                let anchors: Vec<(PixelPoint, PixelPoint)> = tracker
                    .graph
                    .nodes()
                    .iter()
                    .filter_map(|a| {
                        let au = *matches.get(&(a.id.clone(), u))?;
                        let av = *matches.get(&(a.id.clone(), v))?;
                        Some((centroid(u, au), centroid(v, av)))
                    })
                    .collect();
                let (in_u, in_v): (Vec<_>, Vec<_>) = anchors.iter().copied().unzip();
                let plane = (anchors.len() >= MIN_HOMOGRAPHY_ANCHORS)
                    .then(|| {
                        homography::fit_robust(
                            &in_u,
                            &in_v,
                            f64::from(config.tau_homography) * diagonal_px,
                        )
                    })
                    .flatten();
                // The node's support, where this view sees it now, when some free detection
                // of the node's kind rests on it (else the cue is silent).
                let support_here = supported_by(tracker, node)
                    .and_then(|(p, class)| Some((class, *matches.get(&(p.clone(), v))?)))
                    .filter(|&(class, ds)| {
                        free.iter().any(|&d| {
                            let det = &observed[v].detections[d];
                            det.label == node.class
                                && attributes_agree(&node.attributes, &det.attributes)
                                && rests_on(tracker, &observed[v], d, ds, class) == Some(true)
                        })
                    });
                free.iter()
                    .map(|&d| {
                        let det = &observed[v].detections[d];
                        if det.label != node.class
                            || !attributes_agree(&node.attributes, &det.attributes)
                        {
                            return None;
                        }
                        // 1. Calibrated views.
                        if let Some(gap) = metric_gap(loci, (u, du), (v, d)) {
                            let tau = f64::from(config.tau_metric_m);
                            return (gap <= tau).then(|| gap / tau * f64::from(config.tau_geo));
                        }
                        // 2. The anchors' homography.
                        if let Some(h) = &plane {
                            let tau = f64::from(config.tau_homography);
                            let fraction = h
                                .residual(centroid(u, du), centroid(v, d))
                                .map_or(f64::INFINITY, |r| r / diagonal_px);
                            return (fraction <= tau)
                                .then(|| fraction / tau * f64::from(config.tau_geo));
                        }
                        // 3. What the node rests on, seen here: a detection of its kind resting
                        //    on that support's detection is the node, one that is not is not
                        //    (a red cube on its plate, not the identical one on the table).
                        if let Some(&(support, ds)) = support_here.as_ref() {
                            if let Some(yes) = rests_on(tracker, &observed[v], d, ds, support) {
                                if !yes {
                                    return None;
                                }
                                let tie_break = signature(centroid(u, du), &in_u)
                                    .zip(signature(centroid(v, d), &in_v))
                                    .map_or(0.0, |(a, b)| signature_distance(&a, &b));
                                return Some(0.25 * f64::from(config.tau_geo) * tie_break.min(1.0));
                            }
                        }
                        // 4. Signatures, or the only ones of their kind.
                        if anchors.len() < config.min_anchors.max(1) {
                            let looks = cosine_distance(
                                tracker.embeddings.get(&node.id).map(Vec::as_slice),
                                det.embedding.as_deref(),
                            )?;
                            let unique = unique_node(node) && unique_detection(d);
                            return (unique && looks < f64::from(config.tau_vis))
                                .then(|| 0.5 * f64::from(config.tau_geo));
                        }
                        let sig_u = signature(centroid(u, du), &in_u)?;
                        let sig_v = signature(centroid(v, d), &in_v)?;
                        Some(signature_distance(&sig_u, &sig_v))
                    })
                    .collect()
            })
            .collect();
        for (row, col) in assign(&costs, free.len(), f64::from(config.tau_geo)) {
            matches.insert((open[row].0.id.clone(), v), free[col]);
        }
    }
}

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
pub(super) fn rests_on(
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

/// How far apart, metres, two calibrated detections are: their 3D centroids' distance (depth)
/// or their centroid rays' closest approach, infinite when the rays meet under the tabletop or
/// high above it (an oblique ray grazing the air above a nearer object); `None` unless both
/// views are calibrated.
pub(super) fn metric_gap(
    loci: &Loci,
    (u, du): (usize, usize),
    (v, dv): (usize, usize),
) -> Option<f64> {
    let (a, b) = (loci[u][du]?, loci[v][dv]?);
    let on_the_table = metric::closest_approach(a, b)
        .is_none_or(|p| (-TABLE_SLACK_M..=MAX_OBJECT_HEIGHT_M).contains(&p[2]));
    Some(if on_the_table {
        metric::distance(a, b)
    } else {
        f64::INFINITY
    })
}

/// Per view, per detection: where it is in the world (calibrated views only).
pub(super) type Loci = [Vec<Option<metric::Locus>>];

/// Rays that meet this far below the tabletop (`z = 0`), metres, cannot share an object.
const TABLE_SLACK_M: f64 = 0.03;

/// Rays that meet higher than this above the tabletop, metres, are taken to pass over the
/// objects rather than through one.
const MAX_OBJECT_HEIGHT_M: f64 = 0.35;
