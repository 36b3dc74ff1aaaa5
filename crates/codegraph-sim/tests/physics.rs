//! The realistic world's physics (issue 16): a grasp needs the TCP within the grasp tolerance,
//! and a release is corrected by at most the release tolerance; the ideal world snaps.

mod common;
use common::object;

use codegraph_sim::{Action, Colour, GripperCommand, Shape, Sim, SimConfig, Support, TaskKind};
use glam::Vec3;

/// Drives the TCP to `to` with the gripper as given (at most 60 ticks).
fn go(sim: &mut Sim, to: Vec3, gripper: GripperCommand) {
    for _ in 0..60 {
        sim.step(&Action {
            tcp_target: to,
            yaw: 0.0,
            gripper,
        });
        if sim.proprio().tcp_position.distance(to) < 0.002 {
            break;
        }
    }
    sim.step(&Action {
        tcp_target: to,
        yaw: 0.0,
        gripper,
    });
}

/// Grasps the cube at `(x, y)` from `off_m` beside its centre, carries it over the cup with an
/// error of `miss_m` along x, releases it, and returns where the cube came to rest.
fn drop_into_cup(config: SimConfig, grasp_off_m: f32, miss_m: f32) -> (Option<usize>, Support) {
    let cube = object(Colour::Red, Shape::cube(), 0.6, -0.1);
    let cup = object(Colour::Blue, Shape::cup(), 0.6, 0.15);
    let mut sim = Sim::with_objects(TaskKind::PlaceAndStack, vec![cube, cup], 0, config)
        .unwrap_or_else(|e| panic!("{e}"));
    let grasp = Vec3::new(0.6 + grasp_off_m, -0.1, 0.035);
    go(&mut sim, grasp + Vec3::Z * 0.2, GripperCommand::Open);
    go(&mut sim, grasp, GripperCommand::Open);
    go(&mut sim, grasp, GripperCommand::Close);
    let held = sim.held();
    go(&mut sim, grasp + Vec3::Z * 0.25, GripperCommand::Close);
    let over = Vec3::new(0.6 + miss_m - grasp_off_m, 0.15, 0.2);
    go(&mut sim, over, GripperCommand::Close);
    go(&mut sim, over, GripperCommand::Open);
    (held, sim.objects()[0].support)
}

#[test]
fn a_grasp_needs_the_tcp_within_the_tolerance() {
    let realistic = SimConfig {
        grasp_failure: 0.0,
        placement_noise_m: 0.0,
        ..SimConfig::realistic()
    };
    assert_eq!(drop_into_cup(realistic.clone(), 0.01, 0.0).0, Some(0));
    assert_eq!(
        drop_into_cup(realistic, 0.02, 0.0).0,
        None,
        "2 cm off grasps nothing"
    );
    assert_eq!(drop_into_cup(SimConfig::default(), 0.02, 0.0).0, Some(0));
}

#[test]
fn a_release_is_corrected_only_within_the_tolerance() {
    let realistic = SimConfig {
        grasp_failure: 0.0,
        placement_noise_m: 0.0,
        ..SimConfig::realistic()
    };
    // The cube (footprint radius 2.8 cm) clears the cup's walls within ~1.1 cm of its centre,
    // is guided in up to 1.5 cm more, and beyond that hits the rim and falls off outside.
    for (miss, inside) in [(0.0, true), (0.02, true), (0.035, false)] {
        let (held, support) = drop_into_cup(realistic.clone(), 0.0, miss);
        assert_eq!(held, Some(0));
        assert_eq!(
            support == Support::In(1),
            inside,
            "a miss of {miss} m ended {support:?}"
        );
        if !inside {
            assert_eq!(support, Support::Table);
        }
    }
    // The ideal world drops anything released over the cup into it.
    assert_eq!(
        drop_into_cup(SimConfig::default(), 0.0, 0.035).1,
        Support::In(1)
    );
}

