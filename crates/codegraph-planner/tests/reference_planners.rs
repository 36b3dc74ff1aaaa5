//! The reference planners in `planners/` drive their tasks to completion on hand-built graph
//! sequences, recover from failed subtasks, and never repeat a completed one.

#![allow(clippy::unwrap_used)]

mod world;

use codegraph_planner::{Planner, PlannerLimits};
use world::{obj, World, WorldExt};

fn planner(file: &str) -> Planner {
    let path = format!("{}/../../planners/{file}", env!("CARGO_MANIFEST_DIR"));
    let source = std::fs::read_to_string(&path).unwrap();
    Planner::compile(&source, file, PlannerLimits::default()).unwrap()
}

/// Runs until done (or 40 steps); `fail(i)` makes the i-th subtask have no effect.
fn drive(
    planner: &Planner,
    mut world: World,
    fail: impl Fn(usize) -> bool,
) -> (World, Vec<String>) {
    let mut subtasks = Vec::new();
    for i in 0..40 {
        let step = planner
            .step(&world.view())
            .unwrap_or_else(|e| panic!("step {i}: {e}"));
        if step.done {
            world.apply_ok(&step, false);
            return (world, subtasks);
        }
        subtasks.push(step.subtask.clone());
        world.apply_ok(&step, fail(i));
    }
    panic!("not done after 40 steps: {subtasks:#?}");
}

/// Runs up to `steps` steps (or until done), the planner shown what `seen` makes of the world
/// at each (step index, the world, which it may also change: a tracker's id swap). A subtask
/// naming an object that view shows unseen does nothing (no camera shows the arm where it is).
fn drive_seen(
    planner: &Planner,
    mut world: World,
    steps: usize,
    mut seen: impl FnMut(usize, &mut World) -> codegraph_planner::GraphView,
) -> (World, Vec<String>) {
    let mut subtasks = Vec::new();
    for i in 0..steps {
        let view = seen(i, &mut world);
        let step = planner
            .step(&view)
            .unwrap_or_else(|e| panic!("step {i}: {e}"));
        if step.done {
            break;
        }
        subtasks.push(step.subtask.clone());
        let unseen = step.relevant.iter().any(|r| {
            view.objects
                .iter()
                .any(|o| o.id == r.as_str() && !o.visible)
        });
        world.apply_ok(&step, unseen);
    }
    (world, subtasks)
}

fn pnp_world() -> World {
    World::new(
        "pick up the cube, place it on the other plate, then put it back",
        vec![
            obj("cube_1", "cube", "cube", None),
            obj("plate_1", "plate", "plate", None),
            obj("plate_2", "plate", "plate", None),
        ],
    )
    .place("cube_1", "on", "plate_2")
}

#[test]
fn pick_place_twice_goes_there_and_back() {
    let (world, subtasks) = drive(&planner("pick_place_twice.py"), pnp_world(), |_| false);
    assert_eq!(
        subtasks,
        [
            "pick up the cube",
            "put the cube on the plate",
            "pick up the cube",
            "put the cube on the plate"
        ]
    );
    assert!(world.rests("cube_1", "on", "plate_2"));
    let done: Vec<_> = world
        .task_memory
        .iter()
        .filter_map(|m| m.get("done"))
        .collect();
    assert_eq!(done, [&serde_json::json!(2)], "both moves counted, once");
}

#[test]
fn pick_place_twice_does_not_count_a_move_done_without_a_lift() {
    // After the first step, perception also shows the cube "on" the other plate (it stands
    // behind it): with no lift yet, the first move is not done. A memoryless call (the
    // markovian baseline's) has nothing to check against and goes by the present alone.
    let p = planner("pick_place_twice.py");
    let world = pnp_world();
    let first = p.step(&world.view()).unwrap();
    let false_on = codegraph_planner::EdgeView {
        src: "cube_1".into(),
        rel: "on".into(),
        dst: "plate_1".into(),
    };
    let mut view = world.view();
    view.task_memory = first.task_memory;
    view.edges.push(false_on.clone());
    let step = p.step(&view).unwrap();
    assert_eq!(step.subtask, "pick up the cube");
    assert!(!step.task_memory.iter().any(|m| m.get("done").is_some()));
    let mut view = world.view();
    view.edges.push(false_on);
    let step = p.step(&view).unwrap();
    assert!(step.task_memory.iter().any(|m| m.get("done").is_some()));
}

