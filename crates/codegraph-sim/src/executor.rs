//! The scripted executor: the VLA's stand-in. It reads the subtask (BRIEF 3.2 grammar), finds
//! its targets in the images it is given (colour and shape cues; masked images hide everything
//! else), back-projects them onto horizontal planes with the known cameras, and emits an action
//! chunk of approach / grasp / lift / move / release primitives. It never reads simulator
//! state: clutter in unmasked images really can mislead it.

use crate::camera::Camera;
use crate::error::{Result, SimError};
use crate::scene::Colour;
use crate::sim::{Action, GripperCommand, Proprio};
use codegraph_core::{ObjectPhrase, Placement, Subtask, SubtaskAction};
use glam::Vec3;

/// Actions per chunk (the paper's H = 10).
pub const CHUNK: usize = 10;

/// An object as the subtask names it: `[colour] class`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObjectRef {
    /// Colour word, if named.
    pub colour: Option<Colour>,
    /// Class word (`cup`, `plate`, `cube`, `bowl`, `block`).
    pub class: String,
}

/// A subtask's targets, as the executor acts on them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Targets {
    /// `pick up the X`.
    Pick(ObjectRef),
    /// `put the X on the Y`, `put the X inside the Y`, `stack the X on the Y`.
    Place {
        /// The held object.
        object: ObjectRef,
        /// Where it goes.
        destination: ObjectRef,
        /// `inside` rather than `on`.
        inside: bool,
    },
}

fn object_ref(p: &ObjectPhrase) -> ObjectRef {
    let colour = p
        .modifiers
        .iter()
        .chain(std::iter::once(&p.class))
        .find_map(|w| Colour::from_word(w));
    ObjectRef {
        colour,
        class: p.class.clone(),
    }
}

/// The targets of a subtask of the executor grammar (parsed by the core's one parser,
/// [`Subtask::parse_action`]).
pub fn targets(text: &str) -> Result<Targets> {
    let subtask = Subtask::parse_action(text)?;
    match subtask.action() {
        Some(SubtaskAction::Pick(p)) => Ok(Targets::Pick(object_ref(p))),
        Some(SubtaskAction::Place {
            object,
            destination,
            placement,
            ..
        }) => Ok(Targets::Place {
            object: object_ref(object),
            destination: object_ref(destination),
            inside: *placement == Placement::Inside,
        }),
        None => Err(SimError::BadSubtask(text.to_owned())),
    }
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
fn class_height(class: &str) -> f32 {
    match class {
        "plate" => 0.015,
        "cup" => 0.12,
        "bowl" => 0.05,
        "block" => 0.045,
        _ => 0.04,
    }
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
fn locate_in(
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
    let mut best: Option<(Vec3, f32)> = None;
    for colour in colours {
        let mask: Vec<bool> = view
            .rgb
            .chunks_exact(3)
            .map(|p| matches_colour([p[0], p[1], p[2]], colour))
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
            let z = 0.5 * class_height(&target.class)
                + if target.class == "plate" {
                    0.0
                } else if oblique {
                    support_top_m(view.rgb, w, h, &blob)
                } else {
                    UNKNOWN_SUPPORT_M
                };
            let Some(p) = view
                .camera
                .back_project_to_plane(blob.centroid.0, blob.centroid.1, z)
            else {
                continue;
            };
            let mut base = Vec3::new(p.x, p.y, 0.0);
            let tall = class_height(&target.class) > class_width(&target.class);
            if oblique && tall && grasping {
                // A tall object (a cup) seen from above at an angle: its base is what nearby
                // objects hide, its rim's far side (the blob's top edge) almost never (not so a
                // destination: the held object, carried over it, hides its top). Measured
                // on 30 seeds (swap-cups, clutter 8, ideal, cameras): p90 error 1.8 cm from the
                // rim against 5.8 cm from the centroid, medians 1.0 and 1.1 cm.
                let support = z - 0.5 * class_height(&target.class);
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
                    eprintln!(
                        "RIM bbox={:?} c={:?} rim={rim} base={base} z={z}",
                        blob.bbox, blob.centroid
                    );
                }
            } else if oblique {
                // Calibrated per class on the simulator's layouts: a plate's visible part is its
                // front (what stands on it hides the back); a cup shows its rim's far side.
                let away = (base - view.camera.eye())
                    .truncate()
                    .normalize_or_zero()
                    .extend(0.0);
                base += away
                    * match target.class.as_str() {
                        "plate" => 0.017,
                        "cup" => -0.006,
                        _ => 0.0,
                    };
            }
            if best.as_ref().is_none_or(|b| score > b.1) {
                best = Some((base, score));
            }
        }
    }
    Ok(best)
}

