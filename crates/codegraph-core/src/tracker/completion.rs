//! Cross-view completion: nodes matched in some view but not in view `v` are placed onto the
//! leftover detections of `v` (a wrist camera coming over an object the shoulder camera
//! tracks). The best geometry available judges each pair, and a pair it rejects is never
//! rescued by a weaker cue:
//! 1. both views calibrated: the rays through the two centroids pass within `tau_metric_m`
//!    (3D centroids with depth), and where they pass closest is between the tabletop and an
//!    object's height (not in the air above a nearer object);
//! 2. at least [`MIN_HOMOGRAPHY_ANCHORS`] nodes matched in both views: their homography maps
//!    the node's footprint (where it meets the table, `association::footprint`) within
//!    `tau_homography` of the detection's;
//! 3. the node's support (its one `on`/`in` edge) matched in `v` with a free detection of the
//!    node's kind resting on it (the relation rules, in `v` alone): only such detections;
//! 4. otherwise, distance signatures to the shared anchors (the paper's geometric step), or,
//!    with too few anchors, the only node and detection of a kind that look alike.

use super::context::attributes_agree;
use super::context::StepContext;
use super::matching::{Matches, Summaries};
use super::support::{resting_on, supported_by};
use super::GraphTracker;
use crate::association::homography::{self, Homography, MIN_HOMOGRAPHY_ANCHORS};
use crate::association::{assign::assign, cosine_distance, metric, signature, signature_distance};
use crate::association::{AssociationConfig, ViewDetections};
use crate::graph::Node;
use crate::mask::PixelPoint;
use std::collections::{BTreeMap, BTreeSet};

/// Places nodes matched in some view but not in view `v` onto leftover detections of `v` (see
/// the module docs).
pub(super) fn complete_across_views(
    tracker: &GraphTracker,
    observed: &[ViewDetections],
    summaries: &Summaries,
    loci: &Loci,
    matches: &mut Matches,
    step: &StepContext,
) {
    let config = &tracker.config.association;
    let feet = crate::association::footprints(observed, summaries);
    let foot = |v: usize, d: usize| feet[v][d];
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
            .filter(|n| {
                !(n.views.contains_key(&observed[v].view) && step.stays_put(&n.id, &observed[v]))
            })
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
        let diagonal_px = observed[v].diagonal_px();
        // Per other view u: the nodes matched in both (as footprint pairs) and their
        // homography, fitted once however many open nodes u serves.
        let mut pairs: BTreeMap<usize, ViewPair> = BTreeMap::new();
        for &(_, u) in &open {
            pairs.entry(u).or_insert_with(|| {
                ViewPair::new(tracker, matches, &feet, (u, v), diagonal_px, config)
            });
        }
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
                let ViewPair { in_u, in_v, plane } = &pairs[&u];
                // The node's support, where this view sees it now, and which free detections
                // rest on it; the cue speaks only when one of the node's kind does.
                let resting = supported_by(tracker, node)
                    .and_then(|(p, class)| Some((*matches.get(&(p.clone(), v))?, class)))
                    .map(|support| resting_on(tracker, &observed[v], node, &free, support))
                    .filter(|verdicts| verdicts.contains(&Some(true)));
                free.iter()
                    .enumerate()
                    .map(|(k, &d)| {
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
                        if let Some(h) = plane {
                            return h.link_cost(foot(u, du), foot(v, d), diagonal_px, config);
                        }
                        // 3. What the node rests on, seen here: a detection of its kind resting
                        //    on that support's detection is the node, one that is not is not
                        //    (a red cube on its plate, not the identical one on the table).
                        match resting.as_ref().and_then(|r| r[k]) {
                            Some(false) => return None,
                            Some(true) => {
                                let tie_break = signature(foot(u, du), in_u)
                                    .zip(signature(foot(v, d), in_v))
                                    .map_or(0.0, |(a, b)| signature_distance(&a, &b));
                                return Some(0.25 * f64::from(config.tau_geo) * tie_break.min(1.0));
                            }
                            None => {}
                        }
                        // 4. Signatures, or the only ones of their kind.
                        if in_u.len() < config.min_anchors.max(1) {
                            let looks = cosine_distance(
                                tracker.tracks.embedding(&node.id),
                                det.embedding.as_deref(),
                            )?;
                            let unique = unique_node(node) && unique_detection(d);
                            return (unique && looks < f64::from(config.tau_vis))
                                .then(|| 0.5 * f64::from(config.tau_geo));
                        }
                        let sig_u = signature(foot(u, du), in_u)?;
                        let sig_v = signature(foot(v, d), in_v)?;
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

/// Two views' shared anchors (nodes matched in both, as footprints in `u` and in `v`) and, with
/// enough of them, their robust homography `u -> v`.
struct ViewPair {
    in_u: Vec<PixelPoint>,
    in_v: Vec<PixelPoint>,
    plane: Option<Homography>,
}

impl ViewPair {
    fn new(
        tracker: &GraphTracker,
        matches: &Matches,
        feet: &[Vec<PixelPoint>],
        (u, v): (usize, usize),
        diagonal_px: f64,
        config: &AssociationConfig,
    ) -> Self {
        let (in_u, in_v): (Vec<_>, Vec<_>) = tracker
            .graph
            .nodes()
            .iter()
            .filter_map(|a| {
                let au = *matches.get(&(a.id.clone(), u))?;
                let av = *matches.get(&(a.id.clone(), v))?;
                Some((feet[u][au], feet[v][av]))
            })
            .unzip();
        let plane = (in_u.len() >= MIN_HOMOGRAPHY_ANCHORS)
            .then(|| {
                homography::fit_robust(&in_u, &in_v, f64::from(config.tau_homography) * diagonal_px)
            })
            .flatten();
        Self { in_u, in_v, plane }
    }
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
