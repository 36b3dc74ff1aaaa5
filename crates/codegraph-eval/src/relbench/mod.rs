//! The relation benchmark (issue 13 item 6): scenes built for the failure classes of relation
//! induction (occluders behind and in front, stacks, contents, identical pairs, the wrist camera
//! looking down), rendered by the simulator, segmented from its id buffer (clean, or with mask
//! and depth noise), and scored against the simulator's own `support` of every object.
//!
//! Association is not under test here: each object's masks carry its true id, so every error
//! is the relation rules'. `codegraph sim relations` prints the table.

pub(crate) mod external;
mod scenes;

pub use scenes::{scene, BenchScene, GroupKind};

use crate::error::Result;
use codegraph_core::{
    induce_relations, DepthMap, Edge, Mask, ObjectId, Relation, RelationConfig, SceneObject,
    ViewGeometry, ViewId, ViewScene,
};
use codegraph_sim::{noisy_depth_m, Frame, Rng, Sim, SimConfig, Support, TaskKind, OBJECT_ID_BASE};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::time::Instant;

/// What the relation rules are given besides masks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GeometryLevel {
    /// Masks only (the paper's setting): views of unknown orientation.
    None,
    /// Masks and calibrated cameras (top-down views inferred from the pose).
    Cameras,
    /// Masks, cameras and depth: relations decided in 3D.
    Depth,
}

impl GeometryLevel {
    /// Every level, weakest first.
    pub const ALL: [GeometryLevel; 3] = [
        GeometryLevel::None,
        GeometryLevel::Cameras,
        GeometryLevel::Depth,
    ];

    /// Its name in tables.
    pub fn name(self) -> &'static str {
        match self {
            GeometryLevel::None => "masks",
            GeometryLevel::Cameras => "masks + cameras",
            GeometryLevel::Depth => "masks + cameras + depth",
        }
    }
}

/// The benchmark's settings.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RelationBenchConfig {
    /// Scenes (two groups each; the group kinds cycle).
    pub scenes: usize,
    /// Seed of layouts and noise.
    pub seed: u64,
    /// The relation thresholds under test.
    pub relations: RelationConfig,
}

impl Default for RelationBenchConfig {
    fn default() -> Self {
        Self {
            scenes: 220,
            seed: 0,
            relations: RelationConfig::default(),
        }
    }
}

/// Noise of the "noisy" condition, per object and view: the mask is eroded or dilated by up to
/// [`NOISE_MORPH_PX`] pixels (dilation takes in background pixels, like a real segmenter's
/// halo, and with them background depth) and shifted by up to one pixel; depth gets
/// [`noisy_depth_m`] (the simulator's depth-camera noise, as in the realistic world's
/// `eval --geometry depth`).
pub const NOISE_MORPH_PX: u32 = 1;

/// True, false and missed edges of one relation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    /// Predicted and true.
    pub true_positives: usize,
    /// Predicted, not true.
    pub false_positives: usize,
    /// True, not predicted.
    pub false_negatives: usize,
}

impl Counts {
    /// `tp / (tp + fp)`; 1 when nothing was predicted.
    pub fn precision(&self) -> f64 {
        let n = self.true_positives + self.false_positives;
        if n == 0 {
            1.0
        } else {
            self.true_positives as f64 / n as f64
        }
    }

    /// `tp / (tp + fn)`; 1 when nothing was true.
    pub fn recall(&self) -> f64 {
        let n = self.true_positives + self.false_negatives;
        if n == 0 {
            1.0
        } else {
            self.true_positives as f64 / n as f64
        }
    }
}

/// Errors attributed to one group kind (by the subject of the edge).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct GroupErrors {
    /// Wrong `on`/`in` edges whose subject belongs to the group.
    pub false_positives: usize,
    /// Missed `on`/`in` edges whose subject belongs to the group.
    pub false_negatives: usize,
}

/// One condition's scores.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConditionReport {
    /// What the rules were given.
    pub geometry: GeometryLevel,
    /// Mask and depth noise on.
    pub noisy: bool,
    /// `on`.
    pub on: Counts,
    /// `in`.
    pub inside: Counts,
    /// True edges left out because no view saw their subject or their parent.
    pub unseen_true_edges: usize,
    /// Errors by group kind.
    pub errors_by_group: BTreeMap<GroupKind, GroupErrors>,
    /// Median and 95th percentile of one `induce_relations` call (both views), microseconds
    /// (wall time on this machine; informative, not a result).
    pub induce_us: [u64; 2],
}

