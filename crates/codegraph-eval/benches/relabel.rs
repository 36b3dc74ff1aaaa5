//! `cargo bench -p codegraph-eval --bench relabel`: training-data throughput in frames per
//! second (divan's items/s) on a recorded simulator dataset (2 Pick-and-Place Twice episodes,
//! two 320x240 views, 10 fps, ids recorded): `relabel` from the recorded ids (decode both AV1
//! videos, serve's transform per frame, planner every 10 frames, masked re-encode, parquet), and
//! `sim record` itself. Compare the items/s with the dataset's 10 fps: above is faster than real
//! time. Needs ffmpeg with libsvtav1/libdav1d (else it says so and measures nothing).

#![allow(missing_docs, clippy::unwrap_used)]

use codegraph_eval::{record_episode, sim_dataset_info, EpisodeConfig, Method};
use codegraph_lerobot::{CodebaseVersion, DatasetWriter, Ffmpeg};
use codegraph_relabel::{relabel, GripperRule, RelabelConfig, Shard};
use codegraph_serve::ServeConfig;
use codegraph_tasks::TaskKind;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn main() {
    if Ffmpeg::detect().is_err() {
        eprintln!("skipped: ffmpeg with libsvtav1 and libdav1d is not installed");
        return;
    }
    divan::main();
}

const EPISODES: u64 = 2;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "codegraph-bench-relabel-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn record(out: &Path) -> u64 {
    let base = EpisodeConfig::new(TaskKind::PickPlaceTwice, 0, Method::CodeGraph);
    let info = sim_dataset_info(
        CodebaseVersion::V2_1,
        base.sim.width as usize,
        base.sim.height as usize,
        true,
    );
    let mut w = DatasetWriter::create(out, info).unwrap();
    let (mut index, mut seed) = (0, 0);
    while index < EPISODES {
        let mut c = base.clone();
        c.seed = seed;
        seed += 1;
        if record_episode(&c, &mut w, index, true).unwrap().success {
            index += 1;
        }
    }
    w.finish().unwrap().total_frames
}

fn recorded() -> &'static (PathBuf, u64) {
    static DATA: OnceLock<(PathBuf, u64)> = OnceLock::new();
    DATA.get_or_init(|| {
        let dir = scratch("input");
        let frames = record(&dir);
        (dir, frames)
    })
}

fn config(input: &Path, output: &Path) -> RelabelConfig {
    RelabelConfig {
        input: input.to_owned(),
        output: output.to_owned(),
        serve: ServeConfig::new(codegraph_eval::reference_planners(), None),
        cameras: None,
        segmentation_key: Some("observation.ids".into()),
        horizon: 10,
        shard: Shard::default(),
        gripper: GripperRule::Grasping {
            closed: 7,
            width: 6,
            min_width: 0.005,
        },
        interrupted: std::sync::Arc::default(),
    }
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn relabel_from_ids(bencher: divan::Bencher) {
    let (input, frames) = recorded();
    bencher
        .counter(divan::counter::ItemsCount::new(*frames))
        .bench(|| {
            let out = scratch("out");
            relabel(&config(input, &out), &mut |_| {}).unwrap();
            let _ = std::fs::remove_dir_all(&out);
        });
}

#[divan::bench(sample_count = 3, sample_size = 1)]
fn sim_record(bencher: divan::Bencher) {
    let (_, frames) = recorded();
    bencher
        .counter(divan::counter::ItemsCount::new(*frames))
        .bench(|| {
            let out = scratch("rec");
            record(&out);
            let _ = std::fs::remove_dir_all(&out);
        });
}
