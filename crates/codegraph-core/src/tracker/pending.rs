//! New objects: detections no node took are candidates ([`Pending`]) until seen in
//! `confirm_steps` consecutive steps, then a node, or an unseen node of their kind come back
//! ([`GraphTracker::reidentify`]).

use super::{context, GraphTracker};
use crate::association::{cosine_distance, Cluster, ViewDetections};
use crate::ids::{ObjectId, ViewId};
use crate::mask::PixelPoint;
use std::collections::BTreeMap;

/// A candidate object seen in consecutive steps but not yet confirmed.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Pending {
    pub(super) label: String,
    pub(super) attributes: BTreeMap<String, String>,
    pub(super) embedding: Option<Vec<f32>>,
    pub(super) centroids: BTreeMap<ViewId, PixelPoint>,
    pub(super) seen_steps: u32,
}

impl GraphTracker {
    /// Matches leftover clusters to pending candidates; returns the clusters confirmed this step
    /// and the number of leftover detections still unconfirmed.
    pub(super) fn track_pending(
        &mut self,
        views: &[ViewDetections],
        clusters: &[Cluster],
    ) -> (Vec<Cluster>, usize) {
        let diag = context::diagonal(views);
        let mut next = Vec::new();
        let mut confirmed = Vec::new();
        let mut unconfirmed = 0;
        let mut used = vec![false; self.pending.len()];
        for cluster in clusters {
            let Some((&v0, &d0)) = cluster.members.iter().next() else {
                continue;
            };
            let first = &views[v0].detections[d0];
            let centroids: BTreeMap<ViewId, PixelPoint> = cluster
                .members
                .iter()
                .filter_map(|(&v, &d)| {
                    Some((
                        views[v].view.clone(),
                        views[v].detections[d].mask.centroid()?,
                    ))
                })
                .collect();
            let previous = self.pending.iter().enumerate().find(|(i, p)| {
                !used[*i]
                    && p.label == first.label
                    && centroids.iter().any(|(view, c)| {
                        p.centroids
                            .get(view)
                            .is_some_and(|pc| pc.distance(c) / diag <= self.config.max_motion)
                    })
            });
            let seen_steps = match previous {
                Some((i, p)) => {
                    used[i] = true;
                    p.seen_steps + 1
                }
                None => 1,
            };
            if seen_steps >= self.config.confirm_steps {
                confirmed.push(cluster.clone());
            } else {
                unconfirmed += cluster.members.len();
                next.push(Pending {
                    label: first.label.clone(),
                    attributes: first.attributes.clone(),
                    embedding: first.embedding.clone(),
                    centroids,
                    seen_steps,
                });
            }
        }
        self.pending = next;
        (confirmed, unconfirmed)
    }

    /// An invisible node of the same class and attributes (and, when both have one, a close
    /// embedding) that a confirmed candidate is taken to be.
    pub(super) fn reidentify(
        &self,
        views: &[ViewDetections],
        cluster: &Cluster,
    ) -> Option<ObjectId> {
        let (&v0, &d0) = cluster.members.iter().next()?;
        let first = &views[v0].detections[d0];
        let tau = f64::from(self.config.association.tau_vis);
        self.graph
            .nodes()
            .iter()
            .filter(|n| {
                !n.visible
                    && n.class == first.label
                    && context::attributes_agree(&n.attributes, &first.attributes)
            })
            .filter_map(|n| {
                let distance =
                    cosine_distance(self.tracks.embedding(&n.id), first.embedding.as_deref());
                match distance {
                    Some(d) if d < tau => Some((d, n.id.clone())),
                    Some(_) => None,
                    None => Some((tau, n.id.clone())),
                }
            })
            .min_by(|a, b| a.0.total_cmp(&b.0).then_with(|| a.1.cmp(&b.1)))
            .map(|(_, id)| id)
    }
}
