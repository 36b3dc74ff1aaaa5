//! Multi-view association (paper section 3.2): link per-view detections into view-consistent
//! objects. Every step is gated on the label and the attributes (a detection never joins a
//! cluster whose members disagree with one of its attributes) and solves an optimal assignment
//! (Hungarian):
//! 1. semantic: embedding cosine distance under `tau_vis`, but only where it discriminates
//!    (the cluster has one candidate under `tau_vis` and the detection one cluster): identical
//!    objects (two plates, two bowls) are never linked by the embedding alone;
//! 2. metric, where both views are calibrated: 3D centroid distance (with depth) or the closest
//!    approach of the rays through the mask centroids (cameras only), under `tau_metric_m`;
//! 3. geometric, relative to the anchors matched so far, through the objects' footprints
//!    ([`footprint`]: where they meet the table): the plane homography from each earlier view
//!    that most candidate pairs (the anchors and every pairing still open) agree on
//!    ([`consensus`]) maps the cluster's footprint into this view, and the pair costs the
//!    distance to the detection's over the image diagonal, under `tau_homography`; with no such
//!    map, normalized distance signatures (`d / max_a d`) under `tau_geo`. Perspective distorts
//!    signatures between very different views (top-down and oblique), not the homography:
//!    identical objects no map pairs may stay unlinked (a duplicate node per view), never
//!    swapped;
//! 4. last resort, for pairs no geometry could judge (no cameras, too few anchors): the
//!    embedding, as in step 1 but without the uniqueness condition.

pub(crate) mod assign;
mod consensus;
pub(crate) mod footprint;
pub(crate) mod homography;
pub(crate) mod metric;

use crate::error::{CoreError, Result};
use crate::geometry::ViewGeometry;
use crate::ids::ViewId;
use crate::mask::{Mask, MaskSummary, PixelPoint};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// One instance found by a segmenter in one view.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Class label, e.g. `cup`.
    pub label: String,
    /// Detector confidence in `[0, 1]`.
    pub score: f32,
    /// The instance mask (non-empty).
    pub mask: Mask,
    /// Appearance embedding of the masked crop (e.g. CLIP), if available.
    pub embedding: Option<Vec<f32>>,
    /// Attributes, e.g. `color = black`.
    pub attributes: BTreeMap<String, String>,
}

impl Detection {
    /// A detection with a label and mask, score 1, no embedding or attributes.
    pub fn new(label: impl Into<String>, mask: Mask) -> Self {
        Self {
            label: label.into(),
            score: 1.0,
            mask,
            embedding: None,
            attributes: BTreeMap::new(),
        }
    }
}

/// The detections of one view at one step, plus the gripper fingers' mask if segmented.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewDetections {
    /// Which view.
    pub view: ViewId,
    /// Its detections.
    pub detections: Vec<Detection>,
    /// Gripper fingers' mask (for `holding` and for predicting carried objects).
    pub gripper: Option<Mask>,
    /// Camera, depth and orientation of the view, where known (default: none).
    pub geometry: ViewGeometry,
}

impl ViewDetections {
    /// The image diagonal, pixels, read off the first detection's mask (1 with none).
    pub(crate) fn diagonal_px(&self) -> f64 {
        self.detections
            .first()
            .map_or(1.0, |d| {
                f64::from(d.mask.width()).hypot(f64::from(d.mask.height()))
            })
            .max(1.0)
    }

    /// The same view with only the detections `keep(index, detection)` accepts (cloning only
    /// those, not the whole view).
    #[must_use]
    pub fn filtered(&self, mut keep: impl FnMut(usize, &Detection) -> bool) -> Self {
        Self {
            view: self.view.clone(),
            detections: self
                .detections
                .iter()
                .enumerate()
                .filter(|(i, d)| keep(*i, d))
                .map(|(_, d)| d.clone())
                .collect(),
            gripper: self.gripper.clone(),
            geometry: self.geometry.clone(),
        }
    }
}

