//! Instance segmentation with YOLO-seg models on ONNX Runtime: YOLOv5-seg and the
//! YOLOv8 / YOLO11 / YOLOE layout ([`YoloLayout`]), letterbox pre-processing, class-aware NMS
//! and prototype masks. Written on `ort` directly (the `usls` crate pins an older `ort`).

mod decode;
mod labels;
mod letterbox;

pub use decode::YoloLayout;
use decode::{candidates, image_box, instance_mask, nms, Prototypes};
pub use labels::{parse_names_metadata, read_labels_file};
pub use letterbox::{Letterbox, PAD_VALUE};

use crate::embedder::OnnxEmbedder;
use crate::error::{PerceptionError, Result};
use crate::onnx::{OnnxModel, OnnxOptions, TensorView};
use crate::segment::{instance_detection, SegmentInput, Segmented, Segmenter};
use codegraph_core::{ImageRef, Mask, PixelBox, ViewDetections};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A dynamic-input model's input for an image of `image_wh`: its own size, scaled down (never
/// up) to a [`DEFAULT_LONG_SIDE_PX`] long side, each side rounded up to a multiple of
/// [`YOLO_STRIDE_PX`] (the letterbox pads the rest).
pub fn dynamic_input_size(image_wh: (u32, u32)) -> (u32, u32) {
    let (w, h) = (image_wh.0.max(1) as f32, image_wh.1.max(1) as f32);
    let scale = (DEFAULT_LONG_SIDE_PX as f32 / w.max(h)).min(1.0);
    let up = |v: f32| ((v * scale).round() as u32).div_ceil(YOLO_STRIDE_PX) * YOLO_STRIDE_PX;
    (up(w).max(YOLO_STRIDE_PX), up(h).max(YOLO_STRIDE_PX))
}

/// The stride every YOLO input side must be a multiple of.
pub const YOLO_STRIDE_PX: u32 = 32;

/// The longest side a dynamic-input model is run at unless configured (ultralytics' 640);
/// smaller images run at their own size (never upscaled: a 256 px robot frame scaled to 640
/// costs about 6x the compute and adds no pixel).
pub const DEFAULT_LONG_SIDE_PX: u32 = 640;

/// How a YOLO-seg model is loaded and its outputs decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct YoloConfig {
    /// The `.onnx` file.
    pub model: PathBuf,
    /// A labels file, used when the model has no `names` metadata (or to override it).
    pub labels: Option<PathBuf>,
    /// Input `(width, height)` for models with dynamic input; `None`: the image's own size
    /// (scaled down to a 640 long side if larger, never up), each side rounded up to a multiple
    /// of 32. A fixed-size model must match.
    pub input_wh: Option<(u32, u32)>,
    /// Detections under this confidence are dropped (ultralytics' default 0.25).
    pub conf_threshold: f32,
    /// NMS IoU threshold (YOLOv5's default 0.45).
    pub iou_threshold: f32,
    /// At most this many detections per image.
    pub max_det: usize,
    /// Runtime options.
    pub onnx: OnnxOptions,
}

impl YoloConfig {
    /// Defaults for a model file.
    pub fn new(model: impl Into<PathBuf>) -> Self {
        Self {
            model: model.into(),
            labels: None,
            input_wh: None,
            conf_threshold: 0.25,
            iou_threshold: 0.45,
            max_det: 100,
            onnx: OnnxOptions::default(),
        }
    }
}

/// One object the segmenter found.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentedObject {
    /// Class name.
    pub label: String,
    /// Class index in the model's output.
    pub class_index: usize,
    /// Confidence in [0, 1].
    pub score: f32,
    /// The box in image pixels (half-open).
    pub box_px: PixelBox,
    /// The instance mask at image resolution (inside the box).
    pub mask: Mask,
}

/// Where one frame's time went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct YoloTimings {
    /// Letterbox and tensor layout.
    pub preprocess: Duration,
    /// ONNX Runtime's run.
    pub run: Duration,
    /// Decoding, NMS and masks.
    pub postprocess: Duration,
}

/// A YOLO-seg model on ONNX Runtime.
#[derive(Debug)]
pub struct YoloSegmenter {
    model: OnnxModel,
    config: YoloConfig,
    labels: Vec<String>,
    fixed_input_wh: Option<(u32, u32)>,
    batch_dynamic: bool,
    layout: Option<YoloLayout>,
    embedder: Option<OnnxEmbedder>,
    on_demand_appearance: bool,
    input: Vec<f32>,
    scratch: Vec<f32>,
    timings: YoloTimings,
}

