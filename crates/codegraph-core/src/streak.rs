//! The one "N steps in a row" counter: what was seen at consecutive steps, and how many. The
//! tracker's rules that act only on evidence that lasts (merge, recolour) keep one per node,
//! and the planner runtime's raise budget is one of `()`.

use serde::{Deserialize, Serialize};

/// `of` seen at `steps` consecutive steps, up to the last one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Streak<K> {
    /// What was seen (the merge partner, the colour, or `()`).
    pub of: K,
    /// Consecutive steps, at least 1.
    pub steps: u32,
}

impl<K: PartialEq> Streak<K> {
    /// The streak after `of` is seen at the next step: one longer when `previous` was of the
    /// same thing, else a new one (saturating: a thawed count is outside data).
    #[must_use]
    pub fn next(previous: Option<Self>, of: K) -> Self {
        match previous {
            Some(s) if s.of == of => Self {
                of,
                steps: s.steps.saturating_add(1),
            },
            _ => Self { of, steps: 1 },
        }
    }

    /// Whether it has lasted `steps` steps.
    pub fn reached(&self, steps: u32) -> bool {
        self.steps >= steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_thing_extends_a_streak_and_another_starts_over() {
        let a = Streak::next(None, "red");
        assert_eq!(a.steps, 1);
        let b = Streak::next(Some(a), "red");
        assert!(b.reached(2) && !b.reached(3));
        assert_eq!(
            Streak::next(Some(b), "blue"),
            Streak {
                of: "blue",
                steps: 1
            }
        );
        let full = Streak {
            of: (),
            steps: u32::MAX,
        };
        assert_eq!(Streak::next(Some(full), ()).steps, u32::MAX);
    }
}
