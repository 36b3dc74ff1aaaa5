//! `cargo bench -p codegraph-planner --bench planner`: one `policy(graph)` call of
//! `planners/swap_cups.py` on a 12-node graph (in process), and the same call through the
//! worker subprocess (round trip included).

#![allow(missing_docs)]

use codegraph_planner::{EdgeView, GraphView, ObjView, Planner, PlannerLimits};
use std::collections::BTreeMap;

fn main() {
    divan::main();
}

fn obj(id: &str, name: &str, cls: &str, color: Option<&str>) -> ObjView {
    let attrs: BTreeMap<String, String> = color
        .map(|c| [("color".to_owned(), c.to_owned())].into())
        .unwrap_or_default();
    ObjView::new(id, name, cls, attrs)
}

fn edge(src: &str, rel: &str, dst: &str) -> EdgeView {
    EdgeView {
        src: src.into(),
        rel: rel.into(),
        dst: dst.into(),
    }
}

/// Mid-task: the plan is bound and the first transfer is done; 12 nodes (2 cups, 3 plates and
/// 7 clutter objects that survived the relevance filter).
pub fn swap_graph() -> GraphView {
    let mut objects = vec![
        obj("cup_1", "black cup", "cup", Some("black")),
        obj("cup_2", "blue cup", "cup", Some("blue")),
        obj("plate_1", "plate", "plate", None),
        obj("plate_2", "plate", "plate", None),
        obj("plate_3", "plate", "plate", None),
    ];
    for i in 0..7 {
        objects.push(obj(&format!("block_{i}"), "block", "block", Some("red")));
    }
    GraphView {
        step: 7,
        instruction: "swap the black cup and the blue cup, start with the black cup".into(),
        objects,
        edges: vec![
            edge("cup_1", "on", "plate_3"),
            edge("cup_2", "on", "plate_2"),
            edge("block_1", "near", "plate_1"),
        ],
        holding: None,
        task_memory: vec![
            serde_json::json!({"swap_plan": [["cup_1", "plate_3"], ["cup_2", "plate_1"], ["cup_1", "plate_2"]]}),
            serde_json::json!({"done": 0}),
        ],
        seed: 0,
        history: Vec::new(),
    }
}

fn swap_planner() -> Planner {
    let source = include_str!("../../../planners/swap_cups.py");
    Planner::compile(source, "swap_cups.py", PlannerLimits::default())
        .unwrap_or_else(|e| panic!("{e}"))
}

#[divan::bench]
fn swap_cups_policy_call_12_nodes(bencher: divan::Bencher<'_, '_>) {
    let planner = swap_planner();
    let graph = swap_graph();
    bencher.bench_local(|| planner.step(divan::black_box(&graph)));
}

#[divan::bench]
fn compile_swap_cups(bencher: divan::Bencher<'_, '_>) {
    let source = include_str!("../../../planners/swap_cups.py");
    bencher.bench_local(|| {
        Planner::compile(
            divan::black_box(source),
            "swap_cups.py",
            PlannerLimits::default(),
        )
    });
}

#[divan::bench]
fn empty_policy_call_12_nodes_overhead(bencher: divan::Bencher<'_, '_>) {
    let planner = Planner::compile(
        "def policy(graph):\n    return ('done', [])\n",
        "t.py",
        PlannerLimits::default(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let graph = swap_graph();
    bencher.bench_local(|| planner.step(divan::black_box(&graph)));
}

#[divan::bench]
fn swap_cups_policy_call_12_nodes_in_worker(bencher: divan::Bencher<'_, '_>) {
    let command = codegraph_planner::WorkerCommand {
        program: env!("CARGO_BIN_EXE_codegraph-planner-worker").into(),
        args: Vec::new(),
    };
    let source = include_str!("../../../planners/swap_cups.py");
    let mut planner = codegraph_planner::WorkerPlanner::spawn(
        command,
        source,
        "swap_cups.py",
        PlannerLimits::default(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let graph = swap_graph();
    bencher.bench_local(|| planner.step(divan::black_box(&graph)));
}
