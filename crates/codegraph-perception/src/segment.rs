//! The [`Segmenter`] trait and the segmenter of given instance segmentations.

use crate::embed::crop_embedding;
use crate::error::{PerceptionError, Result};
use codegraph_core::{Detection, IdBuffer, ImageRef, Mask, ViewDetections, ViewId};

/// Masks smaller than this are segmentation noise, not detections, pixels.
pub const MIN_AREA_PX: u64 = 4;

/// Most instance ids one view's given segmentation may list (objects, robot and gripper).
pub const MAX_LISTED_IDS: usize = 256;

/// One view's segmentation: detections (with the gripper) and the robot's own mask.
#[derive(Clone, Debug)]
pub struct Segmented {
    /// Detections of the view, gripper fingers included.
    pub detections: ViewDetections,
    /// Robot links and fingers (kept visible in masked images unless hidden).
    pub robot: Mask,
}

/// What an instance id of a given segmentation is.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InstanceInfo {
    /// Instance id in the id image.
    pub id: u32,
    /// Class label.
    pub label: String,
    /// Colour attribute, if known.
    pub color: Option<String>,
    /// Detector confidence in [0, 1] (default 1).
    pub score: Option<f32>,
    /// Appearance embedding; computed from the pixels when absent.
    pub embedding: Option<Vec<f32>>,
}

/// An instance segmentation that came with a frame: a row-major id image of the frame's size
/// (0 = nothing) and what its ids are.
#[derive(Clone, Copy, Debug)]
pub struct GivenInstances<'a> {
    /// Instance id per pixel, row-major, read in place.
    pub ids: IdBuffer<'a>,
    /// The objects (ids not listed here, under `robot` or under `gripper` are ignored).
    pub objects: &'a [InstanceInfo],
    /// Robot pixels' ids (links and fingers).
    pub robot: &'a [u32],
    /// Finger ids (for `holding`).
    pub gripper: &'a [u32],
}

/// One frame of one view, as a segmenter gets it.
#[derive(Clone, Copy, Debug)]
pub struct SegmentInput<'a> {
    /// The view.
    pub view: &'a ViewId,
    /// Its RGB image.
    pub image: ImageRef<'a>,
    /// Step index (seeds any randomness, so runs are reproducible).
    pub step: u64,
    /// The frame's own instance segmentation, when it came with one.
    pub given: Option<GivenInstances<'a>>,
}

