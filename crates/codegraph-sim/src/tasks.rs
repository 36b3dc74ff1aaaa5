//! Task progress: the paper's Table 1 success and milestone predicates, from simulator state.

use crate::scene::{Colour, Shape, SimObject, Support, TaskKind};
use crate::sim::Sim;
use serde::{Deserialize, Serialize};

/// Milestone and success of an episode so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Progress {
    /// The task's milestone: PnP Once, Drop Cube or Stage Cup.
    pub milestone: bool,
    /// The whole task.
    pub success: bool,
}

fn find(objects: &[SimObject], f: impl Fn(&SimObject) -> bool) -> Option<usize> {
    objects.iter().position(|o| o.task_object && f(o))
}

fn is_cup(o: &SimObject, colour: Colour) -> bool {
    matches!(o.shape, Shape::Cup { .. }) && o.colour == colour
}

/// Evaluates the task's predicates on the simulator's state and release history.
pub fn progress(sim: &Sim) -> Progress {
    let (now, start, events) = (sim.objects(), sim.initial_objects(), sim.placements());
    let released = sim.held().is_none();
    match sim.task() {
        TaskKind::PickPlaceTwice => {
            let Some(cube) = find(start, |o| matches!(o.shape, Shape::Cube { .. })) else {
                return Progress::default();
            };
            let Support::On(home) = start[cube].support else {
                return Progress::default();
            };
            let is_other_plate = |i: &usize| {
                *i != home
                    && start[*i].task_object
                    && matches!(start[*i].shape, Shape::Plate { .. })
            };
            let Some(other) = (0..start.len()).find(is_other_plate) else {
                return Progress::default();
            };
            let first = events
                .iter()
                .position(|e| e.object == cube && e.support == Support::On(other));
            let back = first.is_some_and(|k| {
                events[k..]
                    .iter()
                    .any(|e| e.object == cube && e.support == Support::On(home))
            });
            Progress {
                milestone: first.is_some(),
                success: back && now[cube].support == Support::On(home) && released,
            }
        }
        TaskKind::PlaceAndStack => {
            let Some(cube) = find(start, |o| matches!(o.shape, Shape::Cube { .. })) else {
                return Progress::default();
            };
            let cups: Vec<usize> = start
                .iter()
                .enumerate()
                .filter(|(_, o)| o.task_object && matches!(o.shape, Shape::Cup { .. }))
                .map(|(i, _)| i)
                .collect();
            let [a, b] = cups[..] else {
                return Progress::default();
            };
            let d = |i: usize| {
                start[i]
                    .position
                    .truncate()
                    .distance(start[cube].position.truncate())
            };
            let (nearest, other) = if d(a) <= d(b) { (a, b) } else { (b, a) };
            let dropped = events
                .iter()
                .any(|e| e.object == cube && e.support == Support::In(nearest));
            let stacked = now[cube].support == Support::In(nearest)
                && now[other].support == Support::On(nearest);
            Progress {
                milestone: dropped,
                success: dropped && stacked && released,
            }
        }
        TaskKind::SwapCupsBlackFirst | TaskKind::SwapCupsBlueFirst => {
            let (first_colour, second_colour) = if sim.task() == TaskKind::SwapCupsBlackFirst {
                (Colour::Black, Colour::Blue)
            } else {
                (Colour::Blue, Colour::Black)
            };
            let (Some(first), Some(second)) = (
                find(start, |o| is_cup(o, first_colour)),
                find(start, |o| is_cup(o, second_colour)),
            ) else {
                return Progress::default();
            };
            let (Support::On(first_plate), Support::On(second_plate)) =
                (start[first].support, start[second].support)
            else {
                return Progress::default();
            };
            let Some(buffer) = start.iter().enumerate().position(|(i, o)| {
                o.task_object
                    && matches!(o.shape, Shape::Plate { .. })
                    && i != first_plate
                    && i != second_plate
            }) else {
                return Progress::default();
            };
            let cup_events: Vec<_> = events
                .iter()
                .filter(|e| e.object == first || e.object == second)
                .collect();
            let staged = cup_events
                .first()
                .is_some_and(|e| e.object == first && e.support == Support::On(buffer));
            let swapped = now[first].support == Support::On(second_plate)
                && now[second].support == Support::On(first_plate);
            Progress {
                milestone: staged,
                success: staged && swapped && released,
            }
        }
    }
}
