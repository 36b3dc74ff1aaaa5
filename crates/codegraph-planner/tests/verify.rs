//! The verifier passes the reference planners and catches broken variants, each by the right
//! check.

#![allow(clippy::unwrap_used)]

mod world;

use codegraph_planner::{verify, GraphView, Planner, PlannerLimits, TaskFamily, VerifyReport};
use world::{obj, World, WorldExt};

fn source(file: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/../../planners/{file}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn check(src: &str, g0: &GraphView, task: TaskFamily) -> VerifyReport {
    let mut planner = Planner::compile(src, "planner.py", PlannerLimits::default()).unwrap();
    verify(
        &mut planner,
        g0,
        codegraph_planner::Goal::Known(task),
        9,
        30,
    )
}

fn failed(report: &VerifyReport) -> Vec<&'static str> {
    report
        .checks
        .iter()
        .filter(|c| !c.passed)
        .map(|c| c.name)
        .collect()
}

fn swap_g0(instruction: &str) -> GraphView {
    World::new(
        instruction,
        vec![
            obj("cup_1", "black cup", "cup", Some("black")),
            obj("cup_2", "blue cup", "cup", Some("blue")),
            obj("plate_1", "yellow plate", "plate", Some("yellow")),
            obj("plate_2", "pink plate", "plate", Some("pink")),
            obj("plate_3", "green plate", "plate", Some("green")),
        ],
    )
    .place("cup_1", "on", "plate_1")
    .place("cup_2", "on", "plate_3")
    .view()
}

fn pnp_g0() -> GraphView {
    World::new(
        "pick up the red cube, place it on the other plate, then put it back",
        vec![
            obj("cube_1", "red cube", "cube", Some("red")),
            obj("plate_1", "yellow plate", "plate", Some("yellow")),
            obj("plate_2", "green plate", "plate", Some("green")),
        ],
    )
    .place("cube_1", "on", "plate_2")
    .view()
}

fn stack_g0() -> GraphView {
    let mut w = World::new(
        "put the red cube into the cup nearest to it, then stack the other cup on that cup",
        vec![
            obj("cube_1", "red cube", "cube", Some("red")),
            obj("cup_1", "blue cup", "cup", Some("blue")),
            obj("cup_2", "green cup", "cup", Some("green")),
        ],
    );
    w.near.push(("cube_1".into(), "cup_2".into()));
    w.view()
}

#[test]
fn reference_planners_pass_every_check() {
    for (file, g0, task) in [
        ("pick_place_twice.py", pnp_g0(), TaskFamily::PickPlaceTwice),
        ("place_and_stack.py", stack_g0(), TaskFamily::PlaceAndStack),
        (
            "swap_cups.py",
            swap_g0("swap the plates of the black cup and the blue cup, start with the black cup"),
            TaskFamily::SwapCups,
        ),
        (
            "swap_cups.py",
            swap_g0("swap the plates of the black cup and the blue cup, start with the blue cup"),
            TaskFamily::SwapCups,
        ),
    ] {
        let report = check(&source(file), &g0, task);
        assert!(
            report.passed(),
            "{file}: {:#?}",
            report
                .checks
                .iter()
                .filter(|c| !c.passed)
                .collect::<Vec<_>>()
        );
        assert_eq!(report.checks.len(), 7);
    }
}

#[test]
fn an_off_by_one_in_the_swap_plan_misses_the_goal() {
    let broken =
        source("swap_cups.py").replace("    if k >= len(plan):\n", "    if k >= len(plan) - 1:\n");
    assert_ne!(broken, source("swap_cups.py"));
    let report = check(
        &broken,
        &swap_g0("swap the cups, start with the black cup"),
        TaskFamily::SwapCups,
    );
    assert_eq!(
        failed(&report),
        ["goal_reached", "recovers_from_failures"],
        "{report:#?}"
    );
    let goal = report
        .checks
        .iter()
        .find(|c| c.name == "goal_reached")
        .unwrap();
    assert!(
        goal.detail.contains("not swapped") && !goal.trace.is_empty(),
        "{goal:?}"
    );
}

#[test]
fn a_planner_without_task_memory_repeats_itself() {
    let broken =
        source("swap_cups.py").replace("    graph.task_memory.append({\"swap_plan\": plan})\n", "");
    assert_ne!(broken, source("swap_cups.py"));
    let report = check(
        &broken,
        &swap_g0("swap the cups, start with the black cup"),
        TaskFamily::SwapCups,
    );
    let f = failed(&report);
    assert!(
        f.contains(&"terminates") && f.contains(&"no_repeated_subtask"),
        "{f:?}"
    );
}

