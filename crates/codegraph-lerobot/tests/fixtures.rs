//! The datasets the real lerobot wrote (`../shared/fixtures/lerobot`): read, stats recomputed
//! as lerobot computes them, videos decoded, and written back in both versions.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use codegraph_lerobot::{
    image_frames, CodebaseVersion, Column, Dataset, DatasetInfo, DatasetWriter, FeatureStats,
    Ffmpeg,
};
use codegraph_test_support::{ffmpeg_av1, shared_dir, TempDir};

fn fixture(version: &str) -> Option<Dataset> {
    let dir = shared_dir(&format!("fixtures/lerobot/{version}"))?;
    Some(Dataset::open(&dir).unwrap())
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= tol * (1.0 + y.abs()))
}

#[test]
#[ignore = "needs ../shared/fixtures/lerobot"]
fn both_fixtures_read_with_their_tasks_and_stats() {
    for version in ["v2.1", "v3.0"] {
        let Some(ds) = fixture(version) else { return };
        assert_eq!(ds.info.version, CodebaseVersion::parse(version).unwrap());
        assert_eq!(
            ds.tasks,
            vec!["pick up the red cube", "open the drawer"],
            "{version}"
        );
        assert_eq!(
            ds.episodes.iter().map(|e| e.length).collect::<Vec<_>>(),
            vec![5, 4]
        );
        let ep1 = ds.episode(1).unwrap();
        let frames = ds.read_frames(ep1).unwrap();
        let tasks = ds.frame_tasks(&frames).unwrap();
        assert_eq!(
            tasks.last().map(String::as_str),
            Some("pick up the red cube"),
            "{version}"
        );
        assert_eq!(
            tasks.first().map(String::as_str),
            Some("open the drawer"),
            "{version}"
        );
        let with_q = version == "v3.0";
        for ep in &ds.episodes {
            let frames = ds.read_frames(ep).unwrap();
            let recorded = ep.stats.as_ref().expect("recorded stats");
            for key in [
                "observation.state",
                "action",
                "timestamp",
                "frame_index",
                "index",
            ] {
                let (v, dim) = frames.get(key).and_then(Column::numeric).unwrap();
                let ours = FeatureStats::of_rows(&v, dim, with_q);
                let theirs = recorded.get(key).unwrap();
                assert_eq!(ours.count, theirs.count, "{version} {key}");
                for (name, a, b) in [
                    ("min", &ours.min, &theirs.min),
                    ("max", &ours.max, &theirs.max),
                    ("mean", &ours.mean, &theirs.mean),
                    ("std", &ours.std, &theirs.std),
                ] {
                    assert!(
                        close(a, b, 1e-5),
                        "{version} ep {} {key} {name}: {a:?} vs {b:?}",
                        ep.index
                    );
                }
                if with_q {
                    let (a, b) = (ours.quantiles.unwrap(), theirs.quantiles.clone().unwrap());
                    for (qa, qb) in a.iter().zip(&b) {
                        assert!(
                            close(qa, qb, 1e-4),
                            "{version} {key} quantiles {a:?} vs {b:?}"
                        );
                    }
                }
            }
            // The embedded PNG images give lerobot's image stats exactly.
            let wrist = image_frames(frames.get("observation.images.wrist").unwrap()).unwrap();
            let refs: Vec<&[u8]> = wrist.iter().map(|f| f.2.as_slice()).collect();
            let ours = FeatureStats::of_frames(&refs, 32, 32, with_q);
            let theirs = recorded.get("observation.images.wrist").unwrap();
            assert!(
                close(&ours.mean, &theirs.mean, 1e-6),
                "{version} wrist mean {:?} vs {:?}",
                ours.mean,
                theirs.mean
            );
            // v3.0 (RunningQuantileStats) takes the variance as E[x²] - E[x]² in float32.
            let tol = if with_q { 1e-4 } else { 1e-6 };
            assert!(
                close(&ours.std, &theirs.std, tol),
                "{version} wrist std {:?} vs {:?}",
                ours.std,
                theirs.std
            );
        }
    }
}

