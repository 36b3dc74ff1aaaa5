//! Set-of-Mark images (the paper's step 2, after microsoft/SoM): each detection's outline in its
//! own colour over a light tint, and its numeric id in a filled box at an interior point (the
//! mask pixel farthest from its border), so a VLM can answer by number.

use crate::error::Result;
use codegraph_core::{ImageRef, Mask, PixelBox};

/// Mark colours, cycled by id (distinct hues that read on photos).
pub const MARK_COLOURS: [[u8; 3]; 10] = [
    [230, 25, 75],
    [60, 180, 75],
    [0, 130, 200],
    [245, 130, 48],
    [145, 30, 180],
    [70, 240, 240],
    [240, 50, 230],
    [210, 245, 60],
    [250, 190, 212],
    [255, 225, 25],
];

/// How strongly a mask's pixels are tinted with its colour (0..1).
const TINT: f32 = 0.25;

/// One mark: its number and the mask it labels.
#[derive(Clone, Copy, Debug)]
pub struct Mark<'a> {
    /// The number drawn.
    pub id: u32,
    /// The object's mask (the image's size).
    pub mask: &'a Mask,
}

/// The interior point of a mask where its label goes: the pixel farthest from the background
/// (chamfer 3-4 distance inside the box), ties to the first in row order; `None` when empty.
pub fn mark_anchor(mask: &Mask) -> Option<(u32, u32)> {
    const FAR: u32 = u32::MAX / 4;
    let b = mask.bbox()?;
    let (w, h) = ((b.x1 - b.x0) as usize, (b.y1 - b.y0) as usize);
    let mut d = vec![0u32; w * h];
    let inside = |x: usize, y: usize| mask.get(b.x0 + x as u32, b.y0 + y as u32);
    for y in 0..h {
        for x in 0..w {
            if !inside(x, y) {
                continue;
            }
            // Outside the box counts as background.
            let mut v = FAR;
            let at = |xx: isize, yy: isize, d: &Vec<u32>| {
                if xx < 0 || yy < 0 || xx >= w as isize || yy >= h as isize {
                    0
                } else {
                    d[yy as usize * w + xx as usize]
                }
            };
            let (xi, yi) = (x as isize, y as isize);
            v = v.min(at(xi - 1, yi, &d) + 3).min(at(xi, yi - 1, &d) + 3);
            v = v
                .min(at(xi - 1, yi - 1, &d) + 4)
                .min(at(xi + 1, yi - 1, &d) + 4);
            d[y * w + x] = v;
        }
    }
    let mut best = (0u32, 0usize, 0usize);
    for y in (0..h).rev() {
        for x in (0..w).rev() {
            if d[y * w + x] == 0 {
                continue;
            }
            let at = |xx: isize, yy: isize, d: &Vec<u32>| {
                if xx < 0 || yy < 0 || xx >= w as isize || yy >= h as isize {
                    0
                } else {
                    d[yy as usize * w + xx as usize]
                }
            };
            let (xi, yi) = (x as isize, y as isize);
            let mut v = d[y * w + x];
            v = v.min(at(xi + 1, yi, &d) + 3).min(at(xi, yi + 1, &d) + 3);
            v = v
                .min(at(xi + 1, yi + 1, &d) + 4)
                .min(at(xi - 1, yi + 1, &d) + 4);
            d[y * w + x] = v;
            if v >= best.0 {
                best = (v, x, y);
            }
        }
    }
    (best.0 > 0).then(|| (b.x0 + best.1 as u32, b.y0 + best.2 as u32))
}

fn blend(px: &mut [u8], colour: [u8; 3], alpha: f32) {
    for (p, c) in px.iter_mut().zip(colour) {
        *p = (f32::from(*p) * (1.0 - alpha) + f32::from(c) * alpha).round() as u8;
    }
}

/// Draws `text` (ASCII) with the public-domain 8x8 font of the `font8x8` crate at an integer
/// `scale`, centred on `(cx, cy)` in a filled box of `background`, clamped into the image.
/// Returns the box drawn. A bitmap font at integer scale is crisp at mark sizes and needs no
/// font file or rasterizer.
pub fn draw_label(
    rgb: &mut [u8],
    width: u32,
    height: u32,
    text: &str,
    (cx, cy): (u32, u32),
    scale: u32,
    background: [u8; 3],
) -> Option<PixelBox> {
    let scale = scale.max(1);
    let glyph_px = 8 * scale;
    let pad = scale + 1;
    let text_w = glyph_px * text.chars().count() as u32;
    let (bw, bh) = (text_w + 2 * pad, glyph_px + 2 * pad);
    if bw > width || bh > height {
        return None;
    }
    let x0 = cx.saturating_sub(bw / 2).min(width - bw);
    let y0 = cy.saturating_sub(bh / 2).min(height - bh);
    let luminance = 0.299 * f32::from(background[0])
        + 0.587 * f32::from(background[1])
        + 0.114 * f32::from(background[2]);
    let ink = if luminance > 150.0 {
        [0, 0, 0]
    } else {
        [255, 255, 255]
    };
    for y in y0..y0 + bh {
        for x in x0..x0 + bw {
            let i = ((y * width + x) * 3) as usize;
            rgb[i..i + 3].copy_from_slice(&background);
        }
    }
    for (k, ch) in text.chars().enumerate() {
        let glyph = font8x8::legacy::BASIC_LEGACY
            .get(ch as usize)
            .copied()
            .unwrap_or([0; 8]);
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8u32 {
                if bits >> col & 1 == 0 {
                    continue;
                }
                for sy in 0..scale {
                    for sx in 0..scale {
                        let x = x0 + pad + k as u32 * glyph_px + col * scale + sx;
                        let y = y0 + pad + row as u32 * scale + sy;
                        let i = ((y * width + x) * 3) as usize;
                        rgb[i..i + 3].copy_from_slice(&ink);
                    }
                }
            }
        }
    }
    Some(PixelBox {
        x0,
        y0,
        x1: x0 + bw,
        y1: y0 + bh,
    })
}

