//! What defines an episode: the method under test, the executor, the task, seed and settings.

use crate::error::{EvalError, Result};
use codegraph_sim::{SegmentationNoise, SimConfig, TaskKind};
use serde::{Deserialize, Serialize};

/// What the robot is given, i.e. which system is evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The full system: persistent graph, task memory, masked images, subtask language.
    #[serde(rename = "codegraph")]
    #[cfg_attr(feature = "clap", value(name = "codegraph"))]
    CodeGraph,
    /// Same perception, planner code and executor, but no persistence: the graph is rebuilt from
    /// the latest observation every step and task memory is discarded (the present only).
    Markovian,
    /// The full system, except the executor gets the raw images (no clutter-free visual cue).
    NoMask,
    /// The Markovian baseline with a frame history (the paper's multi-frame variant): the
    /// graph is rebuilt every step and task memory dropped, but the planner also sees the last
    /// [`HISTORY_GRAPHS`] rebuilt graphs, one per step (1 s apart), as `graph.history`.
    History,
    /// No planner code: a VLM asked every step over the marked views (the paper's Table 2
    /// comparison; needs [`EpisodeConfig::vlm`], see [`crate::VlmLoopPlanner`]).
    VlmLoop,
}

/// Earlier graphs the `history` baseline's planner sees.
pub const HISTORY_GRAPHS: usize = 4;

impl Method {
    /// All methods.
    pub const ALL: [Method; 4] = [
        Method::CodeGraph,
        Method::Markovian,
        Method::History,
        Method::NoMask,
    ];

    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            Method::CodeGraph => "codegraph",
            Method::Markovian => "markovian",
            Method::NoMask => "no-mask",
            Method::History => "history",
            Method::VlmLoop => "vlm-loop",
        }
    }

    /// Parses a CLI name (`vlm-loop` too, which `ALL` leaves out: it needs an endpoint).
    pub fn parse(name: &str) -> Result<Method> {
        Method::ALL
            .into_iter()
            .chain([Method::VlmLoop])
            .find(|m| m.name() == name)
            .ok_or_else(|| {
                EvalError::Invalid(format!(
                    "unknown method `{name}` (codegraph, markovian, history, no-mask, vlm-loop)"
                ))
            })
    }
}

/// What turns the subtask and the (masked) images into actions.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind", deny_unknown_fields)]
pub enum ExecutorSpec {
    /// The built-in scripted executor, in process.
    #[default]
    Scripted,
    /// A remote VLA over the openpi protocol (see [`crate::RemoteExecutor`]).
    Openpi {
        /// `ws://host:port` of the policy server.
        upstream: String,
        /// Rows of each returned chunk executed before the next query.
        horizon: usize,
    },
    /// The simulator as the robot client of a `codegraph serve` (raw images, the instruction,
    /// ground-truth segmentation): graph, planner and masking all run in the server.
    Serve {
        /// `ws://host:port` of the `codegraph serve`.
        upstream: String,
        /// Rows of each returned chunk executed before the next query.
        horizon: usize,
    },
}

/// Everything that defines an episode (and its replay).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Task.
    pub task: TaskKind,
    /// Seed (layout, noise).
    pub seed: u64,
    /// Method.
    pub method: Method,
    /// Simulator settings (clutter, noise).
    pub sim: SimConfig,
    /// Segmentation noise; `None` is exact ground truth.
    pub noise: Option<SegmentationNoise>,
    /// Step cap.
    pub max_steps: usize,
    /// Keep the robot's own pixels in the masked images.
    pub keep_robot_visible: bool,
    /// Planner `(file name, source)`; `None` = the task's reference planner.
    pub planner: Option<(String, String)>,
    /// The executor.
    #[serde(default)]
    pub executor: ExecutorSpec,
    /// Frames of the still scene rendered and segmented before the first action; `G_0` keeps
    /// what a strict majority of them show (`GraphTracker::init_confirmed`). Default 3; old
    /// logs without it read as 1 (how they were made).
    #[serde(default = "one_frame")]
    pub init_frames: usize,
    /// Further frames of the still scene taken one at a time, at most this many, while the
    /// votes over the frames so far are tied (an object seen in half of them, or read as a cup
    /// once and a bowl once: `GraphTracker::still_frames_settled`). Default
    /// [`DEFAULT_SETTLE_FRAMES`]; old logs without it read as 0 (how they were made).
    #[serde(default)]
    pub settle_frames: usize,
    /// While the planner raises on a graph that may be incomplete, the executor looks from
    /// elsewhere (`Executor::look`: the scripted one moves to its next survey pose; a VLA
    /// holds). Default true; old logs without it read as false (the robot held).
    #[serde(default)]
    pub look: bool,
    /// What the graph is given besides masks: nothing (the paper's setting, the default),
    /// the calibrated cameras, or cameras and depth. Old logs without it read as nothing.
    #[serde(default)]
    pub geometry: GeometryInput,
    /// Write the simulator's ground truth into every step record (`StepRecord::truth`), to
    /// audit a run; nothing the method sees changes. Old logs without it read as false.
    #[serde(default, skip_serializing_if = "is_false")]
    pub truth: bool,
    /// The `vlm-loop` method's VLM (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vlm: Option<crate::VlmLoopSpec>,
    /// The tracker's thresholds and rules (`eval --tracker-config`; absent: the defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracker: Option<codegraph_core::TrackerConfig>,
}

