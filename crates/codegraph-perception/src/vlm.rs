//! Relevance by a VLM over Set-of-Mark images (the paper's step 2): the marked views and the
//! instruction go to an OpenAI-compatible chat endpoint, which answers
//! `{"relevant": [{"id", "name", "attributes"}]}` under a JSON schema. The answer is validated
//! (JSON, types, known ids); a bad one gets one repair round, then a clear error. Answers are
//! cached on disk by (model, instruction, images, marks).

use crate::error::{PerceptionError, Result};
use codegraph_core::{fnv1a64, Detection, RelevanceFilter, ViewDetections, ViewId};
use codegraph_llm::{Chat, JsonSchemaFormat, Message, Part};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

/// The name of the answer's JSON schema in `response_format`.
pub const RELEVANCE_SCHEMA_NAME: &str = "relevant_objects";

/// Most objects an answer may list (more is a malformed answer).
pub const MAX_RELEVANT: usize = 64;

/// One view as the VLM sees it: the Set-of-Mark PNG and what each mark is.
#[derive(Clone, Debug)]
pub struct MarkedView {
    /// The view.
    pub view: ViewId,
    /// The marked image (PNG).
    pub png: Vec<u8>,
    /// `(mark id, segmenter label)` of every mark drawn.
    pub marks: Vec<(u32, String)>,
}

impl MarkedView {
    /// The Set-of-Mark view of `view`'s detections over `image`, numbered by `ids` (one per
    /// detection, from [`mark_ids`]).
    pub fn draw(
        view: &ViewDetections,
        ids: &[u32],
        image: codegraph_core::ImageRef<'_>,
    ) -> Result<Self> {
        let marks: Vec<(u32, &codegraph_core::Mask, &str)> = view
            .detections
            .iter()
            .zip(ids)
            .map(|(d, &id)| (id, &d.mask, d.label.as_str()))
            .collect();
        Self::of_marks(view.view.clone(), &marks, image)
    }

    /// The Set-of-Mark view of any `(mark id, mask, label)`s over `image` (a graph's nodes,
    /// say), drawn and encoded as [`MarkedView::draw`] does.
    pub fn of_marks(
        view: ViewId,
        marks: &[(u32, &codegraph_core::Mask, &str)],
        image: codegraph_core::ImageRef<'_>,
    ) -> Result<Self> {
        let drawn: Vec<crate::som::Mark<'_>> = marks
            .iter()
            .map(|&(id, mask, _)| crate::som::Mark { id, mask })
            .collect();
        let rgb = crate::som::draw_marks(image, &drawn)?;
        Ok(Self {
            view,
            png: codegraph_core::encode_png(
                image.width(),
                image.height(),
                codegraph_core::PngColour::Rgb,
                &rgb,
            )?,
            marks: marks
                .iter()
                .map(|&(id, _, label)| (id, label.to_owned()))
                .collect(),
        })
    }
}

/// An object the VLM picked.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelevantObject {
    /// Its mark id.
    pub id: u32,
    /// What the VLM calls it ("black cup").
    pub name: String,
    /// Attributes it read (e.g. `color`).
    #[serde(default)]
    pub attributes: BTreeMap<String, String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Answer {
    relevant: Vec<RelevantObject>,
}

/// The JSON Schema the answer must follow.
pub fn relevance_schema() -> serde_json::Value {
    serde_json::json!({
        "type": "object",
        "properties": {
            "relevant": {
                "type": "array",
                "maxItems": MAX_RELEVANT,
                "items": {
                    "type": "object",
                    "properties": {
                        "id": {"type": "integer", "minimum": 1},
                        "name": {"type": "string"},
                        "attributes": {
                            "type": "object",
                            "properties": {"color": {"type": "string"}},
                            "additionalProperties": {"type": "string"},
                        },
                    },
                    "required": ["id", "name", "attributes"],
                    "additionalProperties": false,
                },
            },
        },
        "required": ["relevant"],
        "additionalProperties": false,
    })
}