#[test]
fn pick_place_twice_retries_failed_subtasks() {
    let (world, subtasks) = drive(&planner("pick_place_twice.py"), pnp_world(), |i| i % 2 == 0);
    assert_eq!(subtasks.len(), 8, "{subtasks:#?}");
    assert!(world.rests("cube_1", "on", "plate_2"));
}

fn stack_world() -> World {
    let mut w = World::new(
        "put the cube into the nearest cup, then stack the other cup on it",
        vec![
            obj("cube_1", "cube", "cube", None),
            obj("cup_1", "red cup", "cup", Some("red")),
            obj("cup_2", "blue cup", "cup", Some("blue")),
        ],
    );
    w.near.push(("cube_1".into(), "cup_2".into()));
    w
}

#[test]
fn place_and_stack_uses_the_cup_that_holds_the_hidden_cube() {
    let (world, subtasks) = drive(&planner("place_and_stack.py"), stack_world(), |_| false);
    assert_eq!(
        subtasks,
        [
            "pick up the cube",
            "put the cube inside the blue cup",
            "pick up the red cup",
            "stack the red cup on the blue cup"
        ]
    );
    assert!(world.rests("cube_1", "in", "cup_2"));
    assert!(world.rests("cup_1", "on", "cup_2"));
}

#[test]
fn place_and_stack_starts_with_the_cube_while_a_cup_is_missing() {
    // The red cup is missed for the first three steps: the cube is picked and held (no error),
    // and once both cups show the task goes on as usual.
    let (world, subtasks) =
        drive_seen(&planner("place_and_stack.py"), stack_world(), 12, |i, w| {
            let mut view = w.view();
            if i < 3 {
                view.objects.retain(|o| o.id != "cup_1");
                view.edges.retain(|e| e.src != "cup_1" && e.dst != "cup_1");
            }
            view
        });
    assert_eq!(&subtasks[..3], ["pick up the cube"; 3], "{subtasks:#?}");
    assert!(world.rests("cube_1", "in", "cup_2"), "{subtasks:#?}");
    assert!(world.rests("cup_1", "on", "cup_2"), "{subtasks:#?}");
}

/// The swap ended with each cup on its `(cup, plate)` after exactly the six subtasks it takes.
fn assert_swapped_in_six(world: &World, subtasks: &[String], a: (&str, &str), b: (&str, &str)) {
    assert_eq!(subtasks.len(), 6, "{subtasks:#?}");
    assert!(
        world.rests(a.0, "on", a.1) && world.rests(b.0, "on", b.1),
        "swapped: {:?} after {subtasks:#?}",
        world.parents
    );
}

fn swap_world(instruction: &str) -> World {
    World::new(
        instruction,
        vec![
            obj("cup_1", "black cup", "cup", Some("black")),
            obj("cup_2", "blue cup", "cup", Some("blue")),
            obj("plate_1", "plate", "plate", None),
            obj("plate_2", "plate", "plate", None),
            obj("plate_3", "plate", "plate", None),
        ],
    )
    .place("cup_1", "on", "plate_1")
    .place("cup_2", "on", "plate_3")
}

#[test]
fn swap_cups_both_variants() {
    for (instruction, first) in [
        (
            "swap the black cup and the blue cup, start with the black cup",
            "black cup",
        ),
        ("swap the two cups; start with the blue cup", "blue cup"),
    ] {
        let (world, subtasks) = drive(&planner("swap_cups.py"), swap_world(instruction), |_| false);
        assert_eq!(subtasks.len(), 6, "{subtasks:#?}");
        assert_eq!(subtasks[0], format!("pick up the {first}"));
        assert!(
            world.rests("cup_1", "on", "plate_3"),
            "{instruction}: {:?}",
            world.parents
        );
        assert!(
            world.rests("cup_2", "on", "plate_1"),
            "{instruction}: {:?}",
            world.parents
        );
        let plan = world
            .task_memory
            .iter()
            .find_map(|m| m.get("swap_plan"))
            .unwrap();
        assert_eq!(plan.as_array().map(Vec::len), Some(3));
    }
}

