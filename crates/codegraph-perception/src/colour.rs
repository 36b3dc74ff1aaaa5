//! Colour names from pixels: the `color` attribute of a detection when its segmenter gives
//! none.
//!
//! An object's pixels are shaded (one side faces the light) and may carry highlights, and a
//! segmenter's mask spills onto its surroundings. So the estimate uses its lit interior: the
//! mask loses [`HALO_PX`] boundary pixels (when a quarter of it remains), then pixels are ordered by luminance, and the band between the 60th
//! and 95th percentiles (above the shadows, below specular highlights) is averaged in linear
//! RGB. That colour is converted to CIELAB (D65) and matched to [`PALETTE`] by a colour
//! difference in lightness, chroma and hue with lightness and chroma weighted ½ (lighting
//! scales them; it keeps the hue). Achromatic colours (black, gray,
//! white) compete only with each other when the chroma is under [`ACHROMATIC_MAX_CHROMA`],
//! chromatic ones otherwise, so a dark blue is never "black" and a pale gray never "blue".
//! The confidence is the margin to the second-best match, `1 - d1 / d2`; a match farther than
//! [`MAX_MATCH_DISTANCE`] is unknown (`None`).

use codegraph_core::{ImageRef, Mask};

/// The named colours and their reference sRGB values. The references of the eight colours
/// the simulator paints (black, white, red, orange, yellow, green, blue, pink) are its own
/// object colours, so the simulator test checks tolerance to shading, not naming accuracy on
/// real objects: with CSS's named colours as references instead, 333 of the 429 shaded
/// objects it checks are named right (saturated red reads as brown).
pub const PALETTE: [(&str, [u8; 3]); 12] = [
    ("black", [25, 25, 28]),
    ("gray", [128, 128, 128]),
    ("white", [235, 235, 232]),
    ("red", [205, 35, 35]),
    ("orange", [235, 125, 25]),
    ("yellow", [228, 205, 35]),
    ("green", [40, 165, 60]),
    ("cyan", [40, 185, 200]),
    ("blue", [35, 70, 205]),
    ("purple", [125, 55, 170]),
    ("pink", [235, 120, 180]),
    ("brown", [115, 70, 35]),
];

/// Pixels dropped from a mask's boundary before its colour is estimated (a segmenter's halo).
pub const HALO_PX: u32 = 2;

/// Chroma (CIELAB C*) under which a colour is black, gray or white.
pub const ACHROMATIC_MAX_CHROMA: f32 = 14.0;

/// Weighted ΔE beyond which no palette colour is claimed.
pub const MAX_MATCH_DISTANCE: f32 = 45.0;

/// Fewest pixels a colour is estimated from.
const MIN_PIXELS: usize = 16;

/// Most pixels read per estimate (a regular subsample beyond).
const MAX_PIXELS: usize = 8192;

/// A colour estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct ColourEstimate {
    /// The palette name.
    pub name: &'static str,
    /// `1 - d1 / d2` in `[0, 1]`: 0 when the two best matches are equally near.
    pub confidence: f32,
    /// The estimated colour in CIELAB (L*, a*, b*).
    pub lab: [f32; 3],
}

/// The sRGB transfer function undone, for one 8-bit channel.
fn linear_of(c: u8) -> f32 {
    let c = f32::from(c) / 255.0;
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// [`linear_of`] by table: every detection of every step reads thousands of pixels.
fn linear(c: u8) -> f32 {
    static TABLE: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| std::array::from_fn(|i| linear_of(i as u8)))[usize::from(c)]
}

/// CIELAB (D65) of a linear-light RGB colour.
fn lab_of_linear([r, g, b]: [f32; 3]) -> [f32; 3] {
    let x = 0.412_456_4 * r + 0.357_576_1 * g + 0.180_437_5 * b;
    let y = 0.212_672_9 * r + 0.715_152_2 * g + 0.072_175 * b;
    let z = 0.019_333_9 * r + 0.119_192 * g + 0.950_304_1 * b;
    let f = |t: f32| {
        if t > 0.008_856 {
            t.cbrt()
        } else {
            7.787 * t + 16.0 / 116.0
        }
    };
    let (fx, fy, fz) = (f(x / 0.950_47), f(y), f(z / 1.088_83));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// CIELAB (D65) of an sRGB colour.
pub fn srgb_to_lab(rgb: [u8; 3]) -> [f32; 3] {
    lab_of_linear(rgb.map(linear))
}

/// The colour difference used for matching: in CIELAB's lightness, chroma and hue, with
/// lightness and chroma weighted ½ and hue in full (ΔH* as in CIE94), because shading and
/// exposure scale lightness and chroma but keep the hue.
fn distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    let (ca, cb) = (a[1].hypot(a[2]), b[1].hypot(b[2]));
    let da = a[1] - b[1];
    let db = a[2] - b[2];
    let dc = ca - cb;
    // ΔH² = Δa² + Δb² - ΔC² (never negative up to rounding).
    let dh2 = (da * da + db * db - dc * dc).max(0.0);
    ((0.5 * (a[0] - b[0])).powi(2) + (0.5 * dc).powi(2) + dh2).sqrt()
}

