//! Crop embeddings from any ONNX image encoder (CLIP's image tower, EfficientNet...): each
//! masked crop squared around its box, background set to the normalisation mean (so it is 0
//! at the input), resized bilinearly, normalised, batched per frame; outputs L2-normalised.

use crate::error::{PerceptionError, Result};
use crate::onnx::{output, OnnxModel, OnnxOptions};
use codegraph_core::{ImageRef, Mask};
use std::path::PathBuf;

/// How an image encoder is run.
#[derive(Clone, Debug, PartialEq)]
pub struct EmbedderConfig {
    /// The `.onnx` file (input `[n, 3, S, S]` float).
    pub model: PathBuf,
    /// Input side `S` in pixels (the model's own when it is fixed).
    pub input_px: u32,
    /// Per-channel mean in 0..255 pixel units (input = (p - mean) / std).
    pub mean: [f32; 3],
    /// Per-channel standard deviation in 0..255 pixel units.
    pub std: [f32; 3],
    /// The output to read (`None`: the first).
    pub output: Option<String>,
    /// Crops per run.
    pub batch: usize,
    /// Margin around the mask's box, as a fraction of its larger side.
    pub margin: f32,
    /// Runtime options.
    pub onnx: OnnxOptions,
}

impl EmbedderConfig {
    /// EfficientNet-Lite0 as exported in `../shared/models` (224 px, (p - 127) / 128, output
    /// `embedding`).
    pub fn efficientnet_lite0(model: impl Into<PathBuf>) -> Self {
        Self {
            model: model.into(),
            input_px: 224,
            mean: [127.0; 3],
            std: [128.0; 3],
            output: Some("embedding".into()),
            batch: 16,
            margin: 0.1,
            onnx: OnnxOptions::default(),
        }
    }

    /// OpenAI CLIP's image preprocessing (224 px, its mean and std), first output.
    pub fn clip(model: impl Into<PathBuf>) -> Self {
        Self {
            mean: [122.770_94, 116.746, 104.093_74],
            std: [68.500_45, 66.632_16, 70.323_16],
            output: None,
            ..Self::efficientnet_lite0(model)
        }
    }
}

/// An ONNX image encoder for masked crops.
#[derive(Debug)]
pub struct OnnxEmbedder {
    model: OnnxModel,
    config: EmbedderConfig,
    batch: Vec<f32>,
}

