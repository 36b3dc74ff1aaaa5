//! What a planner sees of the graph (BRIEF 3.2): ids, names, classes, attributes, visibility,
//! edges, the held object and task memory; no masks. Serializable, so the worker subprocess
//! receives exactly this.

use codegraph_core::SemanticGraph;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One object as the planner sees it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObjView {
    /// Stable id.
    pub id: String,
    /// Name, e.g. `black cup`.
    pub name: String,
    /// Class, e.g. `cup`.
    pub cls: String,
    /// Attributes.
    pub attrs: BTreeMap<String, String>,
    /// Seen now.
    pub visible: bool,
    /// The last step at which the graph showed it held (`None`: never).
    #[serde(default)]
    pub held_at: Option<u64>,
    /// Steps in a row it has been held up to now (0 when not held now).
    #[serde(default)]
    pub held_for: u32,
}

impl ObjView {
    /// An object seen now and never held.
    pub fn new(id: &str, name: &str, cls: &str, attrs: BTreeMap<String, String>) -> Self {
        Self {
            id: id.to_owned(),
            name: name.to_owned(),
            cls: cls.to_owned(),
            attrs,
            visible: true,
            held_at: None,
            held_for: 0,
        }
    }
}

/// One edge as the planner sees it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EdgeView {
    /// Subject id.
    pub src: String,
    /// `in`, `on` or `near`.
    pub rel: String,
    /// Object id.
    pub dst: String,
}

/// The planner's input for one call.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraphView {
    /// Replanning step.
    pub step: u64,
    /// Task instruction.
    pub instruction: String,
    /// Objects.
    pub objects: Vec<ObjView>,
    /// Edges.
    pub edges: Vec<EdgeView>,
    /// Held object id.
    pub holding: Option<String>,
    /// The planner's memory going into this call.
    pub task_memory: Vec<serde_json::Value>,
    /// A per-episode seed for symmetric tie-breaks (the sandbox has no randomness): eval's
    /// episode seed, else 0.
    #[serde(default)]
    pub seed: u64,
    /// Earlier graphs, oldest first (eval's `history` baseline: the last few rebuilt graphs,
    /// one per step; empty otherwise).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub history: Vec<PastGraph>,
}

/// An earlier graph as the `history` baseline's planner sees it: no task memory, ids of its own
/// (a graph rebuilt from one observation does not know which node was which before).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PastGraph {
    /// Replanning step it was seen at.
    pub step: u64,
    /// Objects.
    pub objects: Vec<ObjView>,
    /// Edges.
    pub edges: Vec<EdgeView>,
    /// Held object id.
    pub holding: Option<String>,
}

impl PastGraph {
    /// What a planner keeps of a view in its history.
    pub fn of(view: &GraphView) -> Self {
        Self {
            step: view.step,
            objects: view.objects.clone(),
            edges: view.edges.clone(),
            holding: view.holding.clone(),
        }
    }
}

impl GraphView {
    /// The planner view of a graph (task memory included).
    pub fn of(graph: &SemanticGraph) -> Self {
        Self {
            step: graph.step.0,
            instruction: graph.instruction.clone(),
            objects: graph
                .nodes()
                .iter()
                .map(|n| {
                    let held_now = graph.robot().holding.as_ref() == Some(&n.id);
                    ObjView {
                        id: n.id.to_string(),
                        name: n.name.clone(),
                        cls: n.class.clone(),
                        attrs: n.attributes.clone(),
                        visible: n.visible,
                        held_at: n.held.map(|h| h.last_step.0),
                        held_for: n.held.filter(|_| held_now).map_or(0, |h| h.steps),
                    }
                })
                .collect(),
            edges: graph
                .edges()
                .iter()
                .map(|e| EdgeView {
                    src: e.src.to_string(),
                    rel: e.rel.to_string(),
                    dst: e.dst.to_string(),
                })
                .collect(),
            holding: graph.robot().holding.as_ref().map(ToString::to_string),
            task_memory: graph.task_memory.clone(),
            seed: 0,
            history: Vec::new(),
        }
    }

    /// Whether an object has this id.
    pub fn contains(&self, id: &str) -> bool {
        self.objects.iter().any(|o| o.id == id)
    }
}
