//! End of an update: unseen contents move with their containers, and relations are refreshed
//! without losing what occlusion hides.

use super::GraphTracker;
use crate::association::ViewDetections;
use crate::error::Result;
use crate::graph::{Edge, Grounding, Held, Relation, RobotState, SemanticGraph};
use crate::ids::{ObjectId, ViewId};
use crate::mask::{Mask, PixelBox, PixelPoint};
use crate::relations::{induce_relations, SceneObject, ViewScene};
use std::collections::{BTreeMap, BTreeSet};

/// Every node's grounding centroid per view.
pub(super) fn centroids(graph: &SemanticGraph) -> BTreeMap<(ObjectId, ViewId), PixelPoint> {
    graph
        .nodes()
        .iter()
        .flat_map(|n| {
            n.views
                .iter()
                .map(|(v, g)| ((n.id.clone(), v.clone()), g.centroid()))
        })
        .collect()
}

/// The object `id` rests in or on, if any.
fn parent_of<'a>(graph: &'a SemanticGraph, id: &ObjectId) -> Option<&'a ObjectId> {
    graph
        .edges()
        .iter()
        .find(|e| &e.src == id && e.rel != Relation::Near)
        .map(|e| &e.dst)
}

/// Moves the groundings of objects not seen in a view with whatever carries them there: the
/// gripper for the held object, the container's (or support's) measured motion for contents.
/// Parents move before their contents, so a cube in a cup in a carried box follows too.
pub(super) fn carry_contents(
    tracker: &mut GraphTracker,
    previous: &BTreeMap<(ObjectId, ViewId), PixelPoint>,
    gripper_now: &BTreeMap<ViewId, PixelPoint>,
) -> Result<()> {
    let graph = &tracker.graph;
    let depth = |id: &ObjectId| {
        let mut d = 0usize;
        let mut cur = id;
        while let Some(p) = parent_of(graph, cur) {
            d += 1;
            cur = p;
            if d > graph.nodes().len() {
                break; // a cycle; cannot happen through set_edges' callers, but stay bounded
            }
        }
        d
    };
    let mut order: Vec<(usize, ObjectId)> = graph
        .nodes()
        .iter()
        .map(|n| (depth(&n.id), n.id.clone()))
        .collect();
    order.sort();
    let holding = graph.robot().holding.clone();
    let mut shifts: BTreeMap<(ObjectId, ViewId), (f32, f32)> = BTreeMap::new();
    for view in graph.views().to_vec() {
        for (_, id) in &order {
            let key = (id.clone(), view.clone());
            if tracker.seen_now.contains(&key) {
                if let (Some(now), Some(before)) = (
                    tracker
                        .graph
                        .node(id.as_str())
                        .and_then(|n| n.views.get(&view)),
                    previous.get(&key),
                ) {
                    shifts.insert(
                        key,
                        (now.centroid().x - before.x, now.centroid().y - before.y),
                    );
                }
                continue;
            }
            let shift = if holding.as_ref() == Some(id) {
                match (gripper_now.get(&view), tracker.gripper_centroids.get(&view)) {
                    (Some(now), Some(before)) => Some((now.x - before.x, now.y - before.y)),
                    _ => None,
                }
            } else {
                parent_of(&tracker.graph, id)
                    .and_then(|p| shifts.get(&(p.clone(), view.clone())).copied())
            };
            let Some((dx, dy)) = shift.filter(|(dx, dy)| dx.abs() >= 0.5 || dy.abs() >= 0.5) else {
                continue;
            };
            let moved = tracker
                .graph
                .node(id.as_str())
                .and_then(|n| n.views.get(&view))
                .map(|g| g.mask().translated(dx.round() as i32, dy.round() as i32));
            if let Some(grounding) = moved.and_then(|m| Grounding::new(m).ok()) {
                tracker.graph.set_grounding(id.as_str(), &view, grounding)?;
                shifts.insert(key, (dx, dy));
            }
        }
    }
    Ok(())
}

