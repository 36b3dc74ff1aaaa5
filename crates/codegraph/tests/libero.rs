//! LIBERO as the relation rules' second test world (issue 38): `tools/libero/render_scenes.py`
//! renders a fixed set of LIBERO-90 scenes with the real LIBERO (robosuite, MuJoCo on CPU),
//! and `codegraph relations` scores them. Checked here: every scene file keeps its schema, the
//! cameras and depth agree with the objects' true boxes (a calibration written in the wrong
//! frame or a flipped image fails), the ground truth has both relations, and the benchmark's
//! report adds up and draws every disagreement.

#![allow(clippy::unwrap_used)]

use codegraph_test_support::{repo, schema, schema_errors, skip_or_fail, TempDir};
use std::path::Path;
use std::process::Command;

/// LIBERO-90 tasks with the supports LIBERO's goals use: a bowl on a plate (9), two bowls
/// stacked (16), a frying pan on a stove (18), a ketchup bottle in a basket (48).
const TASKS: &str = "9,16,18,48";

fn render(python: &str, out: &Path) {
    let status = Command::new(python)
        .arg(repo().join("tools/libero/render_scenes.py"))
        .args(["--suite", "libero_90", "--tasks", TASKS, "--size", "128"])
        .arg("--out")
        .arg(out)
        .env(
            "MUJOCO_GL",
            std::env::var("MUJOCO_GL").unwrap_or("egl".into()),
        )
        .status()
        .unwrap();
    assert!(status.success(), "render_scenes.py failed");
}

/// The median of the points the depth map puts under `mask`, in the base frame.
fn median_point(view: &codegraph_eval::LoadedView, instance: u32) -> Option<[f64; 3]> {
    let mask = view.masks.get(&instance)?;
    let (w, h) = view.size;
    let mut points: Vec<[f64; 3]> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let d = view.depth_m[(y * w + x) as usize];
            if mask.get(x, y) && d > 0.0 {
                let p = view.entry.camera.unproject(
                    f64::from(x) + 0.5,
                    f64::from(y) + 0.5,
                    f64::from(d),
                );
                points.push(p);
            }
        }
    }
    if points.is_empty() {
        return None;
    }
    let mut axis = |i: usize| {
        points.sort_by(|a, b| a[i].total_cmp(&b[i]));
        points[points.len() / 2][i]
    };
    Some([axis(0), axis(1), axis(2)])
}

#[test]
#[ignore = "needs LIBERO (CODEGRAPH_LIBERO_PYTHON: a Python with tools/libero/requirements.txt) rendering on CPU (MUJOCO_GL=egl); .ci/run installs it"]
fn libero_scenes_come_calibrated_and_the_relation_benchmark_scores_them() {
    let Some(python) = std::env::var("CODEGRAPH_LIBERO_PYTHON")
        .ok()
        .or_else(|| skip_or_fail("CODEGRAPH_LIBERO_PYTHON is unset"))
    else {
        return;
    };
    let tmp = TempDir::new("libero-scenes");
    let scenes_dir = tmp.join("scenes");
    render(&python, &scenes_dir);
    let validator = schema("relation-scene.v1.schema.json");
    let scenes = codegraph_eval::load_scenes(&scenes_dir).unwrap();
    assert!(scenes.len() >= 8, "{} scenes", scenes.len());
    let (mut checked, mut relations) = (0, std::collections::BTreeSet::new());
    for scene in &scenes {
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(scene.dir.join("scene.json")).unwrap())
                .unwrap();
        let errors = schema_errors(&validator, &json);
        assert!(errors.is_empty(), "{}: {errors:?}", scene.name());
        relations.extend(scene.file.relations.iter().map(|r| r.rel));
        for object in scene.file.objects.iter().filter(|o| !o.fixture) {
            let Some([lo, hi]) = object.aabb_m else {
                continue;
            };
            for view in &scene.views {
                let Some(mask) = view.masks.get(&object.instance).filter(|m| m.area() >= 30) else {
                    continue;
                };
                let b = mask.bbox().unwrap();
                let (w, h) = view.size;
                if b.x0 == 0 || b.y0 == 0 || b.x1 >= w || b.y1 >= h {
                    continue; // cut by the image border: its centre may lie outside
                }
                // The box's centre projects onto the object's mask box (grown by a quarter).
                let centre = [0, 1, 2].map(|i| 0.5 * (lo[i] + hi[i]));
                let (u, v) = view.entry.camera.project(centre).unwrap_or((-1e9, -1e9));
                let (gx, gy) = (0.25 * f64::from(b.width()), 0.25 * f64::from(b.height()));
                let inside = u >= f64::from(b.x0) - gx
                    && u <= f64::from(b.x1) + gx
                    && v >= f64::from(b.y0) - gy
                    && v <= f64::from(b.y1) + gy;
                assert!(
                    inside,
                    "{} {} in {}: centre projects to ({u:.1}, {v:.1}), mask box {b:?}",
                    scene.name(),
                    object.name,
                    view.entry.name
                );
                // Depth puts the object's pixels within 3 cm of its box.
                let p = median_point(view, object.instance).unwrap();
                for i in 0..3 {
                    assert!(
                        p[i] >= lo[i] - 0.03 && p[i] <= hi[i] + 0.03,
                        "{} {} in {}: depth puts it at {p:?}, its box is {lo:?}..{hi:?}",
                        scene.name(),
                        object.name,
                        view.entry.name
                    );
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 30, "only {checked} object views checked");
    assert!(
        relations.contains(&codegraph_core::Relation::On)
            && relations.contains(&codegraph_core::Relation::In),
        "the ground truth should hold both relations: {relations:?}"
    );

    let pictures = tmp.join("pictures");
    let out = Command::new(env!("CARGO_BIN_EXE_codegraph"))
        .args(["relations", "--json", "--scenes"])
        .arg(&scenes_dir)
        .arg("--pictures")
        .arg(&pictures)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let conditions = report["conditions"].as_array().unwrap();
    assert_eq!(conditions.len(), 6);
    let true_edges = report["true_edges"].as_u64().unwrap();
    assert!(true_edges > 0);
    for c in conditions {
        let n = |rel: &str, k: &str| c[rel][k].as_u64().unwrap();
        let truth = n("on", "true_positives")
            + n("on", "false_negatives")
            + n("inside", "true_positives")
            + n("inside", "false_negatives");
        assert_eq!(truth, true_edges, "{c}");
    }
    let disagreements = report["disagreements"].as_array().unwrap().len();
    let drawn = std::fs::read_dir(&pictures)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "png"))
        })
        .count();
    assert_eq!(drawn, disagreements);
    let index = std::fs::read_to_string(pictures.join("index.md")).unwrap();
    assert_eq!(index.matches("![](").count(), disagreements);
}
