//! A scene written as `tools/libero/render_scenes.py` writes one, read back and scored.

#![allow(clippy::unwrap_used)]

use super::*;
use codegraph_core::{encode_png, PngColour};
use codegraph_test_support::TempDir;
use std::path::Path;

const W: u32 = 40;
const H: u32 = 30;

/// Instances: 1 a plate (wide, flat), 2 a cup standing on it, 3 a box far to the right.
fn ids() -> Vec<u32> {
    let mut ids = vec![0u32; (W * H) as usize];
    let mut fill = |id: u32, (x0, y0, x1, y1): (u32, u32, u32, u32)| {
        for y in y0..y1 {
            for x in x0..x1 {
                ids[(y * W + x) as usize] = id;
            }
        }
    };
    fill(1, (5, 16, 30, 26));
    fill(2, (12, 4, 22, 22));
    fill(3, (33, 10, 38, 20));
    ids
}

fn depth_png(mm: &[u16]) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, W, H);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(png::BitDepth::Sixteen);
    let data: Vec<u8> = mm.iter().flat_map(|s| s.to_be_bytes()).collect();
    let mut writer = encoder.write_header().unwrap();
    writer.write_image_data(&data).unwrap();
    writer.finish().unwrap();
    bytes
}

/// A side camera at (-1, 0, 0.5) looking along +x (OpenCV axes).
fn camera() -> serde_json::Value {
    serde_json::json!({
        "intrinsics": {"width": W, "height": H, "fx": 40.0, "fy": 40.0, "cx": 20.0, "cy": 15.0},
        "world_from_camera": [[0.0, 0.0, 1.0, -1.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.5], [0.0, 0.0, 0.0, 1.0]]
    })
}

fn scene_json() -> serde_json::Value {
    serde_json::json!({
        "version": 1, "suite": "test_suite", "task_index": 0, "task": "T", "init_state": 0,
        "variant": "initial", "language": "put the cup on the plate", "gripper_instance": null,
        "objects": [
            {"instance": 1, "name": "plate_1", "label": "plate", "fixture": false, "seen": true,
             "aabb_m": [[0.4, -0.1, 0.0], [0.6, 0.1, 0.02]]},
            {"instance": 2, "name": "red_cup_1", "label": "red cup", "fixture": false, "seen": true,
             "aabb_m": [[0.45, -0.03, 0.02], [0.55, 0.03, 0.12]]},
            {"instance": 3, "name": "box_1", "label": "box", "fixture": false, "seen": true,
             "aabb_m": [[0.9, 0.3, 0.0], [1.0, 0.4, 0.1]]}
        ],
        "views": [{"name": "agentview", "wrist": false, "rgb": "agentview_rgb.png",
                   "ids": "agentview_ids.png", "depth_mm": "agentview_depth.png", "camera": camera()}],
        "relations": [{"src": "red_cup_1", "rel": "on", "dst": "plate_1"}],
        "ambiguous": [], "unevaluated": []
    })
}

fn write_scene(dir: &Path, json: &serde_json::Value, ids: &[u32]) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("scene.json"), json.to_string()).unwrap();
    let rgb = vec![128u8; (W * H * 3) as usize];
    std::fs::write(
        dir.join("agentview_rgb.png"),
        encode_png(W, H, PngColour::Rgb, &rgb).unwrap(),
    )
    .unwrap();
    let id_rgb: Vec<u8> = ids
        .iter()
        .flat_map(|&i| [i as u8, (i >> 8) as u8, (i >> 16) as u8])
        .collect();
    std::fs::write(
        dir.join("agentview_ids.png"),
        encode_png(W, H, PngColour::Rgb, &id_rgb).unwrap(),
    )
    .unwrap();
    std::fs::write(
        dir.join("agentview_depth.png"),
        depth_png(&vec![1500u16; (W * H) as usize]),
    )
    .unwrap();
}

#[test]
fn a_written_scene_is_read_back_and_its_true_edge_found() {
    let tmp = TempDir::new("external-scene");
    write_scene(&tmp.join("s0"), &scene_json(), &ids());
    let scenes = load_scenes(tmp.path()).unwrap();
    assert_eq!(scenes.len(), 1);
    let view = &scenes[0].views[0];
    assert_eq!(view.masks.keys().copied().collect::<Vec<_>>(), [1, 2, 3]);
    assert!((view.depth_m[0] - 1.5).abs() < 1e-6);
    let report = run_external_benchmark(&scenes, &RelationConfig::default(), 0).unwrap();
    assert_eq!(
        (report.scenes, report.objects, report.true_edges),
        (1, 3, 1)
    );
    let masks = report
        .conditions
        .iter()
        .find(|c| c.geometry == GeometryLevel::None && !c.noisy)
        .unwrap();
    assert_eq!(
        masks.on.true_positives,
        1,
        "{}",
        external_bench_table(&report)
    );
    assert_eq!(masks.on.false_positives + masks.inside.false_positives, 0);
    for c in &report.conditions {
        let truth = c.on.true_positives
            + c.on.false_negatives
            + c.inside.true_positives
            + c.inside.false_negatives;
        assert_eq!(truth, 1);
    }
    let pictures = tmp.join("pictures");
    let n = write_pictures(&scenes, &report, &pictures).unwrap();
    assert_eq!(n, report.disagreements.len());
    assert!(pictures.join("index.md").is_file());
}

