#![allow(clippy::unwrap_used, missing_docs)]
use codegraph_runtime::{run_episode, EpisodeConfig, Method};
use codegraph_sim::TaskKind;
#[test]
fn debug() {
    let mut log = Vec::new();
    let r = run_episode(
        &EpisodeConfig::new(TaskKind::PlaceAndStack, 1, Method::CodeGraph),
        Some(&mut log),
        None,
    )
    .unwrap();
    for rec in r.records.iter().take(14) {
        let g = &rec.graph;
        let nodes: Vec<String> = g["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| {
                format!(
                    "{}{}",
                    n["id"].as_str().unwrap(),
                    if n["visible"].as_bool().unwrap() {
                        ""
                    } else {
                        "(hidden)"
                    }
                )
            })
            .collect();
        let edges: Vec<String> = g["edges"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["rel"] != "near")
            .map(|e| {
                format!(
                    "{} {} {}",
                    e["src"].as_str().unwrap(),
                    e["rel"].as_str().unwrap(),
                    e["dst"].as_str().unwrap()
                )
            })
            .collect();
        println!(
            "{} {:?} rel {:?} holding {} gripper {} | {:?} | {:?}",
            rec.step,
            rec.subtask,
            rec.relevant,
            g["robot"]["holding"],
            g["robot"]["gripper_closed"],
            nodes,
            edges
        );
    }
}
