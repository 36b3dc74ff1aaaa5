//! The relation benchmark on a world we did not build (issue 38): scenes rendered by another
//! simulator (`tools/libero/render_scenes.py`: LIBERO's robosuite/MuJoCo scenes, their
//! instance segmentation, metric depth and calibrated cameras), scored against that
//! simulator's own `On`/`In` predicates. As in the built-in benchmark, each object's masks
//! carry its true id, so every error is the relation rules'. `codegraph relations --scenes DIR`
//! prints the table; [`write_pictures`] draws every disagreement.

mod pictures;
mod scene;

pub use pictures::write_pictures;
pub use scene::{
    load_scene, load_scenes, ExternalScene, LoadedView, ObjectEntry, Pair, SceneFile, TruthEdge,
    ViewEntry, MAX_SCENES, SCENE_FILE_VERSION,
};

use super::{median_p95, noisy_mask, precision_recall_cells, Counts, GeometryLevel};
use crate::error::Result;
use codegraph_core::{
    induce_relations, DepthMap, Edge, Mask, ObjectId, Relation, RelationConfig, SceneObject,
    ViewGeometry, ViewId, ViewScene,
};
use codegraph_sim::{noisy_depth_m, Rng};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::time::Instant;

/// What kind of mistake a wrong or missed edge is, read off the ground truth of the pair and
/// the objects' boxes (the rules never see either).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorClass {
    /// A false `on`: the subject stands off the support's footprint, farther from the camera
    /// (behind it in the image).
    Behind,
    /// A false `on`: the subject stands off the support's footprint, nearer the camera (in
    /// front of it or beside it).
    Apart,
    /// A false `on` whose subject has the larger footprint (a fixture or a large object on a
    /// small one).
    LargerOnSmaller,
    /// `in` is true, `on` was said.
    InReadAsOn,
    /// `on` is true, `in` was said.
    OnReadAsIn,
    /// The reverse of a true edge was said.
    Inverted,
    /// A false `in` whose subject stands off the container's footprint.
    InBeside,
    /// A missed edge between two objects of one class (stacked bowls).
    MissedStack,
    /// A missed edge otherwise.
    Missed,
    /// A false edge the other classes do not describe (over the support's footprint, but not
    /// resting on it: e.g. on what stands on it).
    Other,
}

impl ErrorClass {
    /// Every class, in table order.
    pub const ALL: [ErrorClass; 10] = [
        ErrorClass::Behind,
        ErrorClass::Apart,
        ErrorClass::LargerOnSmaller,
        ErrorClass::InReadAsOn,
        ErrorClass::OnReadAsIn,
        ErrorClass::Inverted,
        ErrorClass::InBeside,
        ErrorClass::MissedStack,
        ErrorClass::Missed,
        ErrorClass::Other,
    ];

    /// Its name in tables.
    pub fn name(self) -> &'static str {
        match self {
            ErrorClass::Behind => "on: subject behind the support",
            ErrorClass::Apart => "on: subject beside / in front of the support",
            ErrorClass::LargerOnSmaller => "on: larger object on a smaller one",
            ErrorClass::InReadAsOn => "in read as on",
            ErrorClass::OnReadAsIn => "on read as in",
            ErrorClass::Inverted => "the reverse of a true edge",
            ErrorClass::InBeside => "in: subject beside the container",
            ErrorClass::MissedStack => "missed: stack of one class",
            ErrorClass::Missed => "missed",
            ErrorClass::Other => "other false edge",
        }
    }
}

/// One condition's scores.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExternalCondition {
    /// What the rules were given.
    pub geometry: GeometryLevel,
    /// Mask and depth noise on ([`super::NOISE_MORPH_PX`], the simulator's depth noise).
    pub noisy: bool,
    /// `on`.
    pub on: Counts,
    /// `in`.
    pub inside: Counts,
    /// True edges left out because no view saw their subject or their support.
    pub unseen_true_edges: usize,
    /// Edges said on an ambiguous pair (scored neither way).
    pub ambiguous_said: usize,
    /// Wrong and missed edges by class.
    pub errors: BTreeMap<ErrorClass, usize>,
    /// Median and 95th percentile of one `induce_relations` call (all views), microseconds
    /// (wall time on this machine; informative, not a result).
    pub induce_us: [u64; 2],
}

/// One wrong or missed edge, over the conditions that got it wrong.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Disagreement {
    /// The scene's directory name.
    pub scene: String,
    /// The edge.
    pub edge: Edge,
    /// Said but false (else true but missed).
    pub false_positive: bool,
    /// Its class.
    pub class: ErrorClass,
    /// The conditions (`masks`, `masks + cameras, noisy`, ...) that got it wrong.
    pub conditions: Vec<String>,
}