/// Thresholds of multi-view association.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AssociationConfig {
    /// Semantic matching accepts pairs with embedding cosine distance below this. Default 0.2.
    pub tau_vis: f32,
    /// Geometric matching accepts pairs whose normalized signatures differ (mean absolute
    /// difference) by less than this. Default 0.15.
    pub tau_geo: f32,
    /// Fewest anchors for geometric matching (one anchor gives a constant signature). Default 2.
    pub min_anchors: usize,
    /// Metric matching (calibrated views) accepts pairs whose 3D centroids, or centroid rays,
    /// pass within this many metres. Default 0.06 (the visible parts of one object seen from
    /// two sides have different centroids).
    pub tau_metric_m: f32,
    /// Geometric matching through the table-plane homography accepts pairs whose mapped
    /// footprint lands within this fraction of the image diagonal of the detection's, and the
    /// map is fitted to the pairs that agree within it. Default 0.08 (footprints are read off
    /// masks, a few centimetres from where objects truly stand).
    pub tau_homography: f32,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        Self {
            tau_vis: 0.2,
            tau_geo: 0.15,
            min_anchors: 2,
            tau_metric_m: 0.06,
            tau_homography: 0.08,
        }
    }
}

impl AssociationConfig {
    /// Checks the thresholds are finite and positive.
    pub fn validate(&self) -> Result<()> {
        for (name, value) in [
            ("tau_vis", self.tau_vis),
            ("tau_geo", self.tau_geo),
            ("tau_metric_m", self.tau_metric_m),
            ("tau_homography", self.tau_homography),
        ] {
            if !value.is_finite() || value <= 0.0 || value > 2.0 {
                return Err(CoreError::InvalidThreshold {
                    name,
                    value: f64::from(value),
                    reason: "must be a finite number in (0, 2]",
                });
            }
        }
        Ok(())
    }
}

/// A view-consistent object: for each view that sees it, the index of its detection there.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Cluster {
    /// View index (into the input slice) -> detection index in that view.
    pub members: BTreeMap<usize, usize>,
}

/// Cosine distance `1 - cos(a, b)`, `None` when either is missing, empty, zero or of another
/// length.
pub(crate) fn cosine_distance(a: Option<&[f32]>, b: Option<&[f32]>) -> Option<f64> {
    let (a, b) = (a?, b?);
    if a.len() != b.len() || a.is_empty() {
        return None;
    }
    let (mut dot, mut na, mut nb) = (0f64, 0f64, 0f64);
    for (x, y) in a.iter().zip(b) {
        let (x, y) = (f64::from(*x), f64::from(*y));
        dot += x * y;
        na += x * x;
        nb += y * y;
    }
    let norm = (na * nb).sqrt();
    (norm > 0.0 && norm.is_finite()).then(|| 1.0 - dot / norm)
}

/// Per-detection geometry, computed once.
pub(crate) fn summarize(views: &[ViewDetections]) -> Result<Vec<Vec<MaskSummary>>> {
    views
        .iter()
        .map(|v| {
            v.detections
                .iter()
                .enumerate()
                .map(|(i, d)| {
                    d.mask.summary().ok_or_else(|| {
                        CoreError::EmptyMask(format!(
                            "detection {i} (`{}`) in view `{}`",
                            d.label, v.view
                        ))
                    })
                })
                .collect()
        })
        .collect()
}

/// Distance signature of `point` to `anchors`, normalized by its largest entry; `None` when
/// every anchor coincides with the point.
pub(crate) fn signature(
    point: crate::PixelPoint,
    anchors: &[crate::PixelPoint],
) -> Option<Vec<f64>> {
    let d: Vec<f64> = anchors
        .iter()
        .map(|a| f64::from(point.distance(a)))
        .collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    (max > 0.0).then(|| d.iter().map(|x| x / max).collect())
}

/// Mean absolute difference of two signatures of equal length.
pub(crate) fn signature_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>() / a.len().max(1) as f64
}

