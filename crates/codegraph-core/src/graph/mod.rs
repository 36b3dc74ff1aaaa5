//! The semantic graph `G_t = (V_t, E_t)`: task-relevant objects, their relations, the robot and
//! the planner's task memory. Invariants (unique ids, edges and `holding` naming known nodes,
//! groundings in declared views, one mask size per view) hold for every value of the type.

mod json;

pub use json::GRAPH_SCHEMA;

use crate::error::{CoreError, Result};
use crate::ids::{ObjectId, StepIndex, ViewId};
use crate::mask::{Mask, MaskSummary, PixelBox, PixelPoint};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::fmt;

/// A typed relation between two objects (`holding` lives on [`RobotState`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Relation {
    /// `src` is contained in `dst` (a cube in a cup).
    In,
    /// `src` rests on `dst` (a cup on a plate, a cup stacked on a cup).
    On,
    /// `src` and `dst` are close; emitted in both directions.
    Near,
}

impl Relation {
    /// The JSON / planner spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Relation::In => "in",
            Relation::On => "on",
            Relation::Near => "near",
        }
    }
}

impl fmt::Display for Relation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A directed edge `(src, rel, dst)`.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Edge {
    /// Subject.
    pub src: ObjectId,
    /// Relation type.
    pub rel: Relation,
    /// Object.
    pub dst: ObjectId,
}

impl fmt::Display for Edge {
    /// `src rel dst`, e.g. `cup_0 on plate_1`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {} {}",
            self.src.as_str(),
            self.rel,
            self.dst.as_str()
        )
    }
}

impl Edge {
    /// An edge from its parts.
    pub fn new(src: impl Into<ObjectId>, rel: Relation, dst: impl Into<ObjectId>) -> Self {
        Self {
            src: src.into(),
            rel,
            dst: dst.into(),
        }
    }
}

/// An object's grounding in one view: its mask plus the box, centroid and area derived from it.
#[derive(Clone, Debug, PartialEq)]
pub struct Grounding {
    mask: Mask,
    bbox: PixelBox,
    centroid: PixelPoint,
    area: u64,
}

impl Grounding {
    /// Grounds an object by a non-empty mask.
    pub fn new(mask: Mask) -> Result<Self> {
        let (Some(bbox), Some(centroid)) = (mask.bbox(), mask.centroid()) else {
            return Err(CoreError::EmptyMask(
                "a grounding needs at least one pixel".into(),
            ));
        };
        let area = mask.area();
        Ok(Self {
            mask,
            bbox,
            centroid,
            area,
        })
    }

    /// The mask.
    pub fn mask(&self) -> &Mask {
        &self.mask
    }

    /// Tight half-open bounding box.
    pub fn bbox(&self) -> PixelBox {
        self.bbox
    }

    /// Centre of mass in pixels.
    pub fn centroid(&self) -> PixelPoint {
        self.centroid
    }

    /// Pixel count.
    pub fn area(&self) -> u64 {
        self.area
    }

    /// Area, box and centroid together (cached, not recomputed from the mask).
    pub fn summary(&self) -> MaskSummary {
        MaskSummary {
            area: self.area,
            bbox: self.bbox,
            centroid: self.centroid,
        }
    }
}

/// A graph node: one task-relevant object.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    /// Stable id for the episode.
    pub id: ObjectId,
    /// Human-readable name, e.g. `black cup`.
    pub name: String,
    /// Object class, e.g. `cup`.
    pub class: String,
    /// Task-relevant attributes, e.g. `color = black`.
    pub attributes: BTreeMap<String, String>,
    /// Whether some view sees it at the current step.
    pub visible: bool,
    /// The last step at which some view saw it.
    pub last_seen_step: StepIndex,
    /// When the gripper last held it (`None`: never in this graph).
    pub held: Option<Held>,
    /// Per-view grounding (the last one seen, kept while occluded).
    pub views: BTreeMap<ViewId, Grounding>,
}

/// When the gripper held a node: state on the node, so it follows the object through id trades
/// and is frozen with the graph. Planners read it as `obj.held_at` and `obj.held_for`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Held {
    /// The last step at which the graph showed it held.
    pub last_step: StepIndex,
    /// Steps in a row it was held, ending at `last_step` (at least 1).
    pub steps: u32,
}

impl Held {
    /// The record after the graph shows the node held at `step`: the run goes on when the
    /// step before was held too, else a new run starts.
    #[must_use]
    pub fn at(previous: Option<Self>, step: StepIndex) -> Self {
        match previous {
            Some(h) if h.last_step == step => h,
            Some(h) if h.last_step.next() == step => Self {
                last_step: step,
                steps: h.steps.saturating_add(1),
            },
            _ => Self {
                last_step: step,
                steps: 1,
            },
        }
    }
}