#[test]
fn a_wrong_buffer_plate_is_not_executable() {
    // Uses the second cup's plate as the buffer: the first cup would land on an occupied plate.
    let broken = source("swap_cups.py").replace(
        "    plan = [[first.id, buffer.id], [second.id, first_plate.id], [first.id, second_plate.id]]",
        "    plan = [[first.id, second_plate.id], [second.id, first_plate.id], [first.id, second_plate.id]]",
    );
    assert_ne!(broken, source("swap_cups.py"));
    let report = check(
        &broken,
        &swap_g0("swap the cups, start with the black cup"),
        TaskFamily::SwapCups,
    );
    let f = failed(&report);
    assert!(f.contains(&"subtasks_executable"), "{f:?}");
    let c = report
        .checks
        .iter()
        .find(|c| c.name == "subtasks_executable")
        .unwrap();
    assert!(c.detail.contains("occupied"), "{c:?}");
}

#[test]
fn the_wrong_first_cup_and_unknown_ids_are_caught() {
    let broken = source("swap_cups.py").replace(
        "return \"blue\"\n    return \"black\"",
        "return \"black\"\n    return \"blue\"",
    );
    assert_ne!(broken, source("swap_cups.py"));
    let report = check(
        &broken,
        &swap_g0("swap the cups, start with the black cup"),
        TaskFamily::SwapCups,
    );
    let goal = report
        .checks
        .iter()
        .find(|c| c.name == "goal_reached")
        .unwrap();
    assert!(
        !goal.passed && goal.detail.contains("start with"),
        "{goal:?}"
    );

    let ghost = "def policy(graph):\n    return ('pick up the ghost', ['ghost_1'])\n";
    let report = check(ghost, &pnp_g0(), TaskFamily::PickPlaceTwice);
    assert!(
        failed(&report).contains(&"relevant_ids_exist"),
        "{report:#?}"
    );
}

const NEW_TASK: &str = r#"
def is_held(graph, i):
    return graph.holding is not None and graph.holding.id == i


def policy(graph):
    cube = graph.find("cube")[0]
    plate = graph.find("plate", color="yellow")[0]
    if graph.has(cube.id, "on", plate.id) and not is_held(graph, cube.id):
        return ("done", [])
    if is_held(graph, cube.id):
        return ("put the " + cube.name + " on the " + plate.name, [cube.id, plate.id])
    return ("pick up the " + cube.name, [cube.id])


def goal(g0, g):
    cube = g.find("cube")[0]
    plate = g.find("plate", color="yellow")[0]
    return g.has(cube.id, "on", plate.id) and g.holding is None
"#;

#[test]
fn a_new_instruction_is_verified_against_its_own_goal() {
    let mut planner = Planner::compile(NEW_TASK, "new.py", PlannerLimits::default()).unwrap();
    let goal = codegraph_planner::GoalCheck::compile(NEW_TASK, "new.py", PlannerLimits::default())
        .unwrap();
    let report = verify(
        &mut planner,
        &pnp_g0(),
        codegraph_planner::Goal::Custom(&goal),
        6,
        20,
    );
    assert!(report.passed(), "{report:#?}");
    assert!(report.checks.iter().any(|c| c.name == "goal_consistent"));

    // A goal that already holds at the start is inconsistent.
    let trivial = format!("{NEW_TASK}\n\ndef goal(g0, g):\n    return True\n");
    let goal =
        codegraph_planner::GoalCheck::compile(&trivial, "t.py", PlannerLimits::default()).unwrap();
    let report = verify(
        &mut planner,
        &pnp_g0(),
        codegraph_planner::Goal::Custom(&goal),
        3,
        20,
    );
    assert_eq!(failed(&report), ["goal_consistent"]);
    // A goal of the wrong type is reported in words.
    let wrong = format!("{NEW_TASK}\n\ndef goal(g0, g):\n    return 'yes'\n");
    let goal =
        codegraph_planner::GoalCheck::compile(&wrong, "w.py", PlannerLimits::default()).unwrap();
    let err = goal.holds(&pnp_g0(), &pnp_g0()).unwrap_err();
    assert!(
        err.to_string().contains("must return a bool, not str"),
        "{err}"
    );
}

#[test]
fn a_planner_that_never_returns_fails_every_check_it_leaves_unproven() {
    let report = check(
        "def policy(graph):\n    while True:\n        pass\n",
        &pnp_g0(),
        TaskFamily::PickPlaceTwice,
    );
    assert_eq!(
        failed(&report),
        [
            "relevant_ids_exist",
            "subtasks_executable",
            "terminates",
            "goal_reached",
            "no_repeated_subtask",
            "recovers_from_failures",
            "deterministic"
        ]
    );
    let ids = &report.checks[0];
    assert!(
        ids.detail.contains("not proven") && ids.detail.contains("time limit"),
        "{}",
        ids.detail
    );
}
