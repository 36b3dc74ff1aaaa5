//! The task registry, in one place: the paper's tasks (section 4.1) with their kebab-case names
//! (shared by serde and clap), instructions, reference planners (embedded from this crate's
//! `planners/`), goal families, milestone names, minimal subtask counts, and the groups every
//! `--task` option accepts (`swap-cups` = both variants, `all`).
//!
//! The goals themselves are evaluated where their world lives: on simulator state in
//! `codegraph-sim` (`progress`) and on the symbolic world in `codegraph-planner` (`verify`);
//! both match on [`TaskFamily`].

use serde::{Deserialize, Serialize};
use std::fmt;

/// One task variant: a layout and an instruction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum TaskKind {
    /// Cube to the other plate and back.
    #[serde(alias = "PickPlaceTwice")]
    PickPlaceTwice,
    /// Cube into the nearest cup, then the other cup stacked on it.
    #[serde(alias = "PlaceAndStack")]
    PlaceAndStack,
    /// Swap the cups, starting with the black one.
    #[serde(rename = "swap-cups-black", alias = "SwapCupsBlackFirst")]
    #[cfg_attr(feature = "clap", value(name = "swap-cups-black"))]
    SwapCupsBlackFirst,
    /// Swap the cups, starting with the blue one.
    #[serde(rename = "swap-cups-blue", alias = "SwapCupsBlueFirst")]
    #[cfg_attr(feature = "clap", value(name = "swap-cups-blue"))]
    SwapCupsBlueFirst,
}

/// What a task asks for, whatever its variant: the unit of the paper's tables and of the
/// verifier's goals.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum TaskFamily {
    /// The cube goes to the other plate and back.
    PickPlaceTwice,
    /// The cube in the cup it starts near, the other cup stacked on that cup.
    PlaceAndStack,
    /// The two cups swap plates, the instructed one moved first.
    SwapCups,
}

/// A reference planner: its file name and source.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReferencePlanner {
    /// File name under `planners/`.
    pub file: &'static str,
    /// Python source.
    pub source: &'static str,
}

/// The reference planners, one per family (the examples shown to the LLM in synthesis).
pub const REFERENCE_PLANNERS: [ReferencePlanner; 3] = [
    ReferencePlanner {
        file: "pick_place_twice.py",
        source: include_str!("../planners/pick_place_twice.py"),
    },
    ReferencePlanner {
        file: "place_and_stack.py",
        source: include_str!("../planners/place_and_stack.py"),
    },
    ReferencePlanner {
        file: "swap_cups.py",
        source: include_str!("../planners/swap_cups.py"),
    },
];

impl TaskKind {
    /// All variants.
    pub const ALL: [TaskKind; 4] = [
        TaskKind::PickPlaceTwice,
        TaskKind::PlaceAndStack,
        TaskKind::SwapCupsBlackFirst,
        TaskKind::SwapCupsBlueFirst,
    ];

    /// The kebab-case name (CLI, logs, file names).
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::PickPlaceTwice => "pick-place-twice",
            TaskKind::PlaceAndStack => "place-and-stack",
            TaskKind::SwapCupsBlackFirst => "swap-cups-black",
            TaskKind::SwapCupsBlueFirst => "swap-cups-blue",
        }
    }

    /// The long-horizon instruction.
    pub fn instruction(self) -> &'static str {
        match self {
            TaskKind::PickPlaceTwice => "pick up the red cube, place it on the other plate, then put it back on its original plate",
            TaskKind::PlaceAndStack => "put the red cube into the cup nearest to it, then stack the other cup on that cup",
            TaskKind::SwapCupsBlackFirst => "swap the plates of the black cup and the blue cup, start with the black cup",
            TaskKind::SwapCupsBlueFirst => "swap the plates of the black cup and the blue cup, start with the blue cup",
        }
    }

    /// The family (goal, table row).
    pub fn family(self) -> TaskFamily {
        match self {
            TaskKind::PickPlaceTwice => TaskFamily::PickPlaceTwice,
            TaskKind::PlaceAndStack => TaskFamily::PlaceAndStack,
            TaskKind::SwapCupsBlackFirst | TaskKind::SwapCupsBlueFirst => TaskFamily::SwapCups,
        }
    }

    /// The reference planner.
    pub fn reference_planner(self) -> ReferencePlanner {
        self.family().reference_planner()
    }
}

impl TaskFamily {
    /// All families, in table order.
    pub const ALL: [TaskFamily; 3] = [
        TaskFamily::PickPlaceTwice,
        TaskFamily::PlaceAndStack,
        TaskFamily::SwapCups,
    ];

    /// The kebab-case name (table rows, `--task`).
    pub fn name(self) -> &'static str {
        match self {
            TaskFamily::PickPlaceTwice => "pick-place-twice",
            TaskFamily::PlaceAndStack => "place-and-stack",
            TaskFamily::SwapCups => "swap-cups",
        }
    }

    /// Its variants; episodes of a family alternate over them by seed.
    pub fn variants(self) -> &'static [TaskKind] {
        match self {
            TaskFamily::PickPlaceTwice => &[TaskKind::PickPlaceTwice],
            TaskFamily::PlaceAndStack => &[TaskKind::PlaceAndStack],
            TaskFamily::SwapCups => &[TaskKind::SwapCupsBlackFirst, TaskKind::SwapCupsBlueFirst],
        }
    }

    /// The variant of a run's `index`-th episode (alternating, so both swap orders are
    /// evaluated equally often).
    pub fn variant(self, index: usize) -> TaskKind {
        let v = self.variants();
        v[index % v.len()]
    }

    /// The milestone's name in the paper's Table 1.
    pub fn milestone_name(self) -> &'static str {
        match self {
            TaskFamily::PickPlaceTwice => "PnP Once",
            TaskFamily::PlaceAndStack => "Drop Cube",
            TaskFamily::SwapCups => "Stage Cup",
        }
    }

    /// Fewest effective subtasks (picks and places) that solve the task.
    pub fn minimal_subtasks(self) -> usize {
        match self {
            TaskFamily::PickPlaceTwice | TaskFamily::PlaceAndStack => 4,
            TaskFamily::SwapCups => 6,
        }
    }

    /// The reference planner.
    pub fn reference_planner(self) -> ReferencePlanner {
        REFERENCE_PLANNERS[self as usize]
    }
}

