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

/// Noise of the noisy ground-truth segmenter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentationNoise {
    /// Probability a detection is missing in a frame.
    pub drop: f32,
    /// Probability per view and frame of one false-positive detection.
    pub false_positive: f32,
    /// Probability a mask is eroded or dilated by one pixel.
    pub morph: f32,
}

impl Default for SegmentationNoise {
    fn default() -> Self {
        Self {
            drop: 0.1,
            false_positive: 0.1,
            morph: 0.5,
        }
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

/// The simulator's ground truth (instance ids and object colours), optionally noisy.
#[derive(Clone, Debug)]
pub struct GroundTruthSegmenter {
    /// `(class, colour)` of every object, by instance id.
    objects: BTreeMap<u32, (String, Colour)>,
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
                    (o.shape.class().to_owned(), o.colour),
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
        let mut detections = Vec::new();
        let mut robot = Mask::new(width, height)?;
        let mut gripper = Mask::new(width, height)?;
        for (id, mask) in &masks {
            if *id >= ROBOT_ID_BASE {
                robot.union_in_place(mask)?;
                if given.gripper.contains(id) {
                    gripper.union_in_place(mask)?;
                }
                continue;
            }
            let Some((class, colour)) = self.objects.get(id) else {
                continue;
            };
            let mut mask = mask.clone();
            if let Some(noise) = &self.noise {
                if rng.unit() < noise.drop {
                    continue;
                }
                if rng.unit() < noise.morph {
                    mask = if rng.unit() < 0.5 {
                        mask.erode(1)
                    } else {
                        mask.dilate(1)
                    };
                }
            }
            if mask.area() < MIN_AREA_PX {
                continue;
            }
            detections.push(instance_detection(
                class,
                Some(colour.word()),
                None,
                mask,
                input.image,
            ));
        }
        if let Some(noise) = &self.noise {
            if rng.unit() < noise.false_positive {
                let (x, y) = (
                    (rng.unit() * width.saturating_sub(12) as f32) as u32,
                    (rng.unit() * height.saturating_sub(12) as f32) as u32,
                );
                let mut m = Mask::new(width, height)?;
                m.fill_box(PixelBox::new(x, y, x + 8, y + 8));
                let (class, colour) = self
                    .objects
                    .values()
                    .nth(rng.below(self.objects.len()))
                    .cloned()
                    .unwrap_or_else(|| ("cube".to_owned(), Colour::Red));
                let mut d = instance_detection(&class, Some(colour.word()), None, m, input.image);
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
