//! A deterministic z-buffer triangle rasterizer: RGB with simple two-sided Lambert shading, and
//! an instance-id buffer. Hand-written because the simulator needs the id buffer, exact
//! determinism and no GPU; it is ~200 lines.

use crate::camera::Camera;
use crate::mesh::Triangle;
use glam::{Vec2, Vec3};

/// Distance of the near clipping plane, metres.
const NEAR: f32 = 0.01;
/// Background colour where nothing is drawn.
/// The void behind the table: a dusky violet that no object colour's test accepts at any
/// shading (a near-black void read as a "black cup"; see the executor's artefact tests).
pub(crate) const BACKGROUND: [u8; 3] = [110, 60, 140];

/// The darkest Lambert shade (a surface facing away from the light); shading is a pure scale
/// `MIN_SHADE..=1` of a surface's colour.
pub(crate) const MIN_SHADE: f32 = 0.38;

/// One rendered view.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major RGB, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// Row-major instance ids (0 = nothing).
    pub ids: Vec<u32>,
    /// Row-major z-depth along the optical axis, metres (the z-buffer; 0 where nothing was
    /// drawn), as an RGB-D camera registered to the image would give it.
    pub depth_m: Vec<f32>,
}

/// Renders `triangles` as seen by `camera`.
pub fn render(triangles: &[Triangle], camera: &Camera) -> Frame {
    let (w, h) = (
        camera.intrinsics.width as usize,
        camera.intrinsics.height as usize,
    );
    let mut depth = vec![f32::INFINITY; w * h];
    let mut rgb = vec![0u8; w * h * 3];
    for px in rgb.chunks_exact_mut(3) {
        px.copy_from_slice(&BACKGROUND);
    }
    let mut ids = vec![0u32; w * h];
    let camera_from_world = camera.camera_from_world();
    let light = Vec3::new(0.35, 0.25, 0.9).normalize();
    for t in triangles {
        let normal = (t.v[1] - t.v[0]).cross(t.v[2] - t.v[0]).normalize_or_zero();
        let shade = MIN_SHADE + (1.0 - MIN_SHADE) * normal.dot(light).abs();
        let colour = t
            .rgb
            .map(|c| (f32::from(c) * shade).round().clamp(0.0, 255.0) as u8);
        let cam = t.v.map(|p| camera_from_world.transform_point3(p));
        for tri in clip_near(cam).iter().flatten() {
            let s = tri.map(|p| {
                let (u, v) = camera.project_camera_point(p);
                Vec3::new(u, v, 1.0 / p.z)
            });
            fill(&s, w, h, &mut depth, |index| {
                ids[index] = t.id;
                rgb[3 * index..3 * index + 3].copy_from_slice(&colour);
            });
        }
    }
    for d in &mut depth {
        if !d.is_finite() {
            *d = 0.0;
        }
    }
    Frame {
        width: w as u32,
        height: h as u32,
        rgb,
        ids,
        depth_m: depth,
    }
}

/// Clips a camera-frame triangle against `z >= NEAR`; up to two triangles remain.
fn clip_near(tri: [Vec3; 3]) -> [Option<[Vec3; 3]>; 2] {
    let inside = tri.map(|p| p.z >= NEAR);
    let count = inside.iter().filter(|&&i| i).count();
    if count == 3 {
        return [Some(tri), None];
    }
    if count == 0 {
        return [None, None];
    }
    let cut = |a: Vec3, b: Vec3| a + (b - a) * ((NEAR - a.z) / (b.z - a.z));
    // At most four corners remain (one corner in front: 1 + 2 cuts; two: 2 + 2 cuts).
    let mut poly = [Vec3::ZERO; 4];
    let mut len = 0;
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        if inside[i] {
            poly[len] = a;
            len += 1;
        }
        if inside[i] != inside[(i + 1) % 3] {
            poly[len] = cut(a, b);
            len += 1;
        }
    }
    match len {
        3 => [Some([poly[0], poly[1], poly[2]]), None],
        4 => [
            Some([poly[0], poly[1], poly[2]]),
            Some([poly[0], poly[2], poly[3]]),
        ],
        _ => [None, None],
    }
}

