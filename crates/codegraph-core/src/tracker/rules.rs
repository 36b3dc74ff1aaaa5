//! The tracker's named rules: each decides part of a step's assignment beyond plain matching,
//! and each can be switched off ([`TrackerConfig::rules_off`](super::TrackerConfig::rules_off))
//! to measure what it does (`codegraph eval --tracker-config`). The order of [`TrackerRule::ALL`]
//! is the order in which `GraphTracker::update` runs them.

use serde::{Deserialize, Serialize};

/// A rule of the online update that can be switched off. Plain matching (per view, then
/// gated by motion and cost) and the confirmation of new objects are not rules: without
/// them there is no tracker.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackerRule {
    /// An object released straight down onto where it was held over is the detection there,
    /// even when the matcher's motion gate refused it (`release::fell_straight`).
    FellStraight,
    /// A released object that lands beside look-alikes keeps its id: of the look-alike
    /// detections at the landing place, the one nearest the release is it
    /// (`release::land_among_twins`).
    LandAmongTwins,
    /// A node seen in one view is given its detection in another view through the views'
    /// shared geometry (`completion::complete_across_views`).
    CompleteAcrossViews,
    /// When the gripper closes, the node under it that rises with it is the one held, and its
    /// detections follow the gripper (`grasp::lifted`).
    Lifted,
    /// While the gripper stays closed, every view agrees on which detection is the held
    /// object (`grasp::agree_on_held`).
    AgreeOnHeld,
    /// The released object is matched where it was let go, within the release tolerance
    /// (`release::land`).
    Land,
    /// A node whose colour was read wrong is matched again by class and place, and takes the
    /// colour it is seen with for `RECOLOUR_STEPS` steps (`recolour`).
    Recolour,
    /// A confirmed new object that looks like an unseen node where it was is that node
    /// (`GraphTracker::reidentify`).
    Reidentify,
    /// A new node the released object's look-alike took where it was let go hands its id back
    /// (`release::reclaim`).
    Reclaim,
    /// Two nodes that are one object for `MERGE_STEPS` steps become one; the younger id is
    /// retired (`merge`).
    Merge,
    /// Two still nodes of one kind, each seen only in views the other is not seen in, both on
    /// one support that both views see with no other of their kind on it, are one object for
    /// `MERGE_STEPS` steps, then one node (`merge::across_views`).
    MergeAcrossViews,
    /// After a pick or place of X, a held look-alike of X takes X's id
    /// (`GraphTracker::identify_held`, run by the caller that knows the subtask).
    IdentifyHeld,
    /// Where an object was set down, it stays: a node away from its resting support trades
    /// ids with the one look-alike standing there (`rest`).
    IdentifyBySupport,
}

impl TrackerRule {
    /// Every rule, in the order the update runs them.
    pub const ALL: [Self; 13] = [
        Self::FellStraight,
        Self::LandAmongTwins,
        Self::CompleteAcrossViews,
        Self::Lifted,
        Self::AgreeOnHeld,
        Self::Land,
        Self::Recolour,
        Self::Reidentify,
        Self::Reclaim,
        Self::Merge,
        Self::MergeAcrossViews,
        Self::IdentifyHeld,
        Self::IdentifyBySupport,
    ];

    /// The rule's name in `TrackerConfig` JSON (`"land_among_twins"`).
    pub fn name(self) -> &'static str {
        match self {
            Self::FellStraight => "fell_straight",
            Self::LandAmongTwins => "land_among_twins",
            Self::CompleteAcrossViews => "complete_across_views",
            Self::Lifted => "lifted",
            Self::AgreeOnHeld => "agree_on_held",
            Self::Land => "land",
            Self::Recolour => "recolour",
            Self::Reidentify => "reidentify",
            Self::Reclaim => "reclaim",
            Self::Merge => "merge",
            Self::MergeAcrossViews => "merge_across_views",
            Self::IdentifyHeld => "identify_held",
            Self::IdentifyBySupport => "identify_by_support",
        }
    }
}

/// What a rule did to a node in one update ([`RuleDecision`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecisionKind {
    /// Gave the node a detection in the view (or another one than matching gave it).
    Gave,
    /// Took the node's detection in the view away.
    Took,
    /// Merged `other` (retired) into the node.
    Merged,
    /// The node and `other` traded ids.
    Traded,
}

/// One decision of a named rule in one update, so an audit (`eval --truth`) can name the rule
/// that went wrong. Plain matching's matches are not listed.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuleDecision {
    /// The rule.
    pub rule: TrackerRule,
    /// What it did.
    pub kind: DecisionKind,
    /// The node it decided for (its id after the update).
    pub node: crate::ids::ObjectId,
    /// The view, for a detection given or taken.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub view: Option<crate::ids::ViewId>,
    /// The other node of a merge (the retired one) or a trade.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub other: Option<crate::ids::ObjectId>,
}

impl std::fmt::Display for TrackerRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn names_are_the_json_names_and_all_are_listed_once() {
        let mut seen = std::collections::BTreeSet::new();
        for rule in TrackerRule::ALL {
            let json = serde_json::to_string(&rule).unwrap();
            assert_eq!(json, format!("\"{}\"", rule.name()));
            assert_eq!(serde_json::from_str::<TrackerRule>(&json).unwrap(), rule);
            assert!(seen.insert(rule), "{rule} listed twice");
        }
        assert!(serde_json::from_str::<TrackerRule>("\"sliver\"").is_err());
    }
}