/// The swap plan bound in `swap_world` with the black cup first: to the empty plate, the blue
/// cup onto its plate, then onto the blue cup's.
fn assert_black_first_swap_plan(step: &codegraph_planner::PlanStep) {
    let plan = step
        .task_memory
        .iter()
        .find_map(|m| m.get("swap_plan"))
        .unwrap();
    assert_eq!(
        plan,
        &serde_json::json!([
            ["cup_1", "plate_2"],
            ["cup_2", "plate_1"],
            ["cup_1", "plate_3"]
        ])
    );
}

#[test]
fn swap_cups_binds_the_plate_under_a_cup_that_also_looks_on_its_look_alike() {
    // Perception gave the blue cup two supports: its look-alike in front of it (listed first)
    // and its plate. The plate is the one the swap needs.
    let mut world = swap_world("swap the cups, start with the black cup");
    world
        .objects
        .push(obj("cup_3", "blue cup", "cup", Some("blue")));
    let mut view = world.view();
    view.edges.insert(
        0,
        codegraph_planner::EdgeView {
            src: "cup_2".into(),
            rel: "on".into(),
            dst: "cup_3".into(),
        },
    );
    let step = planner("swap_cups.py").step(&view).unwrap();
    assert_eq!(step.subtask, "pick up the black cup");
    assert_black_first_swap_plan(&step);
}

#[test]
fn swap_cups_starts_towards_the_first_cup_before_it_knows_its_plate() {
    // The black cup's plate is hidden from every camera at the start (its look-alike stands in
    // front of it): no roles yet, but its pick needs none. The arm sets off towards it, and the
    // roles are bound as soon as a step shows what it stands on.
    let p = planner("swap_cups.py");
    let world = swap_world("swap the cups, start with the black cup");
    let mut view = world.view();
    view.edges.retain(|e| e.src != "cup_1");
    let step = p.step(&view).unwrap();
    assert_eq!(step.subtask, "pick up the black cup");
    assert_eq!(step.relevant.len(), 1);
    assert_eq!(step.relevant[0].as_str(), "cup_1");
    assert!(
        !step
            .task_memory
            .iter()
            .any(|m| m.get("swap_plan").is_some()),
        "bound without the plate: {:?}",
        step.task_memory
    );
    let mut view = world.view();
    view.task_memory = step.task_memory;
    let step = p.step(&view).unwrap();
    assert_eq!(step.subtask, "pick up the black cup");
    assert_black_first_swap_plan(&step);
    // With no cup of the first colour at all there is nothing to start with: a loud error.
    let mut view = world.view();
    view.objects.retain(|o| o.id != "cup_1");
    view.edges.retain(|e| e.src != "cup_1");
    let err = p.step(&view).unwrap_err().to_string();
    assert!(err.contains("swap cups needs"), "{err}");
}

/// Drives Swap Cups (black cup first) for up to 12 steps with perception edited by `seen` (step
/// index, world, the view it gives) and checks the cups end up swapped in 6 subtasks.
fn swap_seen_through(seen: impl Fn(usize, &World, &mut codegraph_planner::GraphView)) {
    let world = swap_world("swap the cups, start with the black cup");
    let (world, subtasks) = drive_seen(&planner("swap_cups.py"), world, 12, |i, w| {
        let mut view = w.view();
        seen(i, w, &mut view);
        view
    });
    assert_swapped_in_six(
        &world,
        &subtasks,
        ("cup_1", "plate_3"),
        ("cup_2", "plate_1"),
    );
}

#[test]
fn swap_cups_remembers_the_first_cups_plate_when_the_seconds_shows_only_later() {
    // The blue cup's plate is hidden at the start (behind a look-alike): the black cup is
    // picked and staged on a free plate before any step shows it. The roles bound then must
    // use the plate the black cup started on, not the one it was staged on.
    swap_seen_through(|i, _, view| {
        if i < 2 {
            view.edges.retain(|e| e.src != "cup_2");
        }
    });
}

