//! Relation induction (paper section 3.2, "Relation induction"): lightweight geometric rules on
//! the per-view segmentation masks, one function per relation, combined across views.
//!
//! **View combination rule.** For every ordered pair and relation, each view that sees *both*
//! objects votes yes or no; the relation holds when at least one view votes yes and yes-votes are
//! at least no-votes (a tie holds: one view often cannot see a relation that another shows, e.g.
//! the inside of a cup). `holding` is voted by the views that have a gripper mask.
//!
//! **Consistency.** An object rests on or in at most one parent (the best-scoring candidate; `in`
//! beats `on` for the same pair), two objects never support each other (the weaker direction is
//! dropped), a held object has no support, and `near` is emitted (both directions) only between
//! objects with no `in`/`on` between them.

mod config;
mod rules;

pub use config::RelationConfig;

use crate::error::{CoreError, Result};
use crate::graph::{Edge, Relation};
use crate::ids::{ObjectId, ViewId};
use crate::mask::Mask;
use rules::Features;
use std::collections::{BTreeMap, BTreeSet};

/// One object as seen in one view.
#[derive(Clone, Copy, Debug)]
pub struct SceneObject<'a> {
    /// Graph id.
    pub id: &'a ObjectId,
    /// Class (decides container affordance, see [`RelationConfig::container_classes`]).
    pub class: &'a str,
    /// The object's visible pixels in this view (non-empty).
    pub mask: &'a Mask,
}

/// Everything one view contributes: the objects it sees and, if known, the gripper's mask.
#[derive(Clone, Debug)]
pub struct ViewScene<'a> {
    /// Which view.
    pub view: &'a ViewId,
    /// The objects visible in it.
    pub objects: Vec<SceneObject<'a>>,
    /// The gripper fingers' mask in this view, if segmented (fingers only, not the whole arm).
    pub gripper: Option<&'a Mask>,
}

/// The vote behind one candidate edge (for logs, reports and debugging thresholds).
#[derive(Clone, Debug, PartialEq)]
pub struct RelationEvidence {
    /// The candidate.
    pub edge: Edge,
    /// Views that saw both objects and voted yes.
    pub yes_views: u32,
    /// Views that saw both objects and voted no.
    pub no_views: u32,
    /// Mean rule score over the yes-votes, in `[0, 1]`.
    pub score: f32,
}

/// The induced relations of a scene.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneRelations {
    /// Consistent edges, sorted by `(src, rel, dst)`.
    pub edges: Vec<Edge>,
    /// The held object, if the gripper is closed on one.
    pub holding: Option<ObjectId>,
    /// Every candidate that got at least one yes-vote, held or not.
    pub evidence: Vec<RelationEvidence>,
}

#[derive(Default, Clone, Copy)]
struct Vote {
    yes: u32,
    no: u32,
    score_sum: f32,
}

impl Vote {
    fn cast(&mut self, score: Option<f32>) {
        match score {
            Some(s) => {
                self.yes += 1;
                self.score_sum += s;
            }
            None => self.no += 1,
        }
    }

    fn holds(self) -> bool {
        self.yes >= 1 && self.yes >= self.no
    }

    fn score(self) -> f32 {
        if self.yes == 0 {
            0.0
        } else {
            self.score_sum / self.yes as f32
        }
    }
}

