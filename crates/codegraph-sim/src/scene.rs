//! Scene contents: objects, colours, supports, and the seeded layouts of the three tasks.

use crate::rng::Rng;
pub use codegraph_tasks::TaskKind;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Instance id of the table in id buffers (0 is "nothing").
pub const TABLE_ID: u32 = 1;
/// Instance id of the first object; object `i` has `OBJECT_ID_BASE + i`.
pub const OBJECT_ID_BASE: u32 = 10;
/// Instance id of the first robot link; link `k` has `ROBOT_ID_BASE + k`.
pub const ROBOT_ID_BASE: u32 = 100;
/// Instance ids of the two gripper fingers.
pub const FINGER_IDS: [u32; 2] = [200, 201];

/// Object colours (also the attribute value, e.g. `color = blue`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Colour {
    /// Near black.
    Black,
    /// Saturated blue.
    Blue,
    /// Saturated red.
    Red,
    /// Green.
    Green,
    /// Yellow.
    Yellow,
    /// Pink.
    Pink,
    /// Orange.
    Orange,
    /// Off-white.
    White,
}

impl Colour {
    /// Every colour, for parsing and palette matching.
    pub const ALL: [Colour; 8] = [
        Colour::Black,
        Colour::Blue,
        Colour::Red,
        Colour::Green,
        Colour::Yellow,
        Colour::Pink,
        Colour::Orange,
        Colour::White,
    ];

    /// Base RGB before shading.
    pub fn rgb(self) -> [u8; 3] {
        match self {
            Colour::Black => [28, 28, 32],
            Colour::Blue => [35, 70, 205],
            Colour::Red => [205, 35, 35],
            Colour::Green => [40, 165, 60],
            Colour::Yellow => [225, 200, 35],
            Colour::Pink => [235, 120, 180],
            Colour::Orange => [235, 125, 25],
            Colour::White => [232, 232, 228],
        }
    }

    /// The word used in names.
    pub fn word(self) -> &'static str {
        match self {
            Colour::Black => "black",
            Colour::Blue => "blue",
            Colour::Red => "red",
            Colour::Green => "green",
            Colour::Yellow => "yellow",
            Colour::Pink => "pink",
            Colour::Orange => "orange",
            Colour::White => "white",
        }
    }

    /// Parses a colour word.
    pub fn from_word(word: &str) -> Option<Colour> {
        Colour::ALL.into_iter().find(|c| c.word() == word)
    }
}

/// Geometry of an object, in metres; `position` is the centre of its bottom face.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// A flat cylinder.
    Plate {
        /// Radius.
        radius: f32,
        /// Thickness.
        height: f32,
    },
    /// An open-top hollow cylinder.
    Cup {
        /// Outer radius.
        radius: f32,
        /// Height.
        height: f32,
        /// Wall and floor thickness.
        wall: f32,
    },
    /// A cube.
    Cube {
        /// Edge length.
        size: f32,
    },
    /// A wide, low open-top hollow cylinder.
    Bowl {
        /// Outer radius.
        radius: f32,
        /// Height.
        height: f32,
        /// Wall thickness.
        wall: f32,
    },
    /// A thin flat cylinder the size of a plate (a coaster, a placemat): a plate look-alike
    /// that is not a plate.
    Disc {
        /// Radius.
        radius: f32,
        /// Thickness.
        height: f32,
    },
    /// A box.
    Block {
        /// Extent along x.
        sx: f32,
        /// Extent along y.
        sy: f32,
        /// Height.
        sz: f32,
    },
}

/// Every class label the simulator's objects have (its segmenter's vocabulary).
pub const SIM_CLASSES: [&str; 6] = ["plate", "cup", "cube", "bowl", "block", "disc"];

impl Shape {
    /// Height above its bottom.
    pub fn height(&self) -> f32 {
        match *self {
            Shape::Plate { height, .. }
            | Shape::Disc { height, .. }
            | Shape::Cup { height, .. }
            | Shape::Bowl { height, .. } => height,
            Shape::Cube { size } => size,
            Shape::Block { sz, .. } => sz,
        }
    }

