//! The scripted executor: the VLA's stand-in. It reads the subtask (BRIEF 3.2 grammar), finds
//! its targets in the images it is given (colour and shape cues; masked images hide everything
//! else), back-projects them onto horizontal planes with the known cameras, and emits an action
//! chunk of approach / grasp / lift / move / release primitives. It never reads simulator
//! state: clutter in unmasked images really can mislead it.

use crate::error::{Result, SimError};
use crate::scene::Colour;
use crate::sight::{class_height, hides_from_above, locate_in, ExecutorView, ObjectRef};
use crate::sim::{Action, GripperCommand, Proprio};
use codegraph_core::{ObjectPhrase, Placement, Subtask, SubtaskAction};
use glam::Vec3;

/// Actions per chunk (the paper's H = 10).
pub const CHUNK: usize = 10;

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
    /// `put down the X`: the held object, set down straight below.
    PutDown(ObjectRef),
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
        Some(SubtaskAction::PutDown(p)) => Ok(Targets::PutDown(object_ref(p))),
        None => Err(SimError::BadSubtask(text.to_owned())),
    }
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

    /// Locates where `held` is to be put: [`ScriptedExecutor::locate`], without the wrist view
    /// when `held` hides `destination` from it (a cup carried over a cup leaves a sliver of
    /// the lower one to one side, which the wrist took for all of it). Measured on
    /// Place-and-Stack (realistic, clutter 8, 200 ep, seeds 81000 / 91000): cup-on-cup
    /// releases that miss 223 of 575 with that sliver -> 48 of 412 without; a cube over a cup
    /// keeps the wrist (put-inside misses 7 of 415 with it, 16 of 418 without).
    pub fn locate_destination(
        &self,
        shoulder: &ExecutorView<'_>,
        wrist: Option<&ExecutorView<'_>>,
        destination: &ObjectRef,
        held: &ObjectRef,
    ) -> Result<Option<Vec3>> {
        let wrist = wrist.filter(|_| !hides_from_above(&held.class, &destination.class));
        self.locate(shoulder, wrist, destination, None)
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
                } else if let Some(base) =
                    self.locate_destination(shoulder, wrist, &destination, &object)?
                {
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
            Targets::PutDown(object) => {
                if holding {
                    // Straight down to just above the table, let go, back up: after a lift,
                    // the object goes back where it was picked up (whatever stands below
                    // decides where it rests).
                    let held = (0.5 * class_height(&object.class)).min(0.05);
                    let release = Vec3::new(tcp.x, tcp.y, held + 0.012);
                    plan.go(release, GripperCommand::Close);
                    plan.gripper(GripperCommand::Open);
                    plan.go(Vec3::new(tcp.x, tcp.y, 0.32), GripperCommand::Open);
                } else {
                    plan.go(Vec3::new(tcp.x, tcp.y, 0.3), GripperCommand::Open);
                }
            }
        }
        Ok(plan.finish())
    }
}

impl ScriptedExecutor {
    /// The chunk that looks again while the planner cannot plan (its graph lacks what the task
    /// needs, e.g. a cup whose plate is hidden behind another cup from the shoulder while the
    /// gripper hides it from the wrist). Within [`LOOK_REACH_M`] of the start pose
    /// ([`START_TCP`](crate::START_TCP)) the arm shifts the wrist camera towards the side of
    /// its image the gripper covers ([`LOOK_PIXEL`]), by what separates that side from the
    /// image centre on the table (at most [`LOOK_STEP_M`]), so what the gripper hid comes into
    /// the middle of the view; from farther it goes back to the start pose. From the start that
    /// is: shift, shift further, back. The executor keeps no state: the pose says which look
    /// is next. The gripper stays as it is.
    pub fn look(&self, wrist: Option<&crate::Camera>, proprio: &Proprio) -> Vec<Action> {
        let tcp = proprio.tcp_position;
        let gripper = if proprio.gripper_closed {
            GripperCommand::Close
        } else {
            GripperCommand::Open
        };
        let home = crate::sim::START_TCP;
        let target = match wrist {
            Some(camera) if horizontal(tcp, home) < LOOK_REACH_M => {
                let (w, h) = (
                    camera.intrinsics.width as f32,
                    camera.intrinsics.height as f32,
                );
                let hidden =
                    camera.back_project_to_plane(LOOK_PIXEL[0] * w, LOOK_PIXEL[1] * h, 0.0);
                let centre = camera.back_project_to_plane(0.5 * w, 0.5 * h, 0.0);
                match (hidden, centre) {
                    (Some(a), Some(b)) => {
                        let mut shift = (a - b).truncate();
                        if shift.length() > LOOK_STEP_M {
                            shift = shift.normalize() * LOOK_STEP_M;
                        }
                        Vec3::new(tcp.x + shift.x, tcp.y + shift.y, tcp.z)
                    }
                    _ => home,
                }
            }
            _ => home,
        };
        let mut plan = Plan::new(tcp, proprio.gripper_closed);
        plan.go(target, gripper);
        plan.finish()
    }
}

/// Where in the wrist image (fractions of width and height) the gripper hides most of the
/// table: the middle of its left side.
pub const LOOK_PIXEL: [f32; 2] = [0.12, 0.5];

/// The longest shift one [`ScriptedExecutor::look`] makes.
pub const LOOK_STEP_M: f32 = 0.15;

/// Within this horizontal distance of the start pose, [`ScriptedExecutor::look`] shifts on;
/// beyond it, it goes back.
pub const LOOK_REACH_M: f32 = 0.2;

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

/// The TCP's survey poses: centre, left, right.
const SURVEY_POSES: [Vec3; 3] = [
    Vec3::new(0.62, 0.0, 0.45),
    Vec3::new(0.62, 0.28, 0.45),
    Vec3::new(0.62, -0.28, 0.45),
];

/// Where to look next when the target is in no image: cycle home -> left -> right -> home,
/// read off where the arm is now (the executor keeps no state between chunks).
fn search_pose(tcp: Vec3) -> Vec3 {
    let poses = SURVEY_POSES;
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
}
