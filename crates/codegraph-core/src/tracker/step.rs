//! One step of the online update as a pipeline (`GraphTracker::update` runs these in order):
//! the step's **frame** (what every stage reads: the step, the detections' summaries and loci,
//! what the gripper let go of and what is looked for where it landed, the look-alikes, the
//! step context), the **assignment** (plain matching, then each switchable `TrackerRule` in
//! `TrackerRule::ALL` order; pure: it reads the tracker and returns detection-to-node matches),
//! **applying** it, **new objects** from what nothing claimed, and **closing** the step (the
//! rules that act on the updated graph, visibility, relations, the rest records).

use super::matching::Matches;
use super::{completion, context, grasp, matching, recolour, refresh, release};
use super::{DecisionKind, GraphTracker, RelevanceFilter, RuleDecision, TrackerRule, UpdateReport};
use crate::association::{associate_views, ViewDetections};
use crate::error::Result;
use crate::graph::Node;
use crate::ids::{ObjectId, StepIndex, ViewId};
use crate::mask::MaskSummary;
use crate::mask::PixelPoint;
use std::collections::{BTreeMap, BTreeSet};

/// What every stage of one step reads; computed once, before anything changes.
pub(super) struct Frame {
    pub(super) step: StepIndex,
    /// Each node's centroid per view before the step (to carry contents).
    pub(super) previous: BTreeMap<(ObjectId, ViewId), PixelPoint>,
    pub(super) was_visible: BTreeSet<ObjectId>,
    pub(super) summaries: Vec<Vec<MaskSummary>>,
    pub(super) loci: Vec<Vec<Option<crate::association::metric::Locus>>>,
    pub(super) diag: f32,
    pub(super) gripper_closed: bool,
    /// The object the gripper held at the last step, if it has let go since.
    pub(super) released: Option<ObjectId>,
    /// What is looked for where it was let go: the object just released, or one released at
    /// an earlier step that no static view has found since (the detector missed it).
    pub(super) landing: Option<ObjectId>,
    /// The landing object's look-alikes as they were before this step.
    pub(super) kin: Vec<Node>,
    /// The gripper closed since the last step: something may just have been lifted.
    pub(super) grasped: bool,
    pub(super) context: context::StepContext,
}

/// The assignment of one step: which detection each node gets, the nodes seen in another
/// colour, and what the named rules decided.
pub(super) struct Assignment {
    pub(super) matches: Matches,
    pub(super) recoloured: BTreeMap<ObjectId, String>,
    pub(super) decisions: Vec<RuleDecision>,
}

impl Assignment {
    /// Runs `rule` on the matches and records what it changed ([`attribute`]).
    fn by(
        &mut self,
        rule: TrackerRule,
        observed: &[ViewDetections],
        run: impl FnOnce(&mut Matches) -> Result<()>,
    ) -> Result<()> {
        let before = self.matches.clone();
        run(&mut self.matches)?;
        attribute(rule, &before, &self.matches, observed, &mut self.decisions);
        Ok(())
    }
}

/// Records what `rule` changed between `before` and `after`: each node and view whose
/// detection it gave (or changed), and each whose detection it took away.
fn attribute(
    rule: TrackerRule,
    before: &Matches,
    after: &Matches,
    observed: &[ViewDetections],
    out: &mut Vec<RuleDecision>,
) {
    let decision = |(id, v): &(ObjectId, usize), kind| RuleDecision {
        rule,
        kind,
        node: id.clone(),
        view: observed.get(*v).map(|o| o.view.clone()),
        other: None,
    };
    for (key, d) in after {
        if before.get(key) != Some(d) {
            out.push(decision(key, DecisionKind::Gave));
        }
    }
    for key in before.keys().filter(|k| !after.contains_key(*k)) {
        out.push(decision(key, DecisionKind::Took));
    }
}

impl GraphTracker {
    pub(super) fn frame(&self, observed: &[ViewDetections], gripper_closed: bool) -> Result<Frame> {
        let released = (!gripper_closed)
            .then(|| self.graph.robot().holding.clone())
            .flatten();
        let landing = if gripper_closed {
            None
        } else {
            released
                .clone()
                .or_else(|| self.landing.as_ref().map(|(id, _)| id.clone()))
        };
        let summaries = crate::association::summarize(observed)?;
        let grasped = gripper_closed && !self.graph.robot().gripper_closed;
        Ok(Frame {
            step: self.graph.step.next(),
            previous: refresh::centroids(&self.graph),
            was_visible: self
                .graph
                .nodes()
                .iter()
                .filter(|n| n.visible)
                .map(|n| n.id.clone())
                .collect(),
            loci: crate::association::metric::loci(observed, &summaries),
            diag: context::diagonal(observed),
            gripper_closed,
            kin: release::kin_before(self, landing.as_ref()),
            context: context::StepContext::new(self, observed, grasped, released.as_ref()),
            summaries,
            released,
            landing,
            grasped,
        })
    }

