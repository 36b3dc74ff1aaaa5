//! What the scripted executor sees in one image: colour tests that survive shading, connected
//! blobs scored by shape and size evidence, what an object stands on, and where it is on the
//! table (back-projected with the known camera). Kept apart from the executor's control (its
//! chunk planning, in `executor`), which only asks where a named object is.

use crate::camera::Camera;
use crate::error::{Result, SimError};
use crate::scene::Colour;
use glam::Vec3;

/// An object as the subtask names it: `[colour] class`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObjectRef {
    /// Colour word, if named.
    pub colour: Option<Colour>,
    /// Class word (`cup`, `plate`, `cube`, `bowl`, `block`).
    pub class: String,
}

/// One image the executor may look at.
#[derive(Clone, Copy, Debug)]
pub struct ExecutorView<'a> {
    /// Row-major RGB (possibly masked: black outside the relevant objects).
    pub rgb: &'a [u8],
    /// The camera that took it.
    pub camera: Camera,
}

/// Typical heights per class, metres (the executor's prior, not simulator state).
pub(crate) fn class_height(class: &str) -> f32 {
    match class {
        "plate" => 0.015,
        "cup" => 0.12,
        "bowl" => 0.05,
        "block" => 0.045,
        _ => 0.04,
    }
}

/// Whether `held`, carried right over `destination`, hides it from a camera looking down past
/// the fingers: it is at least as wide (a cup over a cup; not a cube over a cup, a cup over a
/// plate).
pub(crate) fn hides_from_above(held: &str, destination: &str) -> bool {
    class_width(held) >= class_width(destination)
}

/// Expected bounding-box height/width of the class in the oblique shoulder view.
fn class_aspect(class: &str) -> f32 {
    match class {
        "plate" => 0.35,
        "cup" => 1.35,
        "bowl" => 0.6,
        _ => 1.0,
    }
}

/// Expected width of the class in metres as a camera sees it (the executor's prior: the
/// standard objects' diameters and sides).
fn class_width(class: &str) -> f32 {
    match class {
        "plate" => 0.17,
        "cup" => 0.09,
        "bowl" => 0.13,
        "cube" => 0.045,
        "block" => 0.055,
        _ => 0.05,
    }
}

/// How far a pixel's chromaticity may be from its colour's (max over channels), plus the
/// rounding of dark pixels (1.5 / brightness).
const CHROMA_TOLERANCE: f32 = 0.035;

/// Whether a shaded pixel shows `colour`. Shading is a pure scale of a surface's colour
/// (`MIN_SHADE..=1`), so the pixel's chromaticity `rgb / (r + g + b)` must be the colour's
/// and its brightness in the colour's shaded range. No scene colour (the void, the robot, the
/// table) passes any colour's test at any shade (`artefact` tests below).
fn matches_colour(px: [u8; 3], colour: Colour) -> bool {
    is_shade_of(px, colour.rgb())
}

/// Whether `px` is `rgb` under the renderer's shading (see [`matches_colour`]).
fn is_shade_of(px: [u8; 3], rgb: [u8; 3]) -> bool {
    let c = rgb.map(f32::from);
    let p = px.map(f32::from);
    let (sc, sp) = (c.iter().sum::<f32>(), p.iter().sum::<f32>());
    if sp <= 0.0 || sp < crate::raster::MIN_SHADE * sc - 3.0 || sp > sc + 3.0 {
        return false;
    }
    let tolerance = CHROMA_TOLERANCE + 1.5 / sp;
    (0..3).all(|i| (p[i] / sp - c[i] / sc).abs() < tolerance)
}

/// A connected blob of matching pixels.
#[derive(Clone, Copy, Debug)]
struct Blob {
    centroid: (f32, f32),
    bbox: (usize, usize, usize, usize),
    touches_border: bool,
}