#[test]
fn swap_cups_takes_the_plate_next_to_a_cup_lifted_before_its_plate_showed() {
    // No step shows what the black cup stands on while it stands there (its base hidden from
    // every camera); the graph only has it next to its plate, and next to the blue cup's.
    // The arm lifts it: no later step can show its start, so the one free plate next to it
    // is taken for that (the blue cup's plate is not free).
    let near = |a: &str, b: &str| codegraph_planner::EdgeView {
        src: a.into(),
        rel: "near".into(),
        dst: b.into(),
    };
    swap_seen_through(|_, world, view| {
        if world.rests("cup_1", "on", "plate_1") {
            view.edges.retain(|e| e.src != "cup_1");
            for plate in ["plate_1", "plate_3"] {
                view.edges.push(near("cup_1", plate));
                view.edges.push(near(plate, "cup_1"));
            }
        }
    });
}

#[test]
fn swap_cups_follows_the_first_cup_to_a_new_id_on_the_buffer() {
    // Set down on the buffer, the black cup comes back as a new node (cup_9); its old node is
    // left unseen where it last was. The last transfer takes the one black cup on the buffer.
    let world = swap_world("swap the cups, start with the black cup");
    let mut renamed = false;
    let (world, subtasks) = drive_seen(&planner("swap_cups.py"), world, 12, |_, w| {
        if w.holding.is_none() && w.rests("cup_1", "on", "plate_2") {
            renamed = true;
            for o in &mut w.objects {
                if o.id == "cup_1" {
                    o.id = "cup_9".into();
                }
            }
            let rest = w.parents.remove("cup_1").unwrap();
            w.parents.insert("cup_9".into(), rest);
            w.objects
                .push(obj("cup_1", "black cup", "cup", Some("black")));
        }
        let mut view = w.view();
        for o in view
            .objects
            .iter_mut()
            .filter(|o| renamed && o.id == "cup_1")
        {
            o.visible = false;
        }
        view
    });
    assert_swapped_in_six(
        &world,
        &subtasks,
        ("cup_9", "plate_3"),
        ("cup_2", "plate_1"),
    );
}

#[test]
fn swap_cups_takes_the_cup_on_the_plate_when_its_node_drifts_onto_the_look_alike() {
    // Bound to cup_1 on plate_1; at the next step cup_1's node shows the look-alike on the
    // table (no support) and a new node, cup_9, stands on plate_1: that one is picked.
    let p = planner("swap_cups.py");
    let world = swap_world("swap the cups, start with the black cup");
    let bound = p.step(&world.view()).unwrap();
    assert_black_first_swap_plan(&bound);
    let mut view = world.view();
    view.task_memory = bound.task_memory.clone();
    view.objects
        .push(obj("cup_9", "black cup", "cup", Some("black")));
    for e in view.edges.iter_mut().filter(|e| e.src == "cup_1") {
        e.src = "cup_9".into();
    }
    let step = p.step(&view).unwrap();
    assert_eq!(step.subtask, "pick up the black cup");
    assert_eq!(step.relevant[0].as_str(), "cup_9");
    // With cup_1 still on its plate and a look-alike on the table, nothing changes.
    let mut view = world.view();
    view.task_memory = bound.task_memory;
    view.objects
        .push(obj("cup_9", "black cup", "cup", Some("black")));
    let step = p.step(&view).unwrap();
    assert_eq!(step.relevant[0].as_str(), "cup_1");
}

/// Swap Cups (black cup first) with the blue cup's base hidden from every camera while it
/// stands on `blue_on`: no step shows what it stands on until it is lifted; with `near`, the
/// graph has it next to that plate.
fn swap_with_the_blue_cups_plate_hidden(blue_on: &str, near: bool) -> (World, Vec<String>) {
    let mut world = World::new(
        "swap the cups, start with the black cup",
        vec![
            obj("cup_1", "black cup", "cup", Some("black")),
            obj("cup_2", "blue cup", "cup", Some("blue")),
            obj("plate_1", "plate", "plate", None),
            obj("plate_2", "plate", "plate", None),
            obj("plate_3", "plate", "plate", None),
        ],
    )
    .place("cup_1", "on", "plate_1")
    .place("cup_2", "on", blue_on);
    world.task_memory.clear();
    let edge = |a: &str, b: &str| codegraph_planner::EdgeView {
        src: a.into(),
        rel: "near".into(),
        dst: b.into(),
    };
    drive_seen(&planner("swap_cups.py"), world, 12, |_, w| {
        let mut view = w.view();
        if w.rests("cup_2", "on", blue_on) {
            view.edges.retain(|e| e.src != "cup_2");
            if near {
                view.edges.push(edge("cup_2", blue_on));
                view.edges.push(edge(blue_on, "cup_2"));
            }
        }
        view
    })
}

