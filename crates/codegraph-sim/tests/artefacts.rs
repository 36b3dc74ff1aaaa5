//! The scripted executor on raw (unmasked) renders must not be fooled by the scene itself:
//! the void, the robot and a bigger object of the same colour are no target.

mod common;
use common::object;

use codegraph_sim::{
    Colour, ExecutorView, ObjectRef, ScriptedExecutor, Shape, Sim, SimConfig, SimObject, Support,
    TaskKind, OBJECT_ID_BASE, WRIST_AGREE_M, WRIST_SERVO_RADIUS_M,
};
use glam::Vec3;

/// Where the executor finds `colour class` from both views (not reaching for it).
fn locate(objects: &[SimObject], colour: Colour, class: &str) -> Option<Vec3> {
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
    assert_eq!(locate(&scene, Colour::Black, "cup"), None);
    assert_eq!(locate(&scene, Colour::White, "plate"), None);
    assert_eq!(locate(&scene, Colour::White, "cup"), None);
}

#[test]
fn a_big_red_bowl_is_no_red_cube() {
    let cube = Vec3::new(0.5, -0.12, 0.0);
    let scene = vec![
        object(Colour::Red, Shape::bowl(), 0.62, 0.12),
        object(Colour::Red, Shape::cube(), cube.x, cube.y),
    ];
    let found = locate(&scene, Colour::Red, "cube").unwrap_or_else(|| panic!("no red cube"));
    assert!(
        found.truncate().distance(cube.truncate()) < 0.03,
        "the red cube is at {cube:?}, the executor went to {found:?}"
    );
}

/// What one view shows the executor: the raw render, or only some of the scene's objects
/// (indices into it), as a clutter-free prompt does.
#[derive(Clone, Copy)]
enum Shown<'a> {
    Raw,
    Only(&'a [usize]),
}

/// Where the executor finds `colour class` with the arm at home (TCP at 0.6, 0, 0.42), from
/// the shoulder view and, if given, the wrist view, each showing what `Shown` says; with
/// `reaching`, as when reaching for it to grasp it. Also the TCP.
fn locate_shown(
    objects: Vec<SimObject>,
    (colour, class): (Colour, &str),
    shoulder: Shown<'_>,
    wrist: Option<Shown<'_>>,
    reaching: bool,
) -> (Option<Vec3>, Vec3) {
    let sim = Sim::with_objects(TaskKind::PickPlaceTwice, objects, 0, SimConfig::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let obs = sim.observe();
    let tcp = sim.proprio().tcp_position;
    let show = |frame: &codegraph_sim::Frame, shown: Shown<'_>| match shown {
        Shown::Raw => frame.rgb.clone(),
        Shown::Only(keep) => {
            let ids: Vec<u32> = keep.iter().map(|&i| OBJECT_ID_BASE + i as u32).collect();
            common::masked(frame, &ids)
        }
    };
    let shoulder_rgb = show(&obs.shoulder, shoulder);
    let wrist_rgb = wrist.map(|w| show(&obs.wrist, w));
    let shoulder = ExecutorView {
        rgb: &shoulder_rgb,
        camera: obs.shoulder_camera,
    };
    let wrist = wrist_rgb.as_deref().map(|rgb| ExecutorView {
        rgb,
        camera: obs.wrist_camera,
    });
    let target = ObjectRef {
        colour: Some(colour),
        class: class.to_owned(),
    };
    let found = ScriptedExecutor
        .locate(&shoulder, wrist.as_ref(), &target, reaching.then_some(tcp))
        .unwrap_or_else(|e| panic!("{e}"));
    (found, tcp)
}

