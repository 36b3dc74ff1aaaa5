//! The simulated world: objects, arm and gripper, kinematic grasp/place with support and
//! containment parenting, 10 Hz control, and the two cameras.

use crate::camera::{Camera, Intrinsics};
use crate::clutter::DistractorKind;
use crate::error::{Result, SimError};
use crate::layout::layout_with;
use crate::mesh::{MeshBuilder, Triangle};
use crate::raster::{render, Frame};
use crate::rng::Rng;
use crate::robot::{joint_frames, tcp_pose, Arm, GRIPPER_OPEN_WIDTH};
use crate::scene::{Shape, SimObject, Support, TaskKind, OBJECT_ID_BASE, TABLE_ID};
use glam::{Mat4, Vec3};
use serde::{Deserialize, Serialize};

/// The table top's colour (a wood brown no object colour's test accepts).
pub(crate) const TABLE_RGB: [u8; 3] = [150, 112, 76];

/// Control rate.
pub const CONTROL_HZ: f32 = 10.0;

/// Simulator settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Image width of both cameras. Default 320.
    pub width: u32,
    /// Image height. Default 240.
    pub height: u32,
    /// Number of clutter distractors. Default 0.
    pub clutter: usize,
    /// Probability that closing on an object fails to grasp it. Default 0.
    pub grasp_failure: f32,
    /// Standard deviation of the placement error at release, metres. Default 0.
    pub placement_noise_m: f32,
    /// Fastest TCP motion per control tick, metres. Default 0.08 (0.8 m/s).
    pub max_tcp_step_m: f32,
    /// Which distractors clutter brings (`None`: every kind, interleaved).
    pub distractors: Option<DistractorKind>,
    /// How far (horizontally, metres) the TCP may be from an object's centre for a close to
    /// grasp it. Default 0.025 (the ideal world); [`SimConfig::realistic`] 0.015.
    pub grasp_tolerance_m: f32,
    /// How far a release may miss and still be corrected (`None`, the ideal world: anything
    /// released over a cup drops to its centre, a cup over a cup rests centred). With a
    /// tolerance `t`: an object that fits a container falls in where it is released when it
    /// clears the walls, is guided in by the wall when it misses by at most `t`, and otherwise
    /// hits the rim and falls off outside; one that does not fit (a cup on a cup) rests where
    /// it is released on the rim while its centre is within half the rim's radius (or `t`) of
    /// the centre, else tips off outside; flat supports keep it where it lands.
    pub release_tolerance_m: Option<f32>,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            clutter: 0,
            grasp_failure: 0.0,
            placement_noise_m: 0.0,
            max_tcp_step_m: 0.08,
            distractors: None,
            grasp_tolerance_m: 0.025,
            release_tolerance_m: None,
        }
    }
}

/// The headline (realistic) world's physics, documented in one place: a grasp fails 1 time in
/// 20 even when aligned, releases land with 5 mm of noise, a grasp needs the TCP within 1.5 cm
/// of the object's centre, and a release is corrected by at most 1.5 cm.
pub const REALISTIC_GRASP_FAILURE: f32 = 0.05;
/// See [`REALISTIC_GRASP_FAILURE`].
pub const REALISTIC_PLACEMENT_NOISE_M: f32 = 0.005;
/// See [`REALISTIC_GRASP_FAILURE`].
pub const REALISTIC_GRASP_TOLERANCE_M: f32 = 0.015;
/// See [`REALISTIC_GRASP_FAILURE`].
pub const REALISTIC_RELEASE_TOLERANCE_M: f32 = 0.015;

