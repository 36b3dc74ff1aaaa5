//! A deterministic z-buffer triangle rasterizer: RGB with simple two-sided Lambert shading, and
//! an instance-id buffer. Hand-written because the simulator needs the id buffer, exact
//! determinism and no GPU; it is ~150 lines.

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
    let inside: Vec<bool> = tri.iter().map(|p| p.z >= NEAR).collect();
    let count = inside.iter().filter(|&&i| i).count();
    if count == 3 {
        return [Some(tri), None];
    }
    if count == 0 {
        return [None, None];
    }
    let cut = |a: Vec3, b: Vec3| a + (b - a) * ((NEAR - a.z) / (b.z - a.z));
    let mut poly: Vec<Vec3> = Vec::with_capacity(4);
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        if inside[i] {
            poly.push(a);
        }
        if inside[i] != inside[(i + 1) % 3] {
            poly.push(cut(a, b));
        }
    }
    match poly.len() {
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
    let (a, b, c) = (s[0].truncate(), s[1].truncate(), s[2].truncate());
    let area = edge(a, b, c);
    if area.abs() < 1e-9 || !area.is_finite() {
        return;
    }
    let min_x = a.x.min(b.x).min(c.x).floor().max(0.0) as usize;
    let max_x = (a.x.max(b.x).max(c.x).ceil().max(0.0) as usize).min(w);
    let min_y = a.y.min(b.y).min(c.y).floor().max(0.0) as usize;
    let max_y = (a.y.max(b.y).max(c.y).ceil().max(0.0) as usize).min(h);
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
            let inv_z = w0 * s[0].z + w1 * s[1].z + w2 * s[2].z;
            let z = 1.0 / inv_z;
            let index = y * w + x;
            if z < depth[index] {
                depth[index] = z;
                write(index);
            }
        }
    }
}

fn edge(a: Vec2, b: Vec2, p: Vec2) -> f32 {
    (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x)
}