/// The whole benchmark.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExternalBenchReport {
    /// Scenes scored.
    pub scenes: usize,
    /// Objects over all scenes (seen in some view).
    pub objects: usize,
    /// True edges over all scenes (seen).
    pub true_edges: usize,
    /// Suites the scenes come from.
    pub suites: BTreeSet<String>,
    /// One entry per (geometry, noise) condition.
    pub conditions: Vec<ExternalCondition>,
    /// Every wrong or missed edge.
    pub disagreements: Vec<Disagreement>,
}

/// Smallest mask an object needs in a view to count as seen there (the segmenter's minimum).
const MIN_AREA_PX: u64 = codegraph_perception::MIN_AREA_PX;

/// The view masks of `scene` that the rules get, per view: object id -> mask.
fn object_masks(scene: &ExternalScene) -> Vec<BTreeMap<ObjectId, Mask>> {
    scene
        .views
        .iter()
        .map(|v| {
            scene
                .file
                .objects
                .iter()
                .filter_map(|o| {
                    let m = v.masks.get(&o.instance)?;
                    (m.area() >= MIN_AREA_PX).then(|| (ObjectId::new(o.name.clone()), m.clone()))
                })
                .collect()
        })
        .collect()
}

fn condition_name(c: &ExternalCondition) -> String {
    format!(
        "{}, {}",
        c.geometry.name(),
        if c.noisy { "noisy" } else { "clean" }
    )
}

/// Runs every scene under every condition with `relations`; `seed` seeds the noise.
pub fn run_external_benchmark(
    scenes: &[ExternalScene],
    relations: &RelationConfig,
    seed: u64,
) -> Result<ExternalBenchReport> {
    relations.validate()?;
    let mut conditions: Vec<ExternalCondition> = GeometryLevel::ALL
        .iter()
        .flat_map(|&geometry| {
            [false, true].map(|noisy| ExternalCondition {
                geometry,
                noisy,
                on: Counts::default(),
                inside: Counts::default(),
                unseen_true_edges: 0,
                ambiguous_said: 0,
                errors: BTreeMap::new(),
                induce_us: [0, 0],
            })
        })
        .collect();
    let mut timings: Vec<Vec<u64>> = vec![Vec::new(); conditions.len()];
    let mut disagreements: BTreeMap<(String, Edge, bool), Disagreement> = BTreeMap::new();
    let (mut objects, mut true_edges) = (0, 0);
    for (index, scene) in scenes.iter().enumerate() {
        let clean = object_masks(scene);
        let seen: BTreeSet<&ObjectId> = clean.iter().flat_map(BTreeMap::keys).collect();
        objects += seen.len();
        let truth = Truth::of(scene, &seen);
        true_edges += truth.edges.len();
        for (c, condition) in conditions.iter_mut().enumerate() {
            let mut rng = Rng::new(seed ^ 0x5EED ^ ((index as u64) << 8) ^ c as u64);
            let (said, us) = induce(scene, &clean, condition, relations, &mut rng)?;
            timings[c].push(us);
            condition.unseen_true_edges += truth.unseen;
            for (edge, false_positive, class) in truth.score(scene, &said, condition) {
                let key = (scene.name(), edge.clone(), false_positive);
                disagreements
                    .entry(key)
                    .or_insert_with(|| Disagreement {
                        scene: scene.name(),
                        edge,
                        false_positive,
                        class,
                        conditions: Vec::new(),
                    })
                    .conditions
                    .push(condition_name(condition));
            }
        }
    }
    for (condition, t) in conditions.iter_mut().zip(timings) {
        condition.induce_us = median_p95(t);
    }
    Ok(ExternalBenchReport {
        scenes: scenes.len(),
        objects,
        true_edges,
        suites: scenes.iter().map(|s| s.file.suite.clone()).collect(),
        conditions,
        disagreements: disagreements.into_values().collect(),
    })
}

