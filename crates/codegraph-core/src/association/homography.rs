//! A plane homography between two views, fitted to the centroids of the objects already matched
//! in both (the anchors). Objects stand on the table, so one homography maps where an object is
//! in one view to where it is in the other far better than distance signatures do between an
//! oblique and a top-down camera (perspective distorts the signatures, not the mapping).
//!
//! Written here rather than taken from a linear-algebra crate: it is an 8-unknown least-squares
//! solve (DLT with h33 = 1 on Hartley-normalised points), and the core stays dependency-light.

use crate::mask::PixelPoint;

/// Fewest anchors a homography is fitted to (4 determine one exactly; a fifth checks it).
pub(crate) const MIN_HOMOGRAPHY_ANCHORS: usize = 5;

/// A 3x3 projective map of pixel coordinates, row-major, `h[8] = 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Homography {
    h: [f64; 9],
}

impl Homography {
    /// Maps `p`; `None` behind the horizon (w <= 0) or non-finite.
    pub(crate) fn map(&self, p: PixelPoint) -> Option<(f64, f64)> {
        let (x, y) = (f64::from(p.x), f64::from(p.y));
        let h = &self.h;
        let w = h[6] * x + h[7] * y + h[8];
        if w.is_nan() || w <= 1e-9 {
            return None;
        }
        let u = (h[0] * x + h[1] * y + h[2]) / w;
        let v = (h[3] * x + h[4] * y + h[5]) / w;
        (u.is_finite() && v.is_finite()).then_some((u, v))
    }

    /// Distance from `dst` to where `src` maps.
    pub(crate) fn residual(&self, src: PixelPoint, dst: PixelPoint) -> Option<f64> {
        let (u, v) = self.map(src)?;
        Some((u - f64::from(dst.x)).hypot(v - f64::from(dst.y)))
    }

    /// The cost of linking `src` (one view) to `dst` (the other) through this map on the
    /// signature costs' scale (`tau_geo`): the residual as a fraction of the image diagonal,
    /// over `tau_homography`, times `tau_geo`; `None` beyond `tau_homography` (or behind the
    /// horizon). One assignment then takes both kinds of cost under one threshold.
    pub(crate) fn link_cost(
        &self,
        src: PixelPoint,
        dst: PixelPoint,
        diagonal_px: f64,
        config: &super::AssociationConfig,
    ) -> Option<f64> {
        let tau = f64::from(config.tau_homography);
        let fraction = self.residual(src, dst)? / diagonal_px.max(1.0);
        (fraction <= tau).then(|| fraction / tau * f64::from(config.tau_geo))
    }
}

/// Fits `src -> dst` robustly: least squares on every pair, then the worst-fitting anchor is
/// dropped while some anchor is off by more than `tolerance_px` and more than
/// [`MIN_HOMOGRAPHY_ANCHORS`] remain (an anchor matched wrongly, or far off the table's plane).
/// `None` when too few pairs are given, the fit is degenerate, or no consistent subset remains.
pub(crate) fn fit_robust(
    src: &[PixelPoint],
    dst: &[PixelPoint],
    tolerance_px: f64,
) -> Option<Homography> {
    trimmed(
        src,
        dst,
        tolerance_px,
        MIN_HOMOGRAPHY_ANCHORS,
        fit,
        Homography::residual,
    )
}

/// The robust loop every anchor fit shares: `fit` the pairs kept (at first all), and while the
/// worst-fitting one is off by more than `tolerance_px` (by `residual`; `None` counts as
/// infinitely off), drop it and fit again, as long as at least `fewest` remain.
pub(crate) fn trimmed<M>(
    src: &[PixelPoint],
    dst: &[PixelPoint],
    tolerance_px: f64,
    fewest: usize,
    fit: impl Fn(&[PixelPoint], &[PixelPoint]) -> Option<M>,
    residual: impl Fn(&M, PixelPoint, PixelPoint) -> Option<f64>,
) -> Option<M> {
    let mut keep: Vec<usize> = (0..src.len().min(dst.len())).collect();
    loop {
        if keep.len() < fewest.max(1) {
            return None;
        }
        let s: Vec<PixelPoint> = keep.iter().map(|&i| src[i]).collect();
        let d: Vec<PixelPoint> = keep.iter().map(|&i| dst[i]).collect();
        let model = fit(&s, &d)?;
        let (worst, error) = keep
            .iter()
            .enumerate()
            .map(|(k, &i)| (k, residual(&model, src[i], dst[i]).unwrap_or(f64::INFINITY)))
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        if error <= tolerance_px {
            return Some(model);
        }
        keep.remove(worst);
    }
}

