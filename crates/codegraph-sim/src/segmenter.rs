//! The simulator's ground-truth segmenter: instance ids from the renderer's id buffer, labels
//! and colours from the scene, optionally noisy (masks eroded or dilated, detections dropped,
//! false positives added). It implements perception's [`Segmenter`]; the id buffer comes as the
//! frame's given segmentation (see [`GroundTruthSegmenter::input`]).

use crate::raster::Frame;
use crate::rng::Rng;
use crate::scene::{Colour, FINGER_IDS, OBJECT_ID_BASE, ROBOT_ID_BASE};
use crate::sim::Sim;
use codegraph_core::{fnv1a64, IdBuffer, Mask, PixelBox, ViewDetections, ViewId};
use codegraph_perception::{
    instance_detection, GivenInstances, PerceptionError, SegmentInput, Segmented, Segmenter,
    MIN_AREA_PX,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Noise of the noisy ground-truth segmenter: the mistakes a real instance segmenter makes,
/// each at a documented rate, drawn independently per (episode seed, step, view).
///
/// `Default` is the older `--noisy` model (drops, false positives, 1-px morphology, true
/// labels and colours), so logs written with it replay; [`SegmentationNoise::realistic`] is
/// the headline setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentationNoise {
    /// Probability a detection is missing in a frame.
    pub drop: f32,
    /// Probability per view and frame of one false-positive detection (the class and colour
    /// of a random object: with `task_class_false_positives`, of a task object).
    pub false_positive: f32,
    /// Probability a mask is eroded or dilated.
    pub morph: f32,
    /// Largest erosion or dilation radius, pixels (at least 1).
    pub morph_px: u32,
    /// False positives claim a task object's class and colour (a hallucinated "red cube").
    pub task_class_false_positives: bool,
    /// Probability a detection's label is its class's look-alike (cube <-> block, cup <->
    /// bowl, plate <-> disc).
    pub label_confusion: f32,
    /// Colours are estimated from the pixels (CIELAB palette, as on real images) instead of
    /// read from the scene.
    pub colour_from_pixels: bool,
    /// Probability a detection's colour is one of its two neighbouring hues' (red: orange or
    /// pink, blue: black or purple, black: blue or gray, ...).
    pub colour_confusion: f32,
    /// Probability that two touching detections (masks within 2 px) come out merged into one,
    /// labelled as the larger.
    pub merge: f32,
}

impl Default for SegmentationNoise {
    fn default() -> Self {
        Self {
            drop: 0.1,
            false_positive: 0.1,
            morph: 0.5,
            morph_px: 1,
            task_class_false_positives: false,
            label_confusion: 0.0,
            colour_from_pixels: false,
            colour_confusion: 0.0,
            merge: 0.0,
        }
    }
}

impl SegmentationNoise {
    /// The headline setting: 5 % drops, a false positive of a task class in 10 % of frames,
    /// masks eroded or dilated by 1-2 px half the time, 3 % label confusions, colours from
    /// pixels with 2 % hue confusions, and 5 % of touching neighbours merged.
    pub fn realistic() -> Self {
        Self {
            drop: 0.05,
            false_positive: 0.1,
            morph: 0.5,
            morph_px: 2,
            task_class_false_positives: true,
            label_confusion: 0.03,
            colour_from_pixels: true,
            colour_confusion: 0.02,
            merge: 0.05,
        }
    }
}

/// A class's look-alike, which a segmenter confuses it with.
fn look_alike(class: &str) -> &str {
    match class {
        "cube" => "block",
        "block" => "cube",
        "cup" => "bowl",
        "bowl" => "cup",
        "plate" => "disc",
        "disc" => "plate",
        other => other,
    }
}

/// One of a colour's two neighbouring hues, which a segmenter's colour head confuses it with.
fn neighbour_hue(colour: &str, first: bool) -> &'static str {
    let (a, b) = match colour {
        "red" => ("orange", "pink"),
        "orange" => ("red", "yellow"),
        "yellow" => ("orange", "green"),
        "green" => ("yellow", "cyan"),
        "blue" => ("black", "purple"),
        "black" => ("blue", "gray"),
        "pink" => ("red", "purple"),
        "white" => ("yellow", "gray"),
        _ => ("gray", "white"),
    };
    if first {
        a
    } else {
        b
    }
}

/// The simulated depth camera's noise: Gaussian with a standard deviation of
/// `0.002 + 0.003 d^2` metres at `d` metres (a structured-light camera's growth with
/// distance), added to every reading of a z-buffer; no reading (0) stays no reading.
pub fn noisy_depth_m(depth_m: &[f32], rng: &mut Rng) -> Vec<f32> {
    depth_m
        .iter()
        .map(|&d| {
            if d > 0.0 {
                d + rng.normal() * (0.002 + 0.003 * d * d)
            } else {
                d
            }
        })
        .collect()
}