/// Parses and checks an answer: JSON (a fenced block is accepted), the schema's types, ids
/// among `known`, no id twice, non-empty names. The error says what to fix.
pub fn parse_relevance(
    reply: &str,
    known: &BTreeSet<u32>,
) -> std::result::Result<Vec<RelevantObject>, String> {
    let text = reply.trim();
    let text = text
        .strip_prefix("```json")
        .or_else(|| text.strip_prefix("```"))
        .and_then(|t| t.trim_end().strip_suffix("```"))
        .unwrap_or(text)
        .trim();
    let answer: Answer = serde_json::from_str(text).map_err(|e| {
        format!("the answer is not a JSON object {{\"relevant\": [{{\"id\", \"name\", \"attributes\"}}]}}: {e}")
    })?;
    if answer.relevant.len() > MAX_RELEVANT {
        return Err(format!("at most {MAX_RELEVANT} objects may be listed"));
    }
    let mut seen = BTreeSet::new();
    for o in &answer.relevant {
        if !known.contains(&o.id) {
            return Err(format!(
                "id {} is not a mark in the images (the marks are {})",
                o.id,
                known
                    .iter()
                    .map(u32::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        if !seen.insert(o.id) {
            return Err(format!("id {} is listed twice", o.id));
        }
        if o.name.trim().is_empty() {
            return Err(format!("id {} has an empty name", o.id));
        }
    }
    Ok(answer.relevant)
}

const SYSTEM: &str = "You choose which objects a robot needs for a manipulation task. Each image \
is one camera view of the same scene; every detected object is outlined and labelled with a \
number (its mark id). The same object may carry different numbers in different views. List \
every mark of every object the task involves (the objects to move and the places or \
containers they go to), in every view where it is marked, and nothing else. For each give a \
short name and its attributes as strings (at least `color` when you can see it, one of: \
black, white, gray, red, orange, yellow, green, blue, purple, pink, brown). Answer only with \
JSON: {\"relevant\": [{\"id\": 3, \"name\": \"black cup\", \"attributes\": {\"color\": \
\"black\"}}]}.";

/// Relevance by a VLM over Set-of-Mark views.
pub struct VlmRelevance<'c> {
    chat: &'c dyn Chat,
    cache_dir: Option<PathBuf>,
}

impl std::fmt::Debug for VlmRelevance<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VlmRelevance")
            .field("model", &self.chat.model())
            .field("cache_dir", &self.cache_dir)
            .finish()
    }
}

impl<'c> VlmRelevance<'c> {
    /// Over `chat`, caching answers in `cache_dir` when given.
    pub fn new(chat: &'c dyn Chat, cache_dir: Option<PathBuf>) -> Self {
        Self { chat, cache_dir }
    }

    fn cache_key(&self, instruction: &str, views: &[MarkedView]) -> u64 {
        let mut bytes = Vec::new();
        for part in [self.chat.model(), instruction] {
            bytes.extend_from_slice(part.as_bytes());
            bytes.push(0);
        }
        for v in views {
            bytes.extend_from_slice(v.view.as_str().as_bytes());
            bytes.extend_from_slice(&fnv1a64(&v.png).to_le_bytes());
            for (id, label) in &v.marks {
                bytes.extend_from_slice(&id.to_le_bytes());
                bytes.extend_from_slice(label.as_bytes());
                bytes.push(0);
            }
        }
        fnv1a64(&bytes)
    }

    /// The objects the VLM picks for `instruction` in the marked `views`.
    pub fn select(&self, instruction: &str, views: &[MarkedView]) -> Result<Vec<RelevantObject>> {
        let known: BTreeSet<u32> = views
            .iter()
            .flat_map(|v| v.marks.iter().map(|m| m.0))
            .collect();
        let cache = self.cache_dir.as_ref().map(|d| {
            d.join(format!(
                "som-{:016x}.json",
                self.cache_key(instruction, views)
            ))
        });
        if let Some(path) = &cache {
            if let Ok(text) = std::fs::read_to_string(path) {
                match parse_relevance(&text, &known) {
                    Ok(found) => return Ok(found),
                    Err(e) => {
                        tracing::warn!(path = %path.display(), "ignoring a bad cache entry: {e}");
                    }
                }
            }
        }
        let mut parts = vec![Part::text(format!("Task: {instruction}"))];
        for v in views {
            let listing: Vec<String> = v.marks.iter().map(|(id, l)| format!("{id}: {l}")).collect();
            parts.push(Part::text(format!(
                "View `{}`; the segmenter labelled its marks {}.",
                v.view.as_str(),
                if listing.is_empty() {
                    "(none)".to_owned()
                } else {
                    listing.join(", ")
                }
            )));
            parts.push(Part::png(&v.png));
        }
        let mut transcript = vec![
            Message::new("system", SYSTEM),
            Message::parts("user", parts),
        ];
        let format = JsonSchemaFormat {
            name: RELEVANCE_SCHEMA_NAME.into(),
            schema: relevance_schema(),
            strict: false,
        };
        let found =
            codegraph_llm::complete_checked(self.chat, &mut transcript, Some(&format), |reply| {
                parse_relevance(reply, &known)
            })
            .map_err(|e| PerceptionError::Vlm(e.to_string()))?;
        if let Some(path) = &cache {
            let text = serde_json::json!({ "relevant": found }).to_string();
            if let Err(e) = write_atomically(path, text.as_bytes()) {
                tracing::warn!(path = %path.display(), "cannot cache the VLM answer: {e}");
            }
        }
        Ok(found)
    }
}

fn write_atomically(path: &std::path::Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// Mark ids for the detections of `views`: 1, 2, ... across the views in order.
pub fn mark_ids(views: &[ViewDetections]) -> Vec<Vec<u32>> {
    let mut next = 1u32;
    views
        .iter()
        .map(|v| {
            v.detections
                .iter()
                .map(|_| {
                    let id = next;
                    next += 1;
                    id
                })
                .collect()
        })
        .collect()
}

/// What the VLM picked, as a relevance rule for later frames: a detection is relevant when its
/// label and colour are those of a picked one.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SelectedRelevance {
    /// `(label, colour)` of every picked detection (`None`: any colour).
    pub kinds: BTreeSet<(String, Option<String>)>,
}

impl RelevanceFilter for SelectedRelevance {
    fn is_relevant(&self, d: &Detection) -> bool {
        let colour = d.attributes.get("color").cloned();
        self.kinds.contains(&(d.label.clone(), colour.clone()))
            || (colour.is_some() && self.kinds.contains(&(d.label.clone(), None)))
    }
}

/// Applies the VLM's picks: keeps only the picked detections of each view (`ids` from
/// [`mark_ids`]), gives them the attributes the VLM read, and returns the rule for later frames.
pub fn apply_selection(
    views: &mut [ViewDetections],
    ids: &[Vec<u32>],
    picked: &[RelevantObject],
) -> SelectedRelevance {
    let by_id: BTreeMap<u32, &RelevantObject> = picked.iter().map(|o| (o.id, o)).collect();
    let mut rule = SelectedRelevance::default();
    for (view, ids) in views.iter_mut().zip(ids) {
        let mut kept = Vec::new();
        for (d, id) in std::mem::take(&mut view.detections).into_iter().zip(ids) {
            let Some(o) = by_id.get(id) else { continue };
            let mut d = d;
            for (k, v) in &o.attributes {
                d.attributes.insert(k.to_lowercase(), v.to_lowercase());
            }
            rule.kinds
                .insert((d.label.clone(), d.attributes.get("color").cloned()));
            kept.push(d);
        }
        view.detections = kept;
    }
    rule
}

/// The relevance rule of a task: the instruction's words (offline), or what a VLM picked.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Relevance {
    /// [`crate::InstructionRelevance`].
    Instruction(crate::InstructionRelevance),
    /// A VLM's picks.
    Selected(SelectedRelevance),
}

