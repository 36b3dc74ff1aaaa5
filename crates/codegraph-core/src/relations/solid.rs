//! Relations decided in 3D, for objects with points from views that have depth and a camera.
//! Every view's points are fused in the robot (world) frame first, so a pair is decided once,
//! not voted per view. Heights are world z (up), metres.

use super::rules::Verdict;
use super::RelationConfig;
use std::collections::HashMap;

/// Side of the height-map cells used to look up a support's surface, metres.
const CELL_M: f32 = 0.01;
/// Fewest points for an object to be judged in 3D (fewer: the 2D rules decide).
pub(super) const MIN_POINTS: usize = 8;

/// What an object's class makes it, for the 3D rules.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Kind {
    /// It can hold things ([`RelationConfig::is_container`]).
    pub(super) container: bool,
    /// It can support things ([`RelationConfig::is_support`]).
    pub(super) support: bool,
    /// A fixture with compartments ([`RelationConfig::is_enclosure`]).
    pub(super) enclosure: bool,
}

/// One object's fused points and what the 3D rules need of them.
pub(super) struct Solid {
    points: Vec<[f32; 3]>,
    container: bool,
    support: bool,
    enclosure: bool,
    /// Robust lowest and highest z (see [`Solid::new`]).
    z_lo: f32,
    z_hi: f32,
    /// Mean of the base points (those within `base_band_m` of `z_lo`), horizontal.
    base_xy: [f32; 2],
    centroid_xy: [f32; 2],
    /// Counter-clockwise convex hull of the points, horizontal.
    hull: Vec<[f32; 2]>,
    /// Horizontal bounding box `[x0, y0, x1, y1]` of the points (cheap rejections).
    xy_box: [f32; 4],
    hull_area: f32,
    /// Height-map cell -> (lowest z, highest z) of the points in it.
    cells: HashMap<(i32, i32), (f32, f32)>,
}

fn cell_of(x: f32, y: f32) -> (i32, i32) {
    ((x / CELL_M).floor() as i32, (y / CELL_M).floor() as i32)
}

