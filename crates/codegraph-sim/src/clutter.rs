//! Hard clutter: distractors that share the class, the colour, or both with a task object,
//! placed near the task objects, as on a real table (issue 16). Perception cannot tell them
//! from the task's objects by label alone: the instruction and the relations must.
//!
//! Per task, three pools of eight, cycled when a scene asks for more:
//! - [`DistractorKind::Colour`] (the colour, not the class): a red block or bowl beside the
//!   cube, a black bowl beside the black cup, a plate-sized disc in a plate's colour;
//! - [`DistractorKind::Class`] (the class, not the colour): cubes, or (swap cups) cups, of other
//!   colours;
//! - [`DistractorKind::Both`] (class and colour): a second red cube off the plates
//!   (pick-place-twice), a second black or blue cup standing on the table (swap cups). Only
//!   the support relation tells the task's object apart. Place-and-stack has none: a second
//!   loose red cube would make its instruction ("the red cube ... the cup nearest to it")
//!   ambiguous to a person too, so it gets the colour pool instead (and says so:
//!   [`both_applies`]).
//!
//! At most [`MAX_IDENTICAL`] distractors of a scene share both class and colour with task
//! objects (a second red cube, a second black and a second blue cup): the stress test of a
//! real table, not a table of ten black cups; `both` asks for at most that many.
//!
//! `Mixed` (the default) interleaves the three pools (colour, class, both, colour, class,
//! both, colour, class; a third both-slot takes the colour pool). A scene's task objects do not depend on
//! its clutter: the same seed lays them out identically at every level, for every method.

use crate::rng::Rng;
use crate::scene::{Colour, Shape, SimObject, TaskKind};
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// What a distractor shares with a task object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum DistractorKind {
    /// The colour of a task object, another class (a red bowl, a disc in a plate's colour).
    Colour,
    /// The class of a task object, another colour (a green cube, a white cup).
    Class,
    /// Class and colour (a second red cube off the plates): only relations tell them apart.
    Both,
}

impl DistractorKind {
    /// Every kind, in table order.
    pub const ALL: [DistractorKind; 3] = [
        DistractorKind::Colour,
        DistractorKind::Class,
        DistractorKind::Both,
    ];

    /// The kebab-case name (CLI, tables).
    pub fn name(self) -> &'static str {
        match self {
            DistractorKind::Colour => "colour",
            DistractorKind::Class => "class",
            DistractorKind::Both => "both",
        }
    }
}

/// Most distractors a scene has that share class and colour with a task object.
pub const MAX_IDENTICAL: usize = 2;

/// Whether `task` has same-class-and-colour distractors (place-and-stack does not: see the
/// module docs); asked for them, it gets the colour pool.
pub fn both_applies(task: TaskKind) -> bool {
    task != TaskKind::PlaceAndStack
}

/// Which task object a distractor stands beside, and its colour.
#[derive(Clone, Copy)]
enum Paint {
    Fixed(Colour),
    /// The colour of the task object with this index (a plate's random colour).
    Of(usize),
}

type Spec = (Paint, fn() -> Shape, usize);

