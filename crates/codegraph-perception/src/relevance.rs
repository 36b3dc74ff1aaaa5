//! The offline relevance rule: which detections the instruction names.

use codegraph_core::{Detection, RelevanceFilter};

/// Colour words recognised before an object word (the basic colour terms).
pub const COLOUR_WORDS: [&str; 13] = [
    "black", "white", "red", "green", "blue", "yellow", "orange", "pink", "purple", "brown",
    "gray", "grey", "cyan",
];

/// Synonyms: a label matches an instruction word of its group ("put the mug..." names a
/// segmenter's `cup`). Each row is one group.
pub const SYNONYMS: [&[&str]; 10] = [
    &["cup", "mug"],
    &["block", "cube"],
    &["dish", "plate"],
    &["bin", "trash can", "wastebasket"],
    &["couch", "sofa"],
    &["tv", "television", "monitor"],
    &["cell phone", "phone", "smartphone"],
    &["bottle", "flask"],
    &["can", "tin"],
    &["carton", "box"],
];

/// Words that may stand between colours and their object word without ending the phrase:
/// articles, quantifiers, coordination and common size or position adjectives ("the black
/// and the blue cup", "both small purple mugs").
const MODIFIERS: [&str; 20] = [
    "the", "a", "an", "both", "two", "three", "all", "each", "and", "or", "small", "big", "large",
    "little", "tall", "short", "empty", "full", "other", "another",
];

/// The offline relevance rule: a detection is relevant when its label (or a synonym, or its
/// last word) is named in the instruction, singular or plural, and, when colours are named in
/// the phrase before that word, its colour is one of them. Coordination counts ("the black and
/// the blue cup", "black and blue cups"); a colour word that is part of a named label ("orange
/// juice") is not a colour. Any label works ("mug", "bottle"), so a robot's own segmenter can
/// be used.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct InstructionRelevance {
    /// Lower-case words of the instruction.
    words: Vec<String>,
    /// Labels the segmenter tells apart: two of them are never synonyms.
    distinct: Vec<String>,
}

fn words_of(text: &str) -> Vec<String> {
    text.to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(String::from)
        .collect()
}

/// Whether instruction word `w` is `form`'s word, singular or plural.
fn same_word(w: &str, form: &str) -> bool {
    w == form
        || w.strip_suffix('s') == Some(form)
        || w.strip_suffix("es") == Some(form)
        || (w
            .strip_suffix("ies")
            .is_some_and(|s| form.strip_suffix('y') == Some(s)))
}

/// The word sequences that name `label`: itself, its synonyms, and its last word with its
/// synonyms (a "storage bin" is named by "bin"). Two labels that are both `distinct` are not
/// synonyms of each other.
fn forms_of(label: &str, distinct: &[String]) -> Vec<Vec<String>> {
    let label = label.to_lowercase();
    let mut heads = vec![label.clone()];
    if let Some(last) = label.split_whitespace().last() {
        if last != label {
            heads.push(last.to_owned());
        }
    }
    let mut forms: Vec<Vec<String>> = Vec::new();
    for head in heads {
        let group = SYNONYMS.iter().find(|g| g.contains(&head.as_str()));
        let told_apart = |s: &str| distinct.iter().any(|d| d == s);
        let names: Vec<String> = match group {
            Some(g) => g
                .iter()
                .filter(|s| **s == head || !(told_apart(&head) && told_apart(s)))
                .map(|s| (*s).to_owned())
                .collect(),
            None => vec![head],
        };
        for name in names {
            let form = words_of(&name);
            if !form.is_empty() && !forms.contains(&form) {
                forms.push(form);
            }
        }
    }
    // Longest first, so "orange juice" is matched before "juice".
    forms.sort_by_key(|f| std::cmp::Reverse(f.len()));
    forms
}

impl InstructionRelevance {
    /// Reads the instruction.
    pub fn new(instruction: &str) -> Self {
        Self {
            words: words_of(instruction),
            distinct: Vec::new(),
        }
    }