#[test]
fn wrong_and_missed_edges_are_classed_from_the_truth_and_the_boxes() {
    let tmp = TempDir::new("external-classes");
    write_scene(&tmp.join("s0"), &scene_json(), &ids());
    let scene = load_scene(&tmp.join("s0")).unwrap();
    let seen: Vec<ObjectId> = ["plate_1", "red_cup_1", "box_1"].map(ObjectId::new).into();
    let truth = Truth::of(&scene, &seen.iter().collect());
    let edge = |a: &str, rel, b: &str| Edge {
        src: ObjectId::new(a),
        rel,
        dst: ObjectId::new(b),
    };
    let mut condition = ExternalCondition {
        geometry: GeometryLevel::None,
        noisy: false,
        on: Counts::default(),
        inside: Counts::default(),
        unseen_true_edges: 0,
        ambiguous_said: 0,
        errors: BTreeMap::new(),
        induce_us: [0, 0],
    };
    let said = [
        edge("red_cup_1", Relation::In, "plate_1"),
        edge("box_1", Relation::On, "plate_1"),
        edge("plate_1", Relation::On, "red_cup_1"),
    ];
    let wrong = truth.score(&scene, &said, &mut condition);
    let class_of = |e: &Edge, fp: bool| {
        wrong
            .iter()
            .find(|(w, f, _)| w == e && *f == fp)
            .map(|(_, _, c)| *c)
    };
    assert_eq!(class_of(&said[0], true), Some(ErrorClass::OnReadAsIn));
    assert_eq!(class_of(&said[1], true), Some(ErrorClass::Behind));
    assert_eq!(class_of(&said[2], true), Some(ErrorClass::Inverted));
    assert_eq!(
        class_of(&edge("red_cup_1", Relation::On, "plate_1"), false),
        Some(ErrorClass::OnReadAsIn)
    );
    assert_eq!(
        (
            condition.on.false_positives,
            condition.inside.false_positives,
            condition.on.false_negatives
        ),
        (2, 1, 1)
    );
    // Said on an ambiguous pair: counted apart, not as wrong.
    let mut json = scene_json();
    json["ambiguous"] = serde_json::json!([{"src": "box_1", "dst": "plate_1"}]);
    write_scene(&tmp.join("s1"), &json, &ids());
    let scene = load_scene(&tmp.join("s1")).unwrap();
    let truth = Truth::of(&scene, &seen.iter().collect());
    let before = condition.on.false_positives;
    truth.score(&scene, &said[1..2], &mut condition);
    assert_eq!(
        (condition.on.false_positives, condition.ambiguous_said),
        (before, 1)
    );
}

#[test]
fn bad_scene_files_are_refused_with_the_file_named() {
    let tmp = TempDir::new("external-bad");
    let err = |json: serde_json::Value, ids: &[u32]| {
        let dir = tmp.join("bad");
        let _ = std::fs::remove_dir_all(&dir);
        write_scene(&dir, &json, ids);
        load_scene(&dir).map(|_| ()).unwrap_err().to_string()
    };
    let mut json = scene_json();
    json["version"] = 2.into();
    assert!(err(json, &ids()).contains("version 2"));
    let mut json = scene_json();
    json["relations"][0]["dst"] = "table_1".into();
    assert!(err(json, &ids()).contains("`table_1`, no object"));
    let mut json = scene_json();
    json["views"][0]["camera"]["intrinsics"]["width"] = 41.into();
    assert!(err(json, &ids()).contains("must agree"));
    let mut json = scene_json();
    json["views"] = serde_json::json!([]);
    assert!(err(json, &ids()).contains("at least one view"));
    let mut json = scene_json();
    json["surprise"] = true.into();
    assert!(err(json, &ids()).contains("scene.json"));
    let empty = TempDir::new("external-empty");
    assert!(load_scenes(empty.path())
        .unwrap_err()
        .to_string()
        .contains("render_scenes.py"));
}
