//! Table 3 of the paper: success by clutter level, with the clutter-free cue (codegraph) and
//! without it (no-mask), every cell with its episode count and Wilson 95 % interval. The same
//! seeds, hence the same layouts, at every level and for both methods.

use crate::config::{EpisodeConfig, Method};
use crate::error::Result;
use crate::eval::{configs, run_many, wilson_ci95};
use crate::record::EpisodeResult;
use codegraph_sim::{DistractorKind, TaskFamily, TaskSelection};
use serde::Serialize;

/// The methods Table 3 compares: masked images vs raw images, same planner and graph.
pub const CLUTTER_METHODS: [Method; 2] = [Method::CodeGraph, Method::NoMask];

/// One cell: a task, a method, a clutter level.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClutterCell {
    /// Task family.
    pub task: String,
    /// Method.
    pub method: String,
    /// Distractors per scene.
    pub clutter: usize,
    /// Which kind they were (`None`: every kind, interleaved).
    pub distractors: Option<DistractorKind>,
    /// Episodes run.
    pub episodes: usize,
    /// Successful episodes.
    pub successes: usize,
    /// Wilson 95 % interval of the success rate.
    pub success_ci95: [f64; 2],
}

/// Runs every task family x [`CLUTTER_METHODS`] x `levels`, `episodes` seeds each from
/// `first_seed`, on `threads` threads (`on_done` after each episode); `base` gives the other
/// settings.
pub fn clutter_sweep(
    base: &EpisodeConfig,
    levels: &[usize],
    episodes: usize,
    first_seed: u64,
    threads: usize,
    on_done: &(dyn Fn(&EpisodeResult) + Sync),
) -> Result<Vec<ClutterCell>> {
    let mut cells = Vec::new();
    for &clutter in levels {
        let mut level = base.clone();
        level.sim.clutter = clutter;
        let runs = configs(
            &[TaskSelection::All],
            &CLUTTER_METHODS,
            episodes,
            first_seed,
            &level,
        );
        let results = run_many(&runs, threads, None, on_done)?;
        cells.extend(clutter_cells(&results, clutter, base.sim.distractors));
    }
    Ok(cells)
}

/// The cells of one clutter level and distractor kind from episodes already run (only
/// [`CLUTTER_METHODS`]' are used), so a run at that level need not be repeated.
pub fn clutter_cells(
    results: &[EpisodeResult],
    clutter: usize,
    distractors: Option<DistractorKind>,
) -> Vec<ClutterCell> {
    let mut cells = Vec::new();
    for family in TaskFamily::ALL {
        for method in CLUTTER_METHODS {
            let mine: Vec<bool> = results
                .iter()
                .filter(|r| {
                    r.config.task.family() == family
                        && r.config.method == method
                        && r.config.sim.clutter == clutter
                        && r.config.sim.distractors == distractors
                })
                .map(|r| r.success)
                .collect();
            if mine.is_empty() {
                continue;
            }
            let successes = mine.iter().filter(|s| **s).count();
            cells.push(ClutterCell {
                task: family.name().to_owned(),
                method: method.name().to_owned(),
                clutter,
                distractors,
                episodes: mine.len(),
                successes,
                success_ci95: wilson_ci95(successes, mine.len()),
            });
        }
    }
    cells
}

/// Table 3 as Markdown: one row per task and method, one column per clutter level (every
/// kind of distractor), then one per level and single kind, each cell `rate [low, high]`.
pub fn clutter_markdown(cells: &[ClutterCell]) -> String {
    let mut levels: Vec<(Option<DistractorKind>, usize)> =
        cells.iter().map(|c| (c.distractors, c.clutter)).collect();
    levels.sort_unstable();
    levels.dedup();
    let mut out = String::from("| task | method | episodes |");
    for (kind, l) in &levels {
        match kind {
            None => out.push_str(&format!(" clutter {l} |")),
            Some(k) => out.push_str(&format!(" {l} {} only |", k.name())),
        }
    }
    out.push_str("\n|---|---|---|");
    out.push_str(&"---|".repeat(levels.len()));
    out.push('\n');
    let mut keys: Vec<(&str, &str)> = Vec::new();
    for c in cells {
        if !keys.contains(&(c.task.as_str(), c.method.as_str())) {
            keys.push((c.task.as_str(), c.method.as_str()));
        }
    }
    for (task, method) in keys {
        let row: Vec<&ClutterCell> = cells
            .iter()
            .filter(|c| c.task == task && c.method == method)
            .collect();
        let episodes = row.first().map_or(0, |c| c.episodes);
        out.push_str(&format!("| {task} | {method} | {episodes} |"));
        for (kind, l) in &levels {
            match row
                .iter()
                .find(|c| c.clutter == *l && c.distractors == *kind)
            {
                Some(c) => {
                    let rate = c.successes as f64 / c.episodes.max(1) as f64;
                    out.push_str(&format!(
                        " {:.0} % [{:.0}, {:.0}] |",
                        100.0 * rate,
                        100.0 * c.success_ci95[0],
                        100.0 * c.success_ci95[1]
                    ));
                }
                None => out.push_str(" - |"),
            }
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_has_a_column_per_level_and_a_row_per_task_and_method() {
        let cell = |task: &str, method: &str, clutter, successes| ClutterCell {
            task: task.into(),
            method: method.into(),
            clutter,
            distractors: (clutter == 6).then_some(DistractorKind::Both),
            episodes: 20,
            successes,
            success_ci95: wilson_ci95(successes, 20),
        };
        let md = clutter_markdown(&[
            cell("swap-cups", "codegraph", 0, 19),
            cell("swap-cups", "no-mask", 0, 18),
            cell("swap-cups", "codegraph", 8, 19),
            cell("swap-cups", "no-mask", 8, 12),
            cell("swap-cups", "codegraph", 6, 10),
        ]);
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(
            lines[0],
            "| task | method | episodes | clutter 0 | clutter 8 | 6 both only |"
        );
        assert_eq!(
            lines[2],
            "| swap-cups | codegraph | 20 | 95 % [76, 99] | 95 % [76, 99] | 50 % [30, 70] |"
        );
        assert_eq!(
            lines[3],
            "| swap-cups | no-mask | 20 | 90 % [70, 97] | 60 % [39, 78] | - |"
        );
    }
}
