//! Evaluation: many episodes (in parallel), aggregated per task x method as in the paper's
//! Tables 1 and 3, rendered as Markdown and JSON.

use crate::config::{EpisodeConfig, Method};
use crate::error::Result;
use crate::record::{EpisodeResult, StageTimings};
use crate::run::run_episode_with;
use codegraph_planner::WorkerCommand;
use codegraph_sim::{TaskFamily, TaskSelection};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

/// Mean time per step and stage, milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StageMs {
    /// Segmentation.
    pub perception: f64,
    /// Graph update.
    pub graph: f64,
    /// Planner.
    pub planner: f64,
    /// Masking.
    pub prompt: f64,
    /// Executor.
    pub executor: f64,
    /// Simulation and rendering.
    pub sim: f64,
}

/// Median and 95th percentile.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
}

/// One row: a task and a method.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    /// Task name.
    pub task: String,
    /// Method name.
    pub method: String,
    /// Episodes run.
    pub episodes: usize,
    /// Fraction successful.
    pub success_rate: f64,
    /// Wilson 95 % interval of `success_rate`, `[low, high]`.
    pub success_ci95: [f64; 2],
    /// The milestone's name (PnP Once, Drop Cube, Stage Cup).
    pub milestone: String,
    /// Fraction reaching it.
    pub milestone_rate: f64,
    /// Wilson 95 % interval of `milestone_rate`, `[low, high]`.
    pub milestone_ci95: [f64; 2],
    /// Mean planner steps.
    pub mean_steps: f64,
    /// Planner call time, microseconds.
    pub planner_us: Percentiles,
    /// Mean step time by stage.
    pub step_ms: StageMs,
    /// Failure causes and their counts.
    pub failures: BTreeMap<String, usize>,
    /// The planners its episodes ran (one per variant at most), by file and content hash.
    pub planners: Vec<crate::PlannerName>,
}

/// Table 2 of the paper: planning latency per step and method, all tasks pooled: what one
/// planning call costs (the sandboxed `policy(graph)`, or the `vlm-loop` baseline's VLM call).
pub fn latency_markdown(results: &[EpisodeResult]) -> String {
    let mut methods: Vec<Method> = results.iter().map(|r| r.config.method).collect();
    methods.sort_unstable();
    methods.dedup();
    let mut out = String::from(
        "| method | planning calls | median ms | p95 ms | what is timed |\n|---|---|---|---|---|\n",
    );
    for m in methods {
        let calls: Vec<f64> = results
            .iter()
            .filter(|r| r.config.method == m)
            .flat_map(|r| {
                r.records
                    .iter()
                    .map(|s| s.timings.planner_us as f64 / 1000.0)
            })
            .collect();
        let n = calls.len();
        let p = percentiles(calls);
        let what = match m {
            Method::VlmLoop => "the VLM call (marked views in, subtask out)",
            _ => "policy(graph) in the sandbox",
        };
        out.push_str(&format!(
            "| {} | {n} | {:.3} | {:.3} | {what} |\n",
            m.name(),
            p.median,
            p.p95
        ));
    }
    out
}