impl ConditionReport {
    /// `given, masks` as the table prints it (e.g. `masks + cameras, noisy`).
    fn label(&self) -> (&'static str, &'static str) {
        (
            self.geometry.name(),
            if self.noisy { "noisy" } else { "clean" },
        )
    }
}

/// The whole benchmark.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RelationBenchReport {
    /// Settings.
    pub config: RelationBenchConfig,
    /// Objects over all scenes.
    pub objects: usize,
    /// One entry per (geometry, noise) condition.
    pub conditions: Vec<ConditionReport>,
}

/// One rendered scene, ready to be segmented under each condition.
struct Rendered {
    sim: Sim,
    frames: Vec<Frame>,
    geometry: Vec<[ViewGeometry; 2]>,
    views: Vec<ViewId>,
}

/// Runs the benchmark: every scene under every condition.
pub fn run_relation_benchmark(config: &RelationBenchConfig) -> Result<RelationBenchReport> {
    config.relations.validate()?;
    let mut conditions: Vec<ConditionReport> = GeometryLevel::ALL
        .iter()
        .flat_map(|&geometry| {
            [false, true].map(|noisy| ConditionReport {
                geometry,
                noisy,
                on: Counts::default(),
                inside: Counts::default(),
                unseen_true_edges: 0,
                errors_by_group: BTreeMap::new(),
                induce_us: [0, 0],
            })
        })
        .collect();
    let mut timings: Vec<Vec<u64>> = vec![Vec::new(); conditions.len()];
    let mut objects = 0;
    for index in 0..config.scenes {
        let bench = scene(config.seed, index);
        objects += bench.objects.len();
        let rendered = render(&bench, config.seed)?;
        for (c, condition) in conditions.iter_mut().enumerate() {
            let mut rng = Rng::new(config.seed ^ 0x5EED ^ (index as u64) << 8 ^ c as u64);
            let (predicted, us) =
                induce(&rendered, &bench, condition, &config.relations, &mut rng)?;
            timings[c].push(us);
            score(&bench, &rendered, &predicted, condition)?;
        }
    }
    for (condition, t) in conditions.iter_mut().zip(timings) {
        condition.induce_us = median_p95(t);
    }
    Ok(RelationBenchReport {
        config: config.clone(),
        objects,
        conditions,
    })
}

/// The median and 95th percentile of `samples` (0 for none).
fn median_p95(mut samples: Vec<u64>) -> [u64; 2] {
    samples.sort_unstable();
    let at = |q: f64| {
        samples
            .get(((samples.len().max(1) - 1) as f64 * q).round() as usize)
            .copied()
            .unwrap_or(0)
    };
    [at(0.5), at(0.95)]
}

/// `precision (tp/said)` and `recall (tp/true)` of `c` as the tables print them.
fn precision_recall_cells(c: &Counts) -> (String, String) {
    (
        format!(
            "{:.3} ({}/{})",
            c.precision(),
            c.true_positives,
            c.true_positives + c.false_positives
        ),
        format!(
            "{:.3} ({}/{})",
            c.recall(),
            c.true_positives,
            c.true_positives + c.false_negatives
        ),
    )
}

fn render(bench: &BenchScene, seed: u64) -> Result<Rendered> {
    let sim = Sim::with_objects(
        TaskKind::PickPlaceTwice,
        bench.objects.clone(),
        seed,
        SimConfig::default(),
    )?;
    let obs = sim.observe();
    let mut frames = Vec::new();
    let mut geometry = Vec::new();
    for (frame, camera) in [
        (obs.shoulder, obs.shoulder_camera),
        (obs.wrist, obs.wrist_camera),
    ] {
        let depth = DepthMap::from_metres(frame.width, frame.height, frame.depth_m.clone())?;
        let cameras = ViewGeometry {
            camera: Some(camera.model()),
            ..ViewGeometry::default()
        };
        let with_depth = ViewGeometry {
            depth: Some(Arc::new(depth)),
            ..cameras.clone()
        };
        geometry.push([cameras, with_depth]);
        frames.push(frame);
    }
    Ok(Rendered {
        sim,
        frames,
        geometry,
        views: vec![ViewId::new("shoulder"), ViewId::new("wrist")],
    })
}

/// Object `i`'s graph id.
fn object_id(i: usize) -> ObjectId {
    ObjectId::new(format!("o{i}"))
}

/// The clean per-object masks of a frame (objects of at least the segmenter's minimum area).
fn clean_masks(frame: &Frame, n: usize) -> Result<BTreeMap<usize, Mask>> {
    let split = Mask::split_instance_ids(&frame.ids, frame.width, frame.height)?;
    Ok(split
        .into_iter()
        .filter_map(|(id, m)| {
            let i = id.checked_sub(OBJECT_ID_BASE)? as usize;
            (i < n && m.area() >= codegraph_perception::MIN_AREA_PX).then_some((i, m))
        })
        .collect())
}

