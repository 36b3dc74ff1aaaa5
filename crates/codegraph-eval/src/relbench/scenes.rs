//! The relation benchmark's scenes: small groups of simulator objects built for the failure
//! classes of relation induction, laid out under both cameras, with the truth in each object's
//! `support`.

use codegraph_sim::{Colour, Rng, Shape, SimObject, Support};
use glam::{Vec2, Vec3};
use serde::Serialize;

/// What a group of objects is built to test.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GroupKind {
    /// A cube on a plate.
    CubeOnPlate,
    /// A cup on a plate.
    CupOnPlate,
    /// A cube on a block (a stack).
    CubeOnBlock,
    /// A block on a plate.
    BlockOnPlate,
    /// A cup stacked on a cup of the same size.
    CupOnCup,
    /// A cube inside a cup (hidden from the side).
    CubeInCup,
    /// A cube inside a bowl (its top shows over the rim).
    CubeInBowl,
    /// An object on the table just behind a taller one, as the shoulder camera sees it: it
    /// touches it in the image and is partly hidden by it.
    Behind,
    /// A small object on the table just in front of a taller one.
    InFront,
    /// Two objects side by side on the table, almost touching.
    Beside,
    /// Two identical plates, each with an identical cube on it.
    IdenticalPairs,
    /// A cup on a plate, and a tall object on the table just in front of the plate (towards
    /// the shoulder camera): the plate's near half is hidden in that view.
    OccludedPlate,
    /// A cup on the table just behind a plate, as the shoulder camera sees it: its base meets
    /// the plate's far edge in the image.
    BehindPlate,
    /// A cup on a plate and its look-alike on the table right in front of the plate (towards
    /// the shoulder camera, up to 25 degrees to one side), as Swap Cups starts: from the
    /// shoulder, the plate shows only around the front cup, often as a sliver at the top
    /// cup's base.
    HiddenPlate,
}

impl GroupKind {
    /// Every kind, in the order scenes cycle through them.
    pub const ALL: [GroupKind; 14] = [
        GroupKind::CubeOnPlate,
        GroupKind::CupOnPlate,
        GroupKind::CubeOnBlock,
        GroupKind::BlockOnPlate,
        GroupKind::CupOnCup,
        GroupKind::CubeInCup,
        GroupKind::CubeInBowl,
        GroupKind::Behind,
        GroupKind::InFront,
        GroupKind::Beside,
        GroupKind::IdenticalPairs,
        GroupKind::OccludedPlate,
        GroupKind::BehindPlate,
        GroupKind::HiddenPlate,
    ];

    /// The kebab-case name.
    pub fn name(self) -> &'static str {
        match self {
            GroupKind::CubeOnPlate => "cube-on-plate",
            GroupKind::CupOnPlate => "cup-on-plate",
            GroupKind::CubeOnBlock => "cube-on-block",
            GroupKind::BlockOnPlate => "block-on-plate",
            GroupKind::CupOnCup => "cup-on-cup",
            GroupKind::CubeInCup => "cube-in-cup",
            GroupKind::CubeInBowl => "cube-in-bowl",
            GroupKind::Behind => "behind",
            GroupKind::InFront => "in-front",
            GroupKind::Beside => "beside",
            GroupKind::IdenticalPairs => "identical-pairs",
            GroupKind::OccludedPlate => "occluded-plate",
            GroupKind::BehindPlate => "behind-plate",
            GroupKind::HiddenPlate => "hidden-plate",
        }
    }
}

/// One benchmark scene: its objects and which group each belongs to.
pub struct BenchScene {
    /// The objects (their `support` is the truth).
    pub objects: Vec<SimObject>,
    /// The group of each object.
    pub group_of: Vec<GroupKind>,
}

/// Where groups are placed: under both the shoulder camera and the wrist camera at its home
/// pose (which looks down at about (0.6, 0)).
const REGION: ([f32; 2], [f32; 2]) = ([0.47, 0.75], [-0.2, 0.2]);
/// Groups' centres are at least this far apart, metres.
const GROUP_SPACING_M: f32 = 0.3;
/// The shoulder camera's position on the table plane (for "behind" and "in front").
const SHOULDER_XY: Vec2 = Vec2::new(-0.2, -0.8);