/// Links the detections of several views into view-consistent clusters (see the module docs).
/// Every detection ends up in exactly one cluster; the result is sorted canonically (by label,
/// then by first view, then by centroid x and y), so it does not depend on detection order.
pub fn associate_views(
    views: &[ViewDetections],
    config: &AssociationConfig,
) -> Result<Vec<Cluster>> {
    config.validate()?;
    let summaries = summarize(views)?;
    let loci = metric::loci(views, &summaries);
    let feet = footprints(views, &summaries);
    let mut clusters: Vec<Cluster> = Vec::new();
    for (v, view) in views.iter().enumerate() {
        let detections = &view.detections;
        // Same label, and no attribute both know that they disagree on (a pink and a white
        // plate are never one object, however alike their embeddings).
        let compatible = |c: &Cluster, d: &Detection| {
            c.members.iter().all(|(&u, &i)| {
                let m = &views[u].detections[i];
                m.label == d.label
                    && m.attributes
                        .iter()
                        .all(|(k, a)| d.attributes.get(k).is_none_or(|b| a == b))
            })
        };
        // 1. Semantic matching against the clusters built from earlier views.
        let semantic: Vec<Vec<Option<f64>>> = clusters
            .iter()
            .map(|c| {
                let embedding = cluster_embedding(views, c);
                detections
                    .iter()
                    .map(|d| {
                        if !compatible(c, d) {
                            return None;
                        }
                        cosine_distance(embedding.as_deref(), d.embedding.as_deref())
                    })
                    .collect()
            })
            .collect();
        let mut taken = vec![false; detections.len()];
        let mut matched = vec![false; clusters.len()];
        let tau_vis = f64::from(config.tau_vis);
        let discriminating = only_unique_under(&semantic, detections.len(), tau_vis);
        let (links, _) = step(&matched, &taken, tau_vis, |c, d| discriminating[c][d]);
        link(&mut clusters, &mut matched, &mut taken, v, &links);
        // 2. Metric matching where both views are calibrated.
        let (links, mut judged) = step(&matched, &taken, f64::from(config.tau_metric_m), |c, d| {
            compatible(&clusters[c], &detections[d])
                .then(|| metric::cost(&loci, &clusters[c], v, d))
                .flatten()
        });
        link(&mut clusters, &mut matched, &mut taken, v, &links);
        // 3. Geometric matching of the rest, relative to the anchors matched so far.
        let anchors: Vec<usize> = (0..clusters.len()).filter(|&c| matched[c]).collect();
        if anchors.len() >= config.min_anchors.max(1) {
            let planes = PlaneMaps::fit(
                (views, &clusters, &feet),
                &anchors,
                v,
                &|c, d| !matched[c] && !taken[d] && compatible(&clusters[c], &detections[d]),
                config,
            );
            let (links, geometric) = step(&matched, &taken, f64::from(config.tau_geo), |c, d| {
                compatible(&clusters[c], &detections[d])
                    .then(|| {
                        planes.cost(&clusters[c], &feet, v, d).or_else(|| {
                            geometric_cost(&clusters, &summaries, &anchors, c, v, d, config)
                        })
                    })
                    .flatten()
            });
            judged.extend(geometric);
            link(&mut clusters, &mut matched, &mut taken, v, &links);
        }
        // 4. Last resort: the embedding, for pairs no geometry could judge.
        let (links, _) = step(&matched, &taken, tau_vis, |c, d| {
            (!judged.contains(&(c, d)))
                .then_some(semantic[c][d])
                .flatten()
        });
        link(&mut clusters, &mut matched, &mut taken, v, &links);
        // 5. The rest start new clusters.
        for (d, _) in taken.iter().enumerate().filter(|(_, t)| !**t) {
            clusters.push(Cluster {
                members: BTreeMap::from([(v, d)]),
            });
        }
    }
    let key = |c: &Cluster| {
        let (&u, &i) = c.members.iter().next().map_or((&0, &0), |m| m);
        let s = summaries[u][i];
        (
            views[u].detections[i].label.clone(),
            u,
            s.centroid.x.to_bits(),
            s.centroid.y.to_bits(),
            i,
        )
    };
    clusters.sort_by_cached_key(key);
    Ok(clusters)
}