fn induce(
    scene: &ExternalScene,
    clean: &[BTreeMap<ObjectId, Mask>],
    condition: &ExternalCondition,
    relations: &RelationConfig,
    rng: &mut Rng,
) -> Result<(Vec<Edge>, u64)> {
    let mut masks = Vec::new();
    let mut geometry = Vec::new();
    let mut everything = Vec::new();
    for (view, m) in scene.views.iter().zip(clean) {
        let m: BTreeMap<ObjectId, Mask> = if condition.noisy {
            m.iter()
                .map(|(id, mask)| (id.clone(), noisy_mask(mask, rng)))
                .filter(|(_, mask)| !mask.is_empty())
                .collect()
        } else {
            m.clone()
        };
        // What may hide a support: everything the view shows, the robot included.
        let (w, h) = view.size;
        let mut all = Mask::new(w, h)?;
        for mask in view.masks.values() {
            all.union_in_place(mask)?;
        }
        everything.push(all);
        masks.push(m);
        let camera = Some(view.entry.camera);
        geometry.push(match condition.geometry {
            GeometryLevel::None => ViewGeometry::default(),
            GeometryLevel::Cameras => ViewGeometry {
                camera,
                wrist: view.entry.wrist,
                ..ViewGeometry::default()
            },
            GeometryLevel::Depth => {
                let metres = if condition.noisy {
                    noisy_depth_m(&view.depth_m, rng)
                } else {
                    view.depth_m.clone()
                };
                ViewGeometry {
                    camera,
                    depth: Some(Arc::new(DepthMap::from_metres(w, h, metres)?)),
                    wrist: view.entry.wrist,
                    ..ViewGeometry::default()
                }
            }
        });
    }
    let view_ids: Vec<ViewId> = scene
        .views
        .iter()
        .map(|v| ViewId::new(v.entry.name.clone()))
        .collect();
    let classes: BTreeMap<ObjectId, &str> = scene
        .file
        .objects
        .iter()
        .map(|o| (ObjectId::new(o.name.clone()), o.label.as_str()))
        .collect();
    let scenes: Vec<ViewScene<'_>> = view_ids
        .iter()
        .zip(&masks)
        .zip(&geometry)
        .zip(&everything)
        .map(|(((view, m), g), all)| ViewScene {
            view,
            objects: m
                .iter()
                .map(|(id, mask)| SceneObject {
                    id,
                    class: classes.get(id).copied().unwrap_or_default(),
                    mask,
                })
                .collect(),
            gripper: None,
            geometry: Some(g),
            seen: Some(all),
        })
        .collect();
    let started = Instant::now();
    let edges = induce_relations(&scenes, false, relations)?.edges;
    Ok((edges, started.elapsed().as_micros() as u64))
}

/// A scene's ground truth among the objects some view shows.
struct Truth {
    edges: BTreeSet<Edge>,
    ambiguous: BTreeSet<(ObjectId, ObjectId)>,
    unseen: usize,
}

impl Truth {
    fn of(scene: &ExternalScene, seen: &BTreeSet<&ObjectId>) -> Self {
        let mut edges = BTreeSet::new();
        let mut unseen = 0;
        for t in &scene.file.relations {
            let edge = Edge {
                src: ObjectId::new(t.src.clone()),
                rel: t.rel,
                dst: ObjectId::new(t.dst.clone()),
            };
            if seen.contains(&edge.src) && seen.contains(&edge.dst) {
                edges.insert(edge);
            } else {
                unseen += 1;
            }
        }
        let ambiguous = scene
            .file
            .ambiguous
            .iter()
            .map(|p| (ObjectId::new(p.src.clone()), ObjectId::new(p.dst.clone())))
            .collect();
        Self {
            edges,
            ambiguous,
            unseen,
        }
    }

    fn holds(&self, src: &ObjectId, rel: Relation, dst: &ObjectId) -> bool {
        self.edges.contains(&Edge {
            src: src.clone(),
            rel,
            dst: dst.clone(),
        })
    }

    /// Counts `said` into `condition`; returns each wrong or missed edge with its class.
    fn score(
        &self,
        scene: &ExternalScene,
        said: &[Edge],
        condition: &mut ExternalCondition,
    ) -> Vec<(Edge, bool, ErrorClass)> {
        let said: BTreeSet<&Edge> = said.iter().filter(|e| e.rel != Relation::Near).collect();
        let mut wrong = Vec::new();
        for edge in &said {
            let counts = if edge.rel == Relation::In {
                &mut condition.inside
            } else {
                &mut condition.on
            };
            if self.edges.contains(*edge) {
                counts.true_positives += 1;
            } else if self
                .ambiguous
                .contains(&(edge.src.clone(), edge.dst.clone()))
            {
                condition.ambiguous_said += 1;
            } else {
                counts.false_positives += 1;
                let class = self.false_class(scene, edge);
                *condition.errors.entry(class).or_default() += 1;
                wrong.push(((*edge).clone(), true, class));
            }
        }
        for edge in &self.edges {
            if said.contains(edge) {
                continue;
            }
            let counts = if edge.rel == Relation::In {
                &mut condition.inside
            } else {
                &mut condition.on
            };
            counts.false_negatives += 1;
            let other = if edge.rel == Relation::In {
                Relation::On
            } else {
                Relation::In
            };
            let said_other = said.contains(&Edge {
                rel: other,
                ..edge.clone()
            });
            let class = match (edge.rel, said_other) {
                (Relation::In, true) => ErrorClass::InReadAsOn,
                (_, true) => ErrorClass::OnReadAsIn,
                _ if same_class(scene, &edge.src, &edge.dst) => ErrorClass::MissedStack,
                _ => ErrorClass::Missed,
            };
            *condition.errors.entry(class).or_default() += 1;
            wrong.push((edge.clone(), false, class));
        }
        wrong
    }