impl YoloSegmenter {
    /// Loads the model and its labels and checks its input.
    pub fn load(config: YoloConfig) -> Result<Self> {
        let model = OnnxModel::load(&config.model, &config.onnx)?;
        let bad = |reason: String| PerceptionError::Model {
            path: config.model.clone(),
            reason,
        };
        let input = model
            .inputs()
            .first()
            .ok_or_else(|| bad("the model has no input".into()))?;
        let batch_dynamic = input.shape.first().is_some_and(Option::is_none);
        let fixed_input_wh = match input.shape.as_slice() {
            [_, Some(3), Some(h), Some(w)] => Some((*w as u32, *h as u32)),
            [_, Some(3), _, _] => None,
            other => {
                return Err(bad(format!(
                    "input `{}` has shape {other:?}; a YOLO-seg model takes [1, 3, H, W]",
                    input.name
                )))
            }
        };
        if let (Some(fixed), Some(wanted)) = (fixed_input_wh, config.input_wh) {
            if fixed != wanted {
                return Err(bad(format!(
                    "wrong input size: the model takes {}x{} (WxH), {}x{} was asked; \
                     re-export it with that imgsz or drop the input size",
                    fixed.0, fixed.1, wanted.0, wanted.1
                )));
            }
        }
        if let Some((w, h)) = config.input_wh {
            if w == 0 || h == 0 || w % YOLO_STRIDE_PX != 0 || h % YOLO_STRIDE_PX != 0 {
                return Err(bad(format!(
                    "input size {w}x{h} must be positive multiples of {YOLO_STRIDE_PX}"
                )));
            }
        }
        let ranks: Vec<usize> = model.outputs().iter().map(|o| o.shape.len()).collect();
        if !(ranks.contains(&3) && ranks.contains(&4)) {
            let shapes: Vec<String> = model
                .outputs()
                .iter()
                .map(|o| format!("{} {:?}", o.name, o.shape))
                .collect();
            return Err(bad(format!(
                "not a YOLO-seg model: it needs a detection output [1, N, F] and mask \
                 prototypes [1, k, H/4, W/4], and has {} (a detection-only export?)",
                shapes.join(", ")
            )));
        }
        let labels = match &config.labels {
            Some(path) => read_labels_file(path)?,
            None => model
                .metadata()
                .get("names")
                .and_then(|n| parse_names_metadata(n))
                .ok_or_else(|| {
                    bad("the model has no `names` metadata; pass a labels file (--labels)".into())
                })?,
        };
        Ok(Self {
            model,
            config,
            labels,
            fixed_input_wh,
            batch_dynamic,
            layout: None,
            embedder: None,
            on_demand_appearance: false,
            input: Vec::new(),
            scratch: Vec::new(),
            timings: YoloTimings::default(),
        })
    }

    /// Also embeds every detection's masked crop with `embedder` (else the mean-colour
    /// embedding).
    #[must_use]
    pub fn with_embedder(mut self, embedder: OnnxEmbedder) -> Self {
        self.embedder = Some(embedder);
        self
    }

    /// With an embedder: [`Segmenter::segment`] leaves detections without an embedding and
    /// [`Segmenter::embed`] embeds the crops the caller asks for (those whose association is
    /// ambiguous, [`codegraph_core::GraphTracker::wants_appearance`]), instead of every crop of
    /// every frame.
    #[must_use]
    pub fn on_demand_appearance(mut self) -> Self {
        self.on_demand_appearance = true;
        self
    }

    /// The class names.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// The model file.
    pub fn model_path(&self) -> &std::path::Path {
        &self.config.model
    }

    /// The output layout, known after the first frame.
    pub fn layout(&self) -> Option<YoloLayout> {
        self.layout
    }

    /// The last frame's time split.
    pub fn timings(&self) -> YoloTimings {
        self.timings
    }

    /// The model input size for an image of `image_wh`.
    pub fn input_size_for(&self, image_wh: (u32, u32)) -> (u32, u32) {
        if let Some(wh) = self.fixed_input_wh.or(self.config.input_wh) {
            return wh;
        }
        dynamic_input_size(image_wh)
    }

    /// Segments one image: every object over the confidence threshold, best first.
    pub fn detect(&mut self, image: ImageRef<'_>) -> Result<Vec<SegmentedObject>> {
        let input_wh = self.input_size_for((image.width(), image.height()));
        let mut objects = self.run(&[image], input_wh)?;
        Ok(objects.pop().unwrap_or_default())
    }

    /// Whether the model's first input axis is dynamic, so images share one run.
    pub fn takes_a_batch(&self) -> bool {
        self.batch_dynamic
    }