/// Induces `in`, `on`, `near` and `holding` from per-view masks (see the module docs for the
/// combination rule).
pub fn induce_relations(
    views: &[ViewScene<'_>],
    gripper_closed: bool,
    config: &RelationConfig,
) -> Result<SceneRelations> {
    config.validate()?;
    let mut votes: BTreeMap<(ObjectId, Relation, ObjectId), Vote> = BTreeMap::new();
    let mut holding_votes: BTreeMap<ObjectId, Vote> = BTreeMap::new();
    for scene in views {
        let features = view_features(scene, config)?;
        for (i, a) in features.iter().enumerate() {
            for (j, b) in features.iter().enumerate() {
                if i == j {
                    continue;
                }
                let key = |rel| (a.id.clone(), rel, b.id.clone());
                votes.entry(key(Relation::In)).or_default().cast(rules::inside(a, b, config));
                votes.entry(key(Relation::On)).or_default().cast(rules::on(a, b, config));
                if i < j {
                    votes.entry(key(Relation::Near)).or_default().cast(rules::near(a, b, config));
                }
            }
        }
        if let (true, Some(gripper)) = (gripper_closed, scene.gripper) {
            let region = rules::GripperRegion::new(gripper, config.holding_tolerance_px);
            for object in &features {
                let score = rules::holding(&region, object, config)?;
                holding_votes.entry(object.id.clone()).or_default().cast(score);
            }
        }
    }
    Ok(resolve(&votes, &holding_votes))
}

fn view_features<'a>(scene: &ViewScene<'a>, config: &RelationConfig) -> Result<Vec<Features<'a>>> {
    let mut seen = BTreeSet::new();
    let mut features: Vec<Features<'a>> = Vec::with_capacity(scene.objects.len());
    for object in &scene.objects {
        if !seen.insert(object.id) {
            return Err(CoreError::DuplicateObject(format!("{} (view `{}`)", object.id, scene.view)));
        }
        if let Some(first) = features.first() {
            first.mask.check_same_size(object.mask)?;
        }
        if let Some(gripper) = scene.gripper {
            gripper.check_same_size(object.mask)?;
        }
        let f = Features::new(object, config).ok_or_else(|| {
            CoreError::EmptyMask(format!("object `{}` in view `{}`", object.id, scene.view))
        })?;
        features.push(f);
    }
    Ok(features)
}

fn resolve(
    votes: &BTreeMap<(ObjectId, Relation, ObjectId), Vote>,
    holding_votes: &BTreeMap<ObjectId, Vote>,
) -> SceneRelations {
    let evidence: Vec<RelationEvidence> = votes
        .iter()
        .filter(|(_, v)| v.yes > 0)
        .map(|((src, rel, dst), v)| RelationEvidence {
            edge: Edge { src: src.clone(), rel: *rel, dst: dst.clone() },
            yes_views: v.yes,
            no_views: v.no,
            score: v.score(),
        })
        .collect();
    let holding = holding_votes
        .iter()
        .filter(|(_, v)| v.holds())
        .max_by(|(ia, a), (ib, b)| a.score().total_cmp(&b.score()).then_with(|| ib.cmp(ia)))
        .map(|(id, _)| id.clone());

    // Support candidates: best parent per subject; `in` outranks `on`.
    let rank = |rel: Relation| u8::from(rel == Relation::In);
    let mut best: BTreeMap<&ObjectId, (&RelationEvidence, u8)> = BTreeMap::new();
    for ev in evidence.iter().filter(|e| e.edge.rel != Relation::Near) {
        if !votes[&(ev.edge.src.clone(), ev.edge.rel, ev.edge.dst.clone())].holds()
            || holding.as_ref() == Some(&ev.edge.src)
        {
            continue;
        }
        let candidate = (ev, rank(ev.edge.rel));
        let better = |cur: &(&RelationEvidence, u8)| {
            let same_pair = cur.0.edge.dst == ev.edge.dst;
            if same_pair && candidate.1 != cur.1 {
                candidate.1 > cur.1
            } else {
                ev.score > cur.0.score
            }
        };
        match best.get(&ev.edge.src) {
            Some(cur) if !better(cur) => {}
            _ => {
                best.insert(&ev.edge.src, candidate);
            }
        }
    }
    // No mutual support: drop the weaker of a <-> b.
    let mut supports: Vec<&RelationEvidence> = Vec::new();
    for (src, (ev, _)) in &best {
        let mutual = best.get(&ev.edge.dst).filter(|(back, _)| &back.edge.dst == *src);
        match mutual {
            Some((back, _)) if back.score > ev.score || (back.score == ev.score && src > &&ev.edge.dst) => {}
            _ => supports.push(ev),
        }
    }
    let mut edges: Vec<Edge> = supports.iter().map(|e| e.edge.clone()).collect();
    let related: BTreeSet<(&ObjectId, &ObjectId)> = supports
        .iter()
        .flat_map(|e| [(&e.edge.src, &e.edge.dst), (&e.edge.dst, &e.edge.src)])
        .collect();
    for ev in evidence.iter().filter(|e| e.edge.rel == Relation::Near) {
        let key = (ev.edge.src.clone(), Relation::Near, ev.edge.dst.clone());
        if votes[&key].holds() && !related.contains(&(&ev.edge.src, &ev.edge.dst)) {
            edges.push(ev.edge.clone());
            edges.push(Edge { src: ev.edge.dst.clone(), rel: Relation::Near, dst: ev.edge.src.clone() });
        }
    }
    edges.sort();
    SceneRelations { edges, holding, evidence }
}

#[cfg(test)]
mod tests;