/// The scripted executor.
#[derive(Clone, Copy, Debug, Default)]
pub struct ScriptedExecutor;

impl ScriptedExecutor {
    /// Locates `target` in the oblique shoulder view, refined by the top-down wrist view when it
    /// shows the object whole and agrees (the gripper or a held object can hide part of it).
    /// `reaching`: the TCP, when reaching for `target` to grasp it: then a whole wrist sighting
    /// within [`WRIST_SERVO_RADIUS_M`] of the TCP (and within [`WRIST_AGREE_M`] of the
    /// shoulder's, if any) decides, as a VLA servoing on its wrist camera
    /// would (right above an object the wrist view is about a centimetre exact, where the
    /// shoulder's centroid of a cup partly hidden behind another can be 4 cm off). Not for a
    /// destination: the held object hides the middle of what it is carried over.
    pub fn locate(
        &self,
        shoulder: &ExecutorView<'_>,
        wrist: Option<&ExecutorView<'_>>,
        target: &ObjectRef,
        reaching: Option<Vec3>,
    ) -> Result<Option<Vec3>> {
        let grasping = reaching.is_some();
        let from_shoulder = locate_in(shoulder, target, true, grasping)?.map(|(p, _)| p);
        let from_wrist = match wrist {
            Some(w) => locate_in(w, target, false, grasping)?.map(|(p, _)| p),
            None => None,
        };
        Ok(match (from_shoulder, from_wrist) {
            (Some(s), Some(w)) if s.distance(w) < 0.03 => Some(0.5 * (s + w)),
            (s, Some(w))
                if reaching.is_some_and(|tcp| horizontal(tcp, w) < WRIST_SERVO_RADIUS_M)
                    && s.is_none_or(|s| horizontal(s, w) < WRIST_AGREE_M) =>
            {
                Some(w)
            }
            (Some(s), _) => Some(s),
            (None, w) => w,
        })
    }

    /// The next action chunk for `subtask`, from the given images and proprioception.
    pub fn act(
        &self,
        subtask: &str,
        shoulder: &ExecutorView<'_>,
        wrist: Option<&ExecutorView<'_>>,
        proprio: &Proprio,
    ) -> Result<Vec<Action>> {
        let task = targets(subtask)?;
        let tcp = proprio.tcp_position;
        let holding = proprio.gripper_closed && proprio.gripper_width > 0.005;
        let mut plan = Plan::new(tcp, proprio.gripper_closed);
        match task {
            Targets::Pick(target) => {
                if holding {
                    plan.go(Vec3::new(tcp.x, tcp.y, 0.32), GripperCommand::Close);
                } else if proprio.gripper_closed {
                    plan.gripper(GripperCommand::Open);
                    plan.go(Vec3::new(tcp.x, tcp.y, 0.3), GripperCommand::Open);
                } else if let Some(base) = self.locate(shoulder, wrist, &target, Some(tcp))? {
                    let height = class_height(&target.class);
                    let grasp = base + Vec3::Z * (0.015 + (0.5 * height).min(0.05));
                    let above = Vec3::new(grasp.x, grasp.y, (height + 0.17).max(tcp.z.min(0.35)));
                    plan.go(above, GripperCommand::Open);
                    // Closed loop: descend only from right above the target, after looking again
                    // from there (the next chunk), as a VLA re-queried every chunk would.
                    if horizontal(tcp, grasp) < ALIGNED_M {
                        plan.go(grasp, GripperCommand::Open);
                        plan.gripper(GripperCommand::Close);
                        plan.go(Vec3::new(grasp.x, grasp.y, 0.3), GripperCommand::Close);
                    }
                } else {
                    plan.go(search_pose(tcp), GripperCommand::Open);
                }
            }
            Targets::Place {
                object,
                destination,
                inside,
            } => {
                if !holding {
                    plan.go(Vec3::new(tcp.x, tcp.y, 0.3), GripperCommand::Open);
                } else if let Some(base) = self.locate(shoulder, wrist, &destination, None)? {
                    let held = (0.5 * class_height(&object.class)).min(0.05);
                    let top = class_height(&destination.class)
                        + if destination.class == "plate" {
                            0.0
                        } else {
                            0.015
                        };
                    let release = base + Vec3::Z * (top + held + if inside { 0.03 } else { 0.012 });
                    let travel = Vec3::new(
                        release.x,
                        release.y,
                        (release.z + 0.12).max(tcp.z.min(0.35)),
                    );
                    if horizontal(tcp, release) < ALIGNED_M {
                        plan.go(release, GripperCommand::Close);
                        plan.gripper(GripperCommand::Open);
                        plan.go(Vec3::new(release.x, release.y, 0.32), GripperCommand::Open);
                    } else {
                        plan.go(Vec3::new(tcp.x, tcp.y, travel.z), GripperCommand::Close);
                        plan.go(travel, GripperCommand::Close);
                    }
                } else {
                    plan.go(Vec3::new(tcp.x, tcp.y, 0.35), GripperCommand::Close);
                }
            }
        }
        Ok(plan.finish())
    }
}