/// Merges touching detections (masks within 2 px), each touching pair with probability `p`:
/// the union keeps the larger one's label and colour.
fn merge_neighbours(
    found: &mut Vec<(String, Option<&'static str>, Mask)>,
    p: f32,
    rng: &mut Rng,
) -> codegraph_perception::Result<()> {
    let mut i = 0;
    while i < found.len() {
        let grown = found[i].2.dilate(2);
        let mut j = i + 1;
        while j < found.len() {
            if grown.intersection_area(&found[j].2)? > 0 && rng.unit() < p {
                let other = found.remove(j);
                let keep_other = other.2.area() > found[i].2.area();
                let mut union = found[i].2.clone();
                union.union_in_place(&other.2)?;
                if keep_other {
                    found[i].0 = other.0;
                    found[i].1 = other.1;
                }
                found[i].2 = union;
                continue;
            }
            j += 1;
        }
        i += 1;
    }
    Ok(())
}

/// The simulator's ground truth (instance ids and object colours), optionally noisy.
#[derive(Clone, Debug)]
pub struct GroundTruthSegmenter {
    /// `(class, colour, task object)` of every object, by instance id.
    objects: BTreeMap<u32, (String, Colour, bool)>,
    noise: Option<SegmentationNoise>,
    seed: u64,
}

impl GroundTruthSegmenter {
    /// For the objects of `sim`; `noise = None` is exact.
    pub fn new(sim: &Sim, noise: Option<SegmentationNoise>, seed: u64) -> Self {
        let objects = sim
            .objects()
            .iter()
            .enumerate()
            .map(|(i, o)| {
                (
                    OBJECT_ID_BASE + i as u32,
                    (o.shape.class().to_owned(), o.colour, o.task_object),
                )
            })
            .collect();
        Self {
            objects,
            noise,
            seed,
        }
    }

    /// The segmenter input of a rendered frame: its image with its id buffer as the given
    /// segmentation (labels come from the scene, so no object list is needed).
    pub fn input<'a>(
        view: &'a ViewId,
        frame: &'a Frame,
        step: u64,
    ) -> crate::Result<SegmentInput<'a>> {
        Ok(SegmentInput {
            view,
            image: frame.image()?,
            step,
            given: Some(GivenInstances {
                ids: IdBuffer::U32(&frame.ids),
                objects: &[],
                robot: &[],
                gripper: &FINGER_IDS,
            }),
        })
    }
}

impl Segmenter for GroundTruthSegmenter {
    fn segment(&mut self, input: &SegmentInput<'_>) -> codegraph_perception::Result<Segmented> {
        let given = input.given.ok_or_else(|| PerceptionError::NoSegmentation {
            segmenter: "the simulator's ground-truth segmenter",
            view: input.view.as_str().to_owned(),
        })?;
        let (width, height) = (input.image.width(), input.image.height());
        let owned;
        let ids = match given.ids {
            IdBuffer::U32(ids) => ids,
            other => {
                owned = other.ids().collect::<Vec<u32>>();
                &owned
            }
        };
        let masks = Mask::split_instance_ids(ids, width, height)?;
        // Independent noise per (episode seed, step, view).
        let view_hash = fnv1a64(input.view.as_str().as_bytes());
        let mut rng = Rng::new(self.seed ^ input.step.wrapping_mul(0x9E37_79B9) ^ view_hash);
        let mut robot = Mask::new(width, height)?;
        let mut gripper = Mask::new(width, height)?;
        // (label, colour word or None = from pixels, mask)
        let mut found: Vec<(String, Option<&'static str>, Mask)> = Vec::new();
        for (id, mask) in &masks {
            if *id >= ROBOT_ID_BASE {
                robot.union_in_place(mask)?;
                if given.gripper.contains(id) {
                    gripper.union_in_place(mask)?;
                }
                continue;
            }
            let Some((class, colour, _)) = self.objects.get(id) else {
                continue;
            };
            let mut mask = mask.clone();
            let mut class: &str = class;
            let mut colour = Some(colour.word());
            if let Some(noise) = &self.noise {
                if rng.unit() < noise.drop {
                    continue;
                }
                if rng.unit() < noise.morph {
                    let r = 1 + rng.below(noise.morph_px.max(1) as usize) as u32;
                    mask = if rng.unit() < 0.5 {
                        mask.erode(r)
                    } else {
                        mask.dilate(r)
                    };
                }
                if rng.unit() < noise.label_confusion {
                    class = look_alike(class);
                }
                if noise.colour_from_pixels {
                    colour = None;
                }
            }
            if mask.area() < MIN_AREA_PX {
                continue;
            }
            found.push((class.to_owned(), colour, mask));
        }
        if let Some(noise) = self.noise.as_ref().filter(|n| n.merge > 0.0) {
            merge_neighbours(&mut found, noise.merge, &mut rng)?;
        }
        let mut detections = Vec::with_capacity(found.len() + 1);
        for (class, colour, mask) in found {
            let mut d = instance_detection(&class, colour, None, mask, input.image);
            if let Some(noise) = self.noise.as_ref().filter(|n| n.colour_confusion > 0.0) {
                if rng.unit() < noise.colour_confusion {
                    if let Some(c) = d.attributes.get("color").cloned() {
                        let coin = rng.unit() < 0.5;
                        d.attributes
                            .insert("color".into(), neighbour_hue(&c, coin).to_owned());
                    }
                }
            }
            detections.push(d);
        }
        if let Some(noise) = &self.noise {
            if rng.unit() < noise.false_positive {
                let (x, y) = (
                    (rng.unit() * width.saturating_sub(12) as f32) as u32,
                    (rng.unit() * height.saturating_sub(12) as f32) as u32,
                );
                let mut m = Mask::new(width, height)?;
                m.fill_box(PixelBox::new(x, y, x + 8, y + 8));
                let candidates: Vec<&(String, Colour, bool)> = self
                    .objects
                    .values()
                    .filter(|o| o.2 || !noise.task_class_false_positives)
                    .collect();
                let (class, colour) = candidates
                    .get(rng.below(candidates.len().max(1)))
                    .map_or(("cube", Colour::Red), |o| (o.0.as_str(), o.1));
                let mut d = instance_detection(class, Some(colour.word()), None, m, input.image);
                d.score = 0.6;
                detections.push(d);
            }
        }
        let gripper = (!gripper.is_empty()).then_some(gripper);
        Ok(Segmented {
            detections: ViewDetections {
                view: input.view.clone(),
                detections,
                gripper,
                geometry: codegraph_core::ViewGeometry::default(),
            },
            robot,
        })
    }
}