#[test]
fn swap_cups_stages_the_first_cup_off_the_plate_the_other_was_seen_next_to() {
    // The blue cup stands on plate_2, which therefore looks free, and comes first: staging
    // the black cup on the first free plate put it on the blue cup. The plate next to the
    // blue cup is avoided; once the black cup stands staged, the blue cup's plate is the one
    // left.
    let (world, subtasks) = swap_with_the_blue_cups_plate_hidden("plate_2", true);
    assert_swapped_in_six(
        &world,
        &subtasks,
        ("cup_1", "plate_2"),
        ("cup_2", "plate_1"),
    );
    let plan = world.task_memory.iter().find_map(|m| m.get("swap_plan"));
    assert_eq!(
        plan,
        Some(&serde_json::json!([
            ["cup_1", "plate_3"],
            ["cup_2", "plate_1"],
            ["cup_1", "plate_2"]
        ]))
    );
}

#[test]
fn swap_cups_binds_the_second_cups_plate_by_elimination_once_the_first_is_staged() {
    // Nothing at all tells where the blue cup stands: the black cup is staged on a free plate
    // (plate_2), and then the blue cup's must be plate_3. Before, the roles stayed unbound and
    // the black cup was picked up and staged again until the step cap.
    let (world, subtasks) = swap_with_the_blue_cups_plate_hidden("plate_3", false);
    assert_swapped_in_six(
        &world,
        &subtasks,
        ("cup_1", "plate_3"),
        ("cup_2", "plate_1"),
    );
}

/// Drives `world` (up to 20 steps) where the `nth` (0-based) `grasp` subtask closes the hand
/// on `wrong` instead (an object standing on the table); a pick with the hand full has no
/// effect. Returns the world (the hand empty) and the subtasks.
fn drive_with_a_wrong_grasp(
    planner: &Planner,
    mut world: World,
    grasp: &str,
    nth: usize,
    wrong: &str,
) -> (World, Vec<String>) {
    let (mut subtasks, mut seen) = (Vec::new(), 0);
    for _ in 0..20 {
        let step = planner.step(&world.view()).unwrap();
        if step.done {
            break;
        }
        subtasks.push(step.subtask.clone());
        if step.subtask == grasp && world.holding.is_none() {
            seen += 1;
            if seen == nth + 1 {
                world.holding = Some(wrong.into());
                continue;
            }
        }
        let hand_full = world.holding.is_some() && step.subtask.starts_with("pick up");
        world.apply_ok(&step, hand_full);
    }
    assert!(world.holding.is_none(), "{subtasks:#?}");
    (world, subtasks)
}

#[test]
fn swap_cups_sets_down_a_look_alike_grasped_after_the_first_transfer() {
    // Reaching for the blue cup, the arm closes on the black cup's look-alike (cup_9) on the
    // table; the graph sees it held. No pick can follow while the hand is full: after a few
    // steps the planner sets it down (back on the table) and the swap goes on. Before, it
    // asked for the blue cup until the step cap.
    let mut world = swap_world("swap the cups, start with the black cup");
    world
        .objects
        .push(obj("cup_9", "black cup", "cup", Some("black")));
    let (world, subtasks) = drive_with_a_wrong_grasp(
        &planner("swap_cups.py"),
        world,
        "pick up the blue cup",
        0,
        "cup_9",
    );
    assert!(
        subtasks.iter().any(|s| s == "put down the black cup"),
        "{subtasks:#?}"
    );
    assert!(
        world.rests("cup_1", "on", "plate_3") && world.rests("cup_2", "on", "plate_1"),
        "swapped: {:?} after {subtasks:#?}",
        world.parents
    );
    assert!(!world.parents.contains_key("cup_9"), "back on the table");
    assert!(subtasks.len() <= 11, "{subtasks:#?}");
}