impl SimConfig {
    /// The headline world (`codegraph demo`, `eval` without `--ideal`): grasp failure,
    /// placement noise, a tight grasp tolerance and no snapping beyond
    /// [`REALISTIC_RELEASE_TOLERANCE_M`]. `Default` is the ideal world.
    pub fn realistic() -> Self {
        Self {
            grasp_failure: REALISTIC_GRASP_FAILURE,
            placement_noise_m: REALISTIC_PLACEMENT_NOISE_M,
            grasp_tolerance_m: REALISTIC_GRASP_TOLERANCE_M,
            release_tolerance_m: Some(REALISTIC_RELEASE_TOLERANCE_M),
            ..Self::default()
        }
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(SimError::InvalidConfig(m.to_owned()));
        if !(16..=4096).contains(&self.width) || !(16..=4096).contains(&self.height) {
            return bad("width and height must be 16..=4096");
        }
        if !(0.0..=1.0).contains(&self.grasp_failure) {
            return bad("grasp_failure must be a probability");
        }
        if !(0.0..=0.1).contains(&self.placement_noise_m) {
            return bad("placement_noise_m must be 0..=0.1");
        }
        if !(0.001..=0.5).contains(&self.max_tcp_step_m) {
            return bad("max_tcp_step_m must be 0.001..=0.5");
        }
        if !(0.001..=0.05).contains(&self.grasp_tolerance_m) {
            return bad("grasp_tolerance_m must be 0.001..=0.05");
        }
        if self
            .release_tolerance_m
            .is_some_and(|t| !(0.0..=0.1).contains(&t))
        {
            return bad("release_tolerance_m must be 0..=0.1");
        }
        if self.distractors == Some(DistractorKind::Both)
            && self.clutter > crate::clutter::MAX_IDENTICAL
        {
            return bad(&format!(
                "at most {} distractors can share class and colour with task objects (--distractors both --clutter <= {})",
                crate::clutter::MAX_IDENTICAL,
                crate::clutter::MAX_IDENTICAL
            ));
        }
        if self.clutter > 16 {
            return bad("clutter must be at most 16");
        }
        Ok(())
    }
}

/// Gripper command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum GripperCommand {
    /// Open (releases what it holds).
    Open,
    /// Close (grasps what is between the fingers).
    Close,
}

/// One control action: a TCP target (pointing down) and a gripper command.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Action {
    /// TCP target, world frame, metres.
    pub tcp_target: Vec3,
    /// Finger-axis yaw, radians.
    pub yaw: f32,
    /// Gripper command.
    pub gripper: GripperCommand,
}

/// Proprioception.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Proprio {
    /// Joint angles.
    pub joints: [f64; 6],
    /// TCP position.
    pub tcp_position: Vec3,
    /// Finger gap, metres (0 when closed on nothing).
    pub gripper_width: f32,
    /// Whether the gripper is closed.
    pub gripper_closed: bool,
}

impl Proprio {
    /// A closed gripper whose fingers stay at least this far apart holds something.
    pub const GRASPED_MIN_WIDTH_M: f32 = 0.005;

    /// Closed on something: the finger gap (position feedback, which every parallel gripper
    /// reports) tells a grasp from a closed miss.
    pub fn grasping(&self) -> bool {
        self.gripper_closed && self.gripper_width > Self::GRASPED_MIN_WIDTH_M
    }
}

/// A release event: which object came to rest where, at which tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Placement {
    /// Object index.
    pub object: usize,
    /// Where it came to rest.
    pub support: Support,
    /// Control tick.
    pub tick: u64,
}

/// Both views rendered at one instant.
#[derive(Clone, Debug)]
pub struct Observation {
    /// Over-shoulder view.
    pub shoulder: Frame,
    /// Wrist view.
    pub wrist: Frame,
    /// Over-shoulder camera.
    pub shoulder_camera: Camera,
    /// Wrist camera (moves with the flange).
    pub wrist_camera: Camera,
    /// Proprioception.
    pub proprio: Proprio,
}

/// The simulator.
#[derive(Clone, Debug)]
pub struct Sim {
    task: TaskKind,
    config: SimConfig,
    objects: Vec<SimObject>,
    initial: Vec<SimObject>,
    arm: Arm,
    gripper_closed: bool,
    gripper_width: f32,
    held: Option<usize>,
    held_offset: Vec3,
    rng: Rng,
    tick: u64,
    placements: Vec<Placement>,
}

