//! The subtask: what the planner says next and the VLA is prompted with (BRIEF 3.2).
//!
//! Any subtask must be a usable prompt: non-empty, at most [`MAX_SUBTASK_CHARS`] characters, one
//! line without control characters. The executor grammar on top of that, understood by the
//! scripted executor and the symbolic verifier:
//! - `pick up [the] [colour] class`
//! - `put [the] X on|inside|into [the] Y`, `stack [the] X on [the] Y`
//! - `put down [the] X`: set the held object down right where it is (after a lift, back where
//!   it was picked up): how a planner lets go of something it did not mean to hold
//!
//! Free-form subtasks ("open the drawer") are valid prompts with no [`SubtaskAction`]: a VLA may
//! understand them, the scripted executor and the verifier do not. The single parser is
//! [`Subtask::parse`].

use crate::error::{CoreError, Result};
use std::fmt;

/// Longest subtask, in characters (the default planner limit; openpi prompts are short).
pub const MAX_SUBTASK_CHARS: usize = 200;

/// The planner's "finished" subtask.
pub const DONE: &str = "done";

/// An object as a subtask names it: `[colour words] class`, e.g. "black cup".
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct ObjectPhrase {
    /// The words before the class (colours, other adjectives), lower case, "the" dropped.
    pub modifiers: Vec<String>,
    /// The class word: the last word that is not a number ("cup" in "cup 2").
    pub class: String,
}

/// Where a placed object goes relative to its destination.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Placement {
    /// `on` (or `stack ... on`).
    On,
    /// `inside` / `into`.
    Inside,
}

/// The grammar's actions.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum SubtaskAction {
    /// `pick up the X`.
    Pick(ObjectPhrase),
    /// `put the X on/inside the Y`, `stack the X on the Y`.
    Place {
        /// The held object.
        object: ObjectPhrase,
        /// Where it goes.
        destination: ObjectPhrase,
        /// On or inside.
        placement: Placement,
        /// Said as `stack`: the destination may already carry something.
        stack: bool,
    },
    /// `put down the X`: the held object, set down straight below.
    PutDown(ObjectPhrase),
}

/// A validated subtask: its text (trimmed) and, when in the grammar, its action.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Subtask {
    text: String,
    action: Option<SubtaskAction>,
}

fn bad(text: &str, reason: impl Into<String>) -> CoreError {
    CoreError::BadSubtask {
        text: text.chars().take(80).collect(),
        reason: reason.into(),
    }
}

fn phrase(words: &str) -> Option<ObjectPhrase> {
    let words: Vec<&str> = words.split_whitespace().filter(|w| *w != "the").collect();
    let at = words.iter().rposition(|w| w.parse::<u32>().is_err())?;
    Some(ObjectPhrase {
        modifiers: words[..at].iter().map(|w| (*w).to_owned()).collect(),
        class: words[at].to_owned(),
    })
}

fn action(t: &str) -> Option<SubtaskAction> {
    if let Some(rest) = t.strip_prefix("pick up ") {
        return phrase(rest).map(SubtaskAction::Pick);
    }
    let (rest, stack) = if let Some(r) = t.strip_prefix("stack ") {
        (r, true)
    } else {
        (t.strip_prefix("put ")?, false)
    };
    if let Some(held) = rest.strip_prefix("down ") {
        let placed = [" on ", " inside ", " into "]
            .iter()
            .any(|s| held.contains(s));
        if !stack && !placed {
            return phrase(held).map(SubtaskAction::PutDown);
        }
    }
    let separators: &[(&str, Placement)] = if stack {
        &[(" on ", Placement::On)]
    } else {
        &[
            (" inside ", Placement::Inside),
            (" into ", Placement::Inside),
            (" on ", Placement::On),
        ]
    };
    let (sep, placement) = separators.iter().find(|(s, _)| rest.contains(s))?;
    let (a, b) = rest.split_once(sep)?;
    Some(SubtaskAction::Place {
        object: phrase(a)?,
        destination: phrase(b)?,
        placement: *placement,
        stack,
    })
}

impl Subtask {
    /// Validates `text` as a prompt and parses the grammar where it applies.
    pub fn parse(text: &str) -> Result<Self> {
        let trimmed = text.trim();
        if trimmed.is_empty() {
            return Err(bad(text, "it is empty"));
        }
        let chars = trimmed.chars().count();
        if chars > MAX_SUBTASK_CHARS {
            return Err(bad(
                text,
                format!("it is {chars} characters long; at most {MAX_SUBTASK_CHARS} are allowed"),
            ));
        }
        if let Some(c) = trimmed.chars().find(|c| c.is_control()) {
            return Err(bad(
                text,
                format!("it contains the control character {c:?}; a prompt is one plain line"),
            ));
        }
        let lower = trimmed.to_lowercase();
        Ok(Self {
            action: action(&lower),
            text: trimmed.to_owned(),
        })
    }