/// Stacks a green cup onto a blue cup holding a red cube, releasing it `miss_m` off the blue
/// cup's centre along x; returns where the green cup came to rest.
fn stack_on_a_filled_cup(miss_m: f32) -> Support {
    let realistic = SimConfig {
        grasp_failure: 0.0,
        placement_noise_m: 0.0,
        ..SimConfig::realistic()
    };
    let bottom = object(Colour::Blue, Shape::cup(), 0.6, 0.15);
    let mut cube = object(Colour::Red, Shape::cube(), 0.6, 0.15);
    cube.position.z = 0.006; // on the cup's floor
    cube.support = Support::In(0);
    let top = object(Colour::Green, Shape::cup(), 0.6, -0.1);
    let mut sim = Sim::with_objects(
        TaskKind::PlaceAndStack,
        vec![bottom, cube, top],
        0,
        realistic,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let grasp = Vec3::new(0.6, -0.1, 0.065);
    go(&mut sim, grasp + Vec3::Z * 0.2, GripperCommand::Open);
    go(&mut sim, grasp, GripperCommand::Open);
    go(&mut sim, grasp, GripperCommand::Close);
    assert_eq!(sim.held(), Some(2));
    let over = Vec3::new(0.6 + miss_m, 0.15, 0.25);
    go(&mut sim, over, GripperCommand::Close);
    go(&mut sim, over, GripperCommand::Open);
    sim.objects()[2].support
}

#[test]
fn a_cup_that_tips_off_a_rim_never_lands_on_what_is_inside() {
    assert_eq!(
        stack_on_a_filled_cup(0.01),
        Support::On(0),
        "balanced on the rim"
    );
    // Beyond half the radius (2.25 cm) it tips off: onto the table, not onto the cube inside
    // the cup (still under its centre at 2.6 cm, but out of reach: the cup does not fit in).
    assert_eq!(stack_on_a_filled_cup(0.026), Support::Table);
}

#[test]
fn a_look_brings_what_the_gripper_hides_to_the_middle_of_the_wrist_view_then_goes_home() {
    use codegraph_sim::{ScriptedExecutor, LOOK_PIXEL, LOOK_REACH_M, LOOK_STEP_M};
    let mut sim = Sim::new(TaskKind::SwapCupsBlackFirst, 3, SimConfig::default()).unwrap();
    let look = |sim: &mut Sim| {
        for action in ScriptedExecutor.look(Some(&sim.wrist_camera()), &sim.proprio()) {
            assert_eq!(action.gripper, GripperCommand::Open);
            sim.step(&action);
        }
        sim.proprio().tcp_position
    };
    let camera = sim.wrist_camera();
    let (w, h) = (
        camera.intrinsics.width as f32,
        camera.intrinsics.height as f32,
    );
    let hidden = camera
        .back_project_to_plane(LOOK_PIXEL[0] * w, LOOK_PIXEL[1] * h, 0.0)
        .unwrap();
    let start = sim.proprio().tcp_position;
    let first = look(&mut sim);
    let shift = (first - start).truncate().length();
    assert!(shift > 0.02 && shift <= LOOK_STEP_M + 0.01, "{shift}");
    assert!((first.z - start.z).abs() < 0.01);
    // Where the gripper hid a point of the table, the camera now sees it nearer the middle.
    let (u, _) = sim.wrist_camera().project(hidden).unwrap();
    assert!(
        (u - 0.5 * w).abs() < (LOOK_PIXEL[0] * w - 0.5 * w).abs() * 0.5,
        "{u}"
    );
    // Further the same way while within reach of the start pose, then back to it.
    let second = look(&mut sim);
    let further = (second - start).truncate();
    assert!(further.length() > shift + 0.02, "{further}");
    assert!(further.dot((first - start).truncate()) > 0.0);
    assert!(further.length() >= LOOK_REACH_M);
    let third = look(&mut sim);
    assert!((third - start).length() < 0.02, "{start} {third}");
}