fn intrinsics(width: u32, height: u32) -> Intrinsics {
    Intrinsics::with_fov(width, height, 60.0)
}

/// Where the TCP starts every episode (world frame, metres): above the middle of the
/// workspace, the tool pointing down.
pub const START_TCP: Vec3 = Vec3::new(0.6, 0.0, 0.42);

/// The fixed over-shoulder camera for images `width` x `height`.
pub fn shoulder_camera(width: u32, height: u32) -> Camera {
    Camera::look_at(
        intrinsics(width, height),
        Vec3::new(-0.2, -0.8, 0.65),
        Vec3::new(0.64, 0.0, 0.0),
        Vec3::Z,
    )
}

/// The wrist camera at joint angles `q`: beside the flange, looking past the fingertips.
pub fn wrist_camera(width: u32, height: u32, q: &[f64; 6]) -> Camera {
    let flange = joint_frames(q)[6].as_mat4();
    let tcp = tcp_pose(q).as_mat4();
    let (fx, fy, fz) = (
        flange.x_axis.truncate(),
        flange.y_axis.truncate(),
        flange.z_axis.truncate(),
    );
    let eye = flange.w_axis.truncate() + fy * 0.1 - fz * 0.06;
    let target = tcp.w_axis.truncate() + fz * 0.25 + fy * 0.07;
    Camera::look_at(intrinsics(width, height), eye, target, fx)
}

impl Sim {
    /// A seeded episode of `task`.
    pub fn new(task: TaskKind, seed: u64, config: SimConfig) -> Result<Self> {
        let objects = layout_with(task, seed, config.clutter, config.distractors);
        Self::with_objects(task, objects, seed, config)
    }

    /// An episode of `task` on a scene of one's own (`config.clutter` is ignored): what the
    /// relation benchmark renders. Objects' `support` must say what they rest on.
    pub fn with_objects(
        task: TaskKind,
        objects: Vec<SimObject>,
        seed: u64,
        config: SimConfig,
    ) -> Result<Self> {
        config.validate()?;
        let mut arm = Arm::home();
        arm.solve_ik(START_TCP, 0.0, 200);
        Ok(Self {
            task,
            initial: objects.clone(),
            objects,
            arm,
            gripper_closed: false,
            gripper_width: GRIPPER_OPEN_WIDTH,
            held: None,
            held_offset: Vec3::ZERO,
            rng: Rng::new(seed ^ 0xA5A5_5A5A),
            tick: 0,
            placements: Vec::new(),
            config,
        })
    }

