//! The scripted executor on raw (unmasked) renders must not be fooled by the scene itself:
//! the void, the robot and a bigger object of the same colour are no target.

mod common;
use common::object;

use codegraph_sim::{
    Colour, ExecutorView, ObjectRef, ScriptedExecutor, Shape, Sim, SimConfig, SimObject, TaskKind,
};
use glam::Vec3;

/// Where the executor finds `colour class` from both views (not reaching for it).
fn locate(objects: Vec<SimObject>, colour: Colour, class: &str) -> Option<Vec3> {
    let [_, both, _] = locate_reaching(objects, colour, class);
    both
}

#[test]
fn the_void_and_the_robot_are_no_black_or_white_object() {
    // Nothing black or white on the table: the executor finds nothing, rather than the void
    // above the table (once a 24,000-pixel "black cup") or the arm's links ("white").
    let scene = vec![
        object(Colour::Blue, Shape::cup(), 0.62, 0.1),
        object(Colour::Pink, Shape::plate(), 0.55, -0.15),
    ];
    assert_eq!(locate(scene.clone(), Colour::Black, "cup"), None);
    assert_eq!(locate(scene.clone(), Colour::White, "plate"), None);
    assert_eq!(locate(scene, Colour::White, "cup"), None);
}

#[test]
fn a_big_red_bowl_is_no_red_cube() {
    let cube = Vec3::new(0.5, -0.12, 0.0);
    let scene = vec![
        object(Colour::Red, Shape::bowl(), 0.62, 0.12),
        object(Colour::Red, Shape::cube(), cube.x, cube.y),
    ];
    let found = locate(scene, Colour::Red, "cube").unwrap_or_else(|| panic!("no red cube"));
    assert!(
        found.truncate().distance(cube.truncate()) < 0.03,
        "the red cube is at {cube:?}, the executor went to {found:?}"
    );
}

/// Where the executor finds `colour class` with the arm at home (TCP at 0.6, 0, 0.42), from
/// both views and, with `reaching`, as when reaching for it to grasp it.
fn locate_reaching(objects: Vec<SimObject>, colour: Colour, class: &str) -> [Option<Vec3>; 3] {
    let sim = Sim::with_objects(TaskKind::PickPlaceTwice, objects, 0, SimConfig::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let obs = sim.observe();
    let tcp = sim.proprio().tcp_position;
    let shoulder = ExecutorView {
        rgb: &obs.shoulder.rgb,
        camera: obs.shoulder_camera,
    };
    let wrist = ExecutorView {
        rgb: &obs.wrist.rgb,
        camera: obs.wrist_camera,
    };
    let target = ObjectRef {
        colour: Some(colour),
        class: class.to_owned(),
    };
    let at = |wrist: Option<&ExecutorView<'_>>, reaching| {
        ScriptedExecutor
            .locate(&shoulder, wrist, &target, reaching)
            .unwrap_or_else(|e| panic!("{e}"))
    };
    [
        at(None, None),
        at(Some(&wrist), None),
        at(Some(&wrist), Some(tcp)),
    ]
}

#[test]
fn reaching_for_a_cup_the_shoulder_sees_in_part_the_wrist_view_decides() {
    // A blue cup under the arm, half hidden from the shoulder camera (at -0.2, -0.8) by a
    // pink cup in front of it.
    let cup = Vec3::new(0.62, 0.03, 0.0);
    let scene = vec![
        object(Colour::Blue, Shape::cup(), cup.x, cup.y),
        object(Colour::Pink, Shape::cup(), cup.x - 0.05, cup.y - 0.07),
    ];
    let [shoulder, both, reaching] = locate_reaching(scene, Colour::Blue, "cup");
    let error =
        |p: Option<Vec3>| p.map_or(f32::INFINITY, |p| p.truncate().distance(cup.truncate()));
    assert!(
        error(shoulder) > 0.025 && error(both) > 0.025,
        "the scene hides part of the cup from the shoulder: {} m, with the wrist {} m",
        error(shoulder),
        error(both)
    );
    assert!(
        error(reaching) < 0.015,
        "reaching, the wrist view decides: {} m",
        error(reaching)
    );
}