/// `(cluster, detection)` index pairs.
type Pairs = Vec<(usize, usize)>;

/// One assignment step over the clusters not yet matched in this view and the detections not
/// yet taken: the optimal links with `cost(cluster, detection)` under `reject`, and every pair
/// that had a cost at all (it was judged, whether linked or not).
fn step(
    matched: &[bool],
    taken: &[bool],
    reject: f64,
    cost: impl Fn(usize, usize) -> Option<f64>,
) -> (Pairs, BTreeSet<(usize, usize)>) {
    let open: Vec<usize> = (0..matched.len()).filter(|&c| !matched[c]).collect();
    let free: Vec<usize> = (0..taken.len()).filter(|&d| !taken[d]).collect();
    let mut judged = BTreeSet::new();
    let costs: Vec<Vec<Option<f64>>> = open
        .iter()
        .map(|&c| {
            free.iter()
                .map(|&d| {
                    let x = cost(c, d);
                    if x.is_some() {
                        judged.insert((c, d));
                    }
                    x
                })
                .collect()
        })
        .collect();
    let links = assign::assign(&costs, free.len(), reject)
        .into_iter()
        .map(|(row, col)| (open[row], free[col]))
        .collect();
    (links, judged)
}

/// Adds each linked detection of view `v` to its cluster.
fn link(
    clusters: &mut [Cluster],
    matched: &mut [bool],
    taken: &mut [bool],
    v: usize,
    links: &[(usize, usize)],
) {
    for &(c, d) in links {
        clusters[c].members.insert(v, d);
        matched[c] = true;
        taken[d] = true;
    }
}

/// The entries of `costs` under `threshold` that are the only such entry of their row and of
/// their column (an embedding that tells one candidate from the others); the rest `None`.
fn only_unique_under(
    costs: &[Vec<Option<f64>>],
    columns: usize,
    threshold: f64,
) -> Vec<Vec<Option<f64>>> {
    let under = |c: Option<f64>| c.is_some_and(|c| c < threshold);
    let row_count: Vec<usize> = costs
        .iter()
        .map(|r| r.iter().filter(|c| under(**c)).count())
        .collect();
    let col_count: Vec<usize> = (0..columns)
        .map(|k| {
            costs
                .iter()
                .filter(|r| under(r.get(k).copied().flatten()))
                .count()
        })
        .collect();
    costs
        .iter()
        .enumerate()
        .map(|(r, row)| {
            row.iter()
                .enumerate()
                .map(|(k, c)| c.filter(|_| under(*c) && row_count[r] == 1 && col_count[k] == 1))
                .collect()
        })
        .collect()
}

/// Each detection's footprint ([`footprint`]): where it meets the table, in a top-down view
/// (a wrist camera) or an oblique one.
pub(crate) fn footprints(
    views: &[ViewDetections],
    summaries: &[Vec<MaskSummary>],
) -> Vec<Vec<PixelPoint>> {
    views
        .iter()
        .zip(summaries)
        .map(|(view, s)| {
            view.detections
                .iter()
                .zip(s)
                .map(|(d, s)| footprint::footprint(&d.mask, s, view.geometry.wrist))
                .collect()
        })
        .collect()
}

/// The table-plane homographies from each earlier view into view `v`, through the objects'
/// footprints: the map most candidate pairs agree on ([`consensus::fit_consensus`]), the
/// candidates being the anchors and every pairing still open (`open(cluster, detection)`), so
/// identical objects help fit the map that then pairs them.
struct PlaneMaps<'c> {
    /// Earlier view index -> its map into `v`.
    maps: BTreeMap<usize, homography::Homography>,
    /// View `v`'s image diagonal, pixels.
    diagonal_px: f64,
    config: &'c AssociationConfig,
}