    fn false_class(&self, scene: &ExternalScene, edge: &Edge) -> ErrorClass {
        let (a, b) = (&edge.src, &edge.dst);
        if edge.rel == Relation::On && self.holds(a, Relation::In, b) {
            return ErrorClass::InReadAsOn;
        }
        if edge.rel == Relation::In && self.holds(a, Relation::On, b) {
            return ErrorClass::OnReadAsIn;
        }
        if self.holds(b, Relation::On, a) || self.holds(b, Relation::In, a) {
            return ErrorClass::Inverted;
        }
        let boxes = (
            scene.object(a.as_str()).and_then(|o| o.aabb_m),
            scene.object(b.as_str()).and_then(|o| o.aabb_m),
        );
        let (Some(ba), Some(bb)) = boxes else {
            return ErrorClass::Other;
        };
        let footprint = |b: &[[f64; 3]; 2]| (b[1][0] - b[0][0]) * (b[1][1] - b[0][1]);
        let centre = |b: &[[f64; 3]; 2]| [0.5 * (b[0][0] + b[1][0]), 0.5 * (b[0][1] + b[1][1])];
        let c = centre(&ba);
        let over = c[0] >= bb[0][0] && c[0] <= bb[1][0] && c[1] >= bb[0][1] && c[1] <= bb[1][1];
        if edge.rel == Relation::In {
            return if over {
                ErrorClass::Other
            } else {
                ErrorClass::InBeside
            };
        }
        if footprint(&ba) > footprint(&bb) {
            return ErrorClass::LargerOnSmaller;
        }
        if over {
            return ErrorClass::Other;
        }
        // Behind: farther from the first fixed camera than the support.
        let camera = scene.views.iter().find(|v| !v.entry.wrist);
        let farther = camera.is_some_and(|v| {
            let eye = v.entry.camera.eye_world();
            let d = |p: [f64; 2]| (p[0] - eye[0]).hypot(p[1] - eye[1]);
            d(c) > d(centre(&bb))
        });
        if farther {
            ErrorClass::Behind
        } else {
            ErrorClass::Apart
        }
    }
}

/// Whether two objects' labels name one class (their last words agree: "akita black bowl"
/// and "white bowl").
fn same_class(scene: &ExternalScene, a: &ObjectId, b: &ObjectId) -> bool {
    let last = |id: &ObjectId| {
        scene
            .object(id.as_str())
            .and_then(|o| o.label.rsplit(' ').next().map(str::to_owned))
    };
    last(a).is_some() && last(a) == last(b)
}

/// The report as markdown: precision and recall per condition, then errors by class.
pub fn external_bench_table(report: &ExternalBenchReport) -> String {
    let suites: Vec<&str> = report.suites.iter().map(String::as_str).collect();
    let mut out = format!(
        "relation benchmark on rendered scenes ({}): {} scenes, {} objects, {} true on/in edges\n\n",
        suites.join(", "),
        report.scenes,
        report.objects,
        report.true_edges
    );
    out.push_str("| given | masks | on precision | on recall | in precision | in recall | ambiguous said | induce us (median / p95) |\n|---|---|---|---|---|---|---|---|\n");
    let pr = precision_recall_cells;
    for c in &report.conditions {
        let (op, or) = pr(&c.on);
        let (ip, ir) = pr(&c.inside);
        out.push_str(&format!(
            "| {} | {} | {op} | {or} | {ip} | {ir} | {} | {} / {} |\n",
            c.geometry.name(),
            if c.noisy { "noisy" } else { "clean" },
            c.ambiguous_said,
            c.induce_us[0],
            c.induce_us[1]
        ));
    }
    out.push_str("\nwrong and missed edges by class:\n\n| class |");
    for c in &report.conditions {
        out.push_str(&format!(" {} |", condition_name(c)));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(report.conditions.len()));
    out.push('\n');
    for class in ErrorClass::ALL {
        out.push_str(&format!("| {} |", class.name()));
        for c in &report.conditions {
            out.push_str(&format!(
                " {} |",
                c.errors.get(&class).copied().unwrap_or(0)
            ));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests;