/// Within this horizontal distance of the TCP, a whole wrist sighting of the object being
/// reached for decides where it is (see [`ScriptedExecutor::locate`]). Measured on 30 seeds at
/// clutter 8 (ideal world, cameras): wrist median error 1.0 cm (p90 1.1) against the
/// shoulder's 2.4-5.0 cm for cups; 8 cm lets the arm, once over the shoulder's estimate, see
/// the cup and correct.
pub const WRIST_SERVO_RADIUS_M: f32 = 0.08;

/// A wrist sighting farther than this from the shoulder's sighting of the same target is
/// another object (the graph grounded the target on an identical one in the moving view), not
/// a correction: the shoulder's estimate of a cup half hidden behind another is at worst ~6 cm
/// off by its centroid, ~2 cm by its rim (p90). Measured at 60 episodes per task (clutter 8,
/// seeds 9700-9759): pick-place-twice 88 -> 93 % (ideal, cameras) and 53 -> 65 % (ideal), the
/// realistic settings within two episodes. Without it a wrong wrist sighting within
/// [`WRIST_SERVO_RADIUS_M`] of the TCP held the arm over a distractor for the rest of the
/// episode.
pub const WRIST_AGREE_M: f32 = 0.12;

/// How close above its target (horizontally) the TCP must be before descending.
const ALIGNED_M: f32 = 0.02;

fn horizontal(a: Vec3, b: Vec3) -> f32 {
    a.truncate().distance(b.truncate())
}

/// Where to look next when the target is in no image: cycle home -> left -> right -> home,
/// read off where the arm is now (the executor keeps no state between chunks).
fn search_pose(tcp: Vec3) -> Vec3 {
    let poses = [
        Vec3::new(0.62, 0.0, 0.45),
        Vec3::new(0.62, 0.28, 0.45),
        Vec3::new(0.62, -0.28, 0.45),
    ];
    let nearest = (0..poses.len())
        .min_by(|&a, &b| poses[a].distance(tcp).total_cmp(&poses[b].distance(tcp)))
        .unwrap_or(0);
    if poses[nearest].distance(tcp) < 0.05 {
        poses[(nearest + 1) % poses.len()]
    } else {
        poses[0]
    }
}

/// Turns waypoints into per-tick actions at the simulator's speed.
struct Plan {
    at: Vec3,
    gripper: GripperCommand,
    actions: Vec<Action>,
}

/// Distance covered per tick by the plan (a little under the arm's limit so it keeps up).
const STEP_M: f32 = 0.075;

impl Plan {
    fn new(tcp: Vec3, closed: bool) -> Self {
        Self {
            at: tcp,
            gripper: if closed {
                GripperCommand::Close
            } else {
                GripperCommand::Open
            },
            actions: Vec::new(),
        }
    }

    fn push(&mut self) {
        if self.actions.len() < CHUNK {
            self.actions.push(Action {
                tcp_target: self.at,
                yaw: 0.0,
                gripper: self.gripper,
            });
        }
    }

    fn go(&mut self, to: Vec3, gripper: GripperCommand) {
        self.gripper = gripper;
        while self.actions.len() < CHUNK && self.at.distance(to) > 1e-4 {
            let d = to - self.at;
            self.at += d.clamp_length_max(STEP_M);
            self.push();
        }
    }

    fn gripper(&mut self, command: GripperCommand) {
        self.gripper = command;
        self.push();
    }

    fn finish(mut self) -> Vec<Action> {
        while self.actions.len() < CHUNK {
            self.push();
        }
        self.actions
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grammar() {
        assert_eq!(
            targets("pick up the blue cup").ok(),
            Some(Targets::Pick(ObjectRef {
                colour: Some(Colour::Blue),
                class: "cup".into()
            }))
        );
        let Ok(Targets::Place {
            object,
            destination,
            inside,
        }) = targets("put the red cube inside the green cup")
        else {
            panic!()
        };
        assert_eq!(
            (object.class.as_str(), destination.colour, inside),
            ("cube", Some(Colour::Green), true)
        );
        let Ok(Targets::Place { inside, .. }) = targets("stack the blue cup on the green cup")
        else {
            panic!()
        };
        assert!(!inside);
        assert!(targets("dance").is_err());
        assert!(targets("put the cube").is_err());
    }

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