impl<'c> PlaneMaps<'c> {
    fn fit(
        (views, clusters, feet): (&[ViewDetections], &[Cluster], &[Vec<PixelPoint>]),
        anchors: &[usize],
        v: usize,
        open: &dyn Fn(usize, usize) -> bool,
        config: &'c AssociationConfig,
    ) -> Self {
        let diagonal_px = views[v].diagonal_px();
        let tolerance_px = f64::from(config.tau_homography) * diagonal_px;
        let mut maps = BTreeMap::new();
        for u in 0..v {
            let mut candidates: Vec<consensus::Candidate> = anchors
                .iter()
                .filter_map(|&a| {
                    let (iu, iv) = (clusters[a].members.get(&u)?, clusters[a].members.get(&v)?);
                    Some(consensus::Candidate {
                        src: feet[u][*iu],
                        dst: feet[v][*iv],
                        src_id: a,
                        dst_id: *iv,
                    })
                })
                .collect();
            for (c, cluster) in clusters.iter().enumerate() {
                let Some(&iu) = cluster.members.get(&u) else {
                    continue;
                };
                candidates.extend((0..views[v].detections.len()).filter(|&d| open(c, d)).map(
                    |d| consensus::Candidate {
                        src: feet[u][iu],
                        dst: feet[v][d],
                        src_id: c,
                        dst_id: d,
                    },
                ));
            }
            if let Some(h) = consensus::fit_consensus(&candidates, tolerance_px) {
                maps.insert(u, h);
            }
        }
        Self {
            maps,
            diagonal_px,
            config,
        }
    }

    /// The cost of linking `cluster` to detection `d` of view `v` (their footprints `feet`)
    /// through the first earlier view with a map that sees the cluster (infinite beyond
    /// `tau_homography`); `None` when no map applies.
    fn cost(&self, cluster: &Cluster, feet: &[Vec<PixelPoint>], v: usize, d: usize) -> Option<f64> {
        let (u, h) = cluster
            .members
            .keys()
            .find_map(|u| self.maps.get(u).map(|h| (*u, h)))?;
        let cost = h.link_cost(
            feet[u][cluster.members[&u]],
            feet[v][d],
            self.diagonal_px,
            self.config,
        );
        Some(cost.unwrap_or(f64::INFINITY))
    }
}

/// Signature distance between unmatched cluster `c` (in the first earlier view where it and
/// enough anchors are seen) and detection `d` of view `v`.
fn geometric_cost(
    clusters: &[Cluster],
    summaries: &[Vec<MaskSummary>],
    anchors: &[usize],
    c: usize,
    v: usize,
    d: usize,
    config: &AssociationConfig,
) -> Option<f64> {
    for (&u, &i) in &clusters[c].members {
        let shared: Vec<usize> = anchors
            .iter()
            .copied()
            .filter(|&a| clusters[a].members.contains_key(&u))
            .collect();
        if shared.len() < config.min_anchors.max(1) {
            continue;
        }
        let in_u: Vec<_> = shared
            .iter()
            .map(|&a| summaries[u][clusters[a].members[&u]].centroid)
            .collect();
        let in_v: Vec<_> = shared
            .iter()
            .map(|&a| summaries[v][clusters[a].members[&v]].centroid)
            .collect();
        let sig_c = signature(summaries[u][i].centroid, &in_u)?;
        let sig_d = signature(summaries[v][d].centroid, &in_v)?;
        return Some(signature_distance(&sig_c, &sig_d));
    }
    None
}

/// Mean of the members' embeddings (all present ones of one length).
fn cluster_embedding(views: &[ViewDetections], c: &Cluster) -> Option<Vec<f32>> {
    let mut sum: Option<Vec<f32>> = None;
    for (&u, &i) in &c.members {
        let Some(e) = views[u].detections[i].embedding.as_ref() else {
            continue;
        };
        match &mut sum {
            None => sum = Some(e.clone()),
            Some(s) if s.len() == e.len() => s.iter_mut().zip(e).for_each(|(a, b)| *a += b),
            Some(_) => {}
        }
    }
    sum
}

#[cfg(test)]
mod tests;