    /// Segments several images, in order: with a model that takes a batch, images of one input
    /// size share one run ([`YoloTimings`] then describes the last run); else one run each.
    pub fn detect_many(&mut self, images: &[ImageRef<'_>]) -> Result<Vec<Vec<SegmentedObject>>> {
        if !self.batch_dynamic {
            return images.iter().map(|i| self.detect(*i)).collect();
        }
        let mut groups: BTreeMap<(u32, u32), Vec<usize>> = BTreeMap::new();
        for (i, image) in images.iter().enumerate() {
            let size = self.input_size_for((image.width(), image.height()));
            groups.entry(size).or_default().push(i);
        }
        let mut out: Vec<Vec<SegmentedObject>> = vec![Vec::new(); images.len()];
        for (input_wh, members) in groups {
            let batch: Vec<ImageRef<'_>> = members.iter().map(|&i| images[i]).collect();
            for (i, objects) in members.into_iter().zip(self.run(&batch, input_wh)?) {
                out[i] = objects;
            }
        }
        Ok(out)
    }

    /// One model run on `images` (one unless the model takes a batch), all letterboxed to
    /// `input_wh`; each image's objects.
    fn run(
        &mut self,
        images: &[ImageRef<'_>],
        input_wh: (u32, u32),
    ) -> Result<Vec<Vec<SegmentedObject>>> {
        let start = Instant::now();
        let boxes: Vec<Letterbox> = images
            .iter()
            .map(|i| Letterbox::new((i.width(), i.height()), input_wh))
            .collect();
        let mut input = std::mem::take(&mut self.input);
        let mut one = std::mem::take(&mut self.scratch);
        if let ([lb], [image]) = (boxes.as_slice(), images) {
            lb.write_chw(*image, &mut input);
        } else {
            input.clear();
            for (lb, image) in boxes.iter().zip(images) {
                lb.write_chw(*image, &mut one);
                input.extend_from_slice(&one);
            }
        }
        let n = images.len();
        let shape = [n, 3, input_wh.1 as usize, input_wh.0 as usize];
        let preprocessed = Instant::now();
        let mut run_end = preprocessed;
        let mut scratch = one;
        let (labels, config, layout) = (&self.labels, &self.config, &mut self.layout);
        let result = self.model.run(&input, &shape, |outputs| {
            run_end = Instant::now();
            if n == 1 {
                return Ok(vec![decode_outputs(
                    outputs,
                    &boxes[0],
                    labels,
                    config,
                    layout,
                    &mut scratch,
                )?]);
            }
            // Each image's share of every output: the same shapes with a batch of one.
            let shapes: Vec<Vec<usize>> = outputs
                .iter()
                .map(|o| {
                    if o.shape.first() != Some(&n) {
                        return Err(PerceptionError::Onnx(format!(
                            "output `{}` of a batch of {n} has shape {:?}",
                            o.name, o.shape
                        )));
                    }
                    Ok(std::iter::once(1)
                        .chain(o.shape[1..].iter().copied())
                        .collect())
                })
                .collect::<Result<_>>()?;
            boxes
                .iter()
                .enumerate()
                .map(|(b, lb)| {
                    let item: Vec<TensorView<'_>> = outputs
                        .iter()
                        .zip(&shapes)
                        .map(|(o, shape)| {
                            let per = o.data.len() / n;
                            TensorView {
                                name: o.name,
                                shape,
                                data: &o.data[b * per..(b + 1) * per],
                            }
                        })
                        .collect();
                    decode_outputs(&item, lb, labels, config, layout, &mut scratch)
                })
                .collect()
        });
        self.input = input;
        self.scratch = scratch;
        let objects = result?;
        self.timings = YoloTimings {
            preprocess: preprocessed - start,
            run: run_end - preprocessed,
            postprocess: run_end.elapsed(),
        };
        Ok(objects)
    }
}

/// Decodes a YOLO-seg run: finds the detection and prototype outputs by rank, detects the
/// layout once (into `layout`), then candidates, NMS and masks.
pub fn decode_outputs(
    outputs: &[TensorView<'_>],
    lb: &Letterbox,
    labels: &[String],
    config: &YoloConfig,
    layout: &mut Option<YoloLayout>,
    scratch: &mut Vec<f32>,
) -> Result<Vec<SegmentedObject>> {
    let bad = |reason: String| PerceptionError::Model {
        path: config.model.clone(),
        reason,
    };
    let det = outputs
        .iter()
        .find(|o| o.shape.len() == 3)
        .ok_or_else(|| bad("no output of rank 3 (detections)".into()))?;
    let proto = outputs
        .iter()
        .find(|o| o.shape.len() == 4)
        .ok_or_else(|| bad("no output of rank 4 (mask prototypes)".into()))?;
    let &[1, k, mh, mw] = proto.shape else {
        return Err(bad(format!(
            "prototypes `{}` have shape {:?}; expected [1, k, H/4, W/4]",
            proto.name, proto.shape
        )));
    };
    let found = YoloLayout::detect(det.shape, labels.len(), k).ok_or_else(|| {
        bad(format!(
            "output `{}` of shape {:?} is neither YOLOv5-seg [1, N, 5+nc+k] nor YOLOv8/YOLO11/YOLOE \
             [1, 4+nc+k, N] for nc = {} labels and k = {k} prototypes (wrong labels file?)",
            det.name,
            det.shape,
            labels.len()
        ))
    })?;
    *layout = Some(found);
    let anchors = match found {
        YoloLayout::V5 => det.shape[1],
        YoloLayout::V8 => det.shape[2],
    };
    let cands = candidates(
        det.data,
        found,
        anchors,
        labels.len(),
        k,
        config.conf_threshold,
    );
    let kept = nms(cands, config.iou_threshold, config.max_det);
    let protos = Prototypes {
        data: proto.data,
        count: k,
        height: mh,
        width: mw,
    };
    let mut objects = Vec::with_capacity(kept.len());
    for c in &kept {
        let (Some(box_px), Some(mask)) = (image_box(c, lb), instance_mask(c, protos, lb, scratch))
        else {
            continue;
        };
        objects.push(SegmentedObject {
            label: labels[c.class].clone(),
            class_index: c.class,
            score: c.score,
            box_px,
            mask,
        });
    }
    Ok(objects)
}

impl YoloSegmenter {
    /// One view's [`Segmented`] from its objects: embedded now, or left for
    /// [`Segmenter::embed`] when appearance is on demand.
    fn segmented(
        &mut self,
        input: &SegmentInput<'_>,
        objects: Vec<SegmentedObject>,
    ) -> Result<Segmented> {
        let masks: Vec<&Mask> = objects.iter().map(|o| &o.mask).collect();
        let deferred = self.on_demand_appearance && self.embedder.is_some();
        let mut embeddings = match &mut self.embedder {
            Some(e) if !deferred => e
                .embed(input.image, &masks)?
                .into_iter()
                .map(Some)
                .collect(),
            _ => vec![None; objects.len()],
        };
        let detections = objects
            .into_iter()
            .zip(embeddings.drain(..))
            .map(|(o, embedding)| {
                let mut d = instance_detection(&o.label, None, embedding, o.mask, input.image);
                d.score = o.score;
                if deferred {
                    // Not the mean-colour stand-in: the nodes hold the encoder's embeddings.
                    d.embedding = None;
                }
                d
            })
            .collect();
        Ok(Segmented {
            detections: ViewDetections {
                view: input.view.clone(),
                detections,
                gripper: None,
                geometry: codegraph_core::ViewGeometry::default(),
            },
            robot: Mask::new(input.image.width(), input.image.height())?,
        })
    }
}

impl Segmenter for YoloSegmenter {
    fn segment(&mut self, input: &SegmentInput<'_>) -> Result<Segmented> {
        let objects = self.detect(input.image)?;
        self.segmented(input, objects)
    }

    fn segment_many(&mut self, inputs: &[SegmentInput<'_>]) -> Result<Vec<Segmented>> {
        let images: Vec<ImageRef<'_>> = inputs.iter().map(|i| i.image).collect();
        let objects = self.detect_many(&images)?;
        inputs
            .iter()
            .zip(objects)
            .map(|(input, objects)| self.segmented(input, objects))
            .collect()
    }

    fn embed(&mut self, crops: &[(ImageRef<'_>, &Mask)]) -> Option<Result<Vec<Vec<f32>>>> {
        let embedder = self
            .embedder
            .as_mut()
            .filter(|_| self.on_demand_appearance)?;
        Some(embedder.embed_crops(crops))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dynamic_input_is_the_image_own_size_never_upscaled() {
        assert_eq!(dynamic_input_size((256, 256)), (256, 256));
        assert_eq!(
            dynamic_input_size((320, 240)),
            (320, 256),
            "rounded up to 32"
        );
        assert_eq!(dynamic_input_size((600, 400)), (608, 416));
        assert_eq!(
            dynamic_input_size((1280, 720)),
            (640, 384),
            "scaled down to 640"
        );
        assert_eq!(dynamic_input_size((4000, 10)), (640, 32));
        assert_eq!(dynamic_input_size((0, 0)), (32, 32));
    }
}