fn percentiles(mut v: Vec<f64>) -> Percentiles {
    if v.is_empty() {
        return Percentiles::default();
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Percentiles {
        median: at(0.5),
        p95: at(0.95),
    }
}

/// The Wilson score interval (95 %, z = 1.96) of `k` successes in `n` trials: right at small
/// `n` and at rates of 0 or 1, where the normal approximation fails. `[0, 1]` for `n = 0`.
pub fn wilson_ci95(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (k, n, z) = (k as f64, n as f64, 1.96f64);
    let p = k / n;
    let denominator = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denominator;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denominator;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Aggregates results of one task family and method.
pub fn aggregate(task: TaskFamily, method: Method, results: &[&EpisodeResult]) -> Row {
    let n = results.len().max(1) as f64;
    let steps: Vec<_> = results.iter().flat_map(|r| &r.records).collect();
    let s = steps.len().max(1) as f64;
    // An empty float sum is -0.0 in Rust; with no steps every mean is 0.
    let mean = |f: &dyn Fn(&StageTimings) -> u64| {
        steps.iter().map(|r| f(&r.timings) as f64).sum::<f64>() / s / 1000.0 + 0.0
    };
    let successes = results.iter().filter(|r| r.success).count();
    let milestones = results.iter().filter(|r| r.milestone).count();
    let mut failures = BTreeMap::new();
    for r in results {
        if let Some(cause) = &r.failure {
            let key = cause.split(':').next().unwrap_or(cause).to_owned();
            *failures.entry(key).or_insert(0) += 1;
        }
    }
    Row {
        task: task.name().to_owned(),
        method: method.name().to_owned(),
        episodes: results.len(),
        success_rate: successes as f64 / n,
        success_ci95: wilson_ci95(successes, results.len()),
        milestone: task.milestone_name().to_owned(),
        milestone_rate: milestones as f64 / n,
        milestone_ci95: wilson_ci95(milestones, results.len()),
        mean_steps: results.iter().map(|r| r.steps as f64).sum::<f64>() / n + 0.0,
        planner_us: percentiles(steps.iter().map(|r| r.timings.planner_us as f64).collect()),
        step_ms: StageMs {
            perception: mean(&|t| t.perception_us),
            graph: mean(&|t| t.graph_us),
            planner: mean(&|t| t.planner_us),
            prompt: mean(&|t| t.prompt_us),
            executor: mean(&|t| t.executor_us),
            sim: mean(&|t| t.sim_us),
        },
        failures,
        planners: results
            .iter()
            .map(|r| crate::PlannerName::of(&r.config))
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect(),
    }
}

/// The log file name of an episode: `{task}_{method}_seed{seed}.jsonl` with the task as the
/// table names it (`swap-cups`, whichever variant the seed ran).
pub fn log_name(config: &EpisodeConfig) -> String {
    format!(
        "{}_{}_seed{}.jsonl",
        config.task.family().name(),
        config.method.name(),
        config.seed
    )
}

/// Episode configs: per family the `tasks` name (each once, in the order named) and per method,
/// `episodes` seeds from `seed`; a family with variants (swap-cups) alternates them by
/// episode, a named variant always runs itself.
pub fn configs(
    tasks: &[TaskSelection],
    methods: &[Method],
    episodes: usize,
    seed: u64,
    base: &EpisodeConfig,
) -> Vec<EpisodeConfig> {
    let mut families: Vec<(TaskFamily, TaskSelection)> = Vec::new();
    for &selection in tasks {
        for family in selection.families() {
            if !families.iter().any(|(f, _)| *f == family) {
                families.push((family, selection));
            }
        }
    }
    let mut out = Vec::new();
    for (family, selection) in families {
        for &method in methods {
            for k in 0..episodes {
                out.push(EpisodeConfig {
                    task: selection.kind_for(family, k),
                    seed: seed + k as u64,
                    method,
                    ..base.clone()
                });
            }
        }
    }
    out
}

/// Runs `configs` on `threads` worker threads, writing each episode's log into `log_dir` when
/// given; `on_done` is called after each episode (for a progress bar). Results come back in
/// input order, each [`EpisodeResult::without_step_detail`] (the log holds the detail; a few
/// hundred episodes' graphs would otherwise stay in memory until the tables are made).
pub fn run_many(
    configs: &[EpisodeConfig],
    threads: usize,
    log_dir: Option<&std::path::Path>,
    on_done: &(dyn Fn(&EpisodeResult) + Sync),
) -> Result<Vec<EpisodeResult>> {
    run_many_with(configs, threads, log_dir, None, on_done)
}

/// [`run_many`], with every planner a config names itself (a user's file, a synthesized one:
/// untrusted code) run in the sandbox `worker` when given; the built-in reference planners
/// run in process.
pub fn run_many_with(
    configs: &[EpisodeConfig],
    threads: usize,
    log_dir: Option<&std::path::Path>,
    worker: Option<&WorkerCommand>,
    on_done: &(dyn Fn(&EpisodeResult) + Sync),
) -> Result<Vec<EpisodeResult>> {
    let worker_for = |c: &EpisodeConfig| c.planner.as_ref().and(worker).cloned();
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<Result<EpisodeResult>>>> =
        Mutex::new((0..configs.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(config) = configs.get(i) else { return };
                let result = match log_dir {
                    None => run_episode_with(config, worker_for(config), None, None),
                    Some(dir) => {
                        let path = dir.join(log_name(config));
                        match std::fs::File::create(&path) {
                            Ok(file) => {
                                let mut w = std::io::BufWriter::new(file);
                                run_episode_with(config, worker_for(config), Some(&mut w), None)
                            }
                            Err(source) => Err(crate::EvalError::Io {
                                path: path.display().to_string(),
                                source,
                            }),
                        }
                    }
                };
                let result = result.map(EpisodeResult::without_step_detail);
                if let Ok(r) = &result {
                    on_done(r);
                }
                // A panicking episode thread re-panics at the end of the scope; until then the
                // other results must not be lost to a poisoned lock.
                slots.lock().unwrap_or_else(PoisonError::into_inner)[i] = Some(result);
            });
        }
    });
    let slots = slots.into_inner().unwrap_or_else(PoisonError::into_inner);
    slots
        .into_iter()
        .map(|s| s.unwrap_or_else(|| Err(crate::EvalError::Invalid("episode did not run".into()))))
        .collect()
}