    /// The same rule for a segmenter whose vocabulary includes `labels`: two of them are
    /// different things, never synonyms (a simulator with both `block` and `cube` means a
    /// box and a cube; a segmenter with only `block` means the cube the instruction names).
    #[must_use]
    pub fn distinguishing<'a>(mut self, labels: impl IntoIterator<Item = &'a str>) -> Self {
        for label in labels {
            let label = label.to_lowercase();
            if !self.distinct.contains(&label) {
                self.distinct.push(label);
            }
        }
        self
    }

    /// Where `form` is named: the index of its first word, for each mention.
    fn mentions(&self, form: &[String]) -> Vec<usize> {
        let n = form.len();
        if n == 0 || self.words.len() < n {
            return Vec::new();
        }
        (0..=self.words.len() - n)
            .filter(|&i| {
                form[..n - 1]
                    .iter()
                    .zip(&self.words[i..])
                    .all(|(f, w)| f == w)
                    && same_word(&self.words[i + n - 1], &form[n - 1])
            })
            .collect()
    }

    /// The colours named in the phrase before word `start`: walking back over colours and
    /// modifiers until another word.
    fn colours_before(&self, start: usize) -> Vec<&str> {
        let mut colours = Vec::new();
        for w in self.words[..start].iter().rev() {
            if COLOUR_WORDS.contains(&w.as_str()) {
                colours.push(w.as_str());
            } else if !MODIFIERS.contains(&w.as_str()) {
                break;
            }
        }
        colours
    }

    /// The colours named for `label`: `None` when the label is not named at all, an empty
    /// list when no mention of it names a colour (any colour goes).
    fn colours_of(&self, label: &str) -> Option<Vec<&str>> {
        for form in forms_of(label, &self.distinct) {
            let starts = self.mentions(&form);
            if !starts.is_empty() {
                // The longest named form decides; its words are the label (the "orange" of
                // "orange juice" is no colour). Colours of all its mentions count: "the red
                // cube ... then the cube" still means the red one.
                return Some(
                    starts
                        .into_iter()
                        .flat_map(|s| self.colours_before(s))
                        .collect(),
                );
            }
        }
        None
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

    fn det(label: &str, colour: &str) -> Detection {
        let mut d = Detection::new(
            label,
            Mask::from_fn(4, 4, |_, _| true).unwrap_or_else(|e| panic!("{e}")),
        );
        d.attributes.insert("color".into(), colour.into());
        d
    }

    #[test]
    fn relevance_reads_classes_and_colours() {
        let r = InstructionRelevance::new(
            "swap the plates of the black cup and the blue cup, start with the black cup",
        );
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
    }

    #[test]
    fn coordination_names_every_colour() {
        for text in [
            "swap the black and the blue cup",
            "swap the black and blue cups",
            "put black and blue cups on the plate",
        ] {
            let r = InstructionRelevance::new(text);
            assert!(r.is_relevant(&det("cup", "black")), "{text}");
            assert!(r.is_relevant(&det("cup", "blue")), "{text}");
            assert!(!r.is_relevant(&det("cup", "red")), "{text}");
            assert!(r.is_relevant(&det("plate", "white")) == text.contains("plate"));
        }
        // A colour of another object's phrase does not leak across it.
        let r = InstructionRelevance::new("put the red cube and the blue cup on the plate");
        assert!(r.is_relevant(&det("cube", "red")) && !r.is_relevant(&det("cube", "blue")));
        assert!(r.is_relevant(&det("cup", "blue")) && !r.is_relevant(&det("cup", "red")));
        // Adjectives between colour and noun.
        let r = InstructionRelevance::new("pick up the small red cube");
        assert!(r.is_relevant(&det("cube", "red")) && !r.is_relevant(&det("cube", "green")));
    }

    #[test]
    fn compound_labels_are_labels_not_colours() {
        let r = InstructionRelevance::new("pour the orange juice into the white cup");
        assert!(r.is_relevant(&det("orange juice", "yellow")));
        assert!(r.is_relevant(&det("cup", "white")) && !r.is_relevant(&det("cup", "orange")));
        let r = InstructionRelevance::new("put the green orange juice bottle away");
        assert!(r.is_relevant(&det("orange juice", "green")));
        assert!(!r.is_relevant(&det("orange juice", "orange")));
    }

    #[test]
    fn synonyms_name_the_segmenters_labels() {
        let r = InstructionRelevance::new("put the mug on the dish, then stack the blocks");
        assert!(r.is_relevant(&det("cup", "white")));
        assert!(r.is_relevant(&det("plate", "white")));
        assert!(r.is_relevant(&det("cube", "red")));
        assert!(!r.is_relevant(&det("bowl", "red")));
        // A segmenter that tells blocks from cubes: "cube" names only cubes.
        let r = InstructionRelevance::new("stack the red cube on the cup")
            .distinguishing(["cube", "block", "cup"]);
        assert!(r.is_relevant(&det("cube", "red")) && !r.is_relevant(&det("block", "red")));
        assert!(
            r.is_relevant(&det("mug", "red")),
            "mug is not in the vocabulary"
        );
        let r = InstructionRelevance::new("put the cup next to the phone");
        assert!(r.is_relevant(&det("mug", "blue")) && r.is_relevant(&det("cell phone", "black")));
    }

    #[test]
    fn a_later_mention_without_colour_refers_back() {
        let r =
            InstructionRelevance::new("put the red cube on the plate, then the cup on the cube");
        assert!(r.is_relevant(&det("cube", "red")) && !r.is_relevant(&det("cube", "blue")));
        assert!(r.is_relevant(&det("cup", "blue")));
    }
}