fn noisy_mask(mask: &Mask, rng: &mut Rng) -> Mask {
    let r = rng.below(2 * NOISE_MORPH_PX as usize + 1) as i64 - i64::from(NOISE_MORPH_PX);
    let morphed = match r {
        r if r < 0 => mask.erode(r.unsigned_abs() as u32),
        0 => mask.clone(),
        r => mask.dilate(r as u32),
    };
    let (dx, dy) = (rng.below(3) as i32 - 1, rng.below(3) as i32 - 1);
    morphed.translated(dx, dy)
}

fn induce(
    rendered: &Rendered,
    bench: &BenchScene,
    condition: &ConditionReport,
    relations: &RelationConfig,
    rng: &mut Rng,
) -> Result<(Vec<Edge>, u64)> {
    let n = bench.objects.len();
    let ids: Vec<ObjectId> = (0..n).map(object_id).collect();
    let mut masks: Vec<BTreeMap<usize, Mask>> = Vec::new();
    let mut geometry: Vec<ViewGeometry> = Vec::new();
    for (frame, [cameras, with_depth]) in rendered.frames.iter().zip(&rendered.geometry) {
        let mut m = clean_masks(frame, n)?;
        if condition.noisy {
            m = m
                .into_iter()
                .map(|(i, mask)| (i, noisy_mask(&mask, rng)))
                .filter(|(_, mask)| !mask.is_empty())
                .collect();
        }
        masks.push(m);
        geometry.push(match condition.geometry {
            GeometryLevel::None => ViewGeometry::default(),
            GeometryLevel::Cameras => cameras.clone(),
            GeometryLevel::Depth if condition.noisy => {
                let metres = noisy_depth_m(&frame.depth_m, rng);
                let depth = DepthMap::from_metres(frame.width, frame.height, metres)?;
                ViewGeometry {
                    depth: Some(Arc::new(depth)),
                    ..with_depth.clone()
                }
            }
            GeometryLevel::Depth => with_depth.clone(),
        });
    }
    let scenes: Vec<ViewScene<'_>> = rendered
        .views
        .iter()
        .zip(&masks)
        .zip(&geometry)
        .map(|((view, m), g)| ViewScene {
            view,
            objects: m
                .iter()
                .map(|(&i, mask)| SceneObject {
                    id: &ids[i],
                    class: bench.objects[i].shape.class(),
                    mask,
                })
                .collect(),
            gripper: None,
            geometry: Some(g),
            seen: None,
        })
        .collect();
    let started = Instant::now();
    let edges = induce_relations(&scenes, false, relations)?.edges;
    Ok((edges, started.elapsed().as_micros() as u64))
}

fn score(
    bench: &BenchScene,
    rendered: &Rendered,
    predicted: &[Edge],
    condition: &mut ConditionReport,
) -> Result<()> {
    let n = bench.objects.len();
    let mut seen = BTreeSet::new();
    for frame in &rendered.frames {
        seen.extend(clean_masks(frame, n)?.into_keys());
    }
    let mut truth: BTreeSet<Edge> = BTreeSet::new();
    for (i, o) in rendered.sim.objects().iter().enumerate() {
        let (rel, parent) = match o.support {
            Support::On(j) => (Relation::On, j),
            Support::In(j) => (Relation::In, j),
            Support::Table | Support::Held => continue,
        };
        if seen.contains(&i) && seen.contains(&parent) {
            truth.insert(Edge {
                src: object_id(i),
                rel,
                dst: object_id(parent),
            });
        } else {
            condition.unseen_true_edges += 1;
        }
    }
    let group_of = |id: &ObjectId| -> Option<GroupKind> {
        let i: usize = id.as_str().strip_prefix('o')?.parse().ok()?;
        bench.group_of.get(i).copied()
    };
    let predicted: BTreeSet<&Edge> = predicted
        .iter()
        .filter(|e| e.rel != Relation::Near)
        .collect();
    for edge in &predicted {
        let counts = counts_of(condition, edge.rel);
        if truth.contains(*edge) {
            counts.true_positives += 1;
        } else {
            counts.false_positives += 1;
            if let Some(g) = group_of(&edge.src) {
                condition
                    .errors_by_group
                    .entry(g)
                    .or_default()
                    .false_positives += 1;
            }
        }
    }
    for edge in &truth {
        if !predicted.contains(edge) {
            counts_of(condition, edge.rel).false_negatives += 1;
            if let Some(g) = group_of(&edge.src) {
                condition
                    .errors_by_group
                    .entry(g)
                    .or_default()
                    .false_negatives += 1;
            }
        }
    }
    Ok(())
}

