//! YOLO-seg output decoding: candidates from the raw head, class-aware NMS, and instance masks
//! from the prototypes (`sigmoid(coeffs x protos)`, cropped to the box, resampled to the image,
//! thresholded at 0.5), following ultralytics' `non_max_suppression` and `process_mask`.

use super::letterbox::Letterbox;
use codegraph_core::{Mask, PixelBox};

/// The two YOLO-seg head layouts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum YoloLayout {
    /// YOLOv5-seg: `[1, N, 5 + nc + k]` rows of cx, cy, w, h, objectness, class scores, mask
    /// coefficients; confidence = objectness x class score.
    V5,
    /// YOLOv8 / YOLO11 / YOLOE: `[1, 4 + nc + k, N]` columns of cx, cy, w, h, class scores,
    /// mask coefficients (no objectness).
    V8,
}

impl YoloLayout {
    /// The layout of an `output0` of `shape` for `num_classes` classes and `num_coeffs` mask
    /// coefficients, or `None` when it is neither.
    pub fn detect(shape: &[usize], num_classes: usize, num_coeffs: usize) -> Option<Self> {
        let &[1, a, b] = shape else { return None };
        if b == 5 + num_classes + num_coeffs {
            Some(Self::V5)
        } else if a == 4 + num_classes + num_coeffs {
            Some(Self::V8)
        } else {
            None
        }
    }

    /// The number of classes an `output0` of `shape` has in this layout, given `num_coeffs`.
    pub fn classes_in(self, shape: &[usize], num_coeffs: usize) -> Option<usize> {
        let &[1, a, b] = shape else { return None };
        match self {
            Self::V5 => b.checked_sub(5 + num_coeffs),
            Self::V8 => a.checked_sub(4 + num_coeffs),
        }
        .filter(|&n| n > 0)
    }
}

/// A detection before masks: box in model-input pixels `[x0, y0, x1, y1]`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Candidate {
    /// Box corners in input pixels.
    pub box_in: [f32; 4],
    /// Confidence in [0, 1].
    pub score: f32,
    /// Class index.
    pub class: usize,
    /// Mask coefficients.
    pub coeffs: Vec<f32>,
}

/// The candidates of `output0` whose confidence exceeds `conf_threshold` (best class each).
pub(crate) fn candidates(
    output0: &[f32],
    layout: YoloLayout,
    num_anchors: usize,
    num_classes: usize,
    num_coeffs: usize,
    conf_threshold: f32,
) -> Vec<Candidate> {
    let fields = match layout {
        YoloLayout::V5 => 5 + num_classes + num_coeffs,
        YoloLayout::V8 => 4 + num_classes + num_coeffs,
    };
    if output0.len() < fields * num_anchors {
        return Vec::new();
    }
    // Field f of anchor i.
    let at = |i: usize, f: usize| match layout {
        YoloLayout::V5 => output0[i * fields + f],
        YoloLayout::V8 => output0[f * num_anchors + i],
    };
    let first_class = match layout {
        YoloLayout::V5 => 5,
        YoloLayout::V8 => 4,
    };
    // V8 stores each field as a row over the anchors: the best class is found row by row
    // (sequential reads), not anchor by anchor (a cache miss per class).
    let mut best_v8: Vec<(f32, usize)> = Vec::new();
    if layout == YoloLayout::V8 {
        best_v8 = vec![(f32::NEG_INFINITY, 0); num_anchors];
        for c in 0..num_classes {
            let row =
                &output0[(first_class + c) * num_anchors..(first_class + c + 1) * num_anchors];
            for (b, &s) in best_v8.iter_mut().zip(row) {
                if s > b.0 {
                    *b = (s, c);
                }
            }
        }
    }
    let mut out = Vec::new();
    for i in 0..num_anchors {
        let (best, class, objectness) = match layout {
            YoloLayout::V5 => {
                let o = at(i, 4);
                if o.is_nan() || o <= conf_threshold {
                    continue;
                }
                let (mut best, mut class) = (f32::NEG_INFINITY, 0);
                for c in 0..num_classes {
                    let s = at(i, first_class + c);
                    if s > best {
                        (best, class) = (s, c);
                    }
                }
                (best, class, o)
            }
            YoloLayout::V8 => {
                let (best, class) = best_v8.get(i).copied().unwrap_or((f32::NEG_INFINITY, 0));
                (best, class, 1.0)
            }
        };
        let score = best * objectness;
        if !score.is_finite() || score <= conf_threshold {
            continue;
        }
        let (cx, cy, w, h) = (at(i, 0), at(i, 1), at(i, 2), at(i, 3));
        if !(w > 0.0 && h > 0.0 && cx.is_finite() && cy.is_finite()) {
            continue;
        }
        let coeffs = (0..num_coeffs)
            .map(|k| at(i, first_class + num_classes + k))
            .collect();
        out.push(Candidate {
            box_in: [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0],
            score,
            class,
            coeffs,
        });
    }
    out
}

fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// Greedy class-aware NMS: by descending score (ties by input order), a candidate is dropped
/// when it overlaps a kept one of its class by IoU > `iou_threshold`; at most `max_det` kept.
pub(crate) fn nms(mut cands: Vec<Candidate>, iou_threshold: f32, max_det: usize) -> Vec<Candidate> {
    cands.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<Candidate> = Vec::new();
    for c in cands {
        if kept.len() >= max_det {
            break;
        }
        if kept
            .iter()
            .all(|k| k.class != c.class || iou(&k.box_in, &c.box_in) <= iou_threshold)
        {
            kept.push(c);
        }
    }
    kept
}

/// Mask prototypes: `[k, mh, mw]` in row-major order, at `stride` input pixels per cell.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Prototypes<'a> {
    /// Values.
    pub data: &'a [f32],
    /// Number of prototypes (k).
    pub count: usize,
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
}

/// The candidate's box in image pixels (clipped to the image), as a half-open pixel box of the
/// pixels whose centre lies inside it.
pub(crate) fn image_box(c: &Candidate, lb: &Letterbox) -> Option<PixelBox> {
    let (x0, y0) = lb.to_image(c.box_in[0], c.box_in[1]);
    let (x1, y1) = lb.to_image(c.box_in[2], c.box_in[3]);
    let (w, h) = (lb.image_wh.0 as f32, lb.image_wh.1 as f32);
    let px0 = (x0 - 0.5).ceil().clamp(0.0, w) as u32;
    let py0 = (y0 - 0.5).ceil().clamp(0.0, h) as u32;
    let px1 = ((x1 - 0.5).ceil()).clamp(0.0, w) as u32;
    let py1 = ((y1 - 0.5).ceil()).clamp(0.0, h) as u32;
    (px1 > px0 && py1 > py0).then_some(PixelBox {
        x0: px0,
        y0: py0,
        x1: px1,
        y1: py1,
    })
}

