//! `cargo bench -p codegraph-core --bench relations`
//!
//! Divan benchmarks of relation induction (2 views, 640x480, 10 objects; masks only, and with
//! depth and cameras) and of COCO RLE
//! encode/decode, then a same-run comparison against the plain-numpy implementation in
//! `bench/relations_numpy.py` (skipped with a reason when no Python with numpy is found; set
//! `CODEGRAPH_PYTHON` to choose the interpreter).

#![allow(missing_docs)]

#[path = "scene/mod.rs"]
mod scene;

use codegraph_core::{induce_relations, Mask, RelationConfig};
use std::time::Instant;

fn main() {
    divan::main();
    compare_with_numpy();
}

#[divan::bench]
fn induce_2_views_10_objects(bencher: divan::Bencher<'_, '_>) {
    let masks = scene::masks();
    let config = RelationConfig::default();
    bencher.bench_local(|| {
        let scenes = masks.scenes();
        induce_relations(divan::black_box(&scenes), true, &config)
    });
}

/// A camera 1 m above the table looking down, every pixel 1 m away.
fn down_camera_and_flat_depth() -> (codegraph_core::CameraModel, codegraph_core::DepthMap) {
    let camera = codegraph_core::CameraModel {
        intrinsics: codegraph_core::CameraIntrinsics {
            width: 640,
            height: 480,
            fx: 550.0,
            fy: 550.0,
            cx: 320.0,
            cy: 240.0,
        },
        world_from_camera: [
            [1.0, 0.0, 0.0, 0.6],
            [0.0, -1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, 1.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
    };
    let depth = codegraph_core::DepthMap::from_metres(640, 480, vec![1.0; 640 * 480])
        .unwrap_or_else(|e| panic!("{e}"));
    (camera, depth)
}

/// One mask (the shoulder view's cup) to robot-frame points.
#[divan::bench]
fn world_points_640x480(bencher: divan::Bencher<'_, '_>) {
    let mask = cup_mask();
    let (camera, depth) = down_camera_and_flat_depth();
    bencher.bench_local(|| codegraph_core::world_points(divan::black_box(&mask), &camera, &depth));
}

/// The same scene with a depth image and a camera per view (a camera 1 m above the table
/// looking down, every pixel 1 m away: the geometry is flat, the work is not): the cost of
/// the 3D path (points, hulls, height maps, fused decisions).
#[divan::bench]
fn induce_2_views_10_objects_with_depth(bencher: divan::Bencher<'_, '_>) {
    let masks = scene::masks();
    let config = RelationConfig::default();
    let (camera, depth) = down_camera_and_flat_depth();
    let geometry = codegraph_core::ViewGeometry {
        camera: Some(camera),
        depth: Some(std::sync::Arc::new(depth)),
        top_down: Some(false),
        wrist: false,
    };
    bencher.bench_local(|| {
        let mut scenes = masks.scenes();
        for s in &mut scenes {
            s.geometry = Some(&geometry);
        }
        induce_relations(divan::black_box(&scenes), true, &config)
    });
}

#[divan::bench]
fn split_instance_ids_640x480(bencher: divan::Bencher<'_, '_>) {
    let [shoulder, _] = scene::id_buffers();
    bencher.bench_local(|| Mask::split_instance_ids(divan::black_box(&shoulder), 640, 480));
}

fn cup_mask() -> Mask {
    let masks = scene::masks();
    let cup = masks.objects[0].iter().find(|(i, _)| *i == 3);
    cup.map_or_else(
        || panic!("cup_1 is in the shoulder view"),
        |(_, m)| m.clone(),
    )
}

#[divan::bench]
fn rle_encode_640x480(bencher: divan::Bencher<'_, '_>) {
    let mask = cup_mask();
    bencher.bench_local(|| divan::black_box(&mask).to_coco_rle());
}

#[divan::bench]
fn rle_decode_640x480(bencher: divan::Bencher<'_, '_>) {
    let rle = cup_mask().to_coco_rle();
    bencher.bench_local(|| Mask::from_coco_rle(divan::black_box(&rle)));
}

fn median_ms(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

fn compare_with_numpy() {
    let python = std::env::var("CODEGRAPH_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../bench/relations_numpy.py"
    );
    let dir = std::env::temp_dir().join(format!("codegraph-bench-scene-{}", std::process::id()));
    if let Err(e) = scene::write(&dir) {
        println!("numpy comparison skipped: cannot write the scene: {e}");
        return;
    }
    let runs = 30;
    let output = std::process::Command::new(&python)
        .args([script, &dir.to_string_lossy(), "--runs", &runs.to_string()])
        .output();
    let _ = std::fs::remove_dir_all(&dir);
    let output = match output {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            println!(
                "numpy comparison skipped: {python} failed: {}",
                String::from_utf8_lossy(&o.stderr)
                    .lines()
                    .last()
                    .unwrap_or("")
            );
            return;
        }
        Err(e) => {
            println!("numpy comparison skipped: cannot run {python}: {e}");
            return;
        }
    };
    let Ok(numpy) = serde_json::from_slice::<serde_json::Value>(&output.stdout) else {
        println!("numpy comparison skipped: unreadable output from {script}");
        return;
    };
    let masks = scene::masks();
    let config = RelationConfig::default();
    let mut samples = Vec::new();
    let mut result = None;
    for _ in 0..runs * 10 {
        let start = Instant::now();
        let scenes = masks.scenes();
        result = induce_relations(&scenes, true, &config).ok();
        samples.push(start.elapsed().as_secs_f64() * 1e3);
    }
    let rust_ms = median_ms(samples);
    let numpy_ms = numpy["median_ms"].as_f64().unwrap_or(f64::NAN);
    let rust_edges: Vec<[String; 3]> = result
        .iter()
        .flat_map(|r| &r.edges)
        .map(|e| [e.src.to_string(), e.rel.to_string(), e.dst.to_string()])
        .collect();
    let same = serde_json::to_value(&rust_edges).ok().as_ref() == Some(&numpy["edges"]);
    println!("\nrelation induction, 2 views x 640x480, 10 objects (medians, same run):");
    println!("  rust  {rust_ms:>9.3} ms");
    println!("  numpy {numpy_ms:>9.3} ms  ({python})");
    println!(
        "  ratio numpy/rust = {:.1}x; identical edges: {same}",
        numpy_ms / rust_ms
    );
}