fn counts_of(condition: &mut ConditionReport, rel: Relation) -> &mut Counts {
    if rel == Relation::In {
        &mut condition.inside
    } else {
        &mut condition.on
    }
}

/// The report as a markdown table: precision and recall of `on` and `in` per condition (with
/// the edge counts), then the errors by group kind.
pub fn relation_bench_table(report: &RelationBenchReport) -> String {
    let mut out = format!(
        "relation benchmark: {} scenes, {} objects, 2 views (shoulder, wrist looking down)\n\n",
        report.config.scenes, report.objects
    );
    out.push_str("| given | masks | on precision | on recall | in precision | in recall | induce us (median / p95) |\n|---|---|---|---|---|---|---|\n");
    let pr = precision_recall_cells;
    for c in &report.conditions {
        let (op, or) = pr(&c.on);
        let (ip, ir) = pr(&c.inside);
        let (given, masks) = c.label();
        out.push_str(&format!(
            "| {given} | {masks} | {op} | {or} | {ip} | {ir} | {} / {} |\n",
            c.induce_us[0], c.induce_us[1]
        ));
    }
    out.push_str("\nerrors by group (wrong / missed on+in edges):\n\n| group |");
    for c in &report.conditions {
        let (given, masks) = c.label();
        out.push_str(&format!(" {given}, {masks} |"));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(report.conditions.len()));
    out.push('\n');
    for kind in GroupKind::ALL {
        out.push_str(&format!("| {} |", kind.name()));
        for c in &report.conditions {
            let e = c.errors_by_group.get(&kind).copied().unwrap_or_default();
            out.push_str(&format!(" {} / {} |", e.false_positives, e.false_negatives));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn condition(
        report: &RelationBenchReport,
        geometry: GeometryLevel,
        noisy: bool,
    ) -> &ConditionReport {
        report
            .conditions
            .iter()
            .find(|c| c.geometry == geometry && c.noisy == noisy)
            .unwrap_or_else(|| panic!("no condition {geometry:?} {noisy}"))
    }

    #[test]
    fn every_group_kind_is_built_and_true_edges_come_from_the_simulator() {
        let mut kinds = BTreeSet::new();
        for i in 0..GroupKind::ALL.len() {
            let s = scene(3, i);
            kinds.extend(s.group_of.iter().copied());
            assert_eq!(s.objects.len(), s.group_of.len());
        }
        assert_eq!(kinds.len(), GroupKind::ALL.len());
    }

    /// 56 scenes: every group kind 8 times. The goals of issue 13 on clean masks, and the
    /// occlusion classes (objects behind or in front of another, 16 pairs): no false `on` with
    /// depth, at most one with cameras (the 2D rules' known residue, see the full table).
    #[test]
    fn a_small_benchmark_meets_the_clean_goals() {
        let report = run_relation_benchmark(&RelationBenchConfig {
            scenes: 56,
            ..RelationBenchConfig::default()
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let table = relation_bench_table(&report);
        let cameras = condition(&report, GeometryLevel::Cameras, false);
        assert!(
            cameras.on.precision() >= 0.95 && cameras.on.recall() >= 0.9,
            "{table}"
        );
        assert!(
            cameras.inside.precision() >= 0.95 && cameras.inside.recall() >= 0.9,
            "{table}"
        );
        let depth = condition(&report, GeometryLevel::Depth, false);
        assert!(
            depth.on.precision() >= 0.98 && depth.on.recall() >= 0.95,
            "{table}"
        );
        assert!(
            depth.inside.precision() >= 0.98 && depth.inside.recall() >= 0.95,
            "{table}"
        );
        let occlusion_fp = |c: &ConditionReport| {
            [GroupKind::Behind, GroupKind::InFront]
                .iter()
                .map(|k| c.errors_by_group.get(k).map_or(0, |e| e.false_positives))
                .sum::<usize>()
        };
        assert_eq!(occlusion_fp(depth), 0, "{table}");
        assert!(occlusion_fp(cameras) <= 1, "{table}");
        // Masks only (orientation unknown) is measurably worse on the occlusion classes: the
        // benchmark can tell the rules apart.
        let masks = condition(&report, GeometryLevel::None, false);
        assert!(
            masks.on.false_positives > cameras.on.false_positives,
            "{table}"
        );
    }
}