#[test]
fn pick_place_twice_sets_down_a_look_alike_grasped_on_the_way_back() {
    let mut world = pnp_world();
    world.objects.push(obj("cube_9", "cube", "cube", None));
    let (world, subtasks) = drive_with_a_wrong_grasp(
        &planner("pick_place_twice.py"),
        world,
        "pick up the cube",
        1,
        "cube_9",
    );
    assert!(
        subtasks.iter().any(|s| s == "put down the cube"),
        "{subtasks:#?}"
    );
    assert!(
        world.rests("cube_1", "on", "plate_2"),
        "{:?}",
        world.parents
    );
    assert!(!world.parents.contains_key("cube_9"), "back on the table");
    assert!(subtasks.len() <= 9, "{subtasks:#?}");
}

#[test]
fn place_and_stack_sets_down_a_cup_grasped_instead_of_the_cube() {
    let (world, subtasks) = drive_with_a_wrong_grasp(
        &planner("place_and_stack.py"),
        stack_world(),
        "pick up the cube",
        0,
        "cup_1",
    );
    assert!(
        subtasks.iter().any(|s| s == "put down the red cup"),
        "{subtasks:#?}"
    );
    assert!(world.rests("cube_1", "in", "cup_2"), "{:?}", world.parents);
    assert!(world.rests("cup_1", "on", "cup_2"), "{:?}", world.parents);
}

#[test]
fn swap_cups_does_not_count_a_transfer_done_without_a_lift() {
    // Perception shows the black cup "on" the empty plate as well (it stands behind it): with
    // no lift yet, the first transfer is not done, and the black cup is still the one picked.
    let p = planner("swap_cups.py");
    let world = swap_world("swap the cups, start with the black cup");
    let bound = p.step(&world.view()).unwrap();
    assert_black_first_swap_plan(&bound);
    let mut view = world.view();
    view.task_memory = bound.task_memory;
    view.edges.push(codegraph_planner::EdgeView {
        src: "cup_1".into(),
        rel: "on".into(),
        dst: "plate_2".into(),
    });
    let step = p.step(&view).unwrap();
    assert_eq!(step.subtask, "pick up the black cup");
    assert!(
        !step.task_memory.iter().any(|m| m.get("done").is_some()),
        "{:?}",
        step.task_memory
    );
}

#[test]
fn swap_cups_sets_down_a_look_alike_held_when_the_swap_is_done() {
    // The cups are swapped, but the hand closed on a look-alike on the way: not done until it
    // is set down (the task ends with the hand empty).
    let mut world = swap_world("swap the cups, start with the black cup");
    world
        .objects
        .push(obj("cup_9", "blue cup", "cup", Some("blue")));
    let mut grasped_wrong = false;
    let (world, subtasks) = drive_seen(&planner("swap_cups.py"), world, 12, |_, w| {
        if w.rests("cup_1", "on", "plate_3") && w.holding.is_none() && !grasped_wrong {
            grasped_wrong = true;
            w.holding = Some("cup_9".into());
        }
        w.view()
    });
    assert_eq!(
        subtasks.last().map(String::as_str),
        Some("put down the blue cup"),
        "{subtasks:#?}"
    );
    assert!(world.holding.is_none() && world.rests("cup_2", "on", "plate_1"));
}

#[test]
fn swap_cups_keeps_holding_the_first_cup_while_no_plate_looks_free() {
    // The black cup is in the hand before any role is bound, and every plate looks taken
    // (look-alikes read "on" them): no plate to stage it on. It is held on (the pick is the
    // executor's hold) rather than set down anywhere or given up on with an error.
    let mut world = swap_world("swap the cups, start with the black cup");
    world.parents.remove("cup_1");
    world.holding = Some("cup_1".into());
    world
        .objects
        .push(obj("cup_8", "red cup", "cup", Some("red")));
    world
        .objects
        .push(obj("cup_9", "red cup", "cup", Some("red")));
    let world = world
        .place("cup_8", "on", "plate_1")
        .place("cup_9", "on", "plate_2");
    let step = planner("swap_cups.py").step(&world.view()).unwrap();
    assert_eq!(step.subtask, "pick up the black cup");
    assert_eq!(step.relevant.len(), 1);
}

