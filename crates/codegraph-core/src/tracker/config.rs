//! Tracker thresholds and the relevance decision.

use super::rules::TrackerRule;
use crate::association::{AssociationConfig, Detection};
use crate::error::{CoreError, Result};
use crate::relations::RelationConfig;
use serde::{Deserialize, Serialize};

/// Thresholds of the online graph update. Distances are normalized by the image diagonal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Multi-view association (initialization and new objects).
    pub association: AssociationConfig,
    /// Relation induction.
    pub relations: RelationConfig,
    /// Detections scoring below this are ignored. Default 0.3.
    pub min_score: f32,
    /// A new object becomes a node only after this many consecutive steps. Default 2.
    pub confirm_steps: u32,
    /// Detection-to-node matches need a mean cost (IoU, motion, appearance terms) below this.
    /// Default 0.7.
    pub max_match_cost: f32,
    /// Motion gate for an object seen in the view at the previous step (after predicting carried
    /// objects with the gripper). Default 0.15.
    pub max_motion: f32,
    /// Motion gate for an object not seen in the view at the previous step. Default 0.35.
    pub max_motion_unseen: f32,
    /// Weight of the old embedding when a match updates it (exponential moving average).
    /// Default 0.8.
    pub embedding_momentum: f32,
    /// Most nodes a graph may hold. Default 128.
    pub max_nodes: usize,
    /// Most detections per view per step. Default 256.
    pub max_detections_per_view: usize,
    /// Rules switched off ([`TrackerRule`]: what each decides), for ablations; default none.
    /// In JSON, names such as `["merge", "identify_held"]`.
    pub rules_off: Vec<TrackerRule>,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            association: AssociationConfig::default(),
            relations: RelationConfig::default(),
            min_score: 0.3,
            confirm_steps: 2,
            max_match_cost: 0.7,
            max_motion: 0.15,
            max_motion_unseen: 0.35,
            embedding_momentum: 0.8,
            max_nodes: 128,
            max_detections_per_view: 256,
            rules_off: Vec::new(),
        }
    }
}

impl TrackerConfig {
    /// Whether `rule` is on (not in [`rules_off`](Self::rules_off)).
    pub fn is_on(&self, rule: TrackerRule) -> bool {
        !self.rules_off.contains(&rule)
    }

    /// Checks every threshold.
    pub fn validate(&self) -> Result<()> {
        self.association.validate()?;
        self.relations.validate()?;
        let ranges = [
            ("min_score", self.min_score, 0.0, 1.0),
            (
                "max_match_cost",
                self.max_match_cost,
                f32::MIN_POSITIVE,
                1.0,
            ),
            ("max_motion", self.max_motion, f32::MIN_POSITIVE, 2.0),
            (
                "max_motion_unseen",
                self.max_motion_unseen,
                f32::MIN_POSITIVE,
                2.0,
            ),
            ("embedding_momentum", self.embedding_momentum, 0.0, 1.0),
        ];
        for (name, value, lo, hi) in ranges {
            if !value.is_finite() || value < lo || value > hi {
                return Err(CoreError::InvalidThreshold {
                    name,
                    value: f64::from(value),
                    reason: "must be finite and in range (see TrackerConfig docs)",
                });
            }
        }
        if self.confirm_steps == 0 || self.max_nodes == 0 || self.max_detections_per_view == 0 {
            return Err(CoreError::InvalidThreshold {
                name: "confirm_steps / max_nodes / max_detections_per_view",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}

/// Decides which detections are task-relevant (the paper's VLM Set-of-Mark query, or a rule).
pub trait RelevanceFilter {
    /// Whether this detection may become a node.
    fn is_relevant(&self, detection: &Detection) -> bool;
}

impl<F: Fn(&Detection) -> bool> RelevanceFilter for F {
    fn is_relevant(&self, detection: &Detection) -> bool {
        self(detection)
    }
}

/// Everything is relevant.
#[derive(Clone, Copy, Debug, Default)]
pub struct AllRelevant;

impl RelevanceFilter for AllRelevant {
    fn is_relevant(&self, _: &Detection) -> bool {
        true
    }
}
