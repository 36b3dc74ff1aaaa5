//! Where an object meets the table in an image, from its mask alone: the point two views'
//! table-plane homography should map, rather than the centroid. A cup's centroid lies halfway up
//! it in an oblique view and near its rim in a top-down one, so centroids of tall objects sit
//! off the plane by different amounts in the two views (on 200 Swap Cups scenes, clutter 8,
//! the homography mapped a cup's centroid a median 12 % of the diagonal from its own, a
//! look-alike's 26 %; footprints 5.5 % against 22 %).
//!
//! - **Oblique views** (up in the world is up in the image): the middle of the mask's lowest
//!   rows, its front edge on the table.
//! - **Top-down views** (a wrist camera): world up points away from the image centre, so the
//!   mask's edge nearest the centre is the base, and the base's centre lies half the mask's
//!   width beyond it along that direction.

use crate::mask::{Mask, MaskSummary, PixelPoint};

/// Rows at the bottom of an oblique mask averaged for its front edge's middle.
const BOTTOM_ROWS: u32 = 3;

/// The footprint of a mask (with its `summary`) in a top-down (`top_down`) or oblique view.
pub(crate) fn footprint(mask: &Mask, summary: &MaskSummary, top_down: bool) -> PixelPoint {
    if top_down {
        top_down_footprint(mask, summary)
    } else {
        oblique_footprint(mask, summary)
    }
}

fn oblique_footprint(mask: &Mask, s: &MaskSummary) -> PixelPoint {
    let b = s.bbox;
    let last = b.y1.saturating_sub(1);
    let (mut sum, mut n) = (0.0f64, 0u32);
    for y in last.saturating_sub(BOTTOM_ROWS - 1).max(b.y0)..b.y1 {
        let mut xs = (b.x0..b.x1).filter(|&x| mask.get(x, y));
        if let Some(first) = xs.next() {
            let lastx = xs.next_back().unwrap_or(first);
            sum += 0.5 * f64::from(first + lastx) + 0.5;
            n += 1;
        }
    }
    if n == 0 {
        return s.centroid;
    }
    PixelPoint::new((sum / f64::from(n)) as f32, last as f32 + 0.5)
}

fn top_down_footprint(mask: &Mask, s: &MaskSummary) -> PixelPoint {
    let centre = (
        0.5 * f64::from(mask.width()),
        0.5 * f64::from(mask.height()),
    );
    let c = (f64::from(s.centroid.x), f64::from(s.centroid.y));
    let (dx, dy) = (c.0 - centre.0, c.1 - centre.1);
    let norm = dx.hypot(dy);
    if norm < 1.0 {
        return s.centroid;
    }
    // u: outward (world up), p: across it.
    let u = (dx / norm, dy / norm);
    let p = (-u.1, u.0);
    let (mut s_min, mut t_min, mut t_max) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    let b = s.bbox;
    for y in b.y0..b.y1 {
        for x in b.x0..b.x1 {
            if !mask.get(x, y) {
                continue;
            }
            let (px, py) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
            s_min = s_min.min(px * u.0 + py * u.1);
            let t = px * p.0 + py * p.1;
            t_min = t_min.min(t);
            t_max = t_max.max(t);
        }
    }
    if !s_min.is_finite() {
        return s.centroid;
    }
    let along = s_min + 0.5 * (t_max - t_min);
    let across = 0.5 * (t_min + t_max);
    PixelPoint::new(
        (along * u.0 + across * p.0) as f32,
        (along * u.1 + across * p.1) as f32,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mask::PixelBox;

    fn summary(m: &Mask) -> MaskSummary {
        m.summary().unwrap()
    }

    #[test]
    fn an_oblique_footprint_is_the_middle_of_the_bottom_edge() {
        let mut m = Mask::new(100, 80).unwrap();
        m.fill_box(PixelBox::new(40, 10, 60, 50));
        let f = footprint(&m, &summary(&m), false);
        assert!(
            (f.x - 50.0).abs() < 0.01 && (f.y - 49.5).abs() < 0.01,
            "{f:?}"
        );
    }

    #[test]
    fn a_top_down_footprint_of_a_disc_is_its_centre() {
        let mut m = Mask::new(200, 200).unwrap();
        m.fill_disk(PixelPoint::new(150.0, 100.0), 20.0);
        let f = footprint(&m, &summary(&m), true);
        assert!(
            (f.x - 150.0).abs() < 1.0 && (f.y - 100.0).abs() < 1.0,
            "{f:?}"
        );
    }

    #[test]
    fn a_top_down_footprint_of_a_tall_object_lies_towards_the_image_centre() {
        // A cup right of centre: base disc (r 15 at x 140) and the larger rim (r 18 at x 160)
        // displaced outward, joined.
        let mut m = Mask::new(200, 200).unwrap();
        m.fill_disk(PixelPoint::new(140.0, 100.0), 15.0);
        m.fill_disk(PixelPoint::new(160.0, 100.0), 18.0);
        m.fill_box(PixelBox::new(140, 85, 160, 115));
        let s = summary(&m);
        let f = footprint(&m, &s, true);
        assert!(
            f.x < s.centroid.x - 5.0,
            "{f:?} vs centroid {:?}",
            s.centroid
        );
        assert!(
            (f.x - 143.0).abs() < 2.5 && (f.y - 100.0).abs() < 1.0,
            "{f:?}"
        );
    }

    #[test]
    fn a_mask_at_the_image_centre_keeps_its_centroid() {
        let mut m = Mask::new(200, 200).unwrap();
        m.fill_disk(PixelPoint::new(100.0, 100.0), 10.0);
        let s = summary(&m);
        assert_eq!(footprint(&m, &s, true), s.centroid);
    }
}