#[test]
fn swap_cups_follows_the_hand_holding_a_cup_like_the_first_for_steps() {
    // Bound to cup_1; the arm lifted the black cup, but the graph calls the held one cup_9
    // while cup_1's node still shows a black cup on its plate (it drifted onto the look-alike
    // standing there). For two steps the planner waits for the names to settle; at the third
    // it follows the hand and puts the held cup on the buffer.
    let p = planner("swap_cups.py");
    let world = swap_world("swap the cups, start with the black cup");
    let mut memory = p.step(&world.view()).unwrap().task_memory;
    let mut subtasks = Vec::new();
    for _ in 0..3 {
        let mut view = world.view();
        view.task_memory = memory;
        view.objects
            .push(obj("cup_9", "black cup", "cup", Some("black")));
        view.holding = Some("cup_9".into());
        let step = p.step(&view).unwrap();
        subtasks.push((step.subtask.clone(), step.relevant.clone()));
        memory = step.task_memory;
    }
    assert_eq!(subtasks[0].0, "pick up the black cup", "{subtasks:#?}");
    assert_eq!(
        subtasks[2].0, "put the black cup on the plate",
        "{subtasks:#?}"
    );
    let ids: Vec<&str> = subtasks[2]
        .1
        .iter()
        .map(codegraph_core::ObjectId::as_str)
        .collect();
    assert_eq!(ids, ["cup_9", "plate_2"]);
}

#[test]
fn swap_cups_binds_the_first_cups_plate_by_elimination_once_it_is_staged() {
    // No step shows what the black cup stands on before it is lifted (nor a plate next to
    // it); the blue cup's plate shows. Staged on the free plate, the black cup must have come
    // from the plate that is neither. Before, the roles stayed unbound and the black cup was
    // picked up and staged again until the step cap.
    let world = World::new(
        "swap the cups, start with the black cup",
        vec![
            obj("cup_1", "black cup", "cup", Some("black")),
            obj("cup_2", "blue cup", "cup", Some("blue")),
            obj("plate_1", "plate", "plate", None),
            obj("plate_2", "plate", "plate", None),
            obj("plate_3", "plate", "plate", None),
        ],
    )
    .place("cup_1", "on", "plate_3")
    .place("cup_2", "on", "plate_2");
    let (world, subtasks) = drive_seen(&planner("swap_cups.py"), world, 12, |_, w| {
        let mut view = w.view();
        if w.rests("cup_1", "on", "plate_3") {
            view.edges.retain(|e| e.src != "cup_1");
        }
        view
    });
    assert_swapped_in_six(
        &world,
        &subtasks,
        ("cup_1", "plate_2"),
        ("cup_2", "plate_3"),
    );
}

#[test]
fn swap_cups_recovers_from_a_dropped_cup() {
    // The third subtask (pick the second cup) fails twice: re-issued, no completed step repeated.
    let (world, subtasks) = drive(
        &planner("swap_cups.py"),
        swap_world("swap the cups, start with the black cup"),
        |i| i == 2 || i == 3,
    );
    assert_eq!(subtasks.len(), 8, "{subtasks:#?}");
    assert!(world.rests("cup_1", "on", "plate_3") && world.rests("cup_2", "on", "plate_1"));
}

#[test]
fn pick_place_twice_is_not_done_while_the_hand_holds_the_cubes_look_alike() {
    // Back on its start plate, as far as the graph knows, while the hand holds a cube just like
    // it: one of the two is a look-alike the tracker swapped ids with. The task ends with the
    // cube on that plate and the hand empty: the held one goes there before "done".
    let p = planner("pick_place_twice.py");
    let (mut world, subtasks) = drive(&p, pnp_world(), |_| false);
    assert_eq!(subtasks.len(), 4, "{subtasks:#?}");
    world.objects.push(obj("cube_2", "cube", "cube", None));
    world.holding = Some("cube_2".into());
    let step = p.step(&world.view()).unwrap();
    assert!(!step.done, "done while holding a cube: {step:?}");
    assert_eq!(step.subtask, "put the cube on the plate");
    assert_eq!(step.relevant, ["cube_2".into(), "plate_2".into()]);
    // Set down (beside it, or the graph's cube there was the look-alike): the hand is empty.
    world.holding = None;
    let mut view = world.view();
    view.task_memory = step.task_memory;
    assert!(p.step(&view).unwrap().done);
}