    /// The task.
    pub fn task(&self) -> TaskKind {
        self.task
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Objects now.
    pub fn objects(&self) -> &[SimObject] {
        &self.objects
    }

    /// Objects at the start of the episode.
    pub fn initial_objects(&self) -> &[SimObject] {
        &self.initial
    }

    /// Release events so far.
    pub fn placements(&self) -> &[Placement] {
        &self.placements
    }

    /// Control ticks so far.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// The held object.
    pub fn held(&self) -> Option<usize> {
        self.held
    }

    /// Proprioception.
    pub fn proprio(&self) -> Proprio {
        Proprio {
            joints: self.arm.q,
            tcp_position: self.arm.tcp_position(),
            gripper_width: self.gripper_width,
            gripper_closed: self.gripper_closed,
        }
    }

    /// The fixed over-shoulder camera.
    pub fn shoulder_camera(&self) -> Camera {
        shoulder_camera(self.config.width, self.config.height)
    }

    /// The wrist camera: beside the flange, looking past the fingertips.
    pub fn wrist_camera(&self) -> Camera {
        wrist_camera(self.config.width, self.config.height, &self.arm.q)
    }

    /// Every triangle of the scene (table, objects, arm).
    pub fn triangles(&self) -> Vec<Triangle> {
        let mut out = Vec::with_capacity(2048);
        MeshBuilder::new(&mut out, Mat4::IDENTITY, TABLE_ID, TABLE_RGB).slab(2.4, 2.4, -0.04, 0.0);
        for (i, o) in self.objects.iter().enumerate() {
            let m = Mat4::from_rotation_translation(glam::Quat::from_rotation_z(o.yaw), o.position);
            let mut b = MeshBuilder::new(&mut out, m, OBJECT_ID_BASE + i as u32, o.colour.rgb());
            match o.shape {
                Shape::Plate { radius, height } | Shape::Disc { radius, height } => {
                    b.cylinder(radius, 0.0, height);
                }
                Shape::Cup {
                    radius,
                    height,
                    wall,
                }
                | Shape::Bowl {
                    radius,
                    height,
                    wall,
                } => b.hollow(radius, height, wall),
                Shape::Cube { size } => b.cuboid(size, size, 0.0, size),
                Shape::Block { sx, sy, sz } => b.cuboid(sx, sy, 0.0, sz),
            }
        }
        self.arm.triangles(self.gripper_width, &mut out);
        out
    }

    /// Renders both views.
    pub fn observe(&self) -> Observation {
        let triangles = self.triangles();
        let (shoulder_camera, wrist_camera) = (self.shoulder_camera(), self.wrist_camera());
        Observation {
            shoulder: render(&triangles, &shoulder_camera),
            wrist: render(&triangles, &wrist_camera),
            shoulder_camera,
            wrist_camera,
            proprio: self.proprio(),
        }
    }

    /// Executes one control tick.
    pub fn step(&mut self, action: &Action) {
        self.tick += 1;
        let current = self.arm.tcp_position();
        let mut target = action.tcp_target;
        target.z = target.z.max(0.005);
        let delta = target - current;
        let step = delta.clamp_length_max(self.config.max_tcp_step_m);
        self.arm.solve_ik(current + step, action.yaw, 30);
        if let Some(i) = self.held {
            let tcp = self.arm.tcp_position();
            self.move_with_contents(i, tcp + self.held_offset);
        }
        match (action.gripper, self.gripper_closed) {
            (GripperCommand::Close, false) => self.close(),
            (GripperCommand::Open, true) => self.open(),
            _ => {}
        }
    }

    /// Moves object `i` to `position`, and everything resting in or on it by the same amount.
    fn move_with_contents(&mut self, i: usize, position: Vec3) {
        let delta = position - self.objects[i].position;
        for j in self.subtree(i) {
            self.objects[j].position += delta;
        }
    }

    /// `i` and everything resting in or on it, transitively.
    fn subtree(&self, i: usize) -> Vec<usize> {
        let mut out = vec![i];
        let mut k = 0;
        while k < out.len() {
            let parent = out[k];
            for (j, o) in self.objects.iter().enumerate() {
                if matches!(o.support, Support::On(p) | Support::In(p) if p == parent)
                    && !out.contains(&j)
                {
                    out.push(j);
                }
            }
            k += 1;
        }
        out
    }

    fn close(&mut self) {
        self.gripper_closed = true;
        let tcp = self.arm.tcp_position();
        let candidate = self
            .objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.shape.grasp_width() < GRIPPER_OPEN_WIDTH - 0.005)
            .filter(|(_, o)| tcp.z >= o.position.z - 0.005 && tcp.z <= o.top_z() + 0.005)
            .map(|(i, o)| (i, (tcp.truncate() - o.position.truncate()).length()))
            .filter(|(_, d)| *d < self.config.grasp_tolerance_m)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let failed = self.config.grasp_failure > 0.0 && self.rng.unit() < self.config.grasp_failure;
        match candidate {
            Some((i, _)) if !failed => {
                self.held = Some(i);
                self.held_offset = self.objects[i].position - tcp;
                self.objects[i].support = Support::Held;
                self.gripper_width = self.objects[i].shape.grasp_width();
            }
            _ => self.gripper_width = 0.0,
        }
    }