fn object(colour: Colour, shape: Shape, at: Vec3, support: Support) -> SimObject {
    SimObject {
        name: format!("{} {}", colour.word(), shape.class()),
        colour,
        shape,
        position: at,
        yaw: 0.0,
        support,
        task_object: true,
    }
}

fn colour(rng: &mut Rng) -> Colour {
    Colour::ALL[rng.below(Colour::ALL.len())]
}

/// Scene `index` of the set seeded by `seed`: two groups, the kinds cycling so that every kind
/// is equally represented.
pub fn scene(seed: u64, index: usize) -> BenchScene {
    let mut rng = Rng::new(seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let kinds = [
        GroupKind::ALL[(2 * index) % GroupKind::ALL.len()],
        GroupKind::ALL[(2 * index + 1) % GroupKind::ALL.len()],
    ];
    // Both centres at once (placing one first can leave no room for the other).
    let ([x0, x1], [y0, y1]) = REGION;
    let centres = loop {
        let a = Vec2::new(rng.range(x0, x1), rng.range(y0, y1));
        let b = Vec2::new(rng.range(x0, x1), rng.range(y0, y1));
        if a.distance(b) >= GROUP_SPACING_M {
            break [a, b];
        }
    };
    let mut objects = Vec::new();
    let mut group_of = Vec::new();
    for (kind, centre) in kinds.into_iter().zip(centres) {
        let first = objects.len();
        group(kind, centre, first, &mut rng, &mut objects);
        group_of.resize(objects.len(), kind);
    }
    BenchScene { objects, group_of }
}

/// Appends the objects of one group around `c`; `base` is the index of its first object.
fn group(kind: GroupKind, c: Vec2, base: usize, rng: &mut Rng, out: &mut Vec<SimObject>) {
    let jitter = |rng: &mut Rng, r: f32| Vec2::new(rng.range(-r, r), rng.range(-r, r));
    let on_table = |p: Vec2| p.extend(0.0);
    match kind {
        GroupKind::CubeOnPlate | GroupKind::CupOnPlate | GroupKind::BlockOnPlate => {
            let plate = Shape::plate();
            out.push(object(colour(rng), plate, on_table(c), Support::Table));
            let (shape, reach) = match kind {
                GroupKind::CubeOnPlate => (Shape::cube(), 0.03),
                GroupKind::CupOnPlate => (Shape::cup(), 0.02),
                _ => (Shape::block(), 0.03),
            };
            let at = (c + jitter(rng, reach)).extend(plate.height());
            out.push(object(colour(rng), shape, at, Support::On(base)));
        }
        GroupKind::CubeOnBlock => {
            let block = Shape::block();
            out.push(object(colour(rng), block, on_table(c), Support::Table));
            let at = (c + jitter(rng, 0.005)).extend(block.height());
            out.push(object(colour(rng), Shape::cube(), at, Support::On(base)));
        }
        GroupKind::CupOnCup => {
            let cup = Shape::cup();
            out.push(object(colour(rng), cup, on_table(c), Support::Table));
            out.push(object(
                colour(rng),
                cup,
                c.extend(cup.height()),
                Support::On(base),
            ));
        }
        GroupKind::CubeInCup | GroupKind::CubeInBowl => {
            let (container, wall) = if kind == GroupKind::CubeInCup {
                (Shape::cup(), 0.006)
            } else {
                (Shape::bowl(), 0.006)
            };
            out.push(object(colour(rng), container, on_table(c), Support::Table));
            let reach = if kind == GroupKind::CubeInCup {
                0.002
            } else {
                0.015
            };
            let at = (c + jitter(rng, reach)).extend(wall);
            out.push(object(colour(rng), Shape::cube(), at, Support::In(base)));
        }
        GroupKind::Behind | GroupKind::InFront => {
            let tall = if rng.unit() < 0.5 {
                Shape::cup()
            } else {
                Shape::block()
            };
            let small = match rng.below(3) {
                0 => Shape::cube(),
                1 => Shape::block(),
                _ => Shape::cup(),
            };
            let away = (c - SHOULDER_XY).normalize_or(Vec2::X);
            let gap = tall.footprint_radius() + small.footprint_radius() + rng.range(0.003, 0.02);
            let sign = if kind == GroupKind::Behind { 1.0 } else { -1.0 };
            out.push(object(colour(rng), tall, on_table(c), Support::Table));
            let at = c + away * gap * sign;
            out.push(object(colour(rng), small, on_table(at), Support::Table));
        }
        GroupKind::OccludedPlate | GroupKind::BehindPlate => {
            let (plate, cup) = (Shape::plate(), Shape::cup());
            let away = (c - SHOULDER_XY).normalize_or(Vec2::X);
            out.push(object(colour(rng), plate, on_table(c), Support::Table));
            if kind == GroupKind::OccludedPlate {
                let at = (c + jitter(rng, 0.015)).extend(plate.height());
                out.push(object(colour(rng), cup, at, Support::On(base)));
                let tall = [Shape::cup(), Shape::block()][rng.below(2)];
                let gap =
                    plate.footprint_radius() + tall.footprint_radius() + rng.range(0.003, 0.015);
                out.push(object(
                    colour(rng),
                    tall,
                    on_table(c - away * gap),
                    Support::Table,
                ));
            } else {
                let gap =
                    plate.footprint_radius() + cup.footprint_radius() + rng.range(0.003, 0.015);
                out.push(object(
                    colour(rng),
                    cup,
                    on_table(c + away * gap),
                    Support::Table,
                ));
            }
        }
        GroupKind::HiddenPlate => {
            let (plate, cup, cup_colour) = (Shape::plate(), Shape::cup(), colour(rng));
            out.push(object(colour(rng), plate, on_table(c), Support::Table));
            let at = (c + jitter(rng, 0.01)).extend(plate.height());
            out.push(object(cup_colour, cup, at, Support::On(base)));
            let towards = (SHOULDER_XY - c).normalize_or(Vec2::NEG_Y);
            let side = rng.range(-25.0_f32, 25.0).to_radians();
            let gap = plate.footprint_radius() + cup.footprint_radius() + rng.range(0.002, 0.01);
            let front = c + Vec2::from_angle(side).rotate(towards) * gap;
            out.push(object(cup_colour, cup, on_table(front), Support::Table));
        }
        GroupKind::Beside => {
            let a = [Shape::cube(), Shape::block(), Shape::cup()][rng.below(3)];
            let b = [Shape::cube(), Shape::block(), Shape::plate()][rng.below(3)];
            let angle = rng.range(0.0, std::f32::consts::TAU);
            let d = a.footprint_radius() + b.footprint_radius() + rng.range(0.003, 0.015);
            let offset = Vec2::from_angle(angle) * d;
            out.push(object(
                colour(rng),
                a,
                on_table(c - offset * 0.5),
                Support::Table,
            ));
            out.push(object(
                colour(rng),
                b,
                on_table(c + offset * 0.5),
                Support::Table,
            ));
        }
        GroupKind::IdenticalPairs => {
            let (plate_colour, cube_colour) = (colour(rng), colour(rng));
            let plate = Shape::plate();
            let angle = rng.range(0.0, std::f32::consts::TAU);
            let offset = Vec2::from_angle(angle) * (plate.footprint_radius() + 0.01);
            for (k, p) in [c - offset, c + offset].into_iter().enumerate() {
                out.push(object(plate_colour, plate, on_table(p), Support::Table));
                let at = (p + jitter(rng, 0.02)).extend(plate.height());
                out.push(object(
                    cube_colour,
                    Shape::cube(),
                    at,
                    Support::On(base + 2 * k),
                ));
            }
        }
    }
}
