//! Perception behind a trait: the simulator's ground-truth segmenter, optionally made noisy
//! (masks eroded or dilated, detections dropped, false positives added), and the rule-based
//! relevance filter.

use codegraph_core::{Detection, Mask, PixelBox, RelevanceFilter, ViewDetections, ViewId};
use codegraph_sim::{Colour, Frame, Rng, Sim, FINGER_IDS, OBJECT_ID_BASE, ROBOT_ID_BASE};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One view's segmentation: detections (with the gripper) and the robot's own mask.
#[derive(Clone, Debug)]
pub struct Segmented {
    /// Detections of the view, gripper fingers included.
    pub detections: ViewDetections,
    /// Robot links and fingers.
    pub robot: Mask,
}

/// Turns frames into detections.
pub trait Segmenter: Send {
    /// Segments one view; `step` seeds any randomness.
    fn segment(
        &mut self,
        view: &ViewId,
        frame: &Frame,
        step: u64,
    ) -> codegraph_core::Result<Segmented>;
}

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
}

/// Masks smaller than this are segmentation noise and not detections, pixels.
pub(crate) const MIN_AREA_PX: u64 = 4;

/// A detection of one instance of an id image: its label, colour attribute and appearance
/// embedding (`embedding`, else that of its pixels in the row-major RGB image `width` wide).
pub(crate) fn instance_detection(
    label: &str,
    colour: Option<&str>,
    embedding: Option<Vec<f32>>,
    mask: Mask,
    (rgb, width): (&[u8], u32),
) -> Detection {
    let mut d = Detection::new(label, mask);
    d.embedding = Some(embedding.unwrap_or_else(|| crop_embedding(rgb, width, &d.mask)));
    if let Some(colour) = colour {
        d.attributes.insert("color".into(), colour.to_owned());
    }
    d
}

/// Appearance embedding from the pixels under a mask: mean normalized RGB and brightness.
pub(crate) fn crop_embedding(rgb: &[u8], width: u32, mask: &Mask) -> Vec<f32> {
    let (mut sum, mut n) = ([0f64; 3], 0f64);
    if let Some(b) = mask.bbox() {
        for y in b.y0..b.y1 {
            for x in b.x0..b.x1 {
                if mask.get(x, y) {
                    let i = 3 * (y as usize * width as usize + x as usize);
                    for (c, total) in sum.iter_mut().enumerate() {
                        *total += f64::from(rgb.get(i + c).copied().unwrap_or(0));
                    }
                    n += 1.0;
                }
            }
        }
    }
    let mean = sum.map(|s| s / n.max(1.0));
    let total = (mean[0] + mean[1] + mean[2]).max(1.0);
    vec![
        (mean[0] / total) as f32,
        (mean[1] / total) as f32,
        (mean[2] / total) as f32,
        (total / 765.0) as f32,
    ]
}

impl Segmenter for GroundTruthSegmenter {
    fn segment(
        &mut self,
        view: &ViewId,
        frame: &Frame,
        step: u64,
    ) -> codegraph_core::Result<Segmented> {
        let masks = Mask::split_instance_ids(&frame.ids, frame.width, frame.height)?;
        // Independent noise per (episode seed, step, view).
        let view_hash = view
            .as_str()
            .bytes()
            .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
            });
        let mut rng = Rng::new(self.seed ^ step.wrapping_mul(0x9E37_79B9) ^ view_hash);
        let mut detections = Vec::new();
        let mut robot = Mask::new(frame.width, frame.height)?;
        let mut gripper = Mask::new(frame.width, frame.height)?;
        for (id, mask) in &masks {
            if *id >= ROBOT_ID_BASE {
                robot.union_in_place(mask)?;
                if FINGER_IDS.contains(id) {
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
                (&frame.rgb, frame.width),
            ));
        }
        if let Some(noise) = &self.noise {
            if rng.unit() < noise.false_positive {
                let (w, h) = (frame.width, frame.height);
                let (x, y) = (
                    (rng.unit() * w.saturating_sub(12) as f32) as u32,
                    (rng.unit() * h.saturating_sub(12) as f32) as u32,
                );
                let mut m = Mask::new(w, h)?;
                m.fill_box(PixelBox::new(x, y, x + 8, y + 8));
                let (class, colour) = self
                    .objects
                    .values()
                    .nth(rng.below(self.objects.len()))
                    .cloned()
                    .unwrap_or_else(|| ("cube".to_owned(), Colour::Red));
                let image = (&frame.rgb[..], frame.width);
                let mut d = instance_detection(&class, Some(colour.word()), None, m, image);
                d.score = 0.6;
                detections.push(d);
            }
        }
        let gripper = (!gripper.is_empty()).then_some(gripper);
        Ok(Segmented {
            detections: ViewDetections {
                view: view.clone(),
                detections,
                gripper,
            },
            robot,
        })
    }
}