impl RelevanceFilter for Relevance {
    fn is_relevant(&self, d: &Detection) -> bool {
        match self {
            Self::Instruction(r) => r.is_relevant(d),
            Self::Selected(r) => r.is_relevant(d),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_are_validated() {
        let known: BTreeSet<u32> = [1, 2, 3].into();
        let ok = parse_relevance(
            "```json\n{\"relevant\": [{\"id\": 2, \"name\": \"black cup\", \"attributes\": {\"color\": \"black\"}}]}\n```",
            &known,
        );
        assert_eq!(ok.map(|v| v.len()), Ok(1));
        for (bad, why) in [
            ("not json", "not a JSON object"),
            (
                "{\"relevant\": [{\"id\": 9, \"name\": \"x\", \"attributes\": {}}]}",
                "not a mark",
            ),
            (
                "{\"relevant\": [{\"id\": \"2\", \"name\": \"x\", \"attributes\": {}}]}",
                "not a JSON object",
            ),
            (
                "{\"relevant\": [{\"id\": 2, \"name\": \" \", \"attributes\": {}}]}",
                "empty name",
            ),
            (
                "{\"relevant\": [{\"id\": 2, \"name\": \"a\"}, {\"id\": 2, \"name\": \"b\"}]}",
                "twice",
            ),
            ("{\"relevant\": [], \"extra\": 1}", "not a JSON object"),
        ] {
            let e = parse_relevance(bad, &known).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
    }
}