    /// Which detection each node gets this step, and the nodes seen in another colour: plain
    /// matching, then the rules in order. Reads the tracker, changes nothing.
    pub(super) fn assign(
        &self,
        frame: &Frame,
        observed: &[ViewDetections],
        relevance: &dyn RelevanceFilter,
    ) -> Result<Assignment> {
        let on = |rule| self.config.is_on(rule);
        let (summaries, diag, kin) = (&frame.summaries, frame.diag, &frame.kin);
        let prediction = matching::predict(self, observed, &frame.context);
        let (matches, costs) = matching::match_views(
            self,
            observed,
            summaries,
            &frame.loci,
            &prediction,
            &frame.context,
        );
        let mut a = Assignment {
            matches,
            recoloured: BTreeMap::new(),
            decisions: Vec::new(),
        };
        let views = (observed, &summaries[..]);
        let landing = frame.landing.as_ref();
        if let (Some(x), true) = (landing, on(TrackerRule::FellStraight)) {
            a.by(TrackerRule::FellStraight, observed, |m| {
                release::fell_straight(self, x, views, m, diag);
                Ok(())
            })?;
        }
        if let (Some(x), true) = (landing, on(TrackerRule::LandAmongTwins)) {
            a.by(TrackerRule::LandAmongTwins, observed, |m| {
                release::land_among_twins(self, (x, kin), views, m, &costs, diag);
                Ok(())
            })?;
        }
        if on(TrackerRule::CompleteAcrossViews) {
            a.by(TrackerRule::CompleteAcrossViews, observed, |m| {
                let (loci, context) = (&frame.loci, &frame.context);
                completion::complete_across_views(self, observed, summaries, loci, m, context);
                Ok(())
            })?;
        }
        if let (Some(x), true) = (landing, on(TrackerRule::FellStraight)) {
            // Again: completion may have given it a detection in a static view through another.
            a.by(TrackerRule::FellStraight, observed, |m| {
                release::fell_straight(self, x, views, m, diag);
                Ok(())
            })?;
        }
        let twins = &frame.context.twins;
        let lifted = if frame.grasped && on(TrackerRule::Lifted) {
            grasp::lifted(self, observed, twins)?
        } else {
            None
        };
        if let Some(grasp::Lifted { node, held }) = lifted {
            a.by(TrackerRule::Lifted, observed, |m| {
                for (v, d) in held {
                    grasp::give(m, &node, v, d);
                }
                Ok(())
            })?;
        } else if frame.gripper_closed && on(TrackerRule::AgreeOnHeld) {
            a.by(TrackerRule::AgreeOnHeld, observed, |m| {
                grasp::agree_on_held(self, observed, twins, &costs, m)
            })?;
        }
        if let (Some(x), true) = (landing, on(TrackerRule::Land)) {
            a.by(TrackerRule::Land, observed, |m| {
                release::land(self, (x, kin), views, m, diag);
                Ok(())
            })?;
        }
        // Last, what nothing else claimed: a node whose colour was read wrong, seen again.
        if on(TrackerRule::Recolour) {
            let mut recoloured = BTreeMap::new();
            a.by(TrackerRule::Recolour, observed, |m| {
                let context = &frame.context;
                recoloured = recolour::rematch(
                    self,
                    observed,
                    summaries,
                    &prediction,
                    context,
                    relevance,
                    m,
                );
                Ok(())
            })?;
            a.recoloured = recoloured;
        }
        Ok(a)
    }

    /// Gives every matched node its detection; counts the colours seen.
    pub(super) fn apply_assignment(
        &mut self,
        frame: &Frame,
        observed: &[ViewDetections],
        assignment: Assignment,
    ) -> Result<(UpdateReport, Matches)> {
        let Assignment {
            matches,
            recoloured,
            decisions,
        } = assignment;
        self.seen_now.clear();
        for ((id, v), d) in &matches {
            let detection = &observed[*v].detections[*d];
            self.apply_match(id, &observed[*v].view, detection, frame.step)?;
        }
        self.settle_colours(&recoloured);
        let report = UpdateReport {
            step: frame.step,
            matched: matches
                .keys()
                .map(|(id, _)| id.clone())
                .collect::<BTreeSet<_>>()
                .into_iter()
                .collect(),
            decisions,
            ..UpdateReport::default()
        };
        Ok((report, matches))
    }