/// Induces relations on what is seen now, then keeps earlier `in`/`on` edges that nothing
/// contradicts (see ARCHITECTURE.md, "Online update").
pub(super) fn refresh_relations(
    tracker: &mut GraphTracker,
    observed: &[ViewDetections],
    gripper_closed: bool,
) -> Result<()> {
    let graph = &tracker.graph;
    // Per view known to be a side view, everything the segmenter found: what may hide a
    // support (relations' `seen`, which only such views read).
    let min_cos = tracker.config.relations.top_down_min_cos;
    let seen: Vec<Option<Mask>> = observed
        .iter()
        .map(|v| {
            if v.geometry.is_top_down(min_cos) != Some(false) {
                return None;
            }
            let mut masks = v.detections.iter().map(|d| &d.mask);
            let mut all = masks.next()?.clone();
            for m in masks {
                all.union_in_place(m).ok()?;
            }
            Some(all)
        })
        .collect();
    let scenes: Vec<ViewScene<'_>> = observed
        .iter()
        .zip(&seen)
        .map(|(v, seen)| ViewScene {
            view: &v.view,
            objects: graph
                .nodes()
                .iter()
                .filter(|n| tracker.seen_now.contains(&(n.id.clone(), v.view.clone())))
                .filter_map(|n| {
                    Some(SceneObject {
                        id: &n.id,
                        class: &n.class,
                        mask: n.views.get(&v.view)?.mask(),
                    })
                })
                .collect(),
            gripper: v.gripper.as_ref(),
            geometry: Some(&v.geometry),
            seen: seen.as_ref(),
        })
        .collect();
    let induced = induce_relations(&scenes, gripper_closed, &tracker.config.relations)?;
    let previous_holding = graph.robot().holding.clone();

    let holding = if gripper_closed {
        induced.holding.clone().or_else(|| {
            let x = previous_holding.clone()?;
            let rests = induced
                .edges
                .iter()
                .any(|e| e.src == x && e.rel != Relation::Near);
            (!rests).then_some(x)
        })
    } else {
        None
    };
    let mut supports: Vec<Edge> = induced
        .edges
        .iter()
        .filter(|e| e.rel != Relation::Near && Some(&e.src) != holding.as_ref())
        .cloned()
        .collect();
    let has_support = |edges: &[Edge], id: &ObjectId| edges.iter().any(|e| &e.src == id);
    // Candidates no view voted against (only abstentions, or too few yes): seeing both ends
    // then is no evidence against an earlier edge.
    let undecided: BTreeSet<&Edge> = induced
        .evidence
        .iter()
        .filter(|e| e.no_views == 0)
        .map(|e| &e.edge)
        .collect();
    let diag = super::context::diagonal(observed);
    for edge in graph.edges().iter().filter(|e| e.rel != Relation::Near) {
        if Some(&edge.src) == holding.as_ref()
            || has_support(&supports, &edge.src)
            || supports
                .iter()
                .any(|e| e.src == edge.dst && e.dst == edge.src)
            || (!undecided.contains(edge) && contradicted(tracker, edge, diag))
        {
            continue;
        }
        supports.push(edge.clone());
    }
    // Released, and resting on nothing the rules found: it went into (or onto) what was under
    // the gripper, unless a view that sees both votes against that. Out of sight none can; in
    // sight, an object set down on a plate hides the plate's surface behind its base, and the
    // views may only abstain.
    if let Some(x) = previous_holding.filter(|x| holding.is_none() && !has_support(&supports, x)) {
        if let Some(edge) = released_onto(graph, &x, &tracker.config.relations) {
            let both_seen = scenes.iter().any(|s| {
                s.objects.iter().any(|o| o.id == &x) && s.objects.iter().any(|o| o.id == &edge.dst)
            });
            if !both_seen || undecided.contains(&edge) {
                supports.push(edge);
            }
        }
    }
    let related: BTreeSet<(ObjectId, ObjectId)> = supports
        .iter()
        .flat_map(|e| {
            [
                (e.src.clone(), e.dst.clone()),
                (e.dst.clone(), e.src.clone()),
            ]
        })
        .collect();
    let mut edges = supports;
    edges.extend(
        induced.edges.into_iter().filter(|e| {
            e.rel == Relation::Near && !related.contains(&(e.src.clone(), e.dst.clone()))
        }),
    );
    tracker.graph.set_edges(edges)?;
    let step = tracker.graph.step;
    if let Some(node) = holding
        .as_ref()
        .and_then(|h| tracker.graph.node_mut(h.as_str()))
    {
        node.held = Some(Held::at(node.held, step));
    }
    tracker.graph.set_robot(RobotState {
        gripper_closed,
        holding,
    })
}