/// Fills a screen-space triangle (`x, y` pixels, `z` = 1/depth), calling `write` for every
/// pixel centre it covers that is nearer than the depth buffer.
fn fill(s: &[Vec3; 3], w: usize, h: usize, depth: &mut [f32], mut write: impl FnMut(usize)) {
    let Some(([a, b, c], area, [min_x, max_x, min_y, max_y])) = setup(s, w, h) else {
        return;
    };
    let spans = [(b, c), (c, a), (a, b)].map(|(e0, e1)| EdgeSpan::new(e0, e1, area));
    for y in min_y..max_y {
        let py = y as f32 + 0.5;
        // Narrow the row to where every edge can pass, with a margin; the exact per-pixel
        // test below still decides, so the frame is bit-identical to testing the whole box.
        let (mut x0, mut x1) = (min_x as f32, max_x as f32);
        for span in &spans {
            let (lo, hi) = span.at(py);
            x0 = x0.max(lo);
            x1 = x1.min(hi);
        }
        if x0 >= x1 {
            continue;
        }
        let (x0, x1) = (x0 as usize, (x1 as usize).min(max_x));
        let row = y * w;
        for start in (x0..x1).step_by(LANES) {
            // LANES pixels at a time, the same IEEE operations per pixel as one at a time (the
            // compiler vectorises the divisions), so frames do not depend on the chunking.
            let base = start as f32 + 0.5;
            let mut z = [0.0f32; LANES];
            let mut inside = [false; LANES];
            for i in 0..LANES {
                let p = Vec2::new(base + i as f32, py);
                let (w0, w1, w2) = (
                    edge(b, c, p) / area,
                    edge(c, a, p) / area,
                    edge(a, b, p) / area,
                );
                inside[i] = !(w0 < 0.0 || w1 < 0.0 || w2 < 0.0);
                z[i] = 1.0 / (w0 * s[0].z + w1 * s[1].z + w2 * s[2].z);
            }
            for i in 0..LANES.min(x1 - start) {
                let index = row + start + i;
                if inside[i] && z[i] < depth[index] {
                    depth[index] = z[i];
                    write(index);
                }
            }
        }
    }
}

/// A screen-space triangle's corners, signed area and pixel box `[x0, x1, y0, y1)` clipped to
/// the image; `None` for a degenerate one.
#[allow(clippy::type_complexity)]
fn setup(s: &[Vec3; 3], w: usize, h: usize) -> Option<([Vec2; 3], f32, [usize; 4])> {
    let (a, b, c) = (s[0].truncate(), s[1].truncate(), s[2].truncate());
    let area = edge(a, b, c);
    if area.abs() < 1e-9 || !area.is_finite() {
        return None;
    }
    let min_x = a.x.min(b.x).min(c.x).floor().max(0.0) as usize;
    let max_x = (a.x.max(b.x).max(c.x).ceil().max(0.0) as usize).min(w);
    let min_y = a.y.min(b.y).min(c.y).floor().max(0.0) as usize;
    let max_y = (a.y.max(b.y).max(c.y).ceil().max(0.0) as usize).min(h);
    Some(([a, b, c], area, [min_x, max_x, min_y, max_y]))
}

/// Pixels of a row rasterized together.
const LANES: usize = 8;

/// Where one edge lets a row's pixels pass: `edge(a, b, p) / area` is surely negative beyond
/// the column at which the edge crosses the row, widened by [`SPAN_MARGIN_PX`]. The crossing
/// is linear in the row (`x = x_at_a + dx_dy * (py - a.y)`), so a row costs a multiply-add.
struct EdgeSpan {
    /// `None` for a nearly horizontal edge (its crossing is ill-conditioned: the whole row) or
    /// a non-finite one.
    line: Option<(f32, f32, f32)>,
    /// Whether the pixels to pass lie right of the crossing.
    lower_bound: bool,
}