/// The palette colour nearest to a CIELAB colour, with its confidence; `None` if none is near.
pub fn name_lab(lab: [f32; 3]) -> Option<ColourEstimate> {
    let chroma = lab[1].hypot(lab[2]);
    let achromatic = |name: &str| matches!(name, "black" | "gray" | "white");
    let mut distances: Vec<(f32, &'static str)> = PALETTE
        .iter()
        .filter(|(name, _)| achromatic(name) == (chroma < ACHROMATIC_MAX_CHROMA))
        .map(|(name, rgb)| (distance(lab, srgb_to_lab(*rgb)), *name))
        .collect();
    distances.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (d1, name) = *distances.first()?;
    if d1 > MAX_MATCH_DISTANCE {
        return None;
    }
    let d2 = distances.get(1).map_or(f32::INFINITY, |d| d.0);
    let confidence = if d2.is_finite() && d2 > 0.0 {
        (1.0 - d1 / d2).clamp(0.0, 1.0)
    } else {
        1.0
    };
    Some(ColourEstimate {
        name,
        confidence,
        lab,
    })
}

/// The colour of the pixels of `image` under `mask` (see the module docs); `None` for fewer
/// than 16 pixels or no near palette colour.
pub fn colour_of(image: ImageRef<'_>, mask: &Mask) -> Option<ColourEstimate> {
    // A segmenter's mask spills a pixel or two onto what surrounds the object (a bright plate
    // under a small cube outshines it): use the interior when enough of it remains.
    let interior = mask.erode(HALO_PX);
    let mask = if interior.area() >= (mask.area() / 4).max(MIN_PIXELS as u64) {
        &interior
    } else {
        mask
    };
    let bbox = mask.bbox()?;
    let area = usize::try_from(mask.area()).unwrap_or(usize::MAX);
    let stride = area.div_ceil(MAX_PIXELS).max(1);
    let mut pixels: Vec<([f32; 3], f32)> = Vec::with_capacity(area.min(MAX_PIXELS));
    let mut i = 0usize;
    for y in bbox.y0..bbox.y1 {
        for x in bbox.x0..bbox.x1 {
            if !mask.get(x, y) {
                continue;
            }
            i += 1;
            if !i.is_multiple_of(stride) {
                continue;
            }
            if let Some(px) = image.pixel(x, y) {
                let rgb = px.map(linear);
                let luminance = 0.212_672_9 * rgb[0] + 0.715_152_2 * rgb[1] + 0.072_175 * rgb[2];
                pixels.push((rgb, luminance));
            }
        }
    }
    if pixels.len() < MIN_PIXELS {
        return None;
    }
    // The 60th-95th percentile band by luminance, by two selections instead of a sort.
    let n = pixels.len();
    let (lo, hi) = (n * 60 / 100, (n * 95 / 100).max(n * 60 / 100 + 1));
    let by_luminance = |a: &([f32; 3], f32), b: &([f32; 3], f32)| a.1.total_cmp(&b.1);
    pixels.select_nth_unstable_by(hi - 1, by_luminance);
    let below_hi = &mut pixels[..hi];
    below_hi.select_nth_unstable_by(lo, by_luminance);
    let band = &below_hi[lo..];
    let mut mean = [0f32; 3];
    for (rgb, _) in band {
        for (m, v) in mean.iter_mut().zip(rgb) {
            *m += v;
        }
    }
    let mean = mean.map(|m| m / band.len() as f32);
    name_lab(lab_of_linear(mean))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_palette_names_itself_with_full_confidence_margins() {
        for (name, rgb) in PALETTE {
            let e = name_lab(srgb_to_lab(rgb)).unwrap_or_else(|| panic!("{name}"));
            assert_eq!(e.name, name);
            assert!(e.confidence > 0.3, "{name}: {e:?}");
        }
        // Known CIELAB values: white is L 100, black L 0.
        let white = srgb_to_lab([255, 255, 255]);
        assert!(
            (white[0] - 100.0).abs() < 0.1 && white[1].abs() < 0.1,
            "{white:?}"
        );
        assert!(srgb_to_lab([0, 0, 0])[0].abs() < 0.1);
    }

    /// A square patch of `rgb`, shaded from 40 % to 100 % left to right, with a white
    /// highlight in one corner.
    fn shaded_patch(rgb: [u8; 3]) -> (Vec<u8>, Mask) {
        let (w, h) = (40u32, 40u32);
        let mut pixels = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for x in 0..w {
                let px = if x > 34 && y < 5 {
                    [255, 255, 255]
                } else {
                    let shade = 0.4 + 0.6 * x as f32 / (w - 1) as f32;
                    rgb.map(|c| (f32::from(c) * shade) as u8)
                };
                pixels.extend_from_slice(&px);
            }
        }
        let mask = Mask::from_fn(w, h, |_, _| true).unwrap_or_else(|e| panic!("{e}"));
        (pixels, mask)
    }

    #[test]
    fn shading_and_highlights_do_not_change_the_name() {
        for (name, rgb) in PALETTE {
            let (pixels, mask) = shaded_patch(rgb);
            let image = ImageRef::new(40, 40, &pixels).unwrap_or_else(|e| panic!("{e}"));
            let e = colour_of(image, &mask).unwrap_or_else(|| panic!("{name}: unknown"));
            assert_eq!(e.name, name, "{e:?}");
        }
    }

    #[test]
    fn too_few_pixels_or_no_near_colour_is_unknown() {
        let pixels = vec![200u8; 5 * 3 * 3];
        let image = ImageRef::new(5, 3, &pixels).unwrap_or_else(|e| panic!("{e}"));
        let mask = Mask::from_fn(5, 3, |_, _| true).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(colour_of(image, &mask), None, "15 pixels");
        let four = Mask::from_fn(4, 4, |_, _| true).unwrap_or_else(|e| panic!("{e}"));
        let grey = vec![128u8; 4 * 4 * 3];
        let image = ImageRef::new(4, 4, &grey).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            colour_of(image, &four).map(|e| e.name),
            Some("gray"),
            "16 pixels"
        );
        // A CIELAB colour far from every palette entry (beyond the gamut of the palette).
        assert_eq!(name_lab([50.0, 0.0, -120.0]).map(|e| e.name), None);
    }
}
