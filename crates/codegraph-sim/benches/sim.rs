//! `cargo bench -p codegraph-sim --bench sim`: rendering both 320x240 views with ids (one
//! control tick's observation), one control tick of physics + IK, and a whole scripted episode
//! of each task (ground-truth subtasks, executor on masked images).

#![allow(missing_docs, clippy::unwrap_used)]

#[path = "../tests/common/mod.rs"]
mod common;

use codegraph_sim::{Action, GripperCommand, Sim, SimConfig, TaskKind};

fn main() {
    divan::main();
}

#[divan::bench]
fn render_both_views_320x240(bencher: divan::Bencher<'_, '_>) {
    let sim = Sim::new(
        TaskKind::SwapCupsBlackFirst,
        1,
        SimConfig {
            clutter: 4,
            ..SimConfig::default()
        },
    )
    .unwrap();
    bencher.bench_local(|| divan::black_box(&sim).observe());
}

#[divan::bench]
fn control_tick_ik(bencher: divan::Bencher<'_, '_>) {
    let mut sim = Sim::new(TaskKind::PickPlaceTwice, 1, SimConfig::default()).unwrap();
    let mut k = 0u32;
    bencher.bench_local(|| {
        k += 1;
        let y = if k.is_multiple_of(2) { 0.1 } else { -0.1 };
        sim.step(&Action {
            tcp_target: glam::Vec3::new(0.6, y, 0.3),
            yaw: 0.0,
            gripper: GripperCommand::Open,
        });
    });
}

#[divan::bench(args = ["pick-place-twice", "place-and-stack", "swap-cups-black"])]
fn scripted_episode(bencher: divan::Bencher<'_, '_>, task: &str) {
    let task = TaskKind::ALL
        .into_iter()
        .find(|t| t.name() == task)
        .unwrap();
    bencher.bench_local(|| common::solve(task, 0, SimConfig::default()).unwrap());
}