impl EdgeSpan {
    fn new(a: Vec2, b: Vec2, area: f32) -> Self {
        // edge(a, b, (px, py)) = (b.x - a.x) (py - a.y) - (b.y - a.y) (px - a.x).
        let dy = b.y - a.y;
        let dx_dy = (b.x - a.x) / dy;
        let line = (dy.abs() >= 0.5 && dx_dy.is_finite()).then_some((a.x - 0.5, dx_dy, a.y));
        Self {
            line,
            // The edge function grows with px where -dy > 0.
            lower_bound: (-dy > 0.0) == (area > 0.0),
        }
    }

    /// Columns `[lo, hi)` of row centre `py` that may pass. The caller truncates towards zero;
    /// a bound of at least 0 truncated is its floor, so `lo` stays at or below
    /// `cross - margin` and `hi` above `cross + margin` (no libm call).
    fn at(&self, py: f32) -> (f32, f32) {
        let Some((x_at_a, dx_dy, a_y)) = self.line else {
            return (0.0, f32::INFINITY);
        };
        let run = dx_dy * (py - a_y);
        let cross = x_at_a + run;
        // Rounding grows with the terms' size (a vertex projected from near the camera plane
        // lies far off screen): the margin grows with them.
        let margin = SPAN_MARGIN_PX + 1e-5 * (x_at_a.abs() + run.abs());
        if !cross.is_finite() || !margin.is_finite() {
            (0.0, f32::INFINITY)
        } else if self.lower_bound {
            ((cross - margin).max(0.0), f32::INFINITY)
        } else {
            (0.0, (cross + margin + 1.0).max(0.0))
        }
    }
}

/// How far beyond an edge's computed crossing a row's span reaches, pixels, at least: far more
/// than the crossing's rounding error for on-screen vertices (under 0.05 px).
const SPAN_MARGIN_PX: f32 = 2.0;

fn edge(a: Vec2, b: Vec2, p: Vec2) -> f32 {
    (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The plain rasterizer: every pixel of the bounding box through the exact test.
    fn fill_whole_box(
        s: &[Vec3; 3],
        w: usize,
        h: usize,
        depth: &mut [f32],
        written: &mut Vec<usize>,
    ) {
        let Some(([a, b, c], area, [min_x, max_x, min_y, max_y])) = setup(s, w, h) else {
            return;
        };
        for y in min_y..max_y {
            for x in min_x..max_x {
                let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let (w0, w1, w2) = (
                    edge(b, c, p) / area,
                    edge(c, a, p) / area,
                    edge(a, b, p) / area,
                );
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = 1.0 / (w0 * s[0].z + w1 * s[1].z + w2 * s[2].z);
                let index = y * w + x;
                if z < depth[index] {
                    depth[index] = z;
                    written.push(index);
                }
            }
        }
    }

    fn coordinate() -> impl Strategy<Value = f32> {
        // Mostly on and around a 64 x 48 image, sometimes far off it (a vertex projected from
        // near the camera plane).
        prop_oneof![4 => -20.0f32..84.0, 1 => -1e6f32..1e6]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn row_spans_change_no_pixel(
            xy in prop::array::uniform6(coordinate()),
            inv_z in prop::array::uniform3(0.1f32..10.0),
        ) {
            let (w, h) = (64, 48);
            let s = [0, 1, 2].map(|i| Vec3::new(xy[2 * i], xy[2 * i + 1], inv_z[i]));
            // Over a depth buffer with something already drawn, so the depth test matters.
            let start: Vec<f32> = (0..w * h).map(|i| if i % 3 == 0 { 0.5 } else { f32::INFINITY }).collect();
            let (mut fast, mut plain) = (start.clone(), start);
            let (mut fast_px, mut plain_px) = (Vec::new(), Vec::new());
            fill(&s, w, h, &mut fast, |i| fast_px.push(i));
            fill_whole_box(&s, w, h, &mut plain, &mut plain_px);
            prop_assert_eq!(fast_px, plain_px);
            prop_assert!(fast.iter().zip(&plain).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }
}