impl Node {
    /// A visible node with no grounding yet.
    pub fn new(id: impl Into<ObjectId>, name: impl Into<String>, class: impl Into<String>) -> Self {
        Self {
            id: id.into(),
            name: name.into(),
            class: class.into(),
            attributes: BTreeMap::new(),
            visible: true,
            last_seen_step: StepIndex(0),
            held: None,
            views: BTreeMap::new(),
        }
    }

    /// Adds an attribute (builder style).
    #[must_use]
    pub fn with_attribute(mut self, key: impl Into<String>, value: impl Into<String>) -> Self {
        self.attributes.insert(key.into(), value.into());
        self
    }

    /// Adds a grounding (builder style).
    #[must_use]
    pub fn with_grounding(mut self, view: impl Into<ViewId>, grounding: Grounding) -> Self {
        self.views.insert(view.into(), grounding);
        self
    }
}

/// The robot part of the state.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RobotState {
    /// Gripper state from proprioception.
    pub gripper_closed: bool,
    /// The object the robot holds, if any.
    pub holding: Option<ObjectId>,
}

/// The semantic graph state `G_t`.
#[derive(Clone, Debug)]
pub struct SemanticGraph {
    /// Replanning step.
    pub step: StepIndex,
    /// The long-horizon task instruction.
    pub instruction: String,
    /// The planner's persistent memory (any JSON values; usually completed subtasks).
    pub task_memory: Vec<serde_json::Value>,
    views: Vec<ViewId>,
    nodes: Vec<Node>,
    edges: Vec<Edge>,
    robot: RobotState,
    /// Node id -> position in `nodes`, so lookups (and reading a large graph) are not
    /// quadratic. `node_mut` can change an id, so it marks the index stale until the next
    /// `add_node` rebuilds it; a stale index is not used.
    index: HashMap<String, usize>,
    index_stale: bool,
}

impl PartialEq for SemanticGraph {
    /// Equal state; the lookup index is not state.
    fn eq(&self, other: &Self) -> bool {
        self.step == other.step
            && self.instruction == other.instruction
            && self.task_memory == other.task_memory
            && self.views == other.views
            && self.nodes == other.nodes
            && self.edges == other.edges
            && self.robot == other.robot
    }
}

impl SemanticGraph {
    /// An empty graph over the given views.
    pub fn new(instruction: impl Into<String>, views: Vec<ViewId>) -> Self {
        Self {
            step: StepIndex(0),
            instruction: instruction.into(),
            task_memory: Vec::new(),
            views,
            nodes: Vec::new(),
            edges: Vec::new(),
            robot: RobotState::default(),
            index: HashMap::new(),
            index_stale: false,
        }
    }

    fn position(&self, id: &str) -> Option<usize> {
        if self.index_stale {
            self.nodes.iter().position(|n| n.id.as_str() == id)
        } else {
            self.index.get(id).copied()
        }
    }

    /// The declared views.
    pub fn views(&self) -> &[ViewId] {
        &self.views
    }

    /// The nodes, in insertion order.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The edges, sorted by `(src, rel, dst)`.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// The robot state.
    pub fn robot(&self) -> &RobotState {
        &self.robot
    }

    /// The node with this id.
    pub fn node(&self, id: &str) -> Option<&Node> {
        self.position(id).and_then(|i| self.nodes.get(i))
    }

    /// Mutable access to a node's fields other than its groundings' views (use
    /// [`SemanticGraph::set_grounding`] to change those).
    pub fn node_mut(&mut self, id: &str) -> Option<&mut Node> {
        let i = self.position(id)?;
        // The caller may change the id.
        self.index_stale = true;
        self.nodes.get_mut(i)
    }

    /// Whether a node has this id.
    pub fn contains(&self, id: &str) -> bool {
        self.node(id).is_some()
    }

    /// Adds a node, checking its id is new and its groundings fit the declared views.
    pub fn add_node(&mut self, node: Node) -> Result<()> {
        if self.index_stale {
            self.rebuild_index();
        }
        if node.id.as_str().is_empty() {
            return Err(CoreError::InvalidGraph("a node id is empty".into()));
        }
        if self.contains(node.id.as_str()) {
            return Err(CoreError::DuplicateObject(node.id.to_string()));
        }
        for (view, grounding) in &node.views {
            self.check_grounding(&node.id, view, grounding)?;
        }
        self.index
            .insert(node.id.as_str().to_owned(), self.nodes.len());
        self.nodes.push(node);
        Ok(())
    }

    /// Removes a node with every edge that names it (and `holding`, if it is held).
    pub fn remove_node(&mut self, id: &str) -> Option<Node> {
        let at = self.position(id)?;
        let node = self.nodes.remove(at);
        self.edges.retain(|e| e.src != node.id && e.dst != node.id);
        if self.robot.holding.as_ref() == Some(&node.id) {
            self.robot.holding = None;
        }
        self.rebuild_index();
        Some(node)
    }

