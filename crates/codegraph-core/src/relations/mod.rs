//! Relation induction (paper section 3.2, "Relation induction"): lightweight geometric rules on
//! the per-view segmentation masks, one function per relation, combined across views.
//!
//! **View combination rule.** For every ordered pair and relation, each view that sees *both*
//! objects votes yes, no, or abstains (it cannot tell: the subject may stand behind the
//! support, contents may show over a rim); the relation holds on a strict majority of the
//! views that voted, abstentions excluded. Top-down views (declared, or inferred from the
//! camera pose) vote on containment and overlap only, never on image-up ordering. `holding` is
//! a robot state, not a pairwise relation: it is voted by the views that have a gripper mask and
//! holds with at least one yes and no fewer yes than no (a finger often hides the object from
//! one of them).
//!
//! **Depth.** When views carry depth and a camera ([`ViewGeometry`]), each object's masks in
//! those views become points in the robot frame, fused over the views, and every pair whose
//! objects both have points is decided once in 3D (`solid.rs`: support surface under the
//! subject's lowest points, containment in the container's footprint and height range, metric
//! distance). A 3D decision replaces the pair's 2D votes, except where 3D abstains (the
//! subject's sides were never seen): there the 2D votes stand. A container nested in a
//! container of its own class (a bowl in a bowl, a cup in a cup) is a stack: `on`, not `in`.
//!
//! **Consistency.** An object rests on or in at most one parent (the best-scoring candidate; `in`
//! beats `on` for the same pair), two objects never support each other (the weaker direction is
//! dropped), a held object has no support, and `near` is emitted (both directions) only between
//! objects with no `in`/`on` between them.

mod config;
mod rules;
mod solid;

pub use config::{
    RelationConfig, DEFAULT_CLASS_ALIASES, DEFAULT_CONTAINER_CLASSES, DEFAULT_ENCLOSURE_CLASSES,
    DEFAULT_FIXTURE_CLASSES, DEFAULT_FLAT_SUPPORT_CLASSES,
};

use crate::error::{CoreError, Result};
use crate::geometry::{world_points, ViewGeometry};
use crate::graph::{Edge, Relation};
use crate::ids::{ObjectId, ViewId};
use crate::mask::Mask;
use rules::{Features, Orientation, Verdict};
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
    /// Camera, depth and orientation of the view, where known.
    pub geometry: Option<&'a ViewGeometry>,
    /// Everything the segmenter found in this view, task-relevant or not (the union of its
    /// masks), where known: what hides a support from this view (default: only `objects`).
    pub seen: Option<&'a Mask>,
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
    /// Views that saw both objects and could not tell.
    pub abstain_views: u32,
    /// Decided once in 3D from fused depth points (then `yes_views + no_views` is 1).
    pub in_3d: bool,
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
    /// Every candidate that got at least one yes-vote or abstention, held or not.
    pub evidence: Vec<RelationEvidence>,
}

#[derive(Default, Clone, Copy)]
struct Vote {
    yes: u32,
    no: u32,
    abstain: u32,
    score_sum: f32,
    in_3d: bool,
}

impl Vote {
    fn cast(&mut self, verdict: Verdict) {
        match verdict {
            Verdict::Yes(s) => {
                self.yes += 1;
                self.score_sum += s;
            }
            Verdict::No => self.no += 1,
            Verdict::Abstain => self.abstain += 1,
        }
    }

    /// A strict majority of the views that voted.
    fn holds(self) -> bool {
        self.yes >= 1 && self.yes > self.no
    }

