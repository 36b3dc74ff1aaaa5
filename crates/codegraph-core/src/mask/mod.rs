//! Binary masks, bit-packed row-major: one bit per pixel, 64 pixels per word.
//!
//! Bit-packing makes the hot operations of relation induction (areas, intersections, dilation)
//! word-parallel popcounts and shifts. Pixel `(x, y)` lives in word `y * words_per_row + x / 64`,
//! bit `x % 64`; padding bits past the width are always zero.

mod codec;
mod geometry;
mod morph;

pub(crate) use codec::check_buffer;
pub use codec::{CocoRle, IdBuffer};
pub use geometry::{PixelBox, PixelPoint};

use crate::error::{CoreError, Result};
use std::fmt;

/// The largest accepted mask side, in pixels (guards against absurd allocations from bad input).
pub const MAX_MASK_SIDE_PX: u32 = 16_384;

/// Area, tight bounding box and centroid of a non-empty mask.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaskSummary {
    /// Number of set pixels.
    pub area: u64,
    /// Tight half-open bounding box.
    pub bbox: PixelBox,
    /// Centre of mass (pixel centres at `+0.5`).
    pub centroid: PixelPoint,
}

/// A binary image mask of `width x height` pixels.
#[derive(Clone, PartialEq, Eq, Hash)]
pub struct Mask {
    width: u32,
    height: u32,
    words_per_row: usize,
    words: Vec<u64>,
}

impl fmt::Debug for Mask {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Mask")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("area", &self.area())
            .field("bbox", &self.bbox())
            .finish_non_exhaustive()
    }
}

impl Mask {
    /// An empty (all background) mask.
    pub fn new(width: u32, height: u32) -> Result<Self> {
        if width > MAX_MASK_SIDE_PX || height > MAX_MASK_SIDE_PX {
            return Err(CoreError::MaskTooLarge {
                width: u64::from(width),
                height: u64::from(height),
                max: MAX_MASK_SIDE_PX,
            });
        }
        let words_per_row = (width as usize).div_ceil(64);
        Ok(Self {
            width,
            height,
            words_per_row,
            words: vec![0; words_per_row * height as usize],
        })
    }

    /// A mask whose pixel `(x, y)` is `f(x, y)`.
    pub fn from_fn(width: u32, height: u32, mut f: impl FnMut(u32, u32) -> bool) -> Result<Self> {
        let mut mask = Self::new(width, height)?;
        for y in 0..height {
            for x in 0..width {
                if f(x, y) {
                    mask.set_unchecked(x, y);
                }
            }
        }
        Ok(mask)
    }

    /// A mask whose pixel `(x, y)` is `f(x, y)` inside `region` (clipped to the mask) and
    /// background elsewhere; `f` is called only inside the region, so building an instance mask
    /// costs its box, not the image.
    pub fn from_fn_in(
        width: u32,
        height: u32,
        region: PixelBox,
        mut f: impl FnMut(u32, u32) -> bool,
    ) -> Result<Self> {
        let mut mask = Self::new(width, height)?;
        for y in region.y0..region.y1.min(height) {
            for x in region.x0..region.x1.min(width) {
                if f(x, y) {
                    mask.set_unchecked(x, y);
                }
            }
        }
        Ok(mask)
    }