/// Connected components (4-neighbourhood) of `mask`, at least `min_area` pixels.
fn blobs(mask: &[bool], width: usize, height: usize, min_area: usize) -> Vec<Blob> {
    let mut label = vec![false; mask.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || label[start] {
            continue;
        }
        let (mut area, mut sx, mut sy) = (0usize, 0f32, 0f32);
        let mut bbox = (usize::MAX, usize::MAX, 0, 0);
        let mut border = false;
        label[start] = true;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % width, i / width);
            area += 1;
            sx += x as f32 + 0.5;
            sy += y as f32 + 0.5;
            bbox = (
                bbox.0.min(x),
                bbox.1.min(y),
                bbox.2.max(x + 1),
                bbox.3.max(y + 1),
            );
            border |= x == 0 || y == 0 || x + 1 == width || y + 1 == height;
            let neighbours = [
                (x > 0).then(|| i - 1),
                (x + 1 < width).then(|| i + 1),
                (y > 0).then(|| i - width),
                (y + 1 < height).then(|| i + width),
            ];
            for n in neighbours.into_iter().flatten() {
                if mask[n] && !label[n] {
                    label[n] = true;
                    stack.push(n);
                }
            }
        }
        if area >= min_area {
            out.push(Blob {
                centroid: (sx / area as f32, sy / area as f32),
                bbox,
                touches_border: border,
            });
        }
    }
    out
}

/// Thickness of a flat support (a plate's), metres: what an object seen standing on one is
/// raised by.
const FLAT_SUPPORT_M: f32 = 0.015;

/// The support height assumed when the image cannot tell (what is under the object is masked
/// out): half a plate, so standing on either the table or a plate is off by the same.
const UNKNOWN_SUPPORT_M: f32 = 0.5 * FLAT_SUPPORT_M;

/// Rows under a blob's bottom edge read for what it stands on.
const UNDER_BAND_PX: usize = 3;

/// The pixel at `(x, y)` of a row-major RGB image, if inside it.
fn pixel(rgb: &[u8], width: usize, x: usize, y: usize) -> Option<[u8; 3]> {
    let i = 3 * (y * width + x);
    rgb.get(i..i + 3).and_then(|p| <[u8; 3]>::try_from(p).ok())
}

/// What the object of `blob` stands on, as a height (metres), read off an oblique image the
/// way a person would: the pixels right under its base (across the middle half of its width)
/// show the table (0), a flat support ([`FLAT_SUPPORT_M`]), or neither (masked out, or
/// mixed: [`UNKNOWN_SUPPORT_M`]). A support is wider than what stands on it, so its colour
/// must also show beside the base on both sides; an object standing in front, hiding the
/// base, rarely does. In an oblique view a centroid's back-projection is off along the viewing
/// direction by the height error over the tangent of the elevation: 7.5 mm of unknown support
/// is about 1.4 cm on the table.
fn support_top_m(rgb: &[u8], width: usize, height: usize, blob: &Blob) -> f32 {
    let (x0, _, x1, y1) = blob.bbox;
    let w = x1 - x0;
    let quarter = w / 4;
    let rows = y1..(y1 + UNDER_BAND_PX).min(height);
    let under: Vec<[u8; 3]> = rows
        .clone()
        .flat_map(|y| ((x0 + quarter)..(x1 - quarter).max(x0 + quarter + 1)).map(move |x| (x, y)))
        .filter(|&(x, _)| x < width)
        .filter_map(|(x, y)| pixel(rgb, width, x, y))
        .collect();
    let n = under.len();
    let table = under
        .iter()
        .filter(|&&p| is_shade_of(p, crate::sim::TABLE_RGB))
        .count();
    if n > 0 && 2 * table > n {
        return 0.0;
    }
    let count = |px: &[[u8; 3]], c: Colour| px.iter().filter(|&&p| matches_colour(p, c)).count();
    let Some(colour) = Colour::ALL
        .into_iter()
        .max_by_key(|&c| count(&under, c))
        .filter(|&c| n > 0 && 2 * count(&under, c) > n)
    else {
        return UNKNOWN_SUPPORT_M;
    };
    // Beside the base: the rows around its bottom edge, a third of its width out each side.
    let side = (w / 3).max(2);
    let beside = |xs: std::ops::Range<usize>| -> Vec<[u8; 3]> {
        (y1.saturating_sub(UNDER_BAND_PX)..(y1 + UNDER_BAND_PX).min(height))
            .flat_map(|y| xs.clone().map(move |x| (x, y)))
            .filter(|&(x, _)| x < width)
            .filter_map(|(x, y)| pixel(rgb, width, x, y))
            .collect()
    };
    let shows = |px: Vec<[u8; 3]>| !px.is_empty() && 10 * count(&px, colour) >= 3 * px.len();
    if shows(beside(x0.saturating_sub(side)..x0)) && shows(beside(x1..x1 + side)) {
        FLAT_SUPPORT_M
    } else {
        UNKNOWN_SUPPORT_M
    }
}

