//! Appearance embeddings of masked crops.

use codegraph_core::{ImageRef, Mask};

/// The mean-colour embedding of the pixels under `mask`: mean normalized RGB (chromaticity) and
/// brightness, 4 floats. Cheap and shading-tolerant; the association's `tau_vis` is tuned on
/// it. An ONNX image encoder replaces it where one is configured.
pub fn crop_embedding(image: ImageRef<'_>, mask: &Mask) -> Vec<f32> {
    let (mut sum, mut n) = ([0f64; 3], 0f64);
    if let Some(b) = mask.bbox() {
        for y in b.y0..b.y1 {
            for x in b.x0..b.x1 {
                if mask.get(x, y) {
                    if let Some(px) = image.pixel(x, y) {
                        for (total, v) in sum.iter_mut().zip(px) {
                            *total += f64::from(v);
                        }
                        n += 1.0;
                    }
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
