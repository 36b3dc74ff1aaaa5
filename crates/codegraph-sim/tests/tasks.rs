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

#[test]
fn a_cup_put_down_after_its_lift_goes_back_where_it_was_picked_up() {
    use codegraph_sim::OBJECT_ID_BASE;
    for seed in 0..5 {
        let task = TaskKind::SwapCupsBlackFirst;
        let (mut sim, _) = common::solve_steps(task, seed, SimConfig::default(), 1).unwrap();
        let cup = sim.held().expect("the first subtask lifts the black cup");
        let start = sim.initial_objects()[cup].support;
        let keep = [OBJECT_ID_BASE + cup as u32];
        for _ in 0..4 {
            if sim.held().is_none() {
                break;
            }
            common::act(&mut sim, "put down the black cup", &keep);
        }
        assert_eq!(sim.held(), None, "seed {seed}: still held");
        assert_eq!(sim.objects()[cup].support, start, "seed {seed}");
    }
}