fn pool(task: TaskKind, kind: DistractorKind) -> [Spec; 8] {
    use Colour::{Black, Blue, Green, Orange, Pink, Red, Yellow};
    use Paint::{Fixed as F, Of};
    let (disc, bowl, block, cube, cup): (fn() -> Shape, _, _, _, _) = (
        Shape::disc,
        Shape::bowl,
        Shape::block,
        Shape::cube,
        Shape::cup,
    );
    let kind = if kind == DistractorKind::Both && !both_applies(task) {
        DistractorKind::Colour
    } else {
        kind
    };
    match (task, kind) {
        // Task objects: 0, 1 plates, 2 the red cube.
        (TaskKind::PickPlaceTwice, DistractorKind::Colour) => [
            (F(Red), block, 2),
            (Of(0), disc, 0),
            (F(Red), bowl, 1),
            (Of(1), disc, 1),
            (Of(0), bowl, 0),
            (F(Red), block, 1),
            (Of(1), block, 1),
            (F(Red), bowl, 0),
        ],
        (TaskKind::PickPlaceTwice, DistractorKind::Class) => [
            (F(Green), cube, 2),
            (F(Orange), cube, 1),
            (F(Blue), cube, 0),
            (F(Yellow), cube, 2),
            (F(Yellow), cube, 1),
            (F(Black), cube, 0),
            (F(Pink), cube, 2),
            (F(Green), cube, 1),
        ],
        (TaskKind::PickPlaceTwice, DistractorKind::Both) => [
            (F(Red), cube, 2),
            (F(Red), cube, 1),
            (F(Red), cube, 0),
            (F(Red), cube, 2),
            (F(Red), cube, 1),
            (F(Red), cube, 0),
            (F(Red), cube, 2),
            (F(Red), cube, 1),
        ],
        // Task objects: 0 the blue cup, 1 the green cup, 2 the red cube.
        (TaskKind::PlaceAndStack, DistractorKind::Class) => [
            (F(Green), cube, 2),
            (F(Orange), cube, 0),
            (F(Yellow), cube, 1),
            (F(Blue), cube, 2),
            (F(Pink), cube, 0),
            (F(Black), cube, 1),
            (F(Pink), cube, 2),
            (F(Orange), cube, 1),
        ],
        (TaskKind::PlaceAndStack, _) => [
            (F(Red), block, 2),
            (F(Blue), bowl, 0),
            (F(Green), bowl, 1),
            (F(Red), bowl, 2),
            (F(Blue), block, 0),
            (F(Green), block, 1),
            (F(Red), block, 0),
            (F(Red), block, 1),
        ],
        // Task objects: 0-2 plates, 3 the black cup, 4 the blue cup.
        (_, DistractorKind::Colour) => [
            (F(Black), bowl, 3),
            (F(Blue), bowl, 4),
            (Of(0), disc, 0),
            (Of(1), disc, 1),
            (Of(2), disc, 2),
            (F(Black), block, 3),
            (F(Blue), block, 4),
            (F(Black), bowl, 4),
        ],
        (_, DistractorKind::Class) => [
            (F(Pink), cup, 3),
            (F(Red), cup, 4),
            (F(Pink), cup, 0),
            (F(Orange), cup, 1),
            (F(Green), cup, 2),
            (F(Yellow), cup, 3),
            (F(Orange), cup, 4),
            (F(Red), cup, 1),
        ],
        (_, DistractorKind::Both) => [
            (F(Black), cup, 3),
            (F(Blue), cup, 4),
            (F(Black), cup, 0),
            (F(Blue), cup, 2),
            (F(Black), cup, 1),
            (F(Blue), cup, 0),
            (F(Black), cup, 2),
            (F(Blue), cup, 1),
        ],
    }
}

/// Where clutter may stand: the workspace and a margin around it.
const CLUTTER_REGION: ([f32; 2], [f32; 2]) = ([0.40, 0.92], [-0.45, 0.45]);

/// Adds `count` distractors of `kind` (`None` = the three pools interleaved) to `objects`,
/// each beside its task object (a gap of 3 to 8 cm, a random side) where there is room,
/// else anywhere free on the table.
pub(crate) fn add_distractors(
    objects: &mut Vec<SimObject>,
    task: TaskKind,
    kind: Option<DistractorKind>,
    count: usize,
    rng: &mut Rng,
) {
    let task_objects = objects.len();
    let mut placed: Vec<(Vec3, f32)> = objects
        .iter()
        .map(|o| (o.position, o.shape.footprint_radius()))
        .collect();
    for k in 0..count {
        let (kind, slot) = match kind {
            Some(kind) => (kind, k),
            None => (DistractorKind::ALL[k % 3], k / 3),
        };
        let (kind, slot) = if kind == DistractorKind::Both && slot >= MAX_IDENTICAL {
            (DistractorKind::Colour, 8 - MAX_IDENTICAL + slot)
        } else {
            (kind, slot)
        };
        let (paint, shape, near) = pool(task, kind)[slot % 8];
        let shape = shape();
        let colour = match paint {
            Paint::Fixed(c) => c,
            Paint::Of(i) => objects.get(i).map_or(Colour::White, |o| o.colour),
        };
        let r = shape.footprint_radius();
        let anchor = objects
            .get(near.min(task_objects.saturating_sub(1)))
            .map(|o| (o.position, o.shape.footprint_radius()));
        let p = anchor
            .and_then(|(at, ar)| beside(rng, &placed, at, ar, r))
            .unwrap_or_else(|| crate::scene::free_spot(rng, &placed, r, CLUTTER_REGION));
        placed.push((p, r));
        let mut o = SimObject::new(colour, shape, p, false);
        o.yaw = rng.range(-1.0, 1.0);
        let same = objects
            .iter()
            .filter(|x| x.name == o.name || x.name.starts_with(&format!("{} ", o.name)))
            .count();
        if same > 0 {
            o.name = format!("{} {}", o.name, same + 1);
        }
        objects.push(o);
    }
}