#[test]
fn the_present_only_fallback_picks_a_plate_by_the_seed_not_by_order() {
    // The cube in the hand and no memory of where it came from (the markovian baseline):
    // either plate is as likely to be right, so the seed picks, not the sorted order.
    let p = planner("pick_place_twice.py");
    let mut world = pnp_world();
    world.parents.remove("cube_1");
    world.holding = Some("cube_1".into());
    let mut targets = std::collections::BTreeSet::new();
    for seed in 0..4 {
        let mut view = world.view();
        view.seed = seed;
        let step = p.step(&view).unwrap();
        assert!(
            step.subtask.starts_with("put the cube on the"),
            "{}",
            step.subtask
        );
        targets.insert(step.relevant[1].clone());
    }
    assert_eq!(
        targets.len(),
        2,
        "both plates are chosen over seeds: {targets:?}"
    );
}

/// Drives `world` for up to 12 steps; while the hand holds `carried`, the node of `plate` goes
/// stale (unseen where it was) and the plate comes back as a new node, `plate_9`, just like it
/// (as a tracker that lost it makes one) or, with `colour`, named that colour (its own, where
/// the old node's was misread). A put onto a plate no view shows does nothing ([`drive_seen`]).
fn drive_with_a_plate_renamed(
    planner: &Planner,
    world: World,
    carried: &str,
    plate: &str,
    after_steps: usize,
    colour: Option<&str>,
) -> (World, Vec<String>) {
    let renamed = |w: &World| w.objects.iter().any(|o| o.id == "plate_9");
    drive_seen(planner, world, 12, |i, w| {
        if i >= after_steps && w.holding.as_deref() == Some(carried) && !renamed(w) {
            let mut new = w.objects.iter().find(|o| o.id == plate).unwrap().clone();
            new.id = "plate_9".into();
            if let Some(c) = colour {
                new.name = format!("{c} plate");
                new.attrs.insert("color".into(), c.into());
            }
            w.objects.push(new);
            for parent in w.parents.values_mut() {
                if parent.1 == plate {
                    parent.1 = "plate_9".into();
                }
            }
        }
        let mut view = w.view();
        for o in view
            .objects
            .iter_mut()
            .filter(|o| o.id == plate && renamed(w))
        {
            o.visible = false;
        }
        view
    })
}

fn coloured_plates(world: World) -> World {
    let mut world = world;
    for (o, colour) in world
        .objects
        .iter_mut()
        .filter(|o| o.cls == "plate")
        .zip(["green", "pink", "white"])
    {
        o.name = format!("{colour} plate");
        o.attrs.insert("color".into(), colour.into());
    }
    world
}

#[test]
fn swap_cups_follows_a_destination_plate_to_a_new_node() {
    // Carrying the black cup on its last transfer, to the blue cup's plate (plate_3), that
    // plate's node goes stale and a new one (plate_9) takes it: after two steps of waiting
    // over a plate no view shows, the cup goes onto the one plate just like it.
    let world = coloured_plates(swap_world("swap the cups, start with the black cup"));
    let (world, subtasks) =
        drive_with_a_plate_renamed(&planner("swap_cups.py"), world, "cup_1", "plate_3", 4, None);
    assert_eq!(subtasks.len(), 7, "{subtasks:#?}");
    assert_eq!(subtasks[6], subtasks[5], "{subtasks:#?}");
    assert!(
        world.rests("cup_1", "on", "plate_9"),
        "{:?} after {subtasks:#?}",
        world.parents
    );
    assert!(world.rests("cup_2", "on", "plate_1"), "{:?}", world.parents);
}

#[test]
fn swap_cups_follows_a_destination_plate_to_a_new_node_of_another_colour() {
    // As above, but the new node has another colour (the old one's was misread): after twice
    // the wait, the one free plate the plan does not use is it.
    let world = coloured_plates(swap_world("swap the cups, start with the black cup"));
    let (world, subtasks) = drive_with_a_plate_renamed(
        &planner("swap_cups.py"),
        world,
        "cup_1",
        "plate_3",
        4,
        Some("red"),
    );
    assert_eq!(subtasks.len(), 9, "{subtasks:#?}");
    assert_eq!(
        subtasks[8], "put the black cup on the red plate",
        "{subtasks:#?}"
    );
    assert!(
        world.rests("cup_1", "on", "plate_9"),
        "{:?} after {subtasks:#?}",
        world.parents
    );
    assert!(world.rests("cup_2", "on", "plate_1"), "{:?}", world.parents);
}
