//! The seeded layouts of the three tasks: their objects (the same at every clutter level), then
//! the clutter ([`crate::clutter`]).

use crate::clutter::{add_distractors, DistractorKind};
use crate::rng::Rng;
use crate::scene::{free_spot, Colour, Shape, SimObject, Support, TaskKind, WORKSPACE};
use glam::Vec3;

/// Seeded layout of a task with `clutter` distractors of every kind (interleaved).
pub fn layout(task: TaskKind, seed: u64, clutter: usize) -> Vec<SimObject> {
    layout_with(task, seed, clutter, None)
}

/// Seeded layout of a task with `clutter` distractors of `kind` (`None`: every kind,
/// interleaved; see [`crate::DistractorKind`]). The task objects are the same at every clutter
/// level and kind.
pub fn layout_with(
    task: TaskKind,
    seed: u64,
    clutter: usize,
    kind: Option<DistractorKind>,
) -> Vec<SimObject> {
    let mut rng = Rng::new(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ task as u64);
    let mut objects: Vec<SimObject> = Vec::new();
    let mut placed: Vec<(Vec3, f32)> = Vec::new();
    let put = |objects: &mut Vec<SimObject>, placed: &mut Vec<(Vec3, f32)>, o: SimObject| {
        placed.push((o.position, o.shape.footprint_radius()));
        objects.push(o);
        objects.len() - 1
    };
    let plate_colours = {
        let mut c = vec![Colour::Yellow, Colour::Green, Colour::Pink, Colour::White];
        for i in (1..c.len()).rev() {
            c.swap(i, rng.below(i + 1));
        }
        c
    };
    match task {
        TaskKind::PickPlaceTwice => {
            let mut plates = Vec::new();
            for colour in plate_colours.iter().take(2) {
                let p = free_spot(&mut rng, &placed, 0.085, WORKSPACE);
                plates.push(put(
                    &mut objects,
                    &mut placed,
                    SimObject::new(*colour, Shape::plate(), p, true),
                ));
            }
            let start = plates[rng.below(2)];
            let base = objects[start].position
                + Vec3::new(rng.range(-0.02, 0.02), rng.range(-0.02, 0.02), 0.015);
            let mut cube = SimObject::new(Colour::Red, Shape::cube(), base, true);
            cube.support = Support::On(start);
            cube.yaw = rng.range(-0.4, 0.4);
            objects.push(cube);
        }
        TaskKind::PlaceAndStack => {
            let side = if rng.unit() < 0.5 { 1.0 } else { -1.0 };
            let (x_a, x_b) = (rng.range(0.50, 0.78), rng.range(0.50, 0.78));
            let (y_a, y_b) = (rng.range(0.20, 0.32), rng.range(0.20, 0.32));
            let a = put(
                &mut objects,
                &mut placed,
                SimObject::new(
                    Colour::Blue,
                    Shape::cup(),
                    Vec3::new(x_a, y_a * side, 0.0),
                    true,
                ),
            );
            let b = put(
                &mut objects,
                &mut placed,
                SimObject::new(
                    Colour::Green,
                    Shape::cup(),
                    Vec3::new(x_b, -y_b * side, 0.0),
                    true,
                ),
            );
            let near = if rng.unit() < 0.5 { a } else { b };
            // On the side facing the over-shoulder camera (-y, -x), so the cup does not hide it.
            let angle = rng.range(3.4, 5.4);
            let d = rng.range(0.10, 0.13);
            let mut p = objects[near].position + Vec3::new(angle.cos() * d, angle.sin() * d, 0.0);
            p.x = p.x.clamp(WORKSPACE.0[0], WORKSPACE.0[1]);
            let mut cube = SimObject::new(Colour::Red, Shape::cube(), p, true);
            cube.yaw = rng.range(-0.4, 0.4);
            put(&mut objects, &mut placed, cube);
        }
        TaskKind::SwapCupsBlackFirst | TaskKind::SwapCupsBlueFirst => {
            let mut plates = Vec::new();
            let ys = [-0.27, 0.0, 0.27];
            for (k, colour) in plate_colours.iter().take(3).enumerate() {
                let p = Vec3::new(rng.range(0.54, 0.76), ys[k] + rng.range(-0.04, 0.04), 0.0);
                plates.push(put(
                    &mut objects,
                    &mut placed,
                    SimObject::new(*colour, Shape::plate(), p, true),
                ));
            }
            let empty = rng.below(3);
            let with_cups: Vec<usize> = (0..3).filter(|&k| k != empty).collect();
            let (first, second) = if rng.unit() < 0.5 {
                (with_cups[0], with_cups[1])
            } else {
                (with_cups[1], with_cups[0])
            };
            for (plate, colour) in [
                (plates[first], Colour::Black),
                (plates[second], Colour::Blue),
            ] {
                let mut cup = SimObject::new(
                    colour,
                    Shape::cup(),
                    objects[plate].position + Vec3::Z * 0.015,
                    true,
                );
                cup.support = Support::On(plate);
                objects.push(cup);
            }
        }
    }
    // Clutter draws from its own stream, so the task objects never depend on it.
    let mut clutter_rng =
        Rng::new(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xC1u64 ^ task as u64);
    add_distractors(&mut objects, task, kind, clutter.min(16), &mut clutter_rng);
    objects
}
