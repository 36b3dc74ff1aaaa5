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

const GOLDEN_CHECKSUM: &str = "08594f4616e63f89";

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

#[test]
fn depth_and_the_camera_model_put_pixels_back_on_the_objects() {
    // Every object pixel, unprojected with the z-buffer and the reported camera, lands within
    // a few millimetres of that object's body; the table's pixels land on z = 0.
    let sim = Sim::new(TaskKind::PlaceAndStack, 5, SimConfig::default()).unwrap();
    let obs = sim.observe();
    for (frame, camera) in [
        (&obs.shoulder, obs.shoulder_camera),
        (&obs.wrist, obs.wrist_camera),
    ] {
        let model = camera.model();
        model.validate().unwrap();
        let mut checked = 0;
        for (i, (&id, &d)) in frame.ids.iter().zip(&frame.depth_m).enumerate().step_by(7) {
            let (x, y) = (i as u32 % frame.width, i as u32 / frame.width);
            let p = model.unproject(f64::from(x) + 0.5, f64::from(y) + 0.5, f64::from(d));
            if id == codegraph_sim::TABLE_ID {
                assert!(p[2].abs() < 2e-3, "table pixel ({x}, {y}) at z {}", p[2]);
                checked += 1;
            } else if let Some(o) = id
                .checked_sub(OBJECT_ID_BASE)
                .and_then(|i| sim.objects().get(i as usize))
            {
                let r = f64::from(o.shape.footprint_radius()) + 2e-3;
                let dx = p[0] - f64::from(o.position.x);
                let dy = p[1] - f64::from(o.position.y);
                assert!(dx.hypot(dy) <= r, "{}: {p:?} outside its footprint", o.name);
                let z0 = f64::from(o.position.z) - 2e-3;
                assert!(
                    p[2] >= z0 && p[2] <= f64::from(o.top_z()) + 2e-3,
                    "{}: z {}",
                    o.name,
                    p[2]
                );
                checked += 1;
            }
        }
        assert!(checked > 1000, "{checked}");
    }
}
