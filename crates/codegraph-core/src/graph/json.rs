//! The graph's JSON contract, `codegraph.graph/v1` (BRIEF 3.1; schema in
//! `schemas/graph.v1.schema.json`). Wire structs are kept apart from the domain types so the
//! format is explicit and validation happens in one place.

use super::{Edge, Grounding, Node, RobotState, SemanticGraph};
use crate::error::{CoreError, Result};
use crate::ids::{ObjectId, StepIndex, ViewId};
use crate::mask::{CocoRle, Mask, PixelBox, PixelPoint};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The `schema` field of every graph document this build reads and writes.
pub const GRAPH_SCHEMA: &str = "codegraph.graph/v1";

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GraphDoc {
    schema: String,
    step: StepIndex,
    instruction: String,
    views: Vec<ViewId>,
    nodes: Vec<NodeDoc>,
    edges: Vec<Edge>,
    robot: RobotState,
    task_memory: Vec<serde_json::Value>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeDoc {
    id: ObjectId,
    name: String,
    class: String,
    #[serde(default)]
    attributes: BTreeMap<String, String>,
    visible: bool,
    last_seen_step: StepIndex,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    held: Option<super::Held>,
    #[serde(default)]
    views: BTreeMap<ViewId, GroundingDoc>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GroundingDoc {
    bbox: PixelBox,
    centroid: PixelPoint,
    area: u64,
    mask_rle: CocoRle,
}

impl SemanticGraph {
    /// Serializes as `codegraph.graph/v1` JSON.
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string(&self.to_doc())?)
    }

    /// Serializes as indented `codegraph.graph/v1` JSON.
    pub fn to_json_pretty(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(&self.to_doc())?)
    }

    /// The graph as a JSON value.
    pub fn to_json_value(&self) -> Result<serde_json::Value> {
        Ok(serde_json::to_value(self.to_doc())?)
    }

    /// Parses and validates `codegraph.graph/v1` JSON.
    pub fn from_json(text: &str) -> Result<Self> {
        Self::from_doc(serde_json::from_str(text)?)
    }

    /// Parses and validates a JSON value.
    pub fn from_json_value(value: serde_json::Value) -> Result<Self> {
        Self::from_doc(serde_json::from_value(value)?)
    }

    fn to_doc(&self) -> GraphDoc {
        GraphDoc {
            schema: GRAPH_SCHEMA.to_owned(),
            step: self.step,
            instruction: self.instruction.clone(),
            views: self.views.clone(),
            nodes: self
                .nodes
                .iter()
                .map(|n| NodeDoc {
                    id: n.id.clone(),
                    name: n.name.clone(),
                    class: n.class.clone(),
                    attributes: n.attributes.clone(),
                    visible: n.visible,
                    last_seen_step: n.last_seen_step,
                    held: n.held,
                    views: n
                        .views
                        .iter()
                        .map(|(v, g)| {
                            let doc = GroundingDoc {
                                bbox: g.bbox(),
                                centroid: g.centroid(),
                                area: g.area(),
                                mask_rle: g.mask().to_coco_rle(),
                            };
                            (v.clone(), doc)
                        })
                        .collect(),
                })
                .collect(),
            edges: self.edges.clone(),
            robot: self.robot.clone(),
            task_memory: self.task_memory.clone(),
        }
    }

    fn from_doc(doc: GraphDoc) -> Result<Self> {
        if doc.schema != GRAPH_SCHEMA {
            return Err(CoreError::SchemaVersion {
                found: doc.schema,
                expected: GRAPH_SCHEMA,
            });
        }
        let mut graph = SemanticGraph::new(doc.instruction, Vec::new());
        for view in doc.views {
            if graph.views.contains(&view) {
                return Err(CoreError::InvalidGraph(format!(
                    "view `{view}` declared twice"
                )));
            }
            graph.views.push(view);
        }
        graph.step = doc.step;
        graph.task_memory = doc.task_memory;
        for node in doc.nodes {
            let mut views = BTreeMap::new();
            for (view, g) in node.views {
                let context = format!("node `{}` view `{view}`", node.id);
                let mask = Mask::from_coco_rle(&g.mask_rle)
                    .map_err(|e| CoreError::InvalidGraph(format!("{context}: {e}")))?;
                let grounding = Grounding::new(mask)
                    .map_err(|e| CoreError::InvalidGraph(format!("{context}: {e}")))?;
                if grounding.area() != g.area || grounding.bbox() != g.bbox {
                    return Err(CoreError::InvalidGraph(format!(
                        "{context}: area {} / bbox {:?} disagree with its mask (area {}, bbox {:?})",
                        g.area,
                        <[u32; 4]>::from(g.bbox),
                        grounding.area(),
                        <[u32; 4]>::from(grounding.bbox()),
                    )));
                }
                views.insert(view, grounding);
            }
            graph.add_node(Node {
                id: node.id,
                name: node.name,
                class: node.class,
                attributes: node.attributes,
                visible: node.visible,
                last_seen_step: node.last_seen_step,
                held: node.held,
                views,
            })?;
        }
        graph.set_edges(doc.edges)?;
        graph.set_robot(doc.robot)?;
        Ok(graph)
    }
}

impl Serialize for SemanticGraph {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.to_doc().serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for SemanticGraph {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let doc = GraphDoc::deserialize(deserializer)?;
        SemanticGraph::from_doc(doc).map_err(serde::de::Error::custom)
    }
}