/// The candidate's instance mask at image resolution: mask probabilities on the prototype grid
/// (only the cells under the box), resampled bilinearly (half-pixel centres) at each image
/// pixel's centre mapped into the input, kept inside the box where > 0.5. `scratch` is reused.
pub(crate) fn instance_mask(
    c: &Candidate,
    protos: Prototypes<'_>,
    lb: &Letterbox,
    scratch: &mut Vec<f32>,
) -> Option<Mask> {
    let region = image_box(c, lb)?;
    let (mw, mh) = (protos.width, protos.height);
    if mw == 0 || mh == 0 || protos.count != c.coeffs.len() {
        return None;
    }
    let stride_x = lb.input_wh.0 as f32 / mw as f32;
    let stride_y = lb.input_wh.1 as f32 / mh as f32;
    // Proto cells that bilinear sampling inside the box can touch.
    let cell =
        |v: f32, stride: f32, n: usize| ((v / stride - 0.5).floor().max(0.0) as usize).min(n - 1);
    let cx0 = cell(c.box_in[0], stride_x, mw);
    let cy0 = cell(c.box_in[1], stride_y, mh);
    let cx1 = (cell(c.box_in[2], stride_x, mw) + 1).min(mw - 1);
    let cy1 = (cell(c.box_in[3], stride_y, mh) + 1).min(mh - 1);
    let (gw, gh) = (cx1 - cx0 + 1, cy1 - cy0 + 1);
    scratch.clear();
    scratch.resize(gw * gh, 0.0);
    let plane = mw * mh;
    for (k, &coeff) in c.coeffs.iter().enumerate() {
        let proto = &protos.data[k * plane..(k + 1) * plane];
        for gy in 0..gh {
            let src = &proto[(cy0 + gy) * mw + cx0..(cy0 + gy) * mw + cx0 + gw];
            let dst = &mut scratch[gy * gw..(gy + 1) * gw];
            for (d, s) in dst.iter_mut().zip(src) {
                *d += coeff * s;
            }
        }
    }
    for v in scratch.iter_mut() {
        *v = 1.0 / (1.0 + (-*v).exp());
    }
    // Bilinear values are convex combinations of these cells: none over 0.5, no mask pixel.
    if scratch.iter().all(|&v| v <= 0.5) {
        return None;
    }
    // Bilinear resampling is separable: per image column, its two proto columns and weight
    // (computed once); per image row, the two proto rows blended into one (once per row).
    let grid = &*scratch;
    let taps = |n: usize,
                lo: usize,
                hi: usize,
                coord: &dyn Fn(u32) -> f32,
                range: std::ops::Range<u32>| {
        range
            .map(|p| {
                let s = (coord(p) - 0.5).clamp(0.0, (n - 1) as f32);
                let i0 = (s.floor() as usize).clamp(lo, hi);
                let i1 = (i0 + 1).min(n - 1).clamp(lo, hi);
                (i0 - lo, i1 - lo, s - s.floor())
            })
            .collect::<Vec<(usize, usize, f32)>>()
    };
    let columns = taps(
        mw,
        cx0,
        cx1,
        &|x| lb.to_input(x as f32 + 0.5, 0.0).0 / stride_x,
        region.x0..region.x1,
    );
    let rows = taps(
        mh,
        cy0,
        cy1,
        &|y| lb.to_input(0.0, y as f32 + 0.5).1 / stride_y,
        region.y0..region.y1,
    );
    let mut row = vec![0f32; gw];
    let mut row_y = u32::MAX;
    let (w, h) = lb.image_wh;
    let mask = Mask::from_fn_in(w, h, region, |x, y| {
        if y != row_y {
            let (j0, j1, fy) = rows[(y - region.y0) as usize];
            let (top, bottom) = (&grid[j0 * gw..(j0 + 1) * gw], &grid[j1 * gw..(j1 + 1) * gw]);
            for ((r, t), b) in row.iter_mut().zip(top).zip(bottom) {
                *r = t + (b - t) * fy;
            }
            row_y = y;
        }
        let (i0, i1, fx) = columns[(x - region.x0) as usize];
        row[i0] + (row[i1] - row[i0]) * fx > 0.5
    })
    .ok()?;
    (!mask.is_empty()).then_some(mask)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v8_output(anchors: &[[f32; 6]], nc: usize, k: usize) -> Vec<f32> {
        // anchors: cx, cy, w, h, class, score; coefficients all 1.
        let n = anchors.len();
        let fields = 4 + nc + k;
        let mut out = vec![0f32; fields * n];
        for (i, a) in anchors.iter().enumerate() {
            for f in 0..4 {
                out[f * n + i] = a[f];
            }
            out[(4 + a[4] as usize) * n + i] = a[5];
            for c in 0..k {
                out[(4 + nc + c) * n + i] = 1.0;
            }
        }
        out
    }

    #[test]
    fn layouts_are_told_apart_by_their_shape() {
        assert_eq!(
            YoloLayout::detect(&[1, 18900, 117], 80, 32),
            Some(YoloLayout::V5)
        );
        assert_eq!(
            YoloLayout::detect(&[1, 116, 1680], 80, 32),
            Some(YoloLayout::V8)
        );
        assert_eq!(YoloLayout::detect(&[1, 116, 1680], 3, 32), None);
        assert_eq!(YoloLayout::V8.classes_in(&[1, 116, 1680], 32), Some(80));
        assert_eq!(YoloLayout::V5.classes_in(&[1, 18900, 117], 32), Some(80));
    }

    #[test]
    fn nms_is_class_aware_and_keeps_the_best() {
        let raw = v8_output(
            &[
                [50.0, 50.0, 20.0, 20.0, 0.0, 0.9],
                [51.0, 50.0, 20.0, 20.0, 0.0, 0.8], // same class, overlapping: dropped
                [51.0, 50.0, 20.0, 20.0, 1.0, 0.7], // other class: kept
                [150.0, 50.0, 20.0, 20.0, 0.0, 0.2], // under threshold
            ],
            2,
            1,
        );
        let c = candidates(&raw, YoloLayout::V8, 4, 2, 1, 0.25);
        assert_eq!(c.len(), 3);
        let kept = nms(c, 0.45, 300);
        assert_eq!(kept.len(), 2);
        assert_eq!((kept[0].class, kept[1].class), (0, 1));
        assert!((kept[0].score - 0.9).abs() < 1e-6);
    }

    #[test]
    fn masks_are_cropped_to_the_box_and_mapped_through_the_letterbox() {
        // One prototype, everywhere positive: the mask is the box.
        let lb = Letterbox::new((64, 48), (64, 64)); // pad 8 rows top
        let protos = vec![5.0f32; 16 * 16];
        let p = Prototypes {
            data: &protos,
            count: 1,
            height: 16,
            width: 16,
        };
        let c = Candidate {
            box_in: [10.0, 18.0, 30.0, 38.0],
            score: 0.9,
            class: 0,
            coeffs: vec![1.0],
        };
        let mut scratch = Vec::new();
        let m = instance_mask(&c, p, &lb, &mut scratch).unwrap_or_else(|| panic!("no mask"));
        assert_eq!(
            m.bbox(),
            Some(PixelBox {
                x0: 10,
                y0: 10,
                x1: 30,
                y1: 30
            })
        );
        assert_eq!(m.area(), 400);
        // A negative coefficient: no mask.
        let c = Candidate {
            coeffs: vec![-1.0],
            ..c
        };
        assert!(instance_mask(&c, p, &lb, &mut scratch).is_none());
    }
}
