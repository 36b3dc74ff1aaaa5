//! Shared test helpers: masking by ground-truth ids and the ground-truth subtask sequences.

#![allow(dead_code, clippy::unwrap_used)]

use codegraph_sim::{
    progress, ExecutorView, Frame, ScriptedExecutor, Shape, Sim, SimConfig, Support, TaskKind,
    OBJECT_ID_BASE,
};

/// A task object on the table at `(x, y)`, named `colour class`.
pub(crate) fn object(
    colour: codegraph_sim::Colour,
    shape: Shape,
    x: f32,
    y: f32,
) -> codegraph_sim::SimObject {
    codegraph_sim::SimObject {
        name: format!("{} {}", colour.word(), shape.class()),
        colour,
        shape,
        position: glam::Vec3::new(x, y, 0.0),
        yaw: 0.0,
        support: Support::Table,
        task_object: true,
    }
}

/// The frame's RGB with everything but `keep` (instance ids) blacked out.
pub(crate) fn masked(frame: &Frame, keep: &[u32]) -> Vec<u8> {
    let mut rgb = frame.rgb.clone();
    for (i, id) in frame.ids.iter().enumerate() {
        if !keep.contains(id) {
            rgb[3 * i..3 * i + 3].fill(0);
        }
    }
    rgb
}

/// `(subtask, relevant objects, done predicate)` in order.
pub(crate) type Goal = (String, Vec<usize>, Box<dyn Fn(&Sim) -> bool>);

pub(crate) fn ground_truth(sim: &Sim) -> Vec<Goal> {
    let o = sim.initial_objects();
    let name = |i: usize| o[i].name.clone();
    let idx = |f: &dyn Fn(&codegraph_sim::SimObject) -> bool| {
        o.iter().position(|x| x.task_object && f(x)).unwrap()
    };
    let pick = |i: usize| -> Goal {
        (
            format!("pick up the {}", name(i)),
            vec![i],
            Box::new(move |s: &Sim| s.held() == Some(i)),
        )
    };
    let put = |i: usize, j: usize, verb: &str| -> Goal {
        let support = if verb == "inside" {
            Support::In(j)
        } else {
            Support::On(j)
        };
        let text = match verb {
            "stack" => format!("stack the {} on the {}", name(i), name(j)),
            "inside" => format!("put the {} inside the {}", name(i), name(j)),
            _ => format!("put the {} on the {}", name(i), name(j)),
        };
        (
            text,
            vec![i, j],
            Box::new(move |s: &Sim| s.held().is_none() && s.objects()[i].support == support),
        )
    };
    match sim.task() {
        TaskKind::PickPlaceTwice => {
            let cube = idx(&|x| matches!(x.shape, Shape::Cube { .. }));
            let Support::On(home) = o[cube].support else {
                panic!()
            };
            let other = (0..o.len())
                .find(|&i| i != home && matches!(o[i].shape, Shape::Plate { .. }))
                .unwrap();
            vec![
                pick(cube),
                put(cube, other, "on"),
                pick(cube),
                put(cube, home, "on"),
            ]
        }
        TaskKind::PlaceAndStack => {
            let cube = idx(&|x| matches!(x.shape, Shape::Cube { .. }));
            let mut cups: Vec<usize> = (0..o.len())
                .filter(|&i| o[i].task_object && matches!(o[i].shape, Shape::Cup { .. }))
                .collect();
            cups.sort_by(|&a, &b| {
                let d = |i: usize| o[i].position.distance(o[cube].position);
                d(a).total_cmp(&d(b))
            });
            vec![
                pick(cube),
                put(cube, cups[0], "inside"),
                pick(cups[1]),
                put(cups[1], cups[0], "stack"),
            ]
        }
        TaskKind::SwapCupsBlackFirst | TaskKind::SwapCupsBlueFirst => {
            let black = idx(&|x| x.name == "black cup");
            let blue = idx(&|x| x.name == "blue cup");
            let (first, second) = if sim.task() == TaskKind::SwapCupsBlackFirst {
                (black, blue)
            } else {
                (blue, black)
            };
            let (Support::On(pf), Support::On(ps)) = (o[first].support, o[second].support) else {
                panic!()
            };
            let buffer = (0..o.len())
                .find(|&i| i != pf && i != ps && matches!(o[i].shape, Shape::Plate { .. }))
                .unwrap();
            vec![
                pick(first),
                put(first, buffer, "on"),
                pick(second),
                put(second, pf, "on"),
                pick(first),
                put(first, ps, "on"),
            ]
        }
    }
}

/// One chunk of the scripted executor on `subtask`, both views masked to the ids in `keep`.
pub(crate) fn act(sim: &mut Sim, subtask: &str, keep: &[u32]) {
    let obs = sim.observe();
    let (s, w) = (masked(&obs.shoulder, keep), masked(&obs.wrist, keep));
    let shoulder = ExecutorView {
        rgb: &s,
        camera: obs.shoulder_camera,
    };
    let wrist = ExecutorView {
        rgb: &w,
        camera: obs.wrist_camera,
    };
    for action in ScriptedExecutor
        .act(subtask, &shoulder, Some(&wrist), &obs.proprio)
        .unwrap()
    {
        sim.step(&action);
    }
}

/// Runs the ground-truth sequence; returns the number of chunks used, or the failing subtask.
pub(crate) fn solve(task: TaskKind, seed: u64, config: SimConfig) -> Result<usize, String> {
    solve_steps(task, seed, config, usize::MAX).map(|(_, chunks)| chunks)
}

/// Runs the first `steps` ground-truth subtasks; returns the simulator and the chunks used.
pub(crate) fn solve_steps(
    task: TaskKind,
    seed: u64,
    config: SimConfig,
    steps: usize,
) -> Result<(Sim, usize), String> {
    let mut sim = Sim::new(task, seed, config).unwrap();
    let mut chunks = 0;
    let goals = ground_truth(&sim);
    let all = steps >= goals.len();
    for (subtask, relevant, done) in goals.into_iter().take(steps) {
        let keep: Vec<u32> = relevant
            .iter()
            .map(|&i| OBJECT_ID_BASE + i as u32)
            .collect();
        let mut tries = 0;
        while !done(&sim) {
            tries += 1;
            if tries > 6 {
                return Err(format!(
                    "{} seed {seed}: `{subtask}` not achieved",
                    task.name()
                ));
            }
            act(&mut sim, &subtask, &keep);
            chunks += 1;
        }
    }
    let p = progress(&sim);
    if all && !(p.milestone && p.success) {
        return Err(format!(
            "{} seed {seed}: sequence done but progress {p:?}",
            task.name()
        ));
    }
    Ok((sim, chunks))
}
