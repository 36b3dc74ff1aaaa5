//! The image motion of an uncalibrated view between two steps (a wrist camera moving with the
//! arm), estimated from the objects that are unambiguous in it: a node that is the only one of
//! its class and attributes grounded in the view, and a detection that is the only one it could
//! match. Without it a moving camera shifts every object at once, and two identical cubes, each
//! matched to whichever detection lies nearest its old position, trade ids.
//!
//! With at least five such anchors the motion is a plane homography (the table seen from a
//! camera that moved in 3D); with three or four, a similarity (translation, rotation about the
//! optical axis, scale: a downward camera moving over the table); with two, a translation.
//! Every fit has an anchor more than it needs, so an anchor that itself moved (an object
//! pushed, or one that left and came back elsewhere) shows as a disagreement: a fit whose
//! anchors disagree beyond `tolerance` is no estimate, and objects are then predicted where
//! they were last seen, as without it. One anchor proves nothing: no estimate.

use crate::association::homography::{self, fit_robust, Homography};
use crate::mask::PixelPoint;

/// An estimated image motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum ImageMotion {
    /// A projective map of the table's plane.
    Plane(Homography),
    /// `(u, v) = (a x - b y + tx, b x + a y + ty)`.
    Similarity { a: f64, b: f64, tx: f64, ty: f64 },
}

impl ImageMotion {
    /// Where a static point seen at `p` appears now, as a pixel shift.
    pub(super) fn shift(&self, p: PixelPoint) -> Option<(f32, f32)> {
        let (u, v) = match self {
            Self::Plane(h) => h.map(p)?,
            Self::Similarity { a, b, tx, ty } => {
                let (x, y) = (f64::from(p.x), f64::from(p.y));
                (a * x - b * y + tx, b * x + a * y + ty)
            }
        };
        let (dx, dy) = (u - f64::from(p.x), v - f64::from(p.y));
        (dx.is_finite() && dy.is_finite()).then_some((dx as f32, dy as f32))
    }
}

/// Fewest anchors for a homography (below: a similarity).
const PLANE_ANCHORS: usize = 5;

/// Scale changes a similarity may claim between two steps (a camera cannot halve or double
/// its distance to the table in one step).
const MAX_SCALE_CHANGE: f64 = 1.6;

/// Estimates the motion from `before -> now` anchor centroids; `None` when there are none, the
/// anchors disagree beyond `tolerance_px`, or the fit is implausible.
pub(super) fn estimate(
    before: &[PixelPoint],
    now: &[PixelPoint],
    tolerance_px: f64,
) -> Option<ImageMotion> {
    if before.is_empty() || before.len() != now.len() {
        return None;
    }
    if before.len() >= PLANE_ANCHORS {
        if let Some(h) = fit_robust(before, now, tolerance_px) {
            return Some(ImageMotion::Plane(h));
        }
    }
    if before.len() >= 3 {
        if let Some(m) = trimmed(before, now, tolerance_px, 3, similarity) {
            return Some(m);
        }
    }
    if before.len() >= 2 {
        return trimmed(before, now, tolerance_px, 2, translation);
    }
    None
}

/// `fit` on every anchor, dropping the worst-fitting one while some anchor is off by more than
/// `tolerance_px` and at least `fewest` remain.
fn trimmed(
    before: &[PixelPoint],
    now: &[PixelPoint],
    tolerance_px: f64,
    fewest: usize,
    fit: fn(&[PixelPoint], &[PixelPoint]) -> Option<ImageMotion>,
) -> Option<ImageMotion> {
    homography::trimmed(before, now, tolerance_px, fewest, fit, |motion, p, q| {
        let (dx, dy) = motion.shift(p)?;
        Some(f64::from(p.x + dx - q.x).hypot(f64::from(p.y + dy - q.y)))
    })
}

/// The mean displacement (`Option` for `trimmed`'s signature: a translation always exists).
#[allow(clippy::unnecessary_wraps)]
fn translation(src: &[PixelPoint], dst: &[PixelPoint]) -> Option<ImageMotion> {
    let n = src.len() as f64;
    let (sx, sy) = src.iter().zip(dst).fold((0.0, 0.0), |(x, y), (p, q)| {
        (x + f64::from(q.x - p.x), y + f64::from(q.y - p.y))
    });
    Some(ImageMotion::Similarity {
        a: 1.0,
        b: 0.0,
        tx: sx / n,
        ty: sy / n,
    })
}