/// What a `--task` option names: one variant, a family (all its variants), or everything.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskSelection {
    /// Every family.
    All,
    /// One family (`swap-cups` = both variants).
    Family(TaskFamily),
    /// One variant.
    Kind(TaskKind),
}

/// A task name that is none of the registry's.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown task `{0}` (all, pick-place-twice, place-and-stack, swap-cups, swap-cups-black, swap-cups-blue)")]
pub struct UnknownTask(pub String);

impl TaskSelection {
    /// Every accepted name, in help order.
    pub const NAMES: [&'static str; 6] = [
        "all",
        "pick-place-twice",
        "place-and-stack",
        "swap-cups",
        "swap-cups-black",
        "swap-cups-blue",
    ];

    /// Parses a name: `all`, a family or a variant (a family wins where both share a name).
    pub fn parse(name: &str) -> Result<Self, UnknownTask> {
        if name == "all" {
            return Ok(Self::All);
        }
        if let Some(f) = TaskFamily::ALL.into_iter().find(|f| f.name() == name) {
            return Ok(Self::Family(f));
        }
        TaskKind::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .map(Self::Kind)
            .ok_or_else(|| UnknownTask(name.to_owned()))
    }

    /// The families covered, in table order.
    pub fn families(self) -> Vec<TaskFamily> {
        match self {
            Self::All => TaskFamily::ALL.to_vec(),
            Self::Family(f) => vec![f],
            Self::Kind(k) => vec![k.family()],
        }
    }

    /// The variant of the `index`-th episode of `family`: a named variant always, otherwise
    /// alternating.
    pub fn kind_for(self, family: TaskFamily, index: usize) -> TaskKind {
        match self {
            Self::Kind(k) if k.family() == family => k,
            _ => family.variant(index),
        }
    }

    /// The variants covered.
    pub fn kinds(self) -> Vec<TaskKind> {
        match self {
            Self::All => TaskKind::ALL.to_vec(),
            Self::Family(f) => f.variants().to_vec(),
            Self::Kind(k) => vec![k],
        }
    }

    /// The name it was parsed from.
    pub fn name(self) -> &'static str {
        match self {
            Self::All => "all",
            Self::Family(f) => f.name(),
            Self::Kind(k) => k.name(),
        }
    }
}

impl std::str::FromStr for TaskSelection {
    type Err = UnknownTask;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

impl fmt::Display for TaskKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl fmt::Display for TaskFamily {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl fmt::Display for TaskSelection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(feature = "clap")]
impl clap::ValueEnum for TaskSelection {
    fn value_variants<'a>() -> &'a [Self] {
        &[
            Self::All,
            Self::Family(TaskFamily::PickPlaceTwice),
            Self::Family(TaskFamily::PlaceAndStack),
            Self::Family(TaskFamily::SwapCups),
            Self::Kind(TaskKind::SwapCupsBlackFirst),
            Self::Kind(TaskKind::SwapCupsBlueFirst),
        ]
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_through_serde_and_parse() {
        for k in TaskKind::ALL {
            let json = serde_json::to_string(&k).unwrap_or_default();
            assert_eq!(json, format!("\"{}\"", k.name()));
            assert_eq!(serde_json::from_str::<TaskKind>(&json).ok(), Some(k));
            assert_eq!(
                TaskSelection::parse(k.name()).map(TaskSelection::kinds),
                Ok(match k.family() {
                    TaskFamily::SwapCups if k.name() == "swap-cups" =>
                        k.family().variants().to_vec(),
                    _ => vec![k],
                })
            );
        }
        // Logs written before the registry used the Rust variant names.
        assert_eq!(
            serde_json::from_str::<TaskKind>("\"SwapCupsBlueFirst\"").ok(),
            Some(TaskKind::SwapCupsBlueFirst)
        );
        for name in TaskSelection::NAMES {
            assert_eq!(
                TaskSelection::parse(name).map(TaskSelection::name),
                Ok(name)
            );
        }
        assert!(TaskSelection::parse("swap").is_err());
    }

    #[test]
    fn groups_cover_their_variants() {
        let swap = TaskSelection::parse("swap-cups").unwrap_or(TaskSelection::All);
        assert_eq!(swap.kinds(), TaskFamily::SwapCups.variants());
        assert_eq!(TaskSelection::All.kinds(), TaskKind::ALL);
        assert_eq!(
            swap.kind_for(TaskFamily::SwapCups, 0),
            TaskKind::SwapCupsBlackFirst
        );
        assert_eq!(
            swap.kind_for(TaskFamily::SwapCups, 1),
            TaskKind::SwapCupsBlueFirst
        );
        let blue = TaskSelection::Kind(TaskKind::SwapCupsBlueFirst);
        assert_eq!(
            blue.kind_for(TaskFamily::SwapCups, 0),
            TaskKind::SwapCupsBlueFirst
        );
        for k in TaskKind::ALL {
            assert!(k.family().variants().contains(&k));
            assert!(k.reference_planner().source.contains("def policy"));
        }
    }
}