/// Least-squares DLT fit of `src -> dst` (at least 4 pairs), `None` if degenerate.
pub(crate) fn fit(src: &[PixelPoint], dst: &[PixelPoint]) -> Option<Homography> {
    if src.len() < 4 || src.len() != dst.len() {
        return None;
    }
    let (ts, ps) = normalise(src)?;
    let (td, pd) = normalise(dst)?;
    // Normal equations of the 2n x 8 system, accumulated row by row.
    let mut ata = [[0f64; 8]; 8];
    let mut atb = [0f64; 8];
    for ((x, y), (u, v)) in ps.iter().zip(&pd) {
        let rows = [
            ([*x, *y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y], *u),
            ([0.0, 0.0, 0.0, *x, *y, 1.0, -v * x, -v * y], *v),
        ];
        for (a, b) in rows {
            for i in 0..8 {
                atb[i] += a[i] * b;
                for j in 0..8 {
                    ata[i][j] += a[i] * a[j];
                }
            }
        }
    }
    let h8 = solve8(ata, atb)?;
    let hn = [h8[0], h8[1], h8[2], h8[3], h8[4], h8[5], h8[6], h8[7], 1.0];
    // Undo the normalisations: H = Td^-1 * Hn * Ts.
    let h = mul(&mul(&inverse_similarity(&td), &hn), &ts);
    let scale = h[8];
    if !scale.is_finite() || scale.abs() < 1e-12 {
        return None;
    }
    let h = h.map(|x| x / scale);
    h.iter().all(|x| x.is_finite()).then_some(Homography { h })
}

/// A row-major 3x3 similarity `[s 0 tx; 0 s ty; 0 0 1]`.
type Similarity = [f64; 9];

