//! The full loop on the simulator: codegraph solves every task, markovian fails Pick-and-Place
//! Twice for the paper's reason, no-mask does worse under clutter, and planner errors end the
//! episode with their cause.

#![allow(clippy::unwrap_used)]

use codegraph_runtime::{run_episode, EpisodeConfig, Method};
use codegraph_sim::{SimConfig, TaskKind};

#[test]
fn codegraph_solves_every_task() {
    let mut failures = Vec::new();
    for task in TaskKind::ALL {
        for seed in 0..4 {
            let r = run_episode(
                &EpisodeConfig::new(task, seed, Method::CodeGraph),
                None,
                None,
            )
            .unwrap();
            if !r.success {
                let subtasks: Vec<&str> = r.records.iter().map(|s| s.subtask.as_str()).collect();
                failures.push(format!(
                    "{} seed {seed}: {:?} after {} steps: {subtasks:?}",
                    task.name(),
                    r.failure,
                    r.steps
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