/// [`locate_shown`] on the raw renders: from the shoulder alone, from both views, and from
/// both when reaching.
fn locate_reaching(objects: &[SimObject], colour: Colour, class: &str) -> [Option<Vec3>; 3] {
    let at = |wrist, reaching| {
        locate_shown(
            objects.to_vec(),
            (colour, class),
            Shown::Raw,
            wrist,
            reaching,
        )
        .0
    };
    [
        at(None, false),
        at(Some(Shown::Raw), false),
        at(Some(Shown::Raw), true),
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
    let [shoulder, both, reaching] = locate_reaching(&scene, Colour::Blue, "cup");
    let error =
        |p: Option<Vec3>| p.map_or(f32::INFINITY, |p| p.truncate().distance(cup.truncate()));
    // Not reaching (as for a destination), the wrist's sighting is averaged in when it agrees:
    // 2.25 cm off since a tall destination's estimate takes its base's front edge into
    // account (3.6 cm from the shoulder alone), still more than reaching's bound below.
    assert!(
        error(shoulder) > 0.025 && error(both) > 0.02,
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

/// Where the executor, reaching from home for `colour class`, finds it in the shoulder view
/// alone, showing only the objects at `keep` (indices into `objects`; `None`: the raw render).
fn reach_in_shoulder(
    objects: Vec<SimObject>,
    colour: Colour,
    class: &str,
    keep: Option<&[usize]>,
) -> Option<Vec3> {
    let shown = keep.map_or(Shown::Raw, Shown::Only);
    locate_shown(objects, (colour, class), shown, None, true).0
}

#[test]
fn what_a_cube_stands_on_places_it_in_the_oblique_view() {
    // A red cube on a green plate, and one on the table. The shoulder camera looks down at
    // about 30 degrees: a centimetre of unknown support height is ~2 cm along the view.
    let (on_plate, on_table) = (Vec3::new(0.62, 0.05, 0.0), Vec3::new(0.55, -0.15, 0.0));
    let plate = Shape::plate();
    let mut cube = object(Colour::Red, Shape::cube(), on_plate.x, on_plate.y);
    cube.position.z = plate.height();
    cube.support = Support::On(0);
    let raised = vec![object(Colour::Green, plate, on_plate.x, on_plate.y), cube];
    let error = |p: Option<Vec3>, at: Vec3| {
        p.map_or(f32::INFINITY, |p| p.truncate().distance(at.truncate()))
    };
    let with_plate = error(
        reach_in_shoulder(raised.clone(), Colour::Red, "cube", Some(&[0, 1])),
        on_plate,
    );
    let alone = error(
        reach_in_shoulder(raised, Colour::Red, "cube", Some(&[1])),
        on_plate,
    );
    assert!(
        with_plate < 0.006 && alone > 0.01,
        "on a plate: {with_plate} m seen with it, {alone} m with it masked out (support unknown)"
    );
    let table = vec![object(Colour::Red, Shape::cube(), on_table.x, on_table.y)];
    let raw = error(
        reach_in_shoulder(table, Colour::Red, "cube", None),
        on_table,
    );
    assert!(raw < 0.006, "on the table, seen with it: {raw} m");
}

#[test]
fn reaching_for_a_cup_half_hidden_from_the_shoulder_its_rim_places_it() {
    // A blue cup on a white plate, its lower half hidden from the shoulder camera by a pink
    // cup in front (masked out, as for the clutter-free prompt "pick up the blue cup"):
    // reaching for it from the shoulder view alone, the rim's far side places it; the
    // centroid of what is left of it (as for a destination) does not.
    let cup = Vec3::new(0.62, 0.03, 0.0);
    let plate = Shape::plate();
    let mut blue = object(Colour::Blue, Shape::cup(), cup.x, cup.y);
    blue.position.z = plate.height();
    blue.support = Support::On(0);
    let scene = vec![
        object(Colour::White, plate, cup.x, cup.y),
        blue,
        object(Colour::Pink, Shape::cup(), cup.x - 0.05, cup.y - 0.07),
    ];
    // The same masked shoulder image both times: only the rim rule differs.
    let shown = Shown::Only(&[0, 1]);
    let (not_reaching, _) = locate_shown(scene.clone(), (Colour::Blue, "cup"), shown, None, false);
    let reaching = reach_in_shoulder(scene, Colour::Blue, "cup", Some(&[0, 1]));
    let error =
        |p: Option<Vec3>| p.map_or(f32::INFINITY, |p| p.truncate().distance(cup.truncate()));
    assert!(
        error(not_reaching) > 0.025 && error(reaching) < 0.015,
        "centroid {} m, rim {} m",
        error(not_reaching),
        error(reaching)
    );
}

#[test]
fn a_wrist_sighting_far_from_the_shoulders_is_another_object() {
    // Two identical red cubes: the task's, far from the arm, and one right under it. The
    // graph shows the shoulder view the task's cube and the (moving) wrist view the other, as
    // when it grounds the target on the wrong one of identical objects: reaching, the arm
    // must not servo onto the one under it.
    let (task, under) = (Vec3::new(0.55, -0.25, 0.0), Vec3::new(0.61, 0.02, 0.0));
    let scene = vec![
        object(Colour::Red, Shape::cube(), task.x, task.y),
        object(Colour::Red, Shape::cube(), under.x, under.y),
    ];
    let (found, tcp) = locate_shown(
        scene,
        (Colour::Red, "cube"),
        Shown::Only(&[0]),
        Some(Shown::Only(&[1])),
        true,
    );
    assert!(
        tcp.truncate().distance(under.truncate()) < WRIST_SERVO_RADIUS_M,
        "the other cube must be within the wrist's servo radius of the TCP for this test"
    );
    assert!(task.distance(under) > WRIST_AGREE_M);
    let found = found.unwrap_or_else(|| panic!("no red cube found"));
    assert!(
        found.truncate().distance(task.truncate()) < 0.02,
        "reaching went to {found:?}, the task's cube is at {task:?}"
    );
}

#[test]
fn a_cup_carried_over_a_cup_is_aimed_at_its_middle() {
    // Stacking: a green cup carried 13 cm above the rim of a blue cup on the table, where the
    // executor decides to descend and let go (the prompt shows both, the table is masked
    // out). A cup let go more than half its radius (2.25 cm) off the middle of another tips
    // off it, and grasp offset and placement noise add up to 2 cm more. The blue cup's
    // centroid alone put it 2.2 cm off at (0.62, 0.1); the mean with its base's front edge
    // 1.5 cm.
    for at in [Vec3::new(0.62, 0.1, 0.0), Vec3::new(0.55, -0.2, 0.0)] {
        let mut held = object(Colour::Green, Shape::cup(), at.x, at.y);
        held.position.z = Shape::cup().height() + 0.012 + 0.12;
        let scene = vec![object(Colour::Blue, Shape::cup(), at.x, at.y), held];
        let (found, _) = locate_shown(
            scene,
            (Colour::Blue, "cup"),
            Shown::Only(&[0, 1]),
            None,
            false,
        );
        let error = found.map_or(f32::INFINITY, |p| p.truncate().distance(at.truncate()));
        assert!(error < 0.018, "the blue cup at {at:?} is {error} m off");
    }
}