/// The least-squares similarity `src -> dst`; `None` when the scale is implausible or the
/// points coincide.
fn similarity(src: &[PixelPoint], dst: &[PixelPoint]) -> Option<ImageMotion> {
    let n = src.len() as f64;
    let mean = |ps: &[PixelPoint]| {
        let x = ps.iter().map(|p| f64::from(p.x)).sum::<f64>() / n;
        let y = ps.iter().map(|p| f64::from(p.y)).sum::<f64>() / n;
        (x, y)
    };
    let ((sx, sy), (dx, dy)) = (mean(src), mean(dst));
    let (mut num_a, mut num_b, mut den) = (0f64, 0f64, 0f64);
    for (p, q) in src.iter().zip(dst) {
        let (x, y) = (f64::from(p.x) - sx, f64::from(p.y) - sy);
        let (u, v) = (f64::from(q.x) - dx, f64::from(q.y) - dy);
        num_a += x * u + y * v;
        num_b += x * v - y * u;
        den += x * x + y * y;
    }
    if den <= 1.0 {
        return None;
    }
    let (a, b) = (num_a / den, num_b / den);
    let scale = a.hypot(b);
    if !(scale.is_finite() && (1.0 / MAX_SCALE_CHANGE..=MAX_SCALE_CHANGE).contains(&scale)) {
        return None;
    }
    let tx = dx - (a * sx - b * sy);
    let ty = dy - (b * sx + a * sy);
    Some(ImageMotion::Similarity { a, b, tx, ty })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f32, y: f32) -> PixelPoint {
        PixelPoint { x, y }
    }

    #[test]
    fn two_agreeing_anchors_are_a_translation_three_a_similarity() {
        assert!(
            estimate(&[p(10.0, 10.0)], &[p(30.0, 5.0)], 5.0).is_none(),
            "one proves nothing"
        );
        let m = estimate(
            &[p(10.0, 10.0), p(50.0, 80.0)],
            &[p(30.0, 5.0), p(70.0, 75.0)],
            5.0,
        );
        assert_eq!(m.and_then(|m| m.shift(p(100.0, 100.0))), Some((20.0, -5.0)));
        // One of two moved on its own (it left and came back elsewhere): no estimate.
        let m = estimate(
            &[p(160.0, 205.0), p(60.0, 191.0)],
            &[p(160.0, 205.0), p(290.0, 191.0)],
            5.0,
        );
        assert!(m.is_none());
        // Zoom by 1.2 about (100, 100) and move by (+10, 0).
        let before = [p(50.0, 100.0), p(150.0, 120.0), p(90.0, 40.0)];
        let now: Vec<_> = before
            .iter()
            .map(|q| {
                p(
                    100.0 + 1.2 * (q.x - 100.0) + 10.0,
                    100.0 + 1.2 * (q.y - 100.0),
                )
            })
            .collect();
        let m = estimate(&before, &now, 2.0).unwrap();
        let (dx, dy) = m.shift(p(100.0, 50.0)).unwrap();
        assert!(
            (dx - 10.0).abs() < 1e-3 && (dy + 10.0).abs() < 1e-3,
            "{dx} {dy}"
        );
    }

    #[test]
    fn disagreeing_anchors_give_no_estimate() {
        // Three anchors, each moving its own way: no motion two of them agree on.
        let before = [p(50.0, 50.0), p(150.0, 60.0), p(100.0, 150.0)];
        let now = [p(60.0, 50.0), p(150.0, 90.0), p(40.0, 200.0)];
        assert!(estimate(&before, &now, 5.0).is_none());
        // Two move alike, the third on its own: the odd one is dropped.
        let now = [p(60.0, 50.0), p(160.0, 60.0), p(40.0, 200.0)];
        let m = estimate(&before, &now, 5.0).unwrap();
        let (dx, dy) = m.shift(p(120.0, 120.0)).unwrap();
        assert!((dx - 10.0).abs() < 0.5 && dy.abs() < 0.5, "{dx} {dy}");
    }

    #[test]
    fn an_implausible_zoom_is_refused() {
        let before = [p(100.0, 100.0), p(110.0, 100.0), p(100.0, 110.0)];
        let now = [p(100.0, 100.0), p(150.0, 100.0), p(100.0, 150.0)];
        assert!(estimate(&before, &now, 5.0).is_none());
        assert!(estimate(&[], &[], 5.0).is_none());
    }
}