impl OnnxEmbedder {
    /// Loads the encoder and checks its input.
    pub fn load(mut config: EmbedderConfig) -> Result<Self> {
        let model = OnnxModel::load(&config.model, &config.onnx)?;
        let bad = |reason: String| PerceptionError::Model {
            path: config.model.clone(),
            reason,
        };
        let input = model
            .inputs()
            .first()
            .ok_or_else(|| bad("the model has no input".into()))?;
        match input.shape.as_slice() {
            [_, Some(3), Some(h), Some(w)] if h == w => {
                if *h as u32 != config.input_px {
                    tracing::info!(
                        from = config.input_px,
                        to = h,
                        "embedder input size from the model"
                    );
                }
                config.input_px = *h as u32;
            }
            [_, Some(3), None, None] => {}
            other => {
                return Err(bad(format!(
                    "input `{}` has shape {other:?}; an image encoder takes [n, 3, S, S]",
                    input.name
                )))
            }
        }
        if let Some(name) = &config.output {
            if !model.outputs().iter().any(|o| &o.name == name) {
                let names: Vec<&str> = model.outputs().iter().map(|o| o.name.as_str()).collect();
                return Err(bad(format!("no output `{name}` (it has {names:?})")));
            }
        }
        if config
            .std
            .iter()
            .any(|s| s.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater))
            || config.input_px == 0
        {
            return Err(PerceptionError::Config(
                "embedder std must be positive and the input size non-zero".into(),
            ));
        }
        config.batch = config.batch.max(1);
        Ok(Self {
            model,
            config,
            batch: Vec::new(),
        })
    }

    /// The embedding dimension is whatever the model returns; this is its input side.
    pub fn input_px(&self) -> u32 {
        self.config.input_px
    }

    /// One L2-normalised embedding per mask of `image`, in order (an empty mask gets the
    /// embedding of an all-background crop).
    pub fn embed(&mut self, image: ImageRef<'_>, masks: &[&Mask]) -> Result<Vec<Vec<f32>>> {
        let crops: Vec<(ImageRef<'_>, &Mask)> = masks.iter().map(|m| (image, *m)).collect();
        self.embed_crops(&crops)
    }

    /// One L2-normalised embedding per `(image, mask)` crop, in order, in runs of up to
    /// [`EmbedderConfig::batch`] crops (crops of several views share a run).
    pub fn embed_crops(&mut self, crops: &[(ImageRef<'_>, &Mask)]) -> Result<Vec<Vec<f32>>> {
        let side = self.config.input_px as usize;
        let per_crop = 3 * side * side;
        let mut out = Vec::with_capacity(crops.len());
        for chunk in crops.chunks(self.config.batch) {
            self.batch.clear();
            self.batch.resize(per_crop * chunk.len(), 0.0);
            for ((image, mask), slot) in chunk.iter().zip(self.batch.chunks_mut(per_crop)) {
                write_crop(*image, mask, &self.config, slot);
            }
            let shape = [chunk.len(), 3, side, side];
            let wanted = self.config.output.clone();
            let rows = self.model.run(&self.batch, &shape, |outputs| {
                let o = match &wanted {
                    Some(name) => output(outputs, name)?,
                    None => *outputs
                        .first()
                        .ok_or_else(|| PerceptionError::Onnx("the model has no output".into()))?,
                };
                let dim = o.data.len() / chunk.len().max(1);
                if dim == 0 || o.shape.first() != Some(&chunk.len()) {
                    return Err(PerceptionError::Onnx(format!(
                        "embedding output `{}` has shape {:?} for a batch of {}",
                        o.name,
                        o.shape,
                        chunk.len()
                    )));
                }
                Ok(o.data.chunks(dim).map(normalised).collect::<Vec<_>>())
            })?;
            out.extend(rows);
        }
        Ok(out)
    }
}

fn normalised(v: &[f32]) -> Vec<f32> {
    let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if norm > 0.0 && norm.is_finite() {
        v.iter().map(|x| x / norm).collect()
    } else {
        v.to_vec()
    }
}

/// Writes one crop as planar normalised RGB into `slot` (`3 * S * S`).
fn write_crop(image: ImageRef<'_>, mask: &Mask, config: &EmbedderConfig, slot: &mut [f32]) {
    let side = config.input_px as usize;
    let Some(b) = mask.bbox() else { return };
    let (bw, bh) = ((b.x1 - b.x0) as f32, (b.y1 - b.y0) as f32);
    let extent = bw.max(bh) * (1.0 + 2.0 * config.margin);
    let (cx, cy) = ((b.x0 + b.x1) as f32 / 2.0, (b.y0 + b.y1) as f32 / 2.0);
    let (x0, y0) = (cx - extent / 2.0, cy - extent / 2.0);
    let step = extent / side as f32;
    let plane = side * side;
    let (w, h) = (image.width() as f32, image.height() as f32);
    let rgb = image.rgb();
    let iw = image.width() as usize;
    // Bilinear over mask pixels only: background samples take the mean (0 at the input).
    for j in 0..side {
        let sy = y0 + (j as f32 + 0.5) * step - 0.5;
        for i in 0..side {
            let sx = x0 + (i as f32 + 0.5) * step - 0.5;
            let mut acc = [0f32; 3];
            let mut weight = 0f32;
            let (fx0, fy0) = (sx.floor(), sy.floor());
            for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                let (px, py) = (fx0 + dx, fy0 + dy);
                if px < 0.0 || py < 0.0 || px >= w || py >= h {
                    continue;
                }
                let wgt = (1.0 - (sx - px).abs()) * (1.0 - (sy - py).abs());
                if wgt <= 0.0 || !mask.get(px as u32, py as u32) {
                    continue;
                }
                let at = (py as usize * iw + px as usize) * 3;
                for c in 0..3 {
                    acc[c] += wgt * f32::from(rgb[at + c]);
                }
                weight += wgt;
            }
            let px = j * side + i;
            for c in 0..3 {
                // Partial coverage blends towards the mean, as the background.
                let value = acc[c] + (1.0 - weight.min(1.0)) * config.mean[c];
                slot[c * plane + px] = (value - config.mean[c]) / config.std[c];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_crop_is_the_masked_object_on_a_zero_background() {
        let rgb: Vec<u8> = (0..8 * 8).flat_map(|_| [255u8, 127, 0]).collect();
        let image = ImageRef::new(8, 8, &rgb).unwrap_or_else(|e| panic!("{e}"));
        let mask = Mask::from_fn(8, 8, |x, y| (2..6).contains(&x) && (2..6).contains(&y))
            .unwrap_or_else(|e| panic!("{e}"));
        let mut config = EmbedderConfig::efficientnet_lite0("unused.onnx");
        config.input_px = 12;
        config.margin = 0.25; // the 4 px box in a 6 px square: 1 px of background each side
        let mut slot = vec![f32::NAN; 3 * 144];
        write_crop(image, &mask, &config, &mut slot);
        assert!(slot.iter().all(|v| v.is_finite()));
        // The centre is the object: red channel (255 - 127) / 128 = 1.
        let centre = 6 * 12 + 6;
        assert!((slot[centre] - 1.0).abs() < 1e-5, "{}", slot[centre]);
        assert!(slot[144 + centre].abs() < 1e-5, "green is at the mean");
        // The corner is background: 0 in every channel.
        assert!(slot[0].abs() < 1e-6 && slot[144].abs() < 1e-6 && slot[288].abs() < 1e-6);
    }
}