/// Where an object named `target` is, from one image: the centre of its base on the table
/// plane (world frame), with a confidence score.
pub(crate) fn locate_in(
    view: &ExecutorView<'_>,
    target: &ObjectRef,
    oblique: bool,
    grasping: bool,
) -> Result<Option<(Vec3, f32)>> {
    let k = &view.camera.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    if view.rgb.len() != w * h * 3 {
        return Err(SimError::ImageSize {
            got: view.rgb.len(),
            expected: w * h * 3,
            width: k.width,
            height: k.height,
        });
    }
    let colours: Vec<Colour> = target
        .colour
        .map_or_else(|| Colour::ALL.to_vec(), |c| vec![c]);
    let tall = class_height(&target.class) > class_width(&target.class);
    let mut best: Option<(Vec3, f32)> = None;
    for colour in colours {
        // Flat shading paints runs of one colour: a pixel like the last one reuses its answer.
        let mut last: Option<([u8; 3], bool)> = None;
        let mask: Vec<bool> = view
            .rgb
            .chunks_exact(3)
            .map(|p| {
                let px = [p[0], p[1], p[2]];
                match last {
                    Some((prev, yes)) if prev == px => yes,
                    _ => {
                        let yes = matches_colour(px, colour);
                        last = Some((px, yes));
                        yes
                    }
                }
            })
            .collect();
        for blob in blobs(&mask, w, h, 12) {
            // A top-down view only counts when it shows the object whole.
            if !oblique && blob.touches_border {
                continue;
            }
            let (x0, y0, x1, y1) = blob.bbox;
            let aspect = (y1 - y0) as f32 / (x1 - x0).max(1) as f32;
            let shape = if oblique {
                (-(aspect / class_aspect(&target.class)).ln().abs()).exp()
            } else {
                1.0
            };
            // Size evidence, not area: the blob's width on the class's mid-height plane against
            // the class's width (a big red bowl is no red cube, the void no cup).
            let mid_z = 0.5 * class_height(&target.class);
            let cy = blob.centroid.1;
            let size = match (
                view.camera.back_project_to_plane(x0 as f32, cy, mid_z),
                view.camera.back_project_to_plane(x1 as f32, cy, mid_z),
            ) {
                (Some(a), Some(b)) => {
                    let width = a.distance(b).max(1e-4);
                    (-2.0 * (width / class_width(&target.class)).ln().abs()).exp()
                }
                _ => 0.0,
            };
            let score = shape * size * if blob.touches_border { 0.5 } else { 1.0 };
            // Back-project the blob's centroid onto the plane at the class's mid-height, over
            // what it stands on (a plate lies on the table).
            let support = if target.class == "plate" {
                0.0
            } else if oblique {
                support_top_m(view.rgb, w, h, &blob)
            } else {
                UNKNOWN_SUPPORT_M
            };
            let z = support + 0.5 * class_height(&target.class);
            let Some(p) = view
                .camera
                .back_project_to_plane(blob.centroid.0, blob.centroid.1, z)
            else {
                continue;
            };
            let mut base = Vec3::new(p.x, p.y, 0.0);
            if oblique && tall && grasping {
                // A tall object (a cup) seen from above at an angle: its base is what nearby
                // objects hide, its rim's far side (the blob's top edge) almost never (not so a
                // destination: the held object, carried over it, hides its top). Measured
                // on 30 seeds (swap-cups, clutter 8, ideal, cameras): p90 error 1.8 cm from the
                // rim against 5.8 cm from the centroid, medians 1.0 and 1.1 cm.
                let rim_z = support + class_height(&target.class);
                if let Some(rim) = view.camera.back_project_to_plane(
                    blob.centroid.0,
                    blob.bbox.1 as f32 + 0.5,
                    rim_z,
                ) {
                    let away = (rim - view.camera.eye())
                        .truncate()
                        .normalize_or_zero()
                        .extend(0.0);
                    base = Vec3::new(rim.x, rim.y, 0.0) - away * 0.5 * class_width(&target.class);
                }
            } else if oblique {
                let away = (base - view.camera.eye())
                    .truncate()
                    .normalize_or_zero()
                    .extend(0.0);
                // Calibrated per class on the simulator's layouts: a plate's visible part is its
                // front (what stands on it hides the back); a cup shows its rim's far side.
                base += away
                    * match target.class.as_str() {
                        "plate" => 0.017,
                        "cup" => -0.006,
                        _ => 0.0,
                    };
                if tall {
                    // A tall destination: its centroid errs with what hides its top (the
                    // object carried over it) and with the support's height; its base's front
                    // edge (the blob's bottom row) with the mask's jitter (+-2 px is about
                    // +-2 cm on the table). The two err apart: their mean. Measured on
                    // Place-and-Stack (realistic, clutter 8, 200 ep, seeds 51000 / 71000 /
                    // 81000 / 91000), both without the wrist's sighting: success 88 / 86 / 88 /
                    // 82 -> 86 / 90 / 92 / 86 %, cup-on-cup releases that miss 355 of 1074 ->
                    // 126 of 853.
                    if let Some(front) = view.camera.back_project_to_plane(
                        blob.centroid.0,
                        blob.bbox.3 as f32 - 0.5,
                        support,
                    ) {
                        let centre = Vec3::new(front.x, front.y, 0.0)
                            + away * 0.5 * class_width(&target.class);
                        base = 0.5 * (base + centre);
                    }
                }
            }
            if best.as_ref().is_none_or(|b| score > b.1) {
                best = Some((base, score));
            }
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every shade the renderer can give a surface of colour `rgb`.
    fn shades(rgb: [u8; 3]) -> impl Iterator<Item = [u8; 3]> {
        (0..=20).map(move |i| {
            let s = crate::raster::MIN_SHADE + (1.0 - crate::raster::MIN_SHADE) * i as f32 / 20.0;
            rgb.map(|v| (f32::from(v) * s).round() as u8)
        })
    }

    #[test]
    fn no_scene_colour_passes_an_object_colour_test() {
        let scene = [
            ("the void", crate::raster::BACKGROUND),
            ("robot links", crate::robot::ROBOT_LINK_RGB),
            ("the flange", crate::robot::ROBOT_FLANGE_RGB),
            ("fingers", crate::robot::ROBOT_FINGER_RGB),
            ("the table", crate::sim::TABLE_RGB),
            ("a masked-out pixel", [0, 0, 0]),
        ];
        for (what, rgb) in scene {
            for px in shades(rgb) {
                for c in Colour::ALL {
                    assert!(!matches_colour(px, c), "{what} {px:?} looks {c:?}");
                }
            }
        }
    }

    #[test]
    fn only_what_is_as_wide_hides_a_destination_from_above() {
        assert!(hides_from_above("cup", "cup"));
        assert!(!hides_from_above("cube", "cup"));
        assert!(!hides_from_above("cup", "plate"));
    }

    #[test]
    fn colours_survive_shading() {
        for c in Colour::ALL {
            for shade in [0.38f32, 0.4, 0.7, 1.0] {
                let px = c.rgb().map(|v| (f32::from(v) * shade) as u8);
                assert!(matches_colour(px, c), "{c:?} at {shade}");
                for other in Colour::ALL.into_iter().filter(|o| *o != c) {
                    assert!(
                        !matches_colour(px, other),
                        "{c:?} at {shade} looks {other:?}"
                    );
                }
            }
        }
    }
}