    /// Swaps the ids of two nodes, in the nodes, the edges and `holding` (the two objects keep
    /// their groundings, attributes and relations; only which id names which changes). Task
    /// memory is not touched: it goes on naming the same ids. Errors if either id is unknown.
    pub fn swap_ids(&mut self, a: &ObjectId, b: &ObjectId) -> Result<()> {
        for id in [a, b] {
            if !self.contains(id.as_str()) {
                return Err(CoreError::UnknownObject {
                    id: id.to_string(),
                    context: "swap_ids".into(),
                });
            }
        }
        let other = |id: &mut ObjectId| {
            if id == a {
                id.clone_from(b);
            } else if id == b {
                id.clone_from(a);
            }
        };
        for node in &mut self.nodes {
            other(&mut node.id);
        }
        for edge in &mut self.edges {
            other(&mut edge.src);
            other(&mut edge.dst);
        }
        self.edges.sort();
        if let Some(held) = &mut self.robot.holding {
            other(held);
        }
        self.rebuild_index();
        Ok(())
    }

    fn rebuild_index(&mut self) {
        self.index = self
            .nodes
            .iter()
            .enumerate()
            .map(|(i, n)| (n.id.as_str().to_owned(), i))
            .collect();
        self.index_stale = false;
    }

    /// Sets (or replaces) a node's grounding in one view.
    pub fn set_grounding(&mut self, id: &str, view: &ViewId, grounding: Grounding) -> Result<()> {
        let object = ObjectId::new(id);
        self.check_grounding(&object, view, &grounding)?;
        let node = self.node_mut(id).ok_or_else(|| CoreError::UnknownObject {
            id: id.to_owned(),
            context: "set_grounding".into(),
        })?;
        node.views.insert(view.clone(), grounding);
        Ok(())
    }

    /// Replaces all edges, checking each names known nodes and is not a self-loop; stores them
    /// sorted and deduplicated.
    pub fn set_edges(&mut self, mut edges: Vec<Edge>) -> Result<()> {
        for edge in &edges {
            for id in [&edge.src, &edge.dst] {
                if !self.contains(id.as_str()) {
                    return Err(CoreError::UnknownObject {
                        id: id.to_string(),
                        context: format!("edge {} {} {}", edge.src, edge.rel, edge.dst),
                    });
                }
            }
            if edge.src == edge.dst {
                return Err(CoreError::InvalidGraph(format!(
                    "self-loop edge {} {} {}",
                    edge.src, edge.rel, edge.dst
                )));
            }
        }
        edges.sort();
        edges.dedup();
        self.edges = edges;
        Ok(())
    }

    /// Sets the robot state, checking `holding` names a known node.
    pub fn set_robot(&mut self, robot: RobotState) -> Result<()> {
        if let Some(id) = &robot.holding {
            if !self.contains(id.as_str()) {
                return Err(CoreError::UnknownObject {
                    id: id.to_string(),
                    context: "robot.holding".into(),
                });
            }
        }
        self.robot = robot;
        Ok(())
    }

    /// The edges leaving `id` with relation `rel`.
    pub fn edges_from<'a>(&'a self, id: &'a str, rel: Relation) -> impl Iterator<Item = &'a Edge> {
        self.edges
            .iter()
            .filter(move |e| e.src.as_str() == id && e.rel == rel)
    }

    fn check_grounding(&self, id: &ObjectId, view: &ViewId, grounding: &Grounding) -> Result<()> {
        if !self.views.contains(view) {
            return Err(CoreError::UnknownView {
                view: view.to_string(),
                context: format!("grounding of `{id}`"),
            });
        }
        let size = grounding.mask().size();
        let other = self
            .nodes
            .iter()
            .filter(|n| &n.id != id)
            .find_map(|n| n.views.get(view))
            .map(|g| g.mask().size());
        match other {
            Some(expected) if expected != size => Err(CoreError::MaskSizeMismatch {
                left_width: size.0,
                left_height: size.1,
                right_width: expected.0,
                right_height: expected.1,
            }),
            _ => Ok(()),
        }
    }
}

/// What the executor may see of `view`: the union of the relevant nodes' masks there (and of
/// `robot`, when given), `width` x `height`. Ids the graph does not ground in that view add
/// nothing.
pub fn relevant_mask(
    graph: &SemanticGraph,
    view: &ViewId,
    relevant: &[ObjectId],
    robot: Option<&Mask>,
    width: u32,
    height: u32,
) -> Result<Mask> {
    let mut keep = Mask::new(width, height)?;
    for id in relevant {
        if let Some(g) = graph.node(id.as_str()).and_then(|n| n.views.get(view)) {
            keep.union_in_place(g.mask())?;
        }
    }
    if let Some(robot) = robot {
        keep.union_in_place(robot)?;
    }
    Ok(keep)
}

#[cfg(test)]
mod tests;