/// Evidence against an earlier support edge: a view now sees both objects (and induction did
/// not re-derive the edge), or the subject is seen away from where its parent was.
fn contradicted(tracker: &GraphTracker, edge: &Edge, diag: f32) -> bool {
    let graph = &tracker.graph;
    let (Some(src), Some(dst)) = (graph.node(edge.src.as_str()), graph.node(edge.dst.as_str()))
    else {
        return true;
    };
    src.views.iter().any(|(view, g)| {
        let key = |id: &ObjectId| (id.clone(), view.clone());
        if !tracker.seen_now.contains(&key(&edge.src)) {
            return false;
        }
        if tracker.seen_now.contains(&key(&edge.dst)) {
            return true;
        }
        dst.views.get(view).is_some_and(|d| {
            g.centroid().distance(&d.centroid()) / diag > tracker.config.max_motion
        })
    })
}

/// How far, as a fraction of the image diagonal, a box may miss the column under a point and
/// still count as under it ([`spans_below`]).
pub(super) const UNDER_MARGIN: f32 = 0.05;

/// Whether box `b` lies under point `c` (a released object's last centroid): it spans `c`'s
/// column and reaches below it, within `margin` pixels.
pub(super) fn spans_below(c: PixelPoint, b: PixelBox, margin: f32) -> bool {
    c.x >= b.x0 as f32 - margin && c.x <= b.x1 as f32 + margin && c.y <= b.y1 as f32 + margin
}

/// How far an object dropped from `c` falls before it meets box `b` (which spans below it):
/// the distance down to the box's top plus how far it lies to either side, 0 when `c` is
/// inside it. The nearest such box is what it lands in or on.
pub(super) fn drop_gap(c: PixelPoint, b: PixelBox) -> f32 {
    (b.y0 as f32 - c.y).max(0.0) + (b.x0 as f32 - c.x).max(0.0) + (c.x - b.x1 as f32).max(0.0)
}

/// Where a released, unseen object went: the object under its last centroid in some view (its
/// box, grown by 5 % of the diagonal sideways, spans the centroid's column and reaches below
/// it); the nearest such box wins, a container takes it `in`, anything else `on`.
fn released_onto(
    graph: &SemanticGraph,
    id: &ObjectId,
    config: &crate::RelationConfig,
) -> Option<Edge> {
    let node = graph.node(id.as_str())?;
    let mut best: Option<(bool, f32, ObjectId)> = None;
    for (view, g) in &node.views {
        let c = g.centroid();
        let (w, h) = g.mask().size();
        let margin = UNDER_MARGIN * (w as f32).hypot(h as f32);
        for other in graph.nodes().iter().filter(|o| &o.id != id) {
            let Some(og) = other.views.get(view) else {
                continue;
            };
            let b = og.bbox();
            if !spans_below(c, b, margin) {
                continue;
            }
            let candidate = (
                !config.is_container(&other.class),
                drop_gap(c, b),
                other.id.clone(),
            );
            if best
                .as_ref()
                .is_none_or(|b| (candidate.0, candidate.1) < (b.0, b.1))
            {
                best = Some(candidate);
            }
        }
    }
    let (not_container, _, dst) = best?;
    let rel = if not_container {
        Relation::On
    } else {
        Relation::In
    };
    Some(Edge {
        src: id.clone(),
        rel,
        dst,
    })
}
