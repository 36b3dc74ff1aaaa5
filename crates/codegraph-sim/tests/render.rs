//! Rendering: contents of a cup are hidden from the shoulder camera, frames are deterministic
//! (golden checksums), and each task's first frame matches its PNG snapshot
//! (`UPDATE_SNAPSHOTS=1` rewrites them).

#![allow(clippy::unwrap_used)]

mod common;

use codegraph_sim::{Shape, Sim, SimConfig, Support, TaskKind, OBJECT_ID_BASE};
use std::path::PathBuf;

#[test]
fn a_cube_inside_a_cup_has_no_pixels_in_the_shoulder_view() {
    for seed in 0..10 {
        let (sim, _) =
            common::solve_steps(TaskKind::PlaceAndStack, seed, SimConfig::default(), 2).unwrap();
        let cube = sim
            .objects()
            .iter()
            .position(|o| matches!(o.shape, Shape::Cube { .. }))
            .unwrap();
        assert!(
            matches!(sim.objects()[cube].support, Support::In(_)),
            "seed {seed}"
        );
        let obs = sim.observe();
        assert_eq!(
            obs.shoulder.pixel_count(OBJECT_ID_BASE + cube as u32),
            0,
            "seed {seed}: cube visible from the shoulder"
        );
    }
}

fn fnv(bytes: impl Iterator<Item = u8>) -> u64 {
    codegraph_core::fnv1a64(&bytes.collect::<Vec<u8>>())
}

#[test]
fn rendering_is_deterministic() {
    let render = || {
        let sim = Sim::new(
            TaskKind::SwapCupsBlackFirst,
            3,
            SimConfig {
                clutter: 4,
                ..SimConfig::default()
            },
        )
        .unwrap();
        let obs = sim.observe();
        let ids = obs
            .shoulder
            .ids
            .iter()
            .chain(&obs.wrist.ids)
            .flat_map(|i| i.to_le_bytes());
        fnv(obs
            .shoulder
            .rgb
            .iter()
            .chain(&obs.wrist.rgb)
            .copied()
            .chain(ids))
    };
    let first = render();
    assert_eq!(first, render());
    // Golden value: a change here means the renderer, the layout or the cameras changed.
    assert_eq!(
        format!("{first:016x}"),
        GOLDEN_CHECKSUM,
        "rendering changed; update GOLDEN_CHECKSUM if intended"
    );
}

const GOLDEN_CHECKSUM: &str = "be0adf9771b15f45";

#[test]
fn first_frames_match_their_png_snapshots() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots");
    let update = std::env::var_os("UPDATE_SNAPSHOTS").is_some();
    for task in [
        TaskKind::PickPlaceTwice,
        TaskKind::PlaceAndStack,
        TaskKind::SwapCupsBlueFirst,
    ] {
        let sim = Sim::new(
            task,
            0,
            SimConfig {
                clutter: 3,
                ..SimConfig::default()
            },
        )
        .unwrap();
        let obs = sim.observe();
        for (view, frame) in [("shoulder", &obs.shoulder), ("wrist", &obs.wrist)] {
            let png = frame.rgb_png().unwrap();
            let path = dir.join(format!("{}_seed0_{view}.png", task.name()));
            if update {
                std::fs::create_dir_all(&dir).unwrap();
                std::fs::write(&path, &png).unwrap();
            }
            let golden = std::fs::read(&path).unwrap_or_else(|e| {
                panic!("{}: {e} (run with UPDATE_SNAPSHOTS=1)", path.display())
            });
            assert!(golden == png, "{} differs from the render", path.display());
        }
    }
}
