//! The graph JSON written by the core validates against `schemas/graph.v1.schema.json`, and
//! the schema rejects what the parser rejects for shape errors.

use codegraph_core::{Edge, Grounding, Mask, Node, PixelBox, Relation, SemanticGraph, ViewId};

fn schema() -> jsonschema::Validator {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../schemas/graph.v1.schema.json"
    );
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let schema: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    jsonschema::validator_for(&schema).unwrap_or_else(|e| panic!("{e}"))
}

fn graph() -> SemanticGraph {
    let mut g = SemanticGraph::new("put the cube in the cup", vec![ViewId::new("shoulder")]);
    let mut cube = Mask::new(32, 24).unwrap_or_else(|e| panic!("{e}"));
    cube.fill_box(PixelBox::new(4, 4, 9, 9));
    let cube = Grounding::new(cube).unwrap_or_else(|e| panic!("{e}"));
    g.add_node(Node::new("cube_1", "cube", "cube").with_grounding("shoulder", cube))
        .unwrap_or_else(|e| panic!("{e}"));
    g.add_node(Node::new("cup_1", "red cup", "cup").with_attribute("color", "red"))
        .unwrap_or_else(|e| panic!("{e}"));
    g.set_edges(vec![Edge::new("cube_1", Relation::In, "cup_1")])
        .unwrap_or_else(|e| panic!("{e}"));
    g.task_memory
        .push(serde_json::json!({"done": ["pick up the cube"]}));
    g
}

#[test]
fn written_graphs_validate() {
    let value = graph().to_json_value().unwrap_or_else(|e| panic!("{e}"));
    let validator = schema();
    let errors: Vec<String> = validator
        .iter_errors(&value)
        .map(|e| e.to_string())
        .collect();
    assert!(errors.is_empty(), "{errors:?}");
}

type Mutation = Box<dyn Fn(&mut serde_json::Value)>;

#[test]
fn schema_rejects_what_the_parser_rejects() {
    let validator = schema();
    let good = graph().to_json_value().unwrap_or_else(|e| panic!("{e}"));
    let cases: Vec<(&str, Mutation)> = vec![
        (
            "other schema",
            Box::new(|v| v["schema"] = "codegraph.graph/v0".into()),
        ),
        (
            "bad relation",
            Box::new(|v| v["edges"][0]["rel"] = "under".into()),
        ),
        (
            "extra field",
            Box::new(|v| v["nodes"][0]["extra"] = 1.into()),
        ),
        (
            "short bbox",
            Box::new(|v| v["nodes"][0]["views"]["shoulder"]["bbox"] = serde_json::json!([1, 2])),
        ),
        (
            "no robot",
            Box::new(|v| {
                v.as_object_mut().map(|o| o.remove("robot"));
            }),
        ),
    ];
    for (name, mutate) in cases {
        let mut v = good.clone();
        mutate(&mut v);
        assert!(!validator.is_valid(&v), "schema accepted: {name}");
        assert!(
            SemanticGraph::from_json_value(v).is_err(),
            "parser accepted: {name}"
        );
    }
}
