//! Association by camera geometry: where both views are calibrated, a detection in one and a
//! cluster member in the other are the same object when their 3D centroids agree (both views
//! have depth) or, with cameras alone, when the rays through their mask centroids pass close
//! to each other (reprojection consistency).

use super::{Cluster, ViewDetections};
use crate::geometry::{world_points, CameraModel};
use crate::mask::MaskSummary;

/// Where a detection is in the world: a 3D point (depth) or a ray (camera only).
#[derive(Clone, Copy, Debug)]
pub(crate) enum Locus {
    Point([f64; 3]),
    Ray {
        origin: [f64; 3],
        direction: [f64; 3],
    },
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// The locus of every detection of every view (`None` where the view has no camera).
pub(crate) fn loci(
    views: &[ViewDetections],
    summaries: &[Vec<MaskSummary>],
) -> Vec<Vec<Option<Locus>>> {
    views
        .iter()
        .zip(summaries)
        .map(|(view, sums)| {
            let Some(camera) = view.geometry.camera.as_ref() else {
                return vec![None; view.detections.len()];
            };
            view.detections
                .iter()
                .zip(sums)
                .map(|(d, s)| locus(camera, view, d, s))
                .collect()
        })
        .collect()
}

fn locus(
    camera: &CameraModel,
    view: &ViewDetections,
    d: &super::Detection,
    s: &MaskSummary,
) -> Option<Locus> {
    if let Some(depth) = view.geometry.depth.as_deref() {
        let points = world_points(&d.mask, camera, depth).ok()?;
        if !points.is_empty() {
            let n = points.len() as f64;
            let mean = |k: usize| points.iter().map(|p| f64::from(p[k])).sum::<f64>() / n;
            return Some(Locus::Point([mean(0), mean(1), mean(2)]));
        }
    }
    let origin = camera.eye_world();
    let far = camera.unproject(f64::from(s.centroid.x), f64::from(s.centroid.y), 1.0);
    let direction = sub(far, origin);
    let length = norm(direction);
    (length > 0.0).then(|| Locus::Ray {
        origin,
        direction: direction.map(|v| v / length),
    })
}

/// Distance in metres between two loci: points, a point and a ray, or two rays (their closest
/// approach).
pub(crate) fn distance(a: Locus, b: Locus) -> f64 {
    match (a, b) {
        (Locus::Point(p), Locus::Point(q)) => norm(sub(p, q)),
        (Locus::Point(p), Locus::Ray { origin, direction })
        | (Locus::Ray { origin, direction }, Locus::Point(p)) => {
            let v = sub(p, origin);
            let along = dot(v, direction).max(0.0);
            norm(sub(v, direction.map(|x| x * along)))
        }
        (
            Locus::Ray {
                origin: o1,
                direction: d1,
            },
            Locus::Ray {
                origin: o2,
                direction: d2,
            },
        ) => {
            let n = cross(d1, d2);
            let nn = norm(n);
            let w = sub(o2, o1);
            if nn < 1e-9 {
                // Parallel rays: distance from o2 to the first ray.
                let along = dot(w, d1);
                return norm(sub(w, d1.map(|x| x * along)));
            }
            dot(w, n).abs() / nn
        }
    }
}

/// Where two rays pass closest to each other: the midpoint of their closest points, `None`
/// for a point locus, (near-)parallel rays, or a closest point behind either camera.
pub(crate) fn closest_approach(a: Locus, b: Locus) -> Option<[f64; 3]> {
    let ray = |l: Locus| match l {
        Locus::Ray { origin, direction } => Some((origin, direction)),
        Locus::Point(_) => None,
    };
    let ((o1, d1), (o2, d2)) = (ray(a)?, ray(b)?);
    // Minimise |o1 + s d1 - (o2 + t d2)| over s, t (unit directions).
    let w = sub(o1, o2);
    let (b_, d, e) = (dot(d1, d2), dot(d1, w), dot(d2, w));
    let denom = 1.0 - b_ * b_;
    if denom < 1e-9 {
        return None;
    }
    let s = (b_ * e - d) / denom;
    let t = (e - b_ * d) / denom;
    if s < 0.0 || t < 0.0 {
        return None;
    }
    let p = std::array::from_fn(|k| 0.5 * (o1[k] + s * d1[k] + o2[k] + t * d2[k]));
    Some(p)
}

/// The metric cost of linking cluster `c` to detection `d` of view `v`: the smallest distance
/// to a member seen by a calibrated view, `None` when there is none (or `v` has no camera).
pub(super) fn cost(
    loci: &[Vec<Option<Locus>>],
    cluster: &Cluster,
    v: usize,
    d: usize,
) -> Option<f64> {
    let here = loci[v][d]?;
    cluster
        .members
        .iter()
        .filter_map(|(&u, &i)| loci[u][i].map(|l| distance(l, here)))
        .min_by(f64::total_cmp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_distances() {
        let x = Locus::Ray {
            origin: [0.0, 0.0, 0.0],
            direction: [1.0, 0.0, 0.0],
        };
        let y = Locus::Ray {
            origin: [0.0, 0.0, 0.5],
            direction: [0.0, 1.0, 0.0],
        };
        assert!((distance(x, y) - 0.5).abs() < 1e-12);
        let p = Locus::Point([2.0, 0.3, 0.0]);
        assert!((distance(x, p) - 0.3).abs() < 1e-12);
        let parallel = Locus::Ray {
            origin: [0.0, 0.2, 0.0],
            direction: [1.0, 0.0, 0.0],
        };
        assert!((distance(x, parallel) - 0.2).abs() < 1e-12);
        // x and y: closest at (0, 0, 0) and (0, 0, 0.5); both from their origins forwards.
        let p = closest_approach(x, y).unwrap_or_default();
        assert!(p
            .iter()
            .zip([0.0, 0.0, 0.25])
            .all(|(a, b)| (a - b).abs() < 1e-12));
        assert_eq!(closest_approach(x, parallel), None);
        let behind = Locus::Ray {
            origin: [1.0, 0.0, 0.5],
            direction: [0.0, 1.0, 0.0],
        };
        assert!(closest_approach(x, behind).is_some());
        let backwards = Locus::Ray {
            origin: [-1.0, 0.0, 0.5],
            direction: [0.0, 0.0, 1.0],
        };
        assert_eq!(closest_approach(x, backwards), None, "behind x's origin");
    }
}
