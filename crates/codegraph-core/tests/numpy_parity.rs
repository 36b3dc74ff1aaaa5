//! The benchmark scene induces the relations a person would draw, and the plain-numpy port in
//! `bench/relations_numpy.py` (the benchmark's baseline) agrees edge for edge. The numpy half
//! needs a Python with numpy (`CODEGRAPH_PYTHON`, default `python3`) and is skipped, with the
//! reason printed, when there is none.

#[path = "../benches/scene/mod.rs"]
mod scene;

use codegraph_core::{induce_relations, Edge, ObjectId, Relation, RelationConfig};

fn rust_result() -> codegraph_core::SceneRelations {
    let masks = scene::masks();
    induce_relations(&masks.scenes(), true, &RelationConfig::default())
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn bench_scene_relations_are_the_intended_ones() {
    let r = rust_result();
    let e = |s: &str, rel, d: &str| Edge::new(s, rel, d);
    for edge in [
        e("cup_1", Relation::On, "plate_1"),
        e("cup_2", Relation::On, "plate_2"),
        e("cube_1", Relation::In, "cup_1"),
        e("cube_2", Relation::On, "plate_3"),
    ] {
        assert!(
            r.edges.contains(&edge),
            "missing {edge:?} in {:#?}",
            r.edges
        );
    }
    assert_eq!(r.holding, Some(ObjectId::new("block_1")));
    assert!(!r
        .edges
        .iter()
        .any(|e| e.src.as_str() == "block_1" && e.rel != Relation::Near));
    let listed: Vec<String> = r
        .edges
        .iter()
        .map(|e| format!("{} {} {}", e.src, e.rel, e.dst))
        .collect();
    let near = |a: &str, b: &str| [format!("{a} near {b}"), format!("{b} near {a}")];
    let mut expected: Vec<String> = [
        "cube_1 in cup_1",
        "cube_2 on plate_3",
        "cup_1 on plate_1",
        "cup_2 on plate_2",
    ]
    .map(String::from)
    .into_iter()
    .chain(near("block_1", "block_2"))
    .chain(near("block_1", "plate_1"))
    .chain(near("block_2", "plate_1"))
    .chain(near("bowl_1", "cube_2"))
    .chain(near("bowl_1", "cup_2"))
    .chain(near("bowl_1", "plate_2"))
    .chain(near("bowl_1", "plate_3"))
    .chain(near("cube_1", "plate_1"))
    .collect();
    expected.sort();
    let mut sorted = listed.clone();
    sorted.sort();
    assert_eq!(sorted, expected);
}

#[test]
#[ignore = "needs CODEGRAPH_PYTHON, a Python with numpy (.ci/run makes one and runs it)"]
fn numpy_port_agrees() {
    let python = std::env::var("CODEGRAPH_PYTHON").unwrap_or_else(|_| "python3".into());
    let probe = std::process::Command::new(&python)
        .args(["-c", "import numpy"])
        .output();
    assert!(
        probe.is_ok_and(|o| o.status.success()),
        "no numpy in `{python}`: set CODEGRAPH_PYTHON to a Python with numpy \
         (python3 -m venv .venv && .venv/bin/pip install -r bench/requirements.txt)"
    );
    let dir = std::env::temp_dir().join(format!("codegraph-parity-{}", std::process::id()));
    scene::write(&dir).unwrap_or_else(|e| panic!("{e}"));
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../bench/relations_numpy.py"
    );
    let out = std::process::Command::new(&python)
        .args([script, &dir.to_string_lossy(), "--runs", "1"])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let numpy: serde_json::Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}"));
    let r = rust_result();
    let edges: Vec<[String; 3]> = r
        .edges
        .iter()
        .map(|e| [e.src.to_string(), e.rel.to_string(), e.dst.to_string()])
        .collect();
    assert_eq!(serde_json::json!(edges), numpy["edges"]);
    assert_eq!(serde_json::json!(r.holding), numpy["holding"]);
}