    /// Radius of the smallest vertical cylinder around it.
    pub fn footprint_radius(&self) -> f32 {
        match *self {
            Shape::Plate { radius, .. }
            | Shape::Disc { radius, .. }
            | Shape::Cup { radius, .. }
            | Shape::Bowl { radius, .. } => radius,
            Shape::Cube { size } => size * std::f32::consts::FRAC_1_SQRT_2,
            Shape::Block { sx, sy, .. } => 0.5 * sx.hypot(sy),
        }
    }

    /// Width the gripper closes to when holding it.
    pub fn grasp_width(&self) -> f32 {
        match *self {
            Shape::Plate { radius, .. }
            | Shape::Disc { radius, .. }
            | Shape::Cup { radius, .. }
            | Shape::Bowl { radius, .. } => 2.0 * radius,
            Shape::Cube { size } => size,
            Shape::Block { sx, sy, .. } => sx.min(sy),
        }
    }

    /// Class label.
    pub fn class(&self) -> &'static str {
        match self {
            Shape::Plate { .. } => "plate",
            Shape::Cup { .. } => "cup",
            Shape::Cube { .. } => "cube",
            Shape::Bowl { .. } => "bowl",
            Shape::Block { .. } => "block",
            Shape::Disc { .. } => "disc",
        }
    }

    /// Standard shapes.
    pub fn plate() -> Shape {
        Shape::Plate {
            radius: 0.085,
            height: 0.015,
        }
    }
    /// A cup tall enough that its contents are hidden from the shoulder camera.
    pub fn cup() -> Shape {
        Shape::Cup {
            radius: 0.045,
            height: 0.12,
            wall: 0.006,
        }
    }
    /// A 4 cm cube.
    pub fn cube() -> Shape {
        Shape::Cube { size: 0.04 }
    }
    /// A bowl.
    pub fn bowl() -> Shape {
        Shape::Bowl {
            radius: 0.065,
            height: 0.05,
            wall: 0.006,
        }
    }
    /// A plate-sized disc.
    pub fn disc() -> Shape {
        Shape::Disc {
            radius: 0.08,
            height: 0.008,
        }
    }
    /// A small box.
    pub fn block() -> Shape {
        Shape::Block {
            sx: 0.05,
            sy: 0.035,
            sz: 0.045,
        }
    }
}

/// What an object rests on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Support {
    /// The table.
    Table,
    /// On top of object `i`.
    On(usize),
    /// Inside object `i`.
    In(usize),
    /// In the gripper.
    Held,
}

/// One object of the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimObject {
    /// Unique name, e.g. `blue cup`.
    pub name: String,
    /// Colour.
    pub colour: Colour,
    /// Geometry.
    pub shape: Shape,
    /// Centre of the bottom face, world frame.
    pub position: Vec3,
    /// Rotation about z, radians.
    pub yaw: f32,
    /// What it rests on.
    pub support: Support,
    /// Whether the task involves it (false for clutter).
    pub task_object: bool,
}

impl SimObject {
    pub(crate) fn new(colour: Colour, shape: Shape, position: Vec3, task_object: bool) -> Self {
        Self {
            name: format!("{} {}", colour.word(), shape.class()),
            colour,
            shape,
            position,
            yaw: 0.0,
            support: Support::Table,
            task_object,
        }
    }

    /// Height of its top surface.
    pub fn top_z(&self) -> f32 {
        self.position.z + self.shape.height()
    }
}

/// Samples a free table position at least `clearance` away from every placed footprint.
pub(crate) fn free_spot(
    rng: &mut Rng,
    placed: &[(Vec3, f32)],
    radius: f32,
    region: ([f32; 2], [f32; 2]),
) -> Vec3 {
    let ([x0, x1], [y0, y1]) = region;
    let mut best = Vec3::new(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0);
    let mut best_gap = f32::NEG_INFINITY;
    for _ in 0..200 {
        let p = Vec3::new(rng.range(x0, x1), rng.range(y0, y1), 0.0);
        let gap = placed
            .iter()
            .map(|(q, r)| p.truncate().distance(q.truncate()) - r - radius)
            .fold(f32::INFINITY, f32::min);
        if gap > 0.02 {
            return p;
        }
        if gap > best_gap {
            best_gap = gap;
            best = p;
        }
    }
    best
}

/// The workspace in front of the robot where objects are laid out, `([x0, x1], [y0, y1])`.
pub const WORKSPACE: ([f32; 2], [f32; 2]) = ([0.45, 0.85], [-0.38, 0.38]);
