//! Morphology (square structuring element) and the filled convex hull.

use super::{Mask, PixelBox};

impl Mask {
    /// Dilation by a `(2r+1) x (2r+1)` square: every pixel within Chebyshev distance
    /// `radius_px` of a set pixel becomes set.
    #[must_use]
    pub fn dilate(&self, radius_px: u32) -> Mask {
        let Some(bbox) = self.bbox() else {
            return self.clone();
        };
        if radius_px == 0 {
            return self.clone();
        }
        let mut horizontal = self.empty_like();
        for y in bbox.y0..bbox.y1 {
            let row = horizontal.row_mut(y);
            row.copy_from_slice(self.row(y));
            for _ in 0..radius_px.min(self.width) {
                spread_row_once(row);
            }
        }
        horizontal.clear_padding();
        // Vertical pass: OR of the horizontally dilated rows within `radius_px`.
        let out_box = bbox.expand(radius_px, self.width, self.height);
        let mut out = self.empty_like();
        let wpr = self.words_per_row;
        for y in out_box.y0..out_box.y1 {
            let lo = y.saturating_sub(radius_px).max(bbox.y0);
            let hi = (y + radius_px + 1).min(bbox.y1);
            let start = y as usize * wpr;
            for src in lo..hi {
                let src_row = horizontal.row(src);
                for (dst, s) in out.words[start..start + wpr].iter_mut().zip(src_row) {
                    *dst |= s;
                }
            }
        }
        out
    }

    /// Erosion by a `(2r+1) x (2r+1)` square. Pixels outside the image do not erode (a full mask
    /// stays full), so erosion is the complement of dilating the complement.
    #[must_use]
    pub fn erode(&self, radius_px: u32) -> Mask {
        if radius_px == 0 {
            return self.clone();
        }
        let Some(bbox) = self.bbox() else {
            return self.clone();
        };
        // Only background within `radius_px` of the mask can erode it, so the complement is
        // taken in the box around the mask (cost of the box, not of the image) and its
        // dilation cut out; the same as `complement().dilate(r).complement()`.
        let mut background = self.empty_like();
        background.fill_box(bbox.expand(radius_px, self.width, self.height));
        for (b, m) in background.words.iter_mut().zip(&self.words) {
            *b &= !*m;
        }
        let grown = background.dilate(radius_px);
        let mut out = self.clone();
        for (o, g) in out.words.iter_mut().zip(&grown.words) {
            *o &= !*g;
        }
        out
    }

    /// The mask moved by `(dx_px, dy_px)`; pixels moved outside the image are dropped.
    #[must_use]
    pub fn translated(&self, dx_px: i32, dy_px: i32) -> Mask {
        let mut out = self.empty_like();
        let Some(bbox) = self.bbox() else {
            return out;
        };
        for y in bbox.y0..bbox.y1 {
            let ny = i64::from(y) + i64::from(dy_px);
            if ny < 0 || ny >= i64::from(self.height) {
                continue;
            }
            for (i, &word) in self.row(y).iter().enumerate() {
                let mut bits = word;
                while bits != 0 {
                    let nx = (i * 64) as i64 + i64::from(bits.trailing_zeros()) + i64::from(dx_px);
                    if nx >= 0 && nx < i64::from(self.width) {
                        out.set_unchecked(nx as u32, ny as u32);
                    }
                    bits &= bits - 1;
                }
            }
        }
        out
    }

    /// The filled convex hull of the set pixels: every pixel whose centre lies in the convex
    /// hull of the set pixels' centres. Empty for an empty mask.
    #[must_use]
    pub fn convex_hull(&self) -> Mask {
        let mut out = self.empty_like();
        let Some(bbox) = self.bbox() else {
            return out;
        };
        let points = self.row_extreme_points(bbox);
        let hull = convex_hull(points);
        for y in bbox.y0..bbox.y1 {
            if let Some((x0, x1)) = hull_span(&hull, i64::from(y)) {
                out.fill_row_span(y, x0, x1.min(self.width));
            }
        }
        out
    }

    /// The leftmost and rightmost set pixel of every non-empty row in `bbox`, as `(x, y)`.
    fn row_extreme_points(&self, bbox: PixelBox) -> Vec<(i64, i64)> {
        let mut points = Vec::with_capacity(2 * bbox.height() as usize);
        for y in bbox.y0..bbox.y1 {
            let row = self.row(y);
            let first = row.iter().position(|&w| w != 0);
            let last = row.iter().rposition(|&w| w != 0);
            if let (Some(f), Some(l)) = (first, last) {
                let left = f as i64 * 64 + i64::from(row[f].trailing_zeros());
                let right = l as i64 * 64 + 63 - i64::from(row[l].leading_zeros());
                points.push((left, i64::from(y)));
                if right != left {
                    points.push((right, i64::from(y)));
                }
            }
        }
        points
    }
}

/// Shifts a set-bit row one pixel left and right (a 3-wide horizontal dilation), across words.
fn spread_row_once(row: &mut [u64]) {
    let mut previous = 0u64; // the original value of the word before `i`
    for i in 0..row.len() {
        let word = row[i];
        let next = row.get(i + 1).copied().unwrap_or(0);
        row[i] = word | (word << 1) | (previous >> 63) | (word >> 1) | (next << 63);
        previous = word;
    }
}

/// Andrew's monotone chain over integer points (exact arithmetic); returns the hull
/// counter-clockwise without repeating the first point.
fn convex_hull(mut points: Vec<(i64, i64)>) -> Vec<(i64, i64)> {
    points.sort_unstable();
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: (i64, i64), a: (i64, i64), b: (i64, i64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(i64, i64)> = Vec::with_capacity(points.len() + 1);
    for &p in &points {
        while hull.len() >= 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0 {
            hull.pop();
        }
        hull.push(p);
    }
    let lower_len = hull.len() + 1;
    for &p in points.iter().rev().skip(1) {
        while hull.len() >= lower_len && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0 {
            hull.pop();
        }
        hull.push(p);
    }
    hull.pop();
    hull
}

/// The pixel columns `[x0, x1)` whose centres lie in the hull on row `y`.
fn hull_span(hull: &[(i64, i64)], y: i64) -> Option<(u32, u32)> {
    const EPS: f64 = 1e-9;
    match hull.len() {
        0 => return None,
        1 => {
            let (x, py) = hull[0];
            return (py == y).then_some((x as u32, x as u32 + 1));
        }
        _ => {}
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..hull.len() {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let (ya, yb) = (a.1.min(b.1), a.1.max(b.1));
        if y < ya || y > yb {
            continue;
        }
        if a.1 == b.1 {
            lo = lo.min(a.0.min(b.0) as f64);
            hi = hi.max(a.0.max(b.0) as f64);
        } else {
            let t = (y - a.1) as f64 / (b.1 - a.1) as f64;
            let x = a.0 as f64 + t * (b.0 - a.0) as f64;
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    if lo > hi {
        return None;
    }
    let x0 = (lo - EPS).ceil().max(0.0) as u32;
    let x1 = (hi + EPS).floor().max(0.0) as u32 + 1;
    Some((x0, x1))
}