/// Turns frames into detections.
pub trait Segmenter: Send {
    /// Segments one view.
    fn segment(&mut self, input: &SegmentInput<'_>) -> Result<Segmented>;

    /// Segments several views of one moment, in order (a segmenter whose model takes a batch
    /// runs them together; by default, one after another).
    fn segment_many(&mut self, inputs: &[SegmentInput<'_>]) -> Result<Vec<Segmented>> {
        inputs.iter().map(|i| self.segment(i)).collect()
    }

    /// Appearance embeddings for `(image, mask)` crops of detections this segmenter left
    /// without one (a segmenter whose image encoder runs on demand, see
    /// [`crate::YoloSegmenter::on_demand_appearance`]); `None` when it has no such encoder.
    fn embed(&mut self, crops: &[(ImageRef<'_>, &Mask)]) -> Option<Result<Vec<Vec<f32>>>> {
        let _ = crops;
        None
    }
}

/// A colour read from pixels is an attribute only when its match is at least this clear
/// ([`crate::ColourEstimate::confidence`]).
pub const MIN_COLOUR_CONFIDENCE: f32 = 0.15;

/// A detection of one instance: its label, colour attribute (the given one, else the name
/// [`crate::colour_of`] reads from its pixels when clear enough) and appearance embedding (the
/// given one, else [`crop_embedding`] of its pixels). Every segmenter builds detections here.
pub fn instance_detection(
    label: &str,
    colour: Option<&str>,
    embedding: Option<Vec<f32>>,
    mask: Mask,
    image: ImageRef<'_>,
) -> Detection {
    let mut d = Detection::new(label, mask);
    d.embedding = Some(embedding.unwrap_or_else(|| crop_embedding(image, &d.mask)));
    let colour = colour.map(str::to_owned).or_else(|| {
        crate::colour::colour_of(image, &d.mask)
            .filter(|e| e.confidence >= MIN_COLOUR_CONFIDENCE)
            .map(|e| e.name.to_owned())
    });
    if let Some(colour) = colour {
        d.attributes.insert("color".into(), colour);
    }
    d
}

/// The segmenter of given instance segmentations ([`SegmentInput::given`]): one detection per
/// listed object seen in at least [`MIN_AREA_PX`] pixels, the robot and gripper masks from their
/// ids. Only listed ids get masks, so an id image with thousands of distinct values cannot make
/// thousands of masks.
#[derive(Clone, Copy, Debug, Default)]
pub struct GivenSegmentation;

impl Segmenter for GivenSegmentation {
    fn segment(&mut self, input: &SegmentInput<'_>) -> Result<Segmented> {
        let given = input.given.ok_or_else(|| PerceptionError::NoSegmentation {
            segmenter: "the given-segmentation reader",
            view: input.view.as_str().to_owned(),
        })?;
        let (width, height) = (input.image.width(), input.image.height());
        let mut wanted: Vec<u32> = given
            .objects
            .iter()
            .map(|o| o.id)
            .chain(given.robot.iter().copied())
            .chain(given.gripper.iter().copied())
            .collect();
        wanted.sort_unstable();
        wanted.dedup();
        if wanted.len() > MAX_LISTED_IDS {
            return Err(PerceptionError::TooManyIds {
                view: input.view.as_str().to_owned(),
                count: wanted.len(),
                max: MAX_LISTED_IDS,
            });
        }
        let mut masks = Mask::split_listed_ids(given.ids, width, height, &wanted)?;
        let empty = Mask::new(width, height)?;
        let union = |list: &[u32], masks: &std::collections::BTreeMap<u32, Mask>| -> Result<Mask> {
            let mut m = empty.clone();
            for id in list {
                if let Some(part) = masks.get(id) {
                    m.union_in_place(part)?;
                }
            }
            Ok(m)
        };
        let robot = union(given.robot, &masks)?;
        let gripper = union(given.gripper, &masks)?;
        let mut detections = Vec::new();
        for object in given.objects {
            let bad = |reason: &str| PerceptionError::BadObject {
                view: input.view.as_str().to_owned(),
                id: object.id,
                reason: reason.to_owned(),
            };
            if object.label.trim().is_empty() {
                return Err(bad("empty label"));
            }
            if object.score.is_some_and(|s| !(0.0..=1.0).contains(&s)) {
                return Err(bad("score must be in [0, 1]"));
            }
            if object
                .embedding
                .as_ref()
                .is_some_and(|e| e.is_empty() || e.iter().any(|x| !x.is_finite()))
            {
                return Err(bad("embedding is empty or not finite"));
            }
            // Listed but not visible here (or a sliver): no detection.
            let Some(mask) = masks.remove(&object.id).filter(|m| m.area() >= MIN_AREA_PX) else {
                continue;
            };
            let mut d = instance_detection(
                &object.label,
                object.color.as_deref(),
                object.embedding.clone(),
                mask,
                input.image,
            );
            if let Some(score) = object.score {
                d.score = score;
            }
            detections.push(d);
        }
        Ok(Segmented {
            detections: ViewDetections {
                view: input.view.clone(),
                detections,
                gripper: (!gripper.is_empty()).then_some(gripper),
                geometry: codegraph_core::ViewGeometry::default(),
            },
            robot,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn given_segmentation_keeps_listed_visible_objects() {
        let (w, h) = (8u32, 4u32);
        let rgb = vec![100u8; (w * h * 3) as usize];
        let image = ImageRef::new(w, h, &rgb).unwrap_or_else(|e| panic!("{e}"));
        // id 3: 8 px, id 4: 2 px (a sliver), id 7: robot, id 9: unlisted noise.
        let mut ids = vec![0u32; (w * h) as usize];
        ids[..8].fill(3);
        ids[8..10].fill(4);
        ids[16..20].fill(7);
        ids[24..32].fill(9);
        let objects = [
            InstanceInfo {
                id: 3,
                label: "cup".into(),
                color: Some("blue".into()),
                ..InstanceInfo::default()
            },
            InstanceInfo {
                id: 4,
                label: "cube".into(),
                ..InstanceInfo::default()
            },
            InstanceInfo {
                id: 5,
                label: "plate".into(),
                ..InstanceInfo::default()
            },
        ];
        let view = ViewId::new("shoulder");
        let input = SegmentInput {
            view: &view,
            image,
            step: 0,
            given: Some(GivenInstances {
                ids: IdBuffer::U32(&ids),
                objects: &objects,
                robot: &[7],
                gripper: &[7],
            }),
        };
        let out = GivenSegmentation
            .segment(&input)
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(out.detections.detections.len(), 1);
        let cup = &out.detections.detections[0];
        assert_eq!((cup.label.as_str(), cup.mask.area()), ("cup", 8));
        assert_eq!(
            cup.attributes.get("color").map(String::as_str),
            Some("blue")
        );
        assert_eq!(out.robot.area(), 4);
        assert!(out.detections.gripper.is_some());
        // No segmentation, NaN embeddings and empty labels are errors.
        assert!(GivenSegmentation
            .segment(&SegmentInput {
                given: None,
                ..input
            })
            .is_err());
        let nan = [InstanceInfo {
            id: 3,
            label: "cup".into(),
            embedding: Some(vec![f32::NAN]),
            ..InstanceInfo::default()
        }];
        let given = GivenInstances {
            objects: &nan,
            ..input.given.unwrap_or_else(|| unreachable!())
        };
        assert!(GivenSegmentation
            .segment(&SegmentInput {
                given: Some(given),
                ..input
            })
            .is_err());
        let many: Vec<InstanceInfo> = (1..=300)
            .map(|id| InstanceInfo {
                id,
                label: "x".into(),
                ..InstanceInfo::default()
            })
            .collect();
        let given = GivenInstances {
            objects: &many,
            ..given
        };
        assert!(matches!(
            GivenSegmentation.segment(&SegmentInput {
                given: Some(given),
                ..input
            }),
            Err(PerceptionError::TooManyIds { count: 300, .. })
        ));
    }
}