#[test]
#[ignore = "needs ../shared/fixtures/lerobot and ffmpeg with AV1"]
fn fixture_videos_decode_and_round_trip_through_the_writer_in_both_versions() {
    let Some(()) = ffmpeg_av1() else { return };
    let ffmpeg = Ffmpeg::detect().unwrap();
    for version in ["v2.1", "v3.0"] {
        let Some(ds) = fixture(version) else { return };
        for out_version in [CodebaseVersion::V2_1, CodebaseVersion::V3_0] {
            let tmp = TempDir::new("lerobot-roundtrip");
            let out = tmp.join("out");
            let mut features = ds.info.features.clone();
            for (_, f) in &mut features.0 {
                if f.dtype == "video" {
                    *f = codegraph_lerobot::Feature::video(
                        out_version,
                        f.shape[0],
                        f.shape[1],
                        ds.info.fps,
                    );
                }
            }
            let info = DatasetInfo::new(
                out_version,
                ds.info.fps,
                ds.info.robot_type.clone(),
                features,
            );
            let mut w = DatasetWriter::create(&out, info).unwrap();
            let mut decoded = Vec::new();
            for ep in &ds.episodes {
                let frames = ds.read_frames(ep).unwrap();
                let video = ds
                    .read_video(&ffmpeg, ep, "observation.images.front")
                    .unwrap();
                assert_eq!(video.len(), ep.length);
                assert_eq!(video[0].len(), 64 * 96 * 3);
                let mut e = w.begin(ep.index).unwrap();
                e.frame_tasks = ds.frame_tasks(&frames).unwrap();
                e.table = frames;
                for f in &video {
                    e.push_video_frame("observation.images.front", f).unwrap();
                }
                w.commit(e).unwrap();
                decoded.push(video);
            }
            w.finish().unwrap();
            let back = Dataset::open(&out).unwrap();
            assert_eq!(
                back.tasks,
                ds.tasks.iter().take(2).cloned().collect::<Vec<_>>()
            );
            for (ep, original) in back.episodes.iter().zip(&ds.episodes) {
                let a = back.read_frames(ep).unwrap();
                let b = ds.read_frames(original).unwrap();
                for key in [
                    "observation.state",
                    "action",
                    "observation.images.wrist",
                    "frame_index",
                    "index",
                ] {
                    assert_eq!(a.get(key), b.get(key), "{version} -> {out_version} {key}");
                }
                assert_eq!(back.frame_tasks(&a).unwrap(), ds.frame_tasks(&b).unwrap());
                let again = back
                    .read_video(&ffmpeg, ep, "observation.images.front")
                    .unwrap();
                // Re-encoding AV1 loses a little: mean absolute difference per channel value.
                let orig = &decoded[ep.index as usize];
                let (mut sum, mut n) = (0u64, 0u64);
                for (x, y) in again.iter().zip(orig) {
                    for (p, q) in x.iter().zip(y) {
                        sum += u64::from(p.abs_diff(*q));
                        n += 1;
                    }
                }
                let mad = sum as f64 / n as f64;
                assert!(
                    mad < 12.0,
                    "{version} -> {out_version}: re-encoded video differs by {mad} per value"
                );
            }
        }
    }
}

#[test]
#[ignore = "needs ../shared/fixtures/lerobot"]
fn aggregating_the_episodes_stats_gives_the_v3_fixtures_stats_json() {
    let Some(ds) = fixture("v3.0") else { return };
    let episodes: Vec<&codegraph_lerobot::DatasetStats> = ds
        .episodes
        .iter()
        .map(|e| e.stats.as_ref().unwrap())
        .collect();
    let ours = codegraph_lerobot::DatasetStats::aggregate(&episodes);
    let text = std::fs::read_to_string(ds.root.join("meta/stats.json")).unwrap();
    let theirs =
        codegraph_lerobot::DatasetStats::from_json(&serde_json::from_str(&text).unwrap()).unwrap();
    for (key, t) in &theirs.0 {
        let o = ours
            .get(key)
            .unwrap_or_else(|| panic!("no aggregate of {key}"));
        assert_eq!(o.count, t.count, "{key}");
        for (name, a, b) in [
            ("min", &o.min, &t.min),
            ("max", &o.max, &t.max),
            ("mean", &o.mean, &t.mean),
            ("std", &o.std, &t.std),
        ] {
            assert!(close(a, b, 1e-6), "{key} {name}: {a:?} vs {b:?}");
        }
        for (qa, qb) in o
            .quantiles
            .as_ref()
            .unwrap()
            .iter()
            .zip(t.quantiles.as_ref().unwrap())
        {
            assert!(close(qa, qb, 1e-6), "{key} quantiles: {qa:?} vs {qb:?}");
        }
    }
}