/// Rows for every (task family, method) present in `results`, in a stable order.
pub fn table(results: &[EpisodeResult]) -> Vec<Row> {
    // Both swap variants report as one task, as in the paper.
    let mut groups: BTreeMap<(TaskFamily, Method), Vec<&EpisodeResult>> = BTreeMap::new();
    for r in results {
        groups
            .entry((r.config.task.family(), r.config.method))
            .or_default()
            .push(r);
    }
    groups
        .into_iter()
        .map(|((family, method), rs)| aggregate(family, method, &rs))
        .collect()
}

/// `95 % [76, 99]`.
fn rate(rate: f64, [low, high]: [f64; 2]) -> String {
    format!(
        "{:.0} % [{:.0}, {:.0}]",
        100.0 * rate,
        100.0 * low,
        100.0 * high
    )
}

/// The Table-1-style Markdown table.
pub fn markdown(rows: &[Row]) -> String {
    let mut out = String::from("| task | method | episodes | milestone | milestone rate [95 % CI] | success rate [95 % CI] | mean steps | planner us (median / p95) | step ms (perception / graph / planner / prompt / executor / sim) | failures |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let failures: Vec<String> = r
            .failures
            .iter()
            .map(|(k, v)| format!("{k} x{v}"))
            .collect();
        let t = r.step_ms;
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {:.1} | {:.0} / {:.0} | {:.2} / {:.2} / {:.3} / {:.2} / {:.2} / {:.1} | {} |\n",
            r.task,
            r.method,
            r.episodes,
            r.milestone,
            rate(r.milestone_rate, r.milestone_ci95),
            rate(r.success_rate, r.success_ci95),
            r.mean_steps,
            r.planner_us.median,
            r.planner_us.p95,
            t.perception,
            t.graph,
            t.planner,
            t.prompt,
            t.executor,
            t.sim,
            if failures.is_empty() { "-".into() } else { failures.join(", ") },
        ));
    }
    // Which planner each task ran: tables are comparable only when these agree.
    let mut named: BTreeMap<&str, std::collections::BTreeSet<String>> = BTreeMap::new();
    for r in rows {
        if r.method != Method::VlmLoop.name() {
            let names = named.entry(&r.task).or_default();
            names.extend(r.planners.iter().map(ToString::to_string));
        }
    }
    if !named.is_empty() {
        out.push_str("\nPlanners: ");
        let each: Vec<String> = named
            .iter()
            .map(|(task, names)| {
                format!(
                    "{task}: {}",
                    names.iter().cloned().collect::<Vec<_>>().join(", ")
                )
            })
            .collect();
        out.push_str(&each.join("; "));
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_intervals_match_published_values() {
        // 19 of 20: [0.764, 0.991]; 0 of 20: [0, 0.161]; 20 of 20: [0.839, 1].
        let close =
            |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 0.001 && (a[1] - b[1]).abs() < 0.001;
        assert!(
            close(wilson_ci95(19, 20), [0.7639, 0.9911]),
            "{:?}",
            wilson_ci95(19, 20)
        );
        assert!(
            close(wilson_ci95(0, 20), [0.0, 0.1611]),
            "{:?}",
            wilson_ci95(0, 20)
        );
        assert!(
            close(wilson_ci95(20, 20), [0.8389, 1.0]),
            "{:?}",
            wilson_ci95(20, 20)
        );
        assert!(close(wilson_ci95(0, 0), [0.0, 1.0]));
    }

    #[test]
    fn a_row_without_steps_prints_zeros_not_negative_zeros() {
        let config =
            EpisodeConfig::new(codegraph_sim::TaskKind::PlaceAndStack, 0, Method::CodeGraph);
        let failed = EpisodeResult {
            config,
            success: false,
            milestone: false,
            steps: 0,
            failure: Some("server_error: down".into()),
            records: Vec::new(),
        };
        let rows = table(&[failed]);
        let md = markdown(&rows);
        assert!(!md.contains("-0"), "{md}");
        assert!(
            md.contains(
                "| 0.0 | 0 / 0 | 0.00 / 0.00 / 0.000 / 0.00 / 0.00 / 0.0 | server_error x1 |"
            ),
            "{md}"
        );
    }
}