    /// Like [`Subtask::parse`], and the text must be in the executor grammar (or `done`).
    pub fn parse_action(text: &str) -> Result<Self> {
        let s = Self::parse(text)?;
        if s.action.is_none() && !s.is_done() {
            return Err(bad(
                text,
                "not in the executor grammar (`pick up the X`, `put the X on|inside the Y`, `stack the X on the Y`, `put down the X`)",
            ));
        }
        Ok(s)
    }

    /// The prompt text.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// The grammar action, if the text is in the grammar.
    pub fn action(&self) -> Option<&SubtaskAction> {
        self.action.as_ref()
    }

    /// Whether this is the planner's `done`.
    pub fn is_done(&self) -> bool {
        self.text == DONE
    }

    /// Whether it picks something up.
    pub fn is_pick(&self) -> bool {
        matches!(self.action, Some(SubtaskAction::Pick(_)))
    }
}

impl fmt::Display for Subtask {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

impl std::str::FromStr for Subtask {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self> {
        Self::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn place(text: &str) -> (ObjectPhrase, ObjectPhrase, Placement, bool) {
        match Subtask::parse(text).ok().and_then(|s| s.action().cloned()) {
            Some(SubtaskAction::Place {
                object,
                destination,
                placement,
                stack,
            }) => (object, destination, placement, stack),
            other => panic!("{text}: {other:?}"),
        }
    }

    #[test]
    fn grammar() {
        let pick = Subtask::parse("Pick up the blue cup").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            pick.action(),
            Some(&SubtaskAction::Pick(ObjectPhrase {
                modifiers: vec!["blue".into()],
                class: "cup".into()
            }))
        );
        assert!(pick.is_pick());
        let (o, d, p, stack) = place("put the red cube inside the green cup");
        assert_eq!(
            (o.class.as_str(), d.modifiers[0].as_str(), p, stack),
            ("cube", "green", Placement::Inside, false)
        );
        assert_eq!(place("put the cube into the cup").2, Placement::Inside);
        let (_, d, p, stack) = place("stack the blue cup on the green cup 2");
        assert_eq!((d.class.as_str(), p, stack), ("cup", Placement::On, true));
        // Free-form prompts are valid, but not actions.
        let free = Subtask::parse("open the drawer").unwrap_or_else(|e| panic!("{e}"));
        assert!(free.action().is_none());
        assert!(Subtask::parse_action("open the drawer").is_err());
        assert!(Subtask::parse_action("put the cube").is_err());
        assert!(Subtask::parse_action("done").is_ok_and(|s| s.is_done()));
        let down = |t: &str| Subtask::parse(t).ok().and_then(|s| s.action().cloned());
        assert_eq!(
            down("Put down the black cup"),
            Some(SubtaskAction::PutDown(ObjectPhrase {
                modifiers: vec!["black".into()],
                class: "cup".into()
            }))
        );
        // "put down the X on the Y" is a placement of X.
        assert_eq!(place("put down the cube on the plate").1.class, "plate");
        assert!(Subtask::parse_action("put down the").is_err());
    }

    #[test]
    fn prompts_are_one_short_line() {
        for bad in [
            "",
            "   ",
            "pick up\nthe cup",
            "pick up the cup\u{7}",
            "put\tthe cube on the plate",
        ] {
            assert!(Subtask::parse(bad).is_err(), "{bad:?}");
        }
        let long = "pick up the ".to_owned() + &"very ".repeat(50) + "red cube";
        let err = Subtask::parse(&long)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("at most 200"), "{err}");
        assert_eq!(
            Subtask::parse("  pick up the cup  ")
                .map(|s| s.to_string())
                .ok(),
            Some("pick up the cup".into())
        );
    }

    proptest! {
        #[test]
        fn any_text_parses_or_errs_without_panic(s in "\\PC{0,300}") {
            let _ = Subtask::parse(&s);
        }

        #[test]
        fn grammar_round_trips(m in "[a-z]{1,8}", c in "[a-z]{2,8}", d in "[a-z]{2,8}") {
            // The grammar's own words cannot be object words ("put the on x on the y" splits at
            // the first "on").
            let reserved = ["the", "on", "up", "inside", "into"];
            prop_assume!(![&m, &c, &d].iter().any(|w| reserved.contains(&w.as_str())));
            let s = Subtask::parse(&format!("put the {m} {c} on the {d}")).map_err(|e| TestCaseError::fail(e.to_string()))?;
            match s.action() {
                Some(SubtaskAction::Place { object, destination, placement: Placement::On, stack: false }) => {
                    prop_assert_eq!(&object.class, &c);
                    prop_assert_eq!(&destination.class, &d);
                }
                other => prop_assert!(false, "{:?}", other),
            }
        }
    }
}
