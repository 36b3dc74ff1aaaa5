//! Every task is solved by its ground-truth subtask sequence (executor on masked images) for
//! 20 seeds; the milestones and success predicates agree.

mod common;

use codegraph_sim::{SimConfig, TaskKind};

#[test]
fn every_task_is_solved_by_its_ground_truth_subtasks_for_20_seeds() {
    let mut failures = Vec::new();
    for task in TaskKind::ALL {
        for seed in 0..20 {
            if let Err(e) = common::solve(task, seed, SimConfig::default()) {
                failures.push(e);
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