    /// Leftover relevant detections, confirmed over `confirm_steps`: an unseen node seen again
    /// (`reidentify`), else a new node.
    pub(super) fn add_new_objects(
        &mut self,
        frame: &Frame,
        observed: &[ViewDetections],
        matches: &Matches,
        relevance: &dyn RelevanceFilter,
        report: &mut UpdateReport,
    ) -> Result<()> {
        let taken: BTreeSet<(usize, usize)> = matches.iter().map(|((_, v), d)| (*v, *d)).collect();
        let leftovers: Vec<ViewDetections> = observed
            .iter()
            .enumerate()
            .map(|(v, view)| {
                view.filtered(|d, det| !taken.contains(&(v, d)) && relevance.is_relevant(det))
            })
            .collect();
        let clusters = associate_views(&leftovers, &self.config.association)?;
        let (confirmed, unconfirmed) = self.track_pending(&leftovers, &clusters);
        report.unmatched_detections = unconfirmed;
        let reidentify = self.config.is_on(TrackerRule::Reidentify);
        for cluster in confirmed {
            let known = if reidentify {
                self.reidentify(&leftovers, &cluster)
            } else {
                None
            };
            match known {
                Some(id) => {
                    for (&v, &d) in &cluster.members {
                        let (view, detection) = (&leftovers[v].view, &leftovers[v].detections[d]);
                        self.apply_match(&id, view, detection, frame.step)?;
                        report.decisions.push(RuleDecision {
                            rule: TrackerRule::Reidentify,
                            kind: DecisionKind::Gave,
                            node: id.clone(),
                            view: Some(view.clone()),
                            other: None,
                        });
                    }
                    report.matched.push(id.clone());
                    report.reappeared.push(id);
                }
                None => report
                    .added
                    .push(self.add_node(&leftovers, &cluster, frame.step)?),
            }
        }
        Ok(())
    }

    /// The rules that act on the updated graph (reclaim, the landing watch, merge), then the
    /// step's visibility, relations and robot state, provisional nodes and the rest records.
    pub(super) fn close_step(
        &mut self,
        frame: Frame,
        observed: &[ViewDetections],
        report: &mut UpdateReport,
    ) -> Result<()> {
        let Frame {
            step,
            previous,
            was_visible,
            diag,
            gripper_closed,
            released,
            landing,
            kin,
            ..
        } = frame;
        if let (Some(x), true) = (&landing, self.config.is_on(TrackerRule::Reclaim)) {
            if let Some(impostor) = release::reclaim(self, x, &kin, diag) {
                for (_, view) in self.seen_now.iter().filter(|(id, _)| id == x) {
                    report.decisions.push(RuleDecision {
                        rule: TrackerRule::Reclaim,
                        kind: DecisionKind::Gave,
                        node: x.clone(),
                        view: Some(view.clone()),
                        other: Some(impostor.clone()),
                    });
                }
                // The report names who was seen: the released object, not its look-alike.
                report.reappeared.retain(|id| id != &impostor);
                for id in &mut report.matched {
                    if id == &impostor {
                        id.clone_from(x);
                    }
                }
            }
        }
        self.landing = release::still_landing(self, landing, released.is_some(), observed);
        let before = report.merged.len();
        let rules = self.merge_split(observed, report)?;
        let merged: Vec<_> = report.merged[before..].to_vec();
        for ((retired, survivor), rule) in merged.into_iter().zip(rules) {
            report.decisions.push(RuleDecision {
                rule,
                kind: DecisionKind::Merged,
                node: survivor,
                view: None,
                other: Some(retired),
            });
        }
        self.graph.step = step;
        let ids: Vec<ObjectId> = self.graph.nodes().iter().map(|n| n.id.clone()).collect();
        for id in ids {
            let visible = self.seen_now.iter().any(|(seen, _)| seen == &id);
            if let Some(n) = self.graph.node_mut(id.as_str()) {
                n.visible = visible;
            }
            if visible && !was_visible.contains(&id) && !report.added.contains(&id) {
                if !report.reappeared.contains(&id) {
                    report.reappeared.push(id);
                }
            } else if !visible && was_visible.contains(&id) {
                report.hidden.push(id);
            }
        }
        report.matched.sort();
        report.matched.dedup();
        self.finish_step(observed, gripper_closed, &previous)?;
        report.dropped = self.settle_provisional(&report.matched);
        report.reidentified = self.keep_rest(released.as_ref())?;
        for (a, b) in &report.reidentified {
            report.decisions.push(RuleDecision {
                rule: TrackerRule::IdentifyBySupport,
                kind: DecisionKind::Traded,
                node: a.clone(),
                view: None,
                other: Some(b.clone()),
            });
        }
        Ok(())
    }
}