    /// `holding`'s rule (see the module docs): a tie holds.
    fn holds_for_gripper(self) -> bool {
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

/// Votes of every ordered pair and relation, densely indexed by interned object index.
struct Ballot {
    ids: Vec<ObjectId>,
    pairs: Vec<Vote>,
    holding: Vec<Vote>,
}

impl Ballot {
    const RELATIONS: [Relation; 3] = [Relation::In, Relation::On, Relation::Near];

    fn new(ids: Vec<ObjectId>) -> Self {
        let n = ids.len();
        Self {
            ids,
            pairs: vec![Vote::default(); n * n * 3],
            holding: vec![Vote::default(); n],
        }
    }

    fn slot(&self, a: usize, rel: Relation, b: usize) -> usize {
        let r = match rel {
            Relation::In => 0,
            Relation::On => 1,
            Relation::Near => 2,
        };
        (a * self.ids.len() + b) * 3 + r
    }

    fn cast(&mut self, a: usize, rel: Relation, b: usize, verdict: Verdict) {
        let slot = self.slot(a, rel, b);
        self.pairs[slot].cast(verdict);
    }

    /// Replaces the pair's votes by one 3D decision, unless 3D abstains.
    fn decide_in_3d(&mut self, a: usize, rel: Relation, b: usize, verdict: Verdict) {
        if verdict == Verdict::Abstain {
            return;
        }
        let slot = self.slot(a, rel, b);
        let mut vote = Vote {
            in_3d: true,
            ..Vote::default()
        };
        vote.cast(verdict);
        self.pairs[slot] = vote;
    }

    /// Replaces the pair's votes by one no that nothing overrides (a physical impossibility).
    fn rule_out(&mut self, a: usize, rel: Relation, b: usize) {
        let slot = self.slot(a, rel, b);
        let in_3d = self.pairs[slot].in_3d;
        self.pairs[slot] = Vote {
            no: 1,
            in_3d,
            ..Vote::default()
        };
    }

    fn vote(&self, edge: &Edge) -> Vote {
        let index = |id: &ObjectId| self.ids.binary_search(id).ok();
        match (index(&edge.src), index(&edge.dst)) {
            (Some(a), Some(b)) => self.pairs[self.slot(a, edge.rel, b)],
            _ => Vote::default(),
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
    let ids: BTreeSet<&ObjectId> = views
        .iter()
        .flat_map(|v| v.objects.iter().map(|o| o.id))
        .collect();
    let mut ballot = Ballot::new(ids.into_iter().cloned().collect());
    let mut points: Vec<Vec<Vec<[f32; 3]>>> = vec![Vec::new(); ballot.ids.len()];
    // What each object's class makes it for the 3D rules, set in a view with depth.
    let mut kinds: Vec<solid::Kind> = vec![solid::Kind::default(); ballot.ids.len()];
    // Each object's container class, if it is one (for stacks of one class), and whether it is
    // an enclosure.
    let mut stack_class: Vec<Option<&str>> = vec![None; ballot.ids.len()];
    let mut enclosure = vec![false; ballot.ids.len()];
    let mut fixture = vec![false; ballot.ids.len()];
    for o in views.iter().flat_map(|v| &v.objects) {
        if let Ok(i) = ballot.ids.binary_search(o.id) {
            stack_class[i] = config.class_of(o.class, &config.container_classes);
            enclosure[i] = config.is_enclosure(o.class);
            fixture[i] = config.is_fixture(o.class);
        }
    }
    for scene in views {
        let features = view_features(scene, config)?;
        let index: Vec<usize> = features
            .iter()
            .map(|f| ballot.ids.binary_search(f.id).unwrap_or_default())
            .collect();
        let orientation = match scene
            .geometry
            .and_then(|g| g.is_top_down(config.top_down_min_cos))
        {
            Some(true) => Orientation::TopDown,
            Some(false) => Orientation::Side,
            None => Orientation::Unknown,
        };
        for (i, a) in features.iter().enumerate() {
            for (j, b) in features.iter().enumerate() {
                if i == j {
                    continue;
                }
                let (ia, ib) = (index[i], index[j]);
                let inside = rules::inside(a, b, orientation, config);
                let on = rules::unless_occluded(
                    rules::on(a, b, orientation, config),
                    a,
                    b,
                    &features,
                    scene.seen,
                    orientation,
                );
                ballot.cast(ia, Relation::In, ib, rules::unless_truncated(inside, a, b));
                ballot.cast(ia, Relation::On, ib, rules::unless_truncated(on, a, b));
                if ia < ib {
                    ballot.cast(ia, Relation::Near, ib, rules::near(a, b, config));
                }
            }
        }
        if gripper_closed {
            for (i, verdict) in
                holding_verdicts(scene, &features, config, config.holding_min_fraction)?
                    .into_iter()
                    .enumerate()
            {
                ballot.holding[index[i]].cast(verdict);
            }
        }
        if let Some((camera, depth)) = scene.geometry.and_then(ViewGeometry::camera_and_depth) {
            for (f, &i) in features.iter().zip(&index) {
                points[i].push(world_points(f.mask, camera, depth)?);
                kinds[i] = solid::Kind {
                    container: f.container,
                    support: f.support,
                    enclosure: enclosure[i],
                };
            }
        }
    }
    let solids: Vec<Option<solid::Solid>> = points
        .into_iter()
        .zip(kinds)
        .map(|(p, kind)| {
            // No view with depth saw it (the common case without depth): nothing to build.
            (!p.is_empty())
                .then(|| solid::Solid::new(p, kind, config))
                .flatten()
        })
        .collect();
    for (a, sa) in solids.iter().enumerate() {
        for (b, sb) in solids.iter().enumerate() {
            let (Some(sa), Some(sb)) = (sa, sb) else {
                continue;
            };
            if a == b {
                continue;
            }
            let inside = solid::inside(sa, sb, config);
            // Nested in a container of its own class (a bowl in a bowl): a stack, `on`.
            let stacked = stack_class[a].is_some() && stack_class[a] == stack_class[b];
            if let (true, Verdict::Yes(score)) = (stacked, inside) {
                ballot.decide_in_3d(a, Relation::In, b, Verdict::No);
                ballot.decide_in_3d(a, Relation::On, b, Verdict::Yes(score));
            } else {
                ballot.decide_in_3d(a, Relation::In, b, inside);
                ballot.decide_in_3d(a, Relation::On, b, solid::on(sa, sb, config));
            }
            if a < b {
                ballot.decide_in_3d(a, Relation::Near, b, solid::near(sa, sb, config));
            }
        }
    }
    // A fixture is built into the scene: it rests on no movable object, whatever a view made
    // of one standing in front of it.
    for (a, &fa) in fixture.iter().enumerate() {
        for (b, &fb) in fixture.iter().enumerate() {
            if fa && !fb {
                ballot.rule_out(a, Relation::In, b);
                ballot.rule_out(a, Relation::On, b);
            }
        }
    }
    Ok(resolve(&ballot))
}

/// `holding` votes of one view's objects (gripper closed), in `features` order; empty when the
/// view can tell nothing (no finger masks and not a wrist view).
/// Each object's `holding` vote in one view; with finger masks, at least `min_fraction` of an
/// object must lie between the fingers.
fn holding_verdicts(
    scene: &ViewScene<'_>,
    features: &[Features<'_>],
    config: &RelationConfig,
    min_fraction: f32,
) -> Result<Vec<Verdict>> {
    let wrist = scene.geometry.is_some_and(|g| g.wrist);
    match scene.gripper {
        Some(gripper) => {
            let region = rules::GripperRegion::new(gripper, config.holding_tolerance_px);
            features
                .iter()
                .map(|object| {
                    Ok(match rules::holding(&region, object, min_fraction)? {
                        Some(score) => Verdict::Yes(score),
                        None => Verdict::No,
                    })
                })
                .collect()
        }
        None if wrist => {
            // No finger masks: the wrist camera's grasp region; the object covering most of it
            // is the held one.
            let Some(size) = features.first().map(|f| f.mask.size()) else {
                return Ok(Vec::new());
            };
            let region = rules::wrist_grasp_box(size, config);
            let covers: Vec<Option<f32>> = features
                .iter()
                .map(|f| rules::wrist_holding(region, f, config))
                .collect();
            let best = covers.iter().flatten().copied().fold(0f32, f32::max);
            Ok(covers
                .into_iter()
                .map(|cover| match cover {
                    Some(c) if c >= best => Verdict::Yes(c),
                    _ => Verdict::No,
                })
                .collect())
        }
        None => Ok(Vec::new()),
    }
}

/// The object one view alone sees in the closed gripper (the best `holding` vote of
/// [`induce_relations`]'s rule), if any: `scene.objects` index.
///
/// The gripper reports a grasp (closed on something), so the question is not whether anything
/// is held but which of these is: the share of an object that must lie between the fingers is
/// half `holding_min_fraction`. A cup grasped at its rim hangs mostly below the fingertips,
/// and in an oblique view the far finger hides behind it (the grasp region, the fingers' hull,
/// is then one finger wide): 17 % of a held cup lay in it where the rule asks 20 %.
pub(crate) fn held_in_view(
    scene: &ViewScene<'_>,
    config: &RelationConfig,
) -> Result<Option<usize>> {
    let features = view_features(scene, config)?;
    let verdicts = holding_verdicts(scene, &features, config, config.holding_min_fraction / 2.0)?;
    Ok(verdicts
        .iter()
        .enumerate()
        .filter_map(|(i, v)| match v {
            Verdict::Yes(score) => Some((i, *score)),
            _ => None,
        })
        .max_by(|a, b| a.1.total_cmp(&b.1).then_with(|| b.0.cmp(&a.0)))
        .map(|(i, _)| i))
}

fn view_features<'a>(scene: &ViewScene<'a>, config: &RelationConfig) -> Result<Vec<Features<'a>>> {
    if let (Some(geometry), Some(first)) = (scene.geometry, scene.objects.first()) {
        geometry.validate(Some(first.mask.size()))?;
    }
    let mut seen = BTreeSet::new();
    let mut features: Vec<Features<'a>> = Vec::with_capacity(scene.objects.len());
    for object in &scene.objects {
        if !seen.insert(object.id) {
            return Err(CoreError::DuplicateObject(format!(
                "{} (view `{}`)",
                object.id, scene.view
            )));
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

fn resolve(ballot: &Ballot) -> SceneRelations {
    let n = ballot.ids.len();
    let mut evidence = Vec::new();
    for a in 0..n {
        for rel in Ballot::RELATIONS {
            for b in 0..n {
                let vote = ballot.pairs[ballot.slot(a, rel, b)];
                if vote.yes > 0 || vote.abstain > 0 {
                    evidence.push(RelationEvidence {
                        edge: Edge {
                            src: ballot.ids[a].clone(),
                            rel,
                            dst: ballot.ids[b].clone(),
                        },
                        yes_views: vote.yes,
                        no_views: vote.no,
                        abstain_views: vote.abstain,
                        in_3d: vote.in_3d,
                        score: vote.score(),
                    });
                }
            }
        }
    }
    let holding = ballot
        .ids
        .iter()
        .zip(&ballot.holding)
        .filter(|(_, v)| v.holds_for_gripper())
        .max_by(|(ia, a), (ib, b)| a.score().total_cmp(&b.score()).then_with(|| ib.cmp(ia)))
        .map(|(id, _)| id.clone());

    // Support candidates: best parent per subject; `in` outranks `on` for the same pair.
    let rank = |rel: Relation| u8::from(rel == Relation::In);
    let mut best: BTreeMap<&ObjectId, (&RelationEvidence, u8)> = BTreeMap::new();
    for ev in evidence.iter().filter(|e| e.edge.rel != Relation::Near) {
        if !ballot.vote(&ev.edge).holds() || holding.as_ref() == Some(&ev.edge.src) {
            continue;
        }
        let candidate = (ev, rank(ev.edge.rel));
        let better = |cur: &(&RelationEvidence, u8)| {
            if cur.0.edge.dst == ev.edge.dst && candidate.1 != cur.1 {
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
    // No mutual support: drop the weaker of a <-> b (on a tie, the one whose subject sorts last).
    let mut supports: Vec<&RelationEvidence> = Vec::new();
    for (src, (ev, _)) in &best {
        let back = best
            .get(&ev.edge.dst)
            .filter(|(back, _)| &back.edge.dst == *src);
        let weaker = back.is_some_and(|(back, _)| match back.score.total_cmp(&ev.score) {
            std::cmp::Ordering::Greater => true,
            std::cmp::Ordering::Equal => *src > &ev.edge.dst,
            std::cmp::Ordering::Less => false,
        });
        if !weaker {
            supports.push(ev);
        }
    }
    let mut edges: Vec<Edge> = supports.iter().map(|e| e.edge.clone()).collect();
    let related: BTreeSet<(&ObjectId, &ObjectId)> = supports
        .iter()
        .flat_map(|e| [(&e.edge.src, &e.edge.dst), (&e.edge.dst, &e.edge.src)])
        .collect();
    for ev in evidence.iter().filter(|e| e.edge.rel == Relation::Near) {
        if ballot.vote(&ev.edge).holds() && !related.contains(&(&ev.edge.src, &ev.edge.dst)) {
            edges.push(ev.edge.clone());
            edges.push(Edge {
                src: ev.edge.dst.clone(),
                rel: Relation::Near,
                dst: ev.edge.src.clone(),
            });
        }
    }
    edges.sort();
    SceneRelations {
        edges,
        holding,
        evidence,
    }
}

#[cfg(test)]
mod occlusion_tests;
#[cfg(test)]
mod stack_tests;
#[cfg(test)]
mod tests;
