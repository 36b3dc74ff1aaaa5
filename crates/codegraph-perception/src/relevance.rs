//! The offline relevance rule: which detections the instruction names.

use codegraph_core::{Detection, RelevanceFilter};

/// The offline relevance rule: a detection is relevant when its label is named in the
/// instruction (singular or plural) and, if colours are named right before that word, its colour
/// is one of them ("the black cup and the blue cup" keeps black and blue cups; "the other
/// plate" any plate). Any label works ("mug", "bottle"), so a robot's own segmenter can be used.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InstructionRelevance {
    /// Lower-case words of the instruction.
    words: Vec<String>,
}

/// Colour words recognised before an object word (the basic colour terms).
pub const COLOUR_WORDS: [&str; 13] = [
    "black", "white", "red", "green", "blue", "yellow", "orange", "pink", "purple", "brown",
    "gray", "grey", "cyan",
];

impl InstructionRelevance {
    /// Reads the instruction.
    pub fn new(instruction: &str) -> Self {
        let words = instruction
            .to_lowercase()
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .map(String::from)
            .collect();
        Self { words }
    }

    /// The colours named before `label` in the instruction: `None` when the label is not
    /// named at all, an empty list when it is named without a colour.
    fn colours_of(&self, label: &str) -> Option<Vec<&str>> {
        let label = label.to_lowercase();
        let last = label.split_whitespace().last().unwrap_or(&label);
        let mut named = false;
        let mut colours = Vec::new();
        for (i, w) in self.words.iter().enumerate() {
            let singular = w
                .strip_suffix("es")
                .filter(|s| *s == last)
                .or_else(|| w.strip_suffix('s'))
                .unwrap_or(w);
            if w == last || singular == last {
                named = true;
                if let Some(prev) = i.checked_sub(1).map(|k| self.words[k].as_str()) {
                    if COLOUR_WORDS.contains(&prev) {
                        colours.push(prev);
                    }
                }
            }
        }
        named.then_some(colours)
    }
}

impl RelevanceFilter for InstructionRelevance {
    fn is_relevant(&self, d: &Detection) -> bool {
        self.colours_of(&d.label).is_some_and(|colours| {
            colours.is_empty()
                || d.attributes
                    .get("color")
                    .is_some_and(|c| colours.contains(&c.as_str()))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use codegraph_core::Mask;

    #[test]
    fn relevance_reads_classes_and_colours() {
        let r = InstructionRelevance::new(
            "swap the plates of the black cup and the blue cup, start with the black cup",
        );
        let det = |label: &str, colour: &str| {
            let mut d = Detection::new(
                label,
                Mask::from_fn(4, 4, |_, _| true).unwrap_or_else(|e| panic!("{e}")),
            );
            d.attributes.insert("color".into(), colour.into());
            d
        };
        assert!(r.is_relevant(&det("cup", "black")) && r.is_relevant(&det("cup", "blue")));
        assert!(!r.is_relevant(&det("cup", "red")));
        assert!(r.is_relevant(&det("plate", "pink")));
        assert!(!r.is_relevant(&det("bowl", "black")));
        // Any label, plurals, and multi-word labels by their last word.
        let r = InstructionRelevance::new("put both purple mugs in the boxes, then wipe the table");
        assert!(r.is_relevant(&det("mug", "purple")) && !r.is_relevant(&det("mug", "red")));
        assert!(
            r.is_relevant(&det("box", "brown")) && r.is_relevant(&det("Coffee Table", "white"))
        );
        assert!(!r.is_relevant(&det("cup", "purple")));
    }
}