    /// An empty mask of the same size (cannot fail: the size was already accepted).
    #[must_use]
    pub fn empty_like(&self) -> Mask {
        Mask {
            width: self.width,
            height: self.height,
            words_per_row: self.words_per_row,
            words: vec![0; self.words.len()],
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// `(width, height)`.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Whether pixel `(x, y)` is set; `false` outside the mask.
    pub fn get(&self, x: u32, y: u32) -> bool {
        if x >= self.width || y >= self.height {
            return false;
        }
        let word = self.words[self.word_index(x, y)];
        (word >> (x % 64)) & 1 == 1
    }

    /// Sets pixel `(x, y)` to `value`.
    pub fn set(&mut self, x: u32, y: u32, value: bool) -> Result<()> {
        if x >= self.width || y >= self.height {
            return Err(CoreError::OutOfBounds {
                x,
                y,
                width: self.width,
                height: self.height,
            });
        }
        let index = self.word_index(x, y);
        let bit = 1u64 << (x % 64);
        if value {
            self.words[index] |= bit;
        } else {
            self.words[index] &= !bit;
        }
        Ok(())
    }

    /// Sets every pixel of the half-open box `[x0, x1) x [y0, y1)`, clipped to the mask.
    pub fn fill_box(&mut self, bbox: PixelBox) {
        let x1 = bbox.x1.min(self.width);
        let y1 = bbox.y1.min(self.height);
        for y in bbox.y0..y1 {
            self.fill_row_span(y, bbox.x0, x1);
        }
    }

    /// Sets every pixel whose centre lies within `radius_px` of `centre_px`, clipped to the mask.
    pub fn fill_disk(&mut self, centre_px: PixelPoint, radius_px: f32) {
        self.fill_ellipse(centre_px, radius_px, radius_px);
    }

    /// Sets every pixel whose centre lies in the axis-aligned ellipse, clipped to the mask.
    pub fn fill_ellipse(&mut self, centre_px: PixelPoint, radius_x_px: f32, radius_y_px: f32) {
        if !(radius_x_px > 0.0 && radius_y_px > 0.0) {
            return;
        }
        let y_min = (centre_px.y - radius_y_px - 0.5).floor().max(0.0) as u32;
        let y_max = ((centre_px.y + radius_y_px).ceil().max(0.0) as u32).min(self.height);
        for y in y_min..y_max {
            let dy = (y as f32 + 0.5 - centre_px.y) / radius_y_px;
            let rest = 1.0 - dy * dy;
            if rest < 0.0 {
                continue;
            }
            let half = radius_x_px * rest.sqrt();
            let x0 = (centre_px.x - half - 0.5).ceil().max(0.0) as u32;
            let x1 = ((centre_px.x + half - 0.5).floor() + 1.0).max(0.0) as u32;
            self.fill_row_span(y, x0, x1.min(self.width));
        }
    }

    /// Number of set pixels.
    pub fn area(&self) -> u64 {
        self.words.iter().map(|w| u64::from(w.count_ones())).sum()
    }

    /// Whether no pixel is set.
    pub fn is_empty(&self) -> bool {
        self.words.iter().all(|&w| w == 0)
    }

    /// The tight half-open bounding box of the set pixels, `None` when empty.
    pub fn bbox(&self) -> Option<PixelBox> {
        let mut rows = (0..self.height).filter(|&y| self.row(y).iter().any(|&w| w != 0));
        let y0 = rows.next()?;
        let y1 = rows.next_back().unwrap_or(y0) + 1;
        let (mut x0, mut x1) = (u32::MAX, 0);
        for y in y0..y1 {
            for (i, &word) in self.row(y).iter().enumerate() {
                if word != 0 {
                    let base = (i * 64) as u32;
                    x0 = x0.min(base + word.trailing_zeros());
                    x1 = x1.max(base + 64 - word.leading_zeros());
                }
            }
        }
        Some(PixelBox { x0, y0, x1, y1 })
    }

    /// Centre of mass of the set pixels (pixel centres at `+0.5`), `None` when empty.
    pub fn centroid(&self) -> Option<PixelPoint> {
        self.summary().map(|s| s.centroid)
    }

    /// Area, bounding box and centroid in one pass over the words; `None` when empty.
    pub fn summary(&self) -> Option<MaskSummary> {
        let (mut sum_x, mut sum_y, mut area) = (0u64, 0u64, 0u64);
        let (mut x0, mut x1, mut y0, mut y1) = (u32::MAX, 0u32, u32::MAX, 0u32);
        for y in 0..self.height {
            for (i, &word) in self.row(y).iter().enumerate() {
                if word == 0 {
                    continue;
                }
                let n = u64::from(word.count_ones());
                let base = (i * 64) as u64;
                area += n;
                sum_y += u64::from(y) * n;
                sum_x += base * n + bit_index_sum(word);
                x0 = x0.min(base as u32 + word.trailing_zeros());
                x1 = x1.max(base as u32 + 64 - word.leading_zeros());
                y0 = y0.min(y);
                y1 = y + 1;
            }
        }
        (area > 0).then(|| MaskSummary {
            area,
            bbox: PixelBox { x0, y0, x1, y1 },
            centroid: PixelPoint::new(
                (sum_x as f64 / area as f64 + 0.5) as f32,
                (sum_y as f64 / area as f64 + 0.5) as f32,
            ),
        })
    }

    /// Number of set pixels inside `region`.
    pub fn area_within(&self, region: PixelBox) -> u64 {
        let (w0, w1) = self.word_range(region);
        let mut total = 0u64;
        for y in region.y0..region.y1.min(self.height) {
            let row = &self.row(y)[w0..w1];
            total += row.iter().map(|w| u64::from(w.count_ones())).sum::<u64>();
        }
        total
    }

    /// `|self ∩ other|`.
    pub fn intersection_area(&self, other: &Mask) -> Result<u64> {
        self.check_same_size(other)?;
        Ok(self
            .words
            .iter()
            .zip(&other.words)
            .map(|(a, b)| u64::from((a & b).count_ones()))
            .sum())
    }

    /// `|self ∩ other|`, counting only rows and words that `region` touches. The caller knows
    /// both masks are empty outside `region` (e.g. the intersection of their boxes). Masks of
    /// different sizes are of different images: they share no pixel (0, never a panic).
    pub(crate) fn intersection_area_within(&self, other: &Mask, region: PixelBox) -> u64 {
        if self.size() != other.size() {
            return 0;
        }
        let (w0, w1) = self.word_range(region);
        let mut total = 0u64;
        for y in region.y0..region.y1.min(self.height) {
            let start = y as usize * self.words_per_row;
            let a = &self.words[start + w0..start + w1];
            let b = &other.words[start + w0..start + w1];
            total += a
                .iter()
                .zip(b)
                .map(|(a, b)| u64::from((a & b).count_ones()))
                .sum::<u64>();
        }
        total
    }

    /// `|self ∪ other|`.
    pub fn union_area(&self, other: &Mask) -> Result<u64> {
        self.check_same_size(other)?;
        Ok(self
            .words
            .iter()
            .zip(&other.words)
            .map(|(a, b)| u64::from((a | b).count_ones()))
            .sum())
    }

    /// Intersection over union in `[0, 1]`; two empty masks have IoU 0.
    pub fn iou(&self, other: &Mask) -> Result<f64> {
        let union = self.union_area(other)?;
        if union == 0 {
            return Ok(0.0);
        }
        Ok(self.intersection_area(other)? as f64 / union as f64)
    }

    /// Fraction of `self`'s pixels that are also in `outer`: `|self ∩ outer| / |self|`
    /// (0 when `self` is empty).
    pub fn containment_in(&self, outer: &Mask) -> Result<f64> {
        let area = self.area();
        if area == 0 {
            self.check_same_size(outer)?;
            return Ok(0.0);
        }
        Ok(self.intersection_area(outer)? as f64 / area as f64)
    }

    /// The pixel-wise AND.
    pub fn intersection(&self, other: &Mask) -> Result<Mask> {
        self.zip_words(other, |a, b| a & b)
    }

    /// The pixel-wise OR.
    pub fn union(&self, other: &Mask) -> Result<Mask> {
        self.zip_words(other, |a, b| a | b)
    }

    /// The pixels of `self` not in `other`.
    pub fn difference(&self, other: &Mask) -> Result<Mask> {
        self.zip_words(other, |a, b| a & !b)
    }

    /// ORs `other` into `self` in place.
    pub fn union_in_place(&mut self, other: &Mask) -> Result<()> {
        self.check_same_size(other)?;
        for (a, b) in self.words.iter_mut().zip(&other.words) {
            *a |= b;
        }
        Ok(())
    }

    /// The complement within the mask's bounds.
    #[must_use]
    pub fn complement(&self) -> Mask {
        let mut out = self.clone();
        for w in &mut out.words {
            *w = !*w;
        }
        out.clear_padding();
        out
    }

    /// Number of pixels of `other` within `tolerance_px` (Chebyshev distance) of a pixel of `self`:
    /// the length of their shared boundary band. Disjoint masks that touch have a positive
    /// contact; with `tolerance_px = 0` this is the plain intersection area.
    pub fn boundary_contact(&self, other: &Mask, tolerance_px: u32) -> Result<u64> {
        self.check_same_size(other)?;
        self.dilate(tolerance_px).intersection_area(other)
    }

    pub(crate) fn check_same_size(&self, other: &Mask) -> Result<()> {
        if self.size() == other.size() {
            Ok(())
        } else {
            Err(CoreError::MaskSizeMismatch {
                left_width: self.width,
                left_height: self.height,
                right_width: other.width,
                right_height: other.height,
            })
        }
    }

    fn zip_words(&self, other: &Mask, op: impl Fn(u64, u64) -> u64) -> Result<Mask> {
        self.check_same_size(other)?;
        let mut out = self.clone();
        for (a, b) in out.words.iter_mut().zip(&other.words) {
            *a = op(*a, *b);
        }
        Ok(out)
    }

    fn word_index(&self, x: u32, y: u32) -> usize {
        y as usize * self.words_per_row + x as usize / 64
    }

    pub(crate) fn set_unchecked(&mut self, x: u32, y: u32) {
        let index = self.word_index(x, y);
        self.words[index] |= 1u64 << (x % 64);
    }

    pub(crate) fn row(&self, y: u32) -> &[u64] {
        let start = y as usize * self.words_per_row;
        &self.words[start..start + self.words_per_row]
    }

    pub(crate) fn row_mut(&mut self, y: u32) -> &mut [u64] {
        let start = y as usize * self.words_per_row;
        &mut self.words[start..start + self.words_per_row]
    }

    /// The word columns `[w0, w1)` that the x-range of `region` touches.
    fn word_range(&self, region: PixelBox) -> (usize, usize) {
        let w0 = (region.x0 as usize / 64).min(self.words_per_row);
        let w1 = (region.x1 as usize).div_ceil(64).min(self.words_per_row);
        (w0, w1.max(w0))
    }

    /// Sets pixels `[x0, x1)` of row `y` (caller clips to the mask).
    pub(crate) fn fill_row_span(&mut self, y: u32, x0: u32, x1: u32) {
        if x0 >= x1 || y >= self.height {
            return;
        }
        let row = self.row_mut(y);
        let (first, last) = (x0 as usize / 64, (x1 as usize - 1) / 64);
        for (i, word) in row.iter_mut().enumerate().take(last + 1).skip(first) {
            let lo = if i == first { x0 as usize % 64 } else { 0 };
            let hi = if i == last {
                (x1 as usize - 1) % 64 + 1
            } else {
                64
            };
            let bits = if hi - lo == 64 {
                u64::MAX
            } else {
                ((1u64 << (hi - lo)) - 1) << lo
            };
            *word |= bits;
        }
    }

    pub(crate) fn clear_padding(&mut self) {
        let tail = self.width as usize % 64;
        if tail == 0 || self.words_per_row == 0 {
            return;
        }
        let keep = (1u64 << tail) - 1;
        let wpr = self.words_per_row;
        for row in self.words.chunks_mut(wpr) {
            row[wpr - 1] &= keep;
        }
    }
}

/// Sum of the indices of the set bits of `word`: bit `k` of an index contributes `2^k` for every
/// set bit whose index has bit `k` set, so six popcounts replace a loop over the bits.
fn bit_index_sum(word: u64) -> u64 {
    const INDEX_BIT: [u64; 6] = [
        0xAAAA_AAAA_AAAA_AAAA,
        0xCCCC_CCCC_CCCC_CCCC,
        0xF0F0_F0F0_F0F0_F0F0,
        0xFF00_FF00_FF00_FF00,
        0xFFFF_0000_FFFF_0000,
        0xFFFF_FFFF_0000_0000,
    ];
    INDEX_BIT
        .iter()
        .enumerate()
        .map(|(k, m)| u64::from((word & m).count_ones()) << k)
        .sum()
}

#[cfg(test)]
mod tests;