/// The Set-of-Mark image of `image`: every mark tinted, outlined (2 px) and numbered. Labels
/// scale with the image (8 px glyphs at 1/130 of the shorter side, 2 to 6 times).
pub fn draw_marks(image: ImageRef<'_>, marks: &[Mark<'_>]) -> Result<Vec<u8>> {
    let (w, h) = (image.width(), image.height());
    let mut rgb = image.rgb().to_vec();
    for m in marks {
        if m.mask.size() != (w, h) {
            return Err(codegraph_core::CoreError::MaskSizeMismatch {
                left_width: w,
                left_height: h,
                right_width: m.mask.width(),
                right_height: m.mask.height(),
            }
            .into());
        }
    }
    for m in marks {
        let colour = MARK_COLOURS[m.id as usize % MARK_COLOURS.len()];
        let Some(b) = m.mask.bbox() else { continue };
        let outline = m.mask.difference(&m.mask.erode(2))?;
        for y in b.y0..b.y1 {
            for x in b.x0..b.x1 {
                let i = ((y * w + x) * 3) as usize;
                if outline.get(x, y) {
                    rgb[i..i + 3].copy_from_slice(&colour);
                } else if m.mask.get(x, y) {
                    blend(&mut rgb[i..i + 3], colour, TINT);
                }
            }
        }
    }
    let scale = (w.min(h) / 130).clamp(2, 6);
    for m in marks {
        let colour = MARK_COLOURS[m.id as usize % MARK_COLOURS.len()];
        if let Some(anchor) = mark_anchor(m.mask) {
            draw_label(&mut rgb, w, h, &m.id.to_string(), anchor, scale, colour);
        }
    }
    Ok(rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_anchor_is_deep_inside_even_for_a_ring() {
        // An L shape: the anchor is in the thick part, not at the centroid.
        let l = Mask::from_fn(40, 40, |x, y| (x < 20 && y < 40) || (y >= 30 && x < 40))
            .unwrap_or_else(|e| panic!("{e}"));
        let (x, y) = mark_anchor(&l).unwrap_or_else(|| panic!("empty"));
        assert!(l.get(x, y));
        assert!((5..15).contains(&x), "{x},{y}");
        // A ring's centroid is a hole; the anchor never is.
        let ring = Mask::from_fn(30, 30, |x, y| {
            let d = ((x as f32 - 15.0).powi(2) + (y as f32 - 15.0).powi(2)).sqrt();
            (8.0..14.0).contains(&d)
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let (x, y) = mark_anchor(&ring).unwrap_or_else(|| panic!("empty"));
        assert!(ring.get(x, y));
        assert_eq!(
            mark_anchor(&Mask::new(4, 4).unwrap_or_else(|e| panic!("{e}"))),
            None
        );
    }

    #[test]
    fn marks_draw_outline_tint_and_number() {
        let rgb = vec![100u8; 64 * 48 * 3];
        let image = ImageRef::new(64, 48, &rgb).unwrap_or_else(|e| panic!("{e}"));
        let mask = Mask::from_fn(64, 48, |x, y| (10..50).contains(&x) && (8..40).contains(&y))
            .unwrap_or_else(|e| panic!("{e}"));
        let out =
            draw_marks(image, &[Mark { id: 7, mask: &mask }]).unwrap_or_else(|e| panic!("{e}"));
        let px = |x: u32, y: u32| {
            let i = ((y * 64 + x) * 3) as usize;
            [out[i], out[i + 1], out[i + 2]]
        };
        let colour = MARK_COLOURS[7];
        assert_eq!(px(10, 20), colour, "outline");
        assert_eq!(px(5, 5), [100, 100, 100], "outside untouched");
        assert_ne!(px(14, 12), [100, 100, 100], "tinted inside");
        // The label box is the mark's colour with ink in it.
        let label: Vec<[u8; 3]> = (22..42)
            .flat_map(|x| (16..32).map(move |y| (x, y)))
            .map(|(x, y)| px(x, y))
            .collect();
        assert!(label.contains(&colour));
        assert!(label.contains(&[0, 0, 0]) || label.contains(&[255, 255, 255]));
    }
}