impl Solid {
    /// From each view's points of the object; `None` when no view has [`MIN_POINTS`] finite
    /// points. Heights are robust per view, then combined: `z_lo` is the lowest of the views'
    /// 2nd percentiles (one view may see only the top face: its lowest points are not the
    /// object's), `z_hi` the highest of their 98th.
    pub(super) fn new(
        per_view: Vec<Vec<[f32; 3]>>,
        kind: Kind,
        config: &RelationConfig,
    ) -> Option<Self> {
        let mut points = Vec::new();
        let (mut z_lo, mut z_hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for mut view in per_view {
            view.retain(|p| p.iter().all(|v| v.is_finite()));
            if view.len() < MIN_POINTS {
                continue;
            }
            let mut z: Vec<f32> = view.iter().map(|p| p[2]).collect();
            z.sort_by(f32::total_cmp);
            let pick = |q: f32| z[((z.len() - 1) as f32 * q).round() as usize];
            z_lo = z_lo.min(pick(0.02));
            z_hi = z_hi.max(pick(0.98));
            points.extend(view);
        }
        if points.is_empty() {
            return None;
        }
        let mean = |ps: &mut dyn Iterator<Item = &[f32; 3]>| {
            let (mut sx, mut sy, mut n) = (0.0f64, 0.0f64, 0usize);
            for p in ps {
                sx += f64::from(p[0]);
                sy += f64::from(p[1]);
                n += 1;
            }
            let n = n.max(1) as f64;
            [(sx / n) as f32, (sy / n) as f32]
        };
        let band = z_lo + config.base_band_m;
        let base_xy = mean(&mut points.iter().filter(|p| p[2] >= z_lo && p[2] <= band));
        let centroid_xy = mean(&mut points.iter());
        let hull = convex_hull(points.iter().map(|p| [p[0], p[1]]).collect());
        // The hull's box is the points' box (a few vertices instead of every point).
        let xy_box = hull.iter().fold(
            [
                f32::INFINITY,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::NEG_INFINITY,
            ],
            |b, p| {
                [
                    b[0].min(p[0]),
                    b[1].min(p[1]),
                    b[2].max(p[0]),
                    b[3].max(p[1]),
                ]
            },
        );
        let hull_area = polygon_area(&hull);
        let mut cells: HashMap<(i32, i32), (f32, f32)> = HashMap::new();
        for p in &points {
            let e = cells.entry(cell_of(p[0], p[1])).or_insert((p[2], p[2]));
            e.0 = e.0.min(p[2]);
            e.1 = e.1.max(p[2]);
        }
        Some(Self {
            points,
            container: kind.container,
            support: kind.support,
            enclosure: kind.enclosure,
            z_lo,
            z_hi,
            base_xy,
            centroid_xy,
            hull,
            xy_box,
            hull_area,
            cells,
        })
    }

    /// Whether the horizontal boxes, grown by `margin`, meet.
    fn boxes_meet(&self, other: &Solid, margin: f32) -> bool {
        let (a, b) = (self.xy_box, other.xy_box);
        a[0] - margin <= b[2]
            && b[0] - margin <= a[2]
            && a[1] - margin <= b[3]
            && b[1] - margin <= a[3]
    }

    /// The height of `self`'s surface under and around `other`: the highest point of `self`
    /// within `k` cells of the cells `other` occupies, except that in `other`'s own cells a
    /// height above `other`'s base (plus `gap`) is not surface but a segmenter's halo (some of
    /// `other`'s pixels in `self`'s mask): there the cell's lowest point counts. `None` when
    /// `self` has no point near `other`.
    fn top_near(&self, other: &Solid, k: i32, gap: f32) -> Option<f32> {
        let mut top: Option<f32> = None;
        for &(cx, cy) in other.cells.keys() {
            for dx in -k..=k {
                for dy in -k..=k {
                    let cell = (cx + dx, cy + dy);
                    let Some(&(lo, hi)) = self.cells.get(&cell) else {
                        continue;
                    };
                    let surface = if other.cells.contains_key(&cell) && hi > other.z_lo + gap {
                        lo
                    } else {
                        hi
                    };
                    top = Some(top.map_or(surface, |t| t.max(surface)));
                }
            }
        }
        top
    }
}

/// `a on b` in 3D: `b` supports things, `a`'s base (the mean of its points within
/// `base_band_m` of its lowest) lies over `b`'s footprint, and `a`'s lowest points are within
/// `on_max_gap_m` of `b`'s surface under and around `a` ([`Solid::top_near`], within
/// `xy_tolerance_m` of `a`'s footprint). Abstains when `a` shows no sides (seen only from
/// above, its bottom is hidden).
pub(super) fn on(a: &Solid, b: &Solid, config: &RelationConfig) -> Verdict {
    if !b.support
        || a.z_lo < b.z_lo - config.on_max_gap_m
        || !a.boxes_meet(b, config.xy_tolerance_m)
    {
        return Verdict::No;
    }
    if !inside_hull(&b.hull, a.base_xy, config.xy_tolerance_m) {
        return Verdict::No;
    }
    if a.z_hi - a.z_lo < config.base_band_m {
        return Verdict::Abstain;
    }
    let k = (config.xy_tolerance_m / CELL_M).ceil() as i32;
    let surface = b.top_near(a, k, config.on_max_gap_m).unwrap_or(b.z_hi);
    let gap = (a.z_lo - surface).abs();
    if gap <= config.on_max_gap_m {
        Verdict::Yes(1.0 - gap / config.on_max_gap_m)
    } else {
        Verdict::No
    }
}

/// `a in b` in 3D: `b` is a container, `a` is smaller than `b`'s footprint, `a`'s lowest
/// points are below `b`'s top (contents seen only over the rim have their lowest visible points
/// just under it) and not below its bottom, and at least `in_min_containment` of
/// `a`'s points lie within `b`'s footprint (hull, plus `xy_tolerance_m`) no higher than
/// `in_max_above_rim_m` over `b`'s top. In an enclosure (a cabinet's drawer, a shelf) `a` is
/// also below `b`'s top as a whole: its highest points at most `in_max_above_rim_m` over it
/// and its middle height more than `on_max_gap_m` under it. An object standing on the
/// fixture's top has its lowest points at the top, where depth noise puts some under it, and
/// its middle above it.
pub(super) fn inside(a: &Solid, b: &Solid, config: &RelationConfig) -> Verdict {
    let enclosed = b.enclosure
        && a.z_hi <= b.z_hi + config.in_max_above_rim_m
        && 0.5 * (a.z_lo + a.z_hi) < b.z_hi - config.on_max_gap_m;
    if !(b.container || enclosed)
        || !a.boxes_meet(b, config.xy_tolerance_m)
        || a.hull_area > config.in_max_area_ratio * b.hull_area
        || a.z_lo >= b.z_hi
        || a.z_lo < b.z_lo - config.on_max_gap_m
    {
        return Verdict::No;
    }
    let top = b.z_hi + config.in_max_above_rim_m;
    let t = config.xy_tolerance_m;
    let bx = b.xy_box;
    let contained = a
        .points
        .iter()
        .filter(|p| {
            p[2] <= top
                && p[0] >= bx[0] - t
                && p[0] <= bx[2] + t
                && p[1] >= bx[1] - t
                && p[1] <= bx[3] + t
                && inside_hull(&b.hull, [p[0], p[1]], t)
        })
        .count();
    let fraction = contained as f32 / a.points.len() as f32;
    if fraction >= config.in_min_containment {
        Verdict::Yes(fraction)
    } else {
        Verdict::No
    }
}

/// `a near b` in 3D: horizontal centroid distance at most `near_max_distance_m`.
pub(super) fn near(a: &Solid, b: &Solid, config: &RelationConfig) -> Verdict {
    let d = (a.centroid_xy[0] - b.centroid_xy[0]).hypot(a.centroid_xy[1] - b.centroid_xy[1]);
    if d <= config.near_max_distance_m {
        Verdict::Yes(1.0 - d / config.near_max_distance_m)
    } else {
        Verdict::No
    }
}

/// Convex hull (monotone chain), counter-clockwise, without collinear points.
fn convex_hull(mut points: Vec<[f32; 2]>) -> Vec<[f32; 2]> {
    points.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: [f32; 2], a: [f32; 2], b: [f32; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f32; 2]> = Vec::with_capacity(points.len() * 2);
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f32; 2]>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

fn polygon_area(hull: &[[f32; 2]]) -> f32 {
    let n = hull.len();
    if n < 3 {
        return 0.0;
    }
    0.5 * (0..n)
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f32>()
        .abs()
}

/// Whether `p` lies in the counter-clockwise convex `hull` or within `tolerance` of it.
fn inside_hull(hull: &[[f32; 2]], p: [f32; 2], tolerance: f32) -> bool {
    let n = hull.len();
    if n == 0 {
        return false;
    }
    if n < 3 {
        return hull
            .iter()
            .any(|q| (q[0] - p[0]).hypot(q[1] - p[1]) <= tolerance);
    }
    (0..n).all(|i| {
        let (a, b) = (hull[i], hull[(i + 1) % n]);
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let len = ex.hypot(ey).max(f32::EPSILON);
        // Signed distance to the left of edge a -> b (inside is left for a ccw hull).
        let left = (ex * (p[1] - a[1]) - ey * (p[0] - a[0])) / len;
        left >= -tolerance
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn every_point_is_inside_its_hull(points in prop::collection::vec((-1.0f32..1.0, -1.0f32..1.0), 1..60)) {
            let pts: Vec<[f32; 2]> = points.iter().map(|&(x, y)| [x, y]).collect();
            let hull = convex_hull(pts.clone());
            for p in &pts {
                prop_assert!(inside_hull(&hull, *p, 1e-4), "{p:?} outside {hull:?}");
            }
            let far = [5.0, 5.0];
            prop_assert!(!inside_hull(&hull, far, 1e-4));
        }
    }

    #[test]
    fn square_hull_and_area() {
        let hull = convex_hull(vec![
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [0.5, 0.5],
        ]);
        assert_eq!(hull.len(), 4);
        assert!((polygon_area(&hull) - 1.0).abs() < 1e-6);
        assert!(inside_hull(&hull, [1.005, 0.5], 0.01));
        assert!(!inside_hull(&hull, [1.05, 0.5], 0.01));
    }
}
