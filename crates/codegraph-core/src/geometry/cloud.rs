//! Masks as 3D points in the robot frame.

use super::{check_depth_size, CameraModel, DepthMap};
use crate::error::Result;
use crate::mask::Mask;

/// At most this many points are taken from one mask in one view (a regular pixel grid thinned
/// to fit), which bounds the cost of 3D relations whatever the image size.
pub const MAX_POINTS_PER_MASK: usize = 768;

/// Depth readings of a mask farther than this from its median depth are dropped, metres.
pub const MAX_DEPTH_SPREAD_M: f32 = 0.1;

/// The world-frame points (metres) of `mask`'s pixels that have a depth reading, sampled on a
/// regular grid of at most [`MAX_POINTS_PER_MASK`] pixels. The mask is first eroded by one
/// pixel when that keeps at least half of it: boundary pixels of real depth sensors mix the
/// object with what is behind it ("flying pixels").
pub fn world_points(mask: &Mask, camera: &CameraModel, depth: &DepthMap) -> Result<Vec<[f32; 3]>> {
    check_depth_size(depth, mask)?;
    let area = mask.area();
    let eroded = mask.erode(1);
    let source = if eroded.area() * 2 >= area {
        &eroded
    } else {
        mask
    };
    let Some(bbox) = source.bbox() else {
        return Ok(Vec::new());
    };
    let area = source.area() as usize;
    let stride = (area as f64 / MAX_POINTS_PER_MASK as f64)
        .sqrt()
        .ceil()
        .max(1.0) as u32;
    let mut samples: Vec<(u32, u32, f32)> =
        Vec::with_capacity((area / (stride * stride) as usize + 1).min(4096));
    // Offset the grid by half a stride so thin objects are not missed by a grid line.
    let start = stride / 2;
    let mut y = bbox.y0 + start.min(bbox.height() - 1);
    while y < bbox.y1 {
        let mut x = bbox.x0 + start.min(bbox.width() - 1);
        while x < bbox.x1 {
            if source.get(x, y) {
                if let Some(d) = depth.metres_at(x, y) {
                    samples.push((x, y, d));
                }
            }
            x += stride;
        }
        y += stride;
    }
    // Readings far from the mask's median depth are what lies behind (or in front of) the
    // object at its outline: a segmenter's halo. No tabletop object spans more than this.
    let mut depths: Vec<f32> = samples.iter().map(|s| s.2).collect();
    let mid = depths.len() / 2;
    let median = if depths.is_empty() {
        0.0
    } else {
        *depths.select_nth_unstable_by(mid, f32::total_cmp).1
    };
    let mut points: Vec<[f32; 3]> = samples
        .iter()
        .filter(|(_, _, d)| (d - median).abs() <= MAX_DEPTH_SPREAD_M)
        .map(|&(x, y, d)| {
            camera
                .unproject(f64::from(x) + 0.5, f64::from(y) + 0.5, f64::from(d))
                .map(|v| v as f32)
        })
        .collect();
    if points.len() > MAX_POINTS_PER_MASK {
        let keep = MAX_POINTS_PER_MASK;
        let n = points.len();
        points = (0..keep).map(|i| points[i * n / keep]).collect();
    }
    Ok(points)
}