/// What perception hands the relation rules besides masks (see `codegraph_core::ViewGeometry`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum GeometryInput {
    /// Masks only: views of unknown orientation.
    #[default]
    None,
    /// The cameras' intrinsics and poses (top-down views are inferred).
    Cameras,
    /// Cameras and each view's depth (the renderer's z-buffer): relations decided in 3D.
    Depth,
}

impl GeometryInput {
    /// The CLI and serde name.
    pub fn name(self) -> &'static str {
        match self {
            GeometryInput::None => "none",
            GeometryInput::Cameras => "cameras",
            GeometryInput::Depth => "depth",
        }
    }
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if passes a reference
fn is_false(b: &bool) -> bool {
    !*b
}

fn one_frame() -> usize {
    1
}

/// Frames `G_0` is confirmed over by default.
pub const DEFAULT_INIT_FRAMES: usize = 3;

/// Further frames `G_0` may take by default while the votes are tied
/// ([`EpisodeConfig::settle_frames`]): with 3 frames, up to 7 in all.
pub const DEFAULT_SETTLE_FRAMES: usize = 4;

impl EpisodeConfig {
    /// The headline setting for a task, seed and method (`codegraph demo`, `eval` without
    /// `--ideal`): [`SimConfig::realistic`] physics and [`SegmentationNoise::realistic`]
    /// perception.
    pub fn realistic(task: TaskKind, seed: u64, method: Method) -> Self {
        Self {
            sim: SimConfig::realistic(),
            noise: Some(SegmentationNoise::realistic()),
            ..Self::new(task, seed, method)
        }
    }

    /// The ideal world for a task, seed and method (exact perception, no grasp failure, exact
    /// placement, releases snapped; `eval --ideal`, and what tests of the loop's mechanics
    /// use).
    pub fn new(task: TaskKind, seed: u64, method: Method) -> Self {
        Self {
            task,
            seed,
            method,
            sim: SimConfig::default(),
            noise: None,
            max_steps: 40,
            keep_robot_visible: true,
            planner: None,
            executor: ExecutorSpec::Scripted,
            init_frames: DEFAULT_INIT_FRAMES,
            settle_frames: DEFAULT_SETTLE_FRAMES,
            look: true,
            geometry: GeometryInput::None,
            truth: false,
            vlm: None,
            tracker: None,
        }
    }
}

impl EpisodeConfig {
    /// The conditions of a run of `episodes` episodes per cell from `first_seed` on, on one
    /// line (every report states them).
    pub fn conditions(&self, episodes: usize, first_seed: u64) -> String {
        let sim = &self.sim;
        let distractors = sim.distractors.map_or("every kind", |k| k.name());
        let perception = match &self.noise {
            None => "exact perception (the simulator's id buffer)".to_owned(),
            Some(n) => format!(
                "noisy perception ({:.0} % drops, {:.0} % frames with a false positive, {:.0} % label and {:.0} % colour confusions, {:.0} % touching neighbours merged, masks +-{} px, colours {})",
                100.0 * n.drop,
                100.0 * n.false_positive,
                100.0 * n.label_confusion,
                100.0 * n.colour_confusion,
                100.0 * n.merge,
                n.morph_px.max(1),
                if n.colour_from_pixels { "from pixels" } else { "from the scene" }
            ),
        };
        let release = match sim.release_tolerance_m {
            None => "releases snapped into place".to_owned(),
            Some(t) => format!("releases corrected by at most {:.1} cm", 100.0 * t),
        };
        let tracker = match &self.tracker {
            Some(t) if *t != codegraph_core::TrackerConfig::default() => {
                let off: Vec<&str> = t.rules_off.iter().map(|r| r.name()).collect();
                let defaults = codegraph_core::TrackerConfig {
                    rules_off: t.rules_off.clone(),
                    ..codegraph_core::TrackerConfig::default()
                };
                let mut said = Vec::new();
                if !off.is_empty() {
                    said.push(format!("tracker rules off: {}", off.join(", ")));
                }
                if *t != defaults {
                    said.push("tracker thresholds not the default (see the settings)".to_owned());
                }
                format!(", {}", said.join(", "))
            }
            _ => String::new(),
        };
        format!(
            "Conditions: {episodes} episodes per cell (seeds {first_seed}-{}), clutter {} (distractors: {distractors}), {perception}, grasp failure {:.0} %, placement noise {:.1} mm, grasp tolerance {:.1} cm, {release}, geometry {}, planner budget {} ms CPU{tracker}; Wilson 95 % intervals.",
            first_seed + episodes.saturating_sub(1) as u64,
            sim.clutter,
            100.0 * sim.grasp_failure,
            1000.0 * sim.placement_noise_m,
            100.0 * sim.grasp_tolerance_m,
            self.geometry.name(),
            crate::EVAL_PLANNER_LIMITS.cpu_ms.unwrap_or(0),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometry_names_are_the_serde_names() {
        for g in [
            GeometryInput::None,
            GeometryInput::Cameras,
            GeometryInput::Depth,
        ] {
            assert_eq!(
                serde_json::to_value(g).ok(),
                Some(serde_json::Value::String(g.name().into()))
            );
        }
    }
}