/// Hartley normalisation: centroid at the origin, mean distance sqrt(2). Returns the similarity
/// (row-major 3x3) and the normalised points; `None` when all points coincide.
fn normalise(points: &[PixelPoint]) -> Option<(Similarity, Vec<(f64, f64)>)> {
    let n = points.len() as f64;
    let cx = points.iter().map(|p| f64::from(p.x)).sum::<f64>() / n;
    let cy = points.iter().map(|p| f64::from(p.y)).sum::<f64>() / n;
    let mean = points
        .iter()
        .map(|p| (f64::from(p.x) - cx).hypot(f64::from(p.y) - cy))
        .sum::<f64>()
        / n;
    if mean.is_nan() || mean <= 1e-9 {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean;
    let t = [s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0];
    let out = points
        .iter()
        .map(|p| (s * (f64::from(p.x) - cx), s * (f64::from(p.y) - cy)))
        .collect();
    Some((t, out))
}

/// The inverse of a similarity `[s 0 tx; 0 s ty; 0 0 1]`.
fn inverse_similarity(t: &[f64; 9]) -> [f64; 9] {
    let s = t[0];
    [
        1.0 / s,
        0.0,
        -t[2] / s,
        0.0,
        1.0 / s,
        -t[5] / s,
        0.0,
        0.0,
        1.0,
    ]
}

fn mul(a: &[f64; 9], b: &[f64; 9]) -> [f64; 9] {
    let mut c = [0f64; 9];
    for i in 0..3 {
        for j in 0..3 {
            c[3 * i + j] = (0..3).map(|k| a[3 * i + k] * b[3 * k + j]).sum();
        }
    }
    c
}

/// Gaussian elimination with partial pivoting; `None` when (near) singular.
fn solve8(mut m: [[f64; 8]; 8], mut b: [f64; 8]) -> Option<[f64; 8]> {
    let scale = m
        .iter()
        .flatten()
        .fold(0f64, |acc, x| acc.max(x.abs()))
        .max(1e-300);
    for col in 0..8 {
        let pivot = (col..8).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[pivot][col].abs() < 1e-12 * scale {
            return None;
        }
        m.swap(col, pivot);
        b.swap(col, pivot);
        let (pivot_row, pivot_b) = (m[col], b[col]);
        for (row, rhs) in m.iter_mut().zip(b.iter_mut()).skip(col + 1) {
            let f = row[col] / pivot_row[col];
            for (x, p) in row.iter_mut().zip(&pivot_row).skip(col) {
                *x -= f * p;
            }
            *rhs -= f * pivot_b;
        }
    }
    let mut x = [0f64; 8];
    for row in (0..8).rev() {
        let s: f64 = (row + 1..8).map(|k| m[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / m[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn apply(h: &[f64; 9], p: PixelPoint) -> PixelPoint {
        let (x, y) = (f64::from(p.x), f64::from(p.y));
        let w = h[6] * x + h[7] * y + h[8];
        PixelPoint {
            x: ((h[0] * x + h[1] * y + h[2]) / w) as f32,
            y: ((h[3] * x + h[4] * y + h[5]) / w) as f32,
        }
    }

    /// An oblique camera's view of the table against a top-down one, roughly.
    const TRUE_H: [f64; 9] = [1.3, 0.4, -20.0, 0.05, 2.1, -90.0, 0.0002, 0.004, 1.0];

    fn points() -> Vec<PixelPoint> {
        [
            (40.0, 60.0),
            (250.0, 70.0),
            (160.0, 200.0),
            (300.0, 180.0),
            (90.0, 150.0),
            (200.0, 120.0),
        ]
        .iter()
        .map(|&(x, y)| PixelPoint { x, y })
        .collect()
    }

    #[test]
    fn recovers_a_projective_map() {
        let src = points();
        let dst: Vec<_> = src.iter().map(|&p| apply(&TRUE_H, p)).collect();
        let h = fit(&src, &dst).unwrap();
        let probe = PixelPoint { x: 120.0, y: 90.0 };
        let want = apply(&TRUE_H, probe);
        let got = h.map(probe).unwrap();
        assert!((got.0 - f64::from(want.x)).abs() < 1e-2, "{got:?} {want:?}");
        assert!((got.1 - f64::from(want.y)).abs() < 1e-2, "{got:?} {want:?}");
    }

    #[test]
    fn drops_an_outlier_anchor() {
        let src = points();
        let mut dst: Vec<_> = src.iter().map(|&p| apply(&TRUE_H, p)).collect();
        dst[2].x += 80.0; // a wrong match among the anchors
        assert!(
            fit_robust(&src[..5], &dst[..5], 3.0).is_none(),
            "4 left: nothing checks them"
        );
        let h = fit_robust(&src, &dst, 3.0).unwrap();
        assert!(h.residual(src[2], dst[2]).unwrap() > 60.0);
        assert!(h.residual(src[0], dst[0]).unwrap() < 1.0);
    }

    #[test]
    fn degenerate_inputs_give_none() {
        let same = vec![PixelPoint { x: 5.0, y: 5.0 }; 6];
        assert!(fit(&same, &same).is_none());
        let line: Vec<_> = (0..6)
            .map(|i| PixelPoint {
                x: i as f32 * 10.0,
                y: 3.0,
            })
            .collect();
        assert!(fit(&line, &line).is_none());
        assert!(fit(&points()[..3], &points()[..3]).is_none());
    }

    proptest! {
        /// Whatever the points, fitting never panics and a returned map is finite.
        #[test]
        fn never_panics(raw in proptest::collection::vec((-1e4f32..1e4, -1e4f32..1e4, -1e4f32..1e4, -1e4f32..1e4), 0..9)) {
            let src: Vec<_> = raw.iter().map(|r| PixelPoint { x: r.0, y: r.1 }).collect();
            let dst: Vec<_> = raw.iter().map(|r| PixelPoint { x: r.2, y: r.3 }).collect();
            if let Some(h) = fit_robust(&src, &dst, 5.0) {
                for p in &src {
                    if let Some((u, v)) = h.map(*p) {
                        prop_assert!(u.is_finite() && v.is_finite());
                    }
                }
            }
        }
    }
}