/// A spot beside `(at, at_r)` for a footprint of radius `r`, clear of everything placed.
fn beside(rng: &mut Rng, placed: &[(Vec3, f32)], at: Vec3, at_r: f32, r: f32) -> Option<Vec3> {
    let ([x0, x1], [y0, y1]) = CLUTTER_REGION;
    for _ in 0..60 {
        let angle = rng.range(0.0, std::f32::consts::TAU);
        let d = at_r + r + rng.range(0.03, 0.08);
        let p = Vec3::new(at.x + angle.cos() * d, at.y + angle.sin() * d, 0.0);
        if !(x0..=x1).contains(&p.x) || !(y0..=y1).contains(&p.y) {
            continue;
        }
        let clear = placed
            .iter()
            .all(|(q, qr)| p.truncate().distance(q.truncate()) - qr - r > 0.012);
        if clear {
            return Some(p);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::layout_with;

    #[test]
    fn every_kind_shares_what_it_says_with_a_task_object() {
        for task in TaskKind::ALL {
            for kind in DistractorKind::ALL {
                for seed in 0..5 {
                    let count = if kind == DistractorKind::Both {
                        MAX_IDENTICAL
                    } else {
                        8
                    };
                    let objects = layout_with(task, seed, count, Some(kind));
                    let (task_objs, clutter): (Vec<_>, Vec<_>) =
                        objects.iter().partition(|o| o.task_object);
                    assert_eq!(clutter.len(), count);
                    let kind = if kind == DistractorKind::Both && !both_applies(task) {
                        DistractorKind::Colour
                    } else {
                        kind
                    };
                    for d in &clutter {
                        let shares = |t: &&SimObject| {
                            let class = t.shape.class() == d.shape.class();
                            let colour = t.colour == d.colour;
                            match kind {
                                DistractorKind::Colour => colour && !class,
                                DistractorKind::Class => class && !colour,
                                DistractorKind::Both => class && colour,
                            }
                        };
                        assert!(
                            task_objs.iter().any(shares),
                            "{task:?} {kind:?} seed {seed}: {} shares nothing",
                            d.name
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn task_objects_do_not_depend_on_the_clutter() {
        for task in TaskKind::ALL {
            let bare = layout_with(task, 3, 0, None);
            for (count, kind) in [(4, None), (8, None), (2, Some(DistractorKind::Both))] {
                let cluttered = layout_with(task, 3, count, kind);
                assert_eq!(&cluttered[..bare.len()], &bare[..]);
            }
        }
    }

    #[test]
    fn distractors_stand_near_task_objects_and_apart() {
        let mut near = 0;
        let mut total = 0;
        for task in TaskKind::ALL {
            for seed in 0..10 {
                let objects = layout_with(task, seed, 8, None);
                for (i, d) in objects.iter().enumerate().filter(|(_, o)| !o.task_object) {
                    total += 1;
                    let gap_to_task = objects
                        .iter()
                        .filter(|o| o.task_object)
                        .map(|o| {
                            d.position.truncate().distance(o.position.truncate())
                                - o.shape.footprint_radius()
                                - d.shape.footprint_radius()
                        })
                        .fold(f32::INFINITY, f32::min);
                    near += usize::from(gap_to_task < 0.09);
                    for (j, o) in objects.iter().enumerate() {
                        if i == j || matches!(o.support, crate::scene::Support::On(_)) {
                            continue;
                        }
                        let gap = d.position.truncate().distance(o.position.truncate())
                            - o.shape.footprint_radius()
                            - d.shape.footprint_radius();
                        assert!(
                            gap > -0.03,
                            "{task:?} seed {seed}: {} overlaps {}",
                            d.name,
                            o.name
                        );
                    }
                }
            }
        }
        assert!(
            near * 10 >= total * 7,
            "only {near} of {total} beside a task object"
        );
    }
}