/// The offline relevance rule: a detection is relevant when its label is named in the
/// instruction (singular or plural) and, if colours are named right before that word, its colour
/// is one of them ("the black cup and the blue cup" keeps black and blue cups; "the other
/// plate" any plate). Any label works ("mug", "bottle"), so a robot's own segmenter can be used.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InstructionRelevance {
    /// Lower-case words of the instruction.
    words: Vec<String>,
}

/// Colour words recognised before an object word (the basic colour terms).
const COLOUR_WORDS: [&str; 13] = [
    "black", "white", "red", "green", "blue", "yellow", "orange", "pink", "purple", "brown",
    "gray", "grey", "cyan",
];

impl InstructionRelevance {
    /// Reads the instruction.
    pub fn new(instruction: &str) -> Self {
        let words = instruction
            .to_lowercase()
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .map(String::from)
            .collect();
        Self { words }
    }

    /// The colours named before `label` in the instruction: `None` when the label is not
    /// named at all, an empty list when it is named without a colour.
    fn colours_of(&self, label: &str) -> Option<Vec<&str>> {
        let label = label.to_lowercase();
        let last = label.split_whitespace().last().unwrap_or(&label);
        let mut named = false;
        let mut colours = Vec::new();
        for (i, w) in self.words.iter().enumerate() {
            let singular = w
                .strip_suffix("es")
                .filter(|s| *s == last)
                .or_else(|| w.strip_suffix('s'))
                .unwrap_or(w);
            if w == last || singular == last {
                named = true;
                if let Some(prev) = i.checked_sub(1).map(|k| self.words[k].as_str()) {
                    if COLOUR_WORDS.contains(&prev) {
                        colours.push(prev);
                    }
                }
            }
        }
        named.then_some(colours)
    }
}

impl RelevanceFilter for InstructionRelevance {
    fn is_relevant(&self, d: &Detection) -> bool {
        self.colours_of(&d.label).is_some_and(|colours| {
            colours.is_empty()
                || d.attributes
                    .get("color")
                    .is_some_and(|c| colours.contains(&c.as_str()))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relevance_reads_classes_and_colours() {
        let r = InstructionRelevance::new(
            "swap the plates of the black cup and the blue cup, start with the black cup",
        );
        let det = |label: &str, colour: &str| {
            let mut d = Detection::new(
                label,
                Mask::from_fn(4, 4, |_, _| true).unwrap_or_else(|e| panic!("{e}")),
            );
            d.attributes.insert("color".into(), colour.into());
            d
        };
        assert!(r.is_relevant(&det("cup", "black")) && r.is_relevant(&det("cup", "blue")));
        assert!(!r.is_relevant(&det("cup", "red")));
        assert!(r.is_relevant(&det("plate", "pink")));
        assert!(!r.is_relevant(&det("bowl", "black")));
        // Any label, plurals, and multi-word labels by their last word.
        let r = InstructionRelevance::new("put both purple mugs in the boxes, then wipe the table");
        assert!(r.is_relevant(&det("mug", "purple")) && !r.is_relevant(&det("mug", "red")));
        assert!(
            r.is_relevant(&det("box", "brown")) && r.is_relevant(&det("Coffee Table", "white"))
        );
        assert!(!r.is_relevant(&det("cup", "purple")));
    }
}