    fn open(&mut self) {
        self.gripper_closed = false;
        self.gripper_width = GRIPPER_OPEN_WIDTH;
        let Some(i) = self.held.take() else { return };
        let noise = self.config.placement_noise_m;
        if noise > 0.0 {
            let offset = Vec3::new(self.rng.normal() * noise, self.rng.normal() * noise, 0.0);
            let p = self.objects[i].position + offset;
            self.move_with_contents(i, p);
        }
        let (support, resting) = self.support_below(i);
        self.objects[i].support = support;
        self.move_with_contents(i, resting);
        self.placements.push(Placement {
            object: i,
            support,
            tick: self.tick,
        });
    }

    /// Where a released object comes to rest: the highest support under its centre (plate top,
    /// cup floor if it fits inside, else the rim), else the table; with a release tolerance, a
    /// miss beyond it falls off the container (see [`SimConfig::release_tolerance_m`]).
    fn support_below(&self, i: usize) -> (Support, Vec3) {
        let o = &self.objects[i];
        let subtree = self.subtree(i);
        let p = o.position;
        let tolerance = self.config.release_tolerance_m;
        let own_r = o.shape.footprint_radius();
        let mut best: Option<(f32, Support, Vec3)> = None;
        let mut fell_off: Option<Vec3> = None;
        for (j, s) in self.objects.iter().enumerate() {
            if subtree.contains(&j) || s.support == Support::Held {
                continue;
            }
            // What rests inside a container is out of reach of an object too big to enter it.
            if let Support::In(k) = s.support {
                let fits = matches!(self.objects[k].shape,
                    Shape::Cup { radius, wall, .. } | Shape::Bowl { radius, wall, .. }
                        if own_r < radius - wall - 0.003);
                if !fits {
                    continue;
                }
            }
            let offset = (p - s.position).truncate();
            let d = offset.length();
            let radius = s.shape.footprint_radius();
            if d > radius {
                continue;
            }
            let centre = Vec3::new(s.position.x, s.position.y, 0.0);
            // Just outside the container's rim, along the miss (or any side when dead centre).
            let outside = || {
                let dir = offset.try_normalize().unwrap_or(glam::Vec2::X);
                let xy = s.position.truncate() + dir * (radius + own_r + 0.005);
                Vec3::new(xy.x, xy.y, 0.0)
            };
            let (z, support, xy) = match (s.shape, tolerance) {
                (Shape::Cup { radius, wall, .. } | Shape::Bowl { radius, wall, .. }, t)
                    if own_r < radius - wall - 0.003 =>
                {
                    let free = radius - wall - 0.003 - own_r;
                    match t {
                        None => (s.position.z + wall, Support::In(j), centre),
                        Some(_) if d <= free => (s.position.z + wall, Support::In(j), p),
                        Some(t) if d <= free + t => {
                            let guided = s.position.truncate() + offset * (free / d.max(1e-6));
                            (
                                s.position.z + wall,
                                Support::In(j),
                                Vec3::new(guided.x, guided.y, 0.0),
                            )
                        }
                        Some(_) => {
                            fell_off.get_or_insert(outside());
                            continue;
                        }
                    }
                }
                (Shape::Cup { .. } | Shape::Bowl { .. }, None) => {
                    (s.top_z(), Support::On(j), centre)
                }
                (Shape::Cup { .. } | Shape::Bowl { .. }, Some(t)) => {
                    // Balanced on the rim while its centre is over the inner half of the rim's
                    // circle (no tilting is simulated), else it tips off.
                    if d <= t.max(0.5 * radius) {
                        (s.top_z(), Support::On(j), p)
                    } else {
                        fell_off.get_or_insert(outside());
                        continue;
                    }
                }
                _ => (s.top_z(), Support::On(j), Vec3::new(p.x, p.y, 0.0)),
            };
            if z > p.z + 0.03 {
                continue; // the object is below this support's top: it cannot land on it
            }
            if best.as_ref().is_none_or(|b| z > b.0) {
                best = Some((z, support, Vec3::new(xy.x, xy.y, z)));
            }
        }
        match (best, fell_off) {
            (Some((_, support, at)), _) => (support, at),
            (None, Some(at)) => (Support::Table, at),
            (None, None) => (Support::Table, Vec3::new(p.x, p.y, 0.0)),
        }
    }
}
