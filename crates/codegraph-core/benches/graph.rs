//! `cargo bench -p codegraph-core --bench graph`: reading a large `codegraph.graph/v1` document
//! (nodes without groundings, so the cost is the graph's own bookkeeping: the id index, edge
//! and holding checks), 1k and 40k nodes. Reading must grow linearly with the node count.

#![allow(missing_docs)]

use codegraph_core::{Edge, Node, Relation, SemanticGraph, ViewId};

fn main() {
    divan::main();
}

fn document(n: usize) -> String {
    let mut g = SemanticGraph::new("sort the blocks", vec![ViewId::new("shoulder")]);
    for i in 0..n {
        g.add_node(Node::new(format!("block_{i}"), "block", "block"))
            .unwrap_or_else(|e| panic!("{e}"));
    }
    let edges = (1..n)
        .step_by(2)
        .map(|i| {
            Edge::new(
                format!("block_{i}"),
                Relation::On,
                format!("block_{}", i - 1),
            )
        })
        .collect();
    g.set_edges(edges).unwrap_or_else(|e| panic!("{e}"));
    g.to_json().unwrap_or_else(|e| panic!("{e}"))
}

#[divan::bench(args = [1_000, 40_000], sample_count = 10)]
fn read_graph_json(bencher: divan::Bencher, n: usize) {
    let text = document(n);
    bencher.bench(|| SemanticGraph::from_json(&text).unwrap_or_else(|e| panic!("{e}")));
}
