//! The `vlm-loop` baseline (the paper's Table 2 comparison): no planner code, an
//! OpenAI-compatible VLM asked every step. It gets each view with the tracked objects marked
//! (Set-of-Mark: outline and number), the instruction, the subtasks it gave so far and the
//! gripper state, and answers `{subtask, relevant, done}` (JSON Schema enforced, validated,
//! one repair round). Perception, masking and the executor are CodeGraph's, so the comparison
//! isolates the planner: code over a graph against a VLM over images.

use crate::error::{EvalError, Result};
use codegraph_core::{ImageRef, ObjectId, SemanticGraph, Subtask, ViewId};
use codegraph_llm::{complete_checked, Chat, JsonSchemaFormat, Message, Part};
use codegraph_perception::MarkedView;
use codegraph_planner::PlanStep;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

/// Where the `vlm-loop` baseline's VLM is (the API key comes from `OPENAI_API_KEY`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VlmLoopSpec {
    /// OpenAI-compatible base URL, e.g. `http://localhost:8000/v1`.
    pub base_url: String,
    /// Model name.
    pub model: String,
}

/// The schema name of the answer.
pub const VLM_LOOP_SCHEMA_NAME: &str = "next_subtask";

/// Subtasks of its own the VLM is reminded of (the most recent).
const MAX_REMINDED: usize = 12;

const SYSTEM: &str = "You control a robot arm, one short subtask at a time. Each image shows the \
scene with the task's objects outlined and numbered. Give the next subtask in exactly one of \
these forms, using the objects' names as listed: \"pick up the NAME\", \"put the NAME on the \
NAME\", \"put the NAME inside the NAME\", \"stack the NAME on the NAME\", \"put down the NAME\" \
(set the held object down where it was picked up); list the numbers of \
the objects it involves in `relevant`; set `done` (and subtask \"done\") when the whole task is \
complete. Answer with the JSON object only.";

/// The answer's JSON Schema (sent as `response_format`).
pub fn vlm_loop_schema() -> serde_json::Value {
    serde_json::json!({
        "type": "object",
        "additionalProperties": false,
        "required": ["subtask", "relevant", "done"],
        "properties": {
            "subtask": {"type": "string", "maxLength": 200},
            "relevant": {"type": "array", "items": {"type": "integer", "minimum": 1}, "maxItems": 8},
            "done": {"type": "boolean"}
        }
    })
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Answer {
    subtask: String,
    relevant: Vec<u32>,
    done: bool,
}

/// Parses and checks an answer against the marks shown (`mark -> node`).
fn parse_answer(
    text: &str,
    marks: &BTreeMap<u32, ObjectId>,
) -> std::result::Result<(String, Vec<ObjectId>, bool), String> {
    let body = text
        .trim()
        .trim_start_matches("```json")
        .trim_start_matches("```")
        .trim_end_matches("```")
        .trim();
    let a: Answer =
        serde_json::from_str(body).map_err(|e| format!("not the JSON object asked for ({e})"))?;
    if a.done {
        return Ok(("done".into(), Vec::new(), true));
    }
    Subtask::parse_action(&a.subtask)
        .map_err(|e| format!("subtask `{}` is not in the grammar ({e})", a.subtask))?;
    let mut relevant = Vec::new();
    for m in &a.relevant {
        let id = marks
            .get(m)
            .ok_or_else(|| format!("object {m} is not one of the marked objects"))?;
        if !relevant.contains(id) {
            relevant.push(id.clone());
        }
    }
    if relevant.is_empty() {
        return Err("`relevant` lists no object".into());
    }
    Ok((a.subtask, relevant, false))
}

/// The VLM-in-the-loop planner of one episode.
pub struct VlmLoopPlanner {
    chat: Box<dyn Chat + Send>,
    said: Vec<String>,
}

impl std::fmt::Debug for VlmLoopPlanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VlmLoopPlanner")
            .field("model", &self.chat.model())
            .field("said", &self.said)
            .finish()
    }
}

impl VlmLoopPlanner {
    /// A planner asking `chat`.
    pub fn new(chat: Box<dyn Chat + Send>) -> Self {
        Self {
            chat,
            said: Vec::new(),
        }
    }

    /// Over HTTP, as `spec` says (timeouts and retries of `codegraph-llm`'s client).
    pub fn http(spec: &VlmLoopSpec) -> Result<Self> {
        let endpoint = codegraph_llm::Endpoint::configure_for(
            "--base-url",
            Some(spec.base_url.clone()),
            Some(spec.model.clone()),
        )
        .map_err(|e| EvalError::Invalid(e.reason().to_owned()))?;
        Ok(Self::new(Box::new(codegraph_llm::HttpChat::new(endpoint))))
    }

    /// The next subtask for `graph` seen in `frames` (one image per graph view, in order);
    /// `elapsed_us` is the VLM's time (both rounds when it needed a repair).
    pub fn step(
        &mut self,
        graph: &SemanticGraph,
        frames: &[(ViewId, ImageRef<'_>)],
        gripper_closed: bool,
    ) -> Result<PlanStep> {
        let started = Instant::now();
        // Node k (graph order) is mark k + 1 in every view that sees it.
        let marks: BTreeMap<u32, ObjectId> = graph
            .nodes()
            .iter()
            .enumerate()
            .map(|(k, n)| (k as u32 + 1, n.id.clone()))
            .collect();
        let listing: Vec<String> = graph
            .nodes()
            .iter()
            .enumerate()
            .map(|(k, n)| format!("{}: {}", k + 1, n.name))
            .collect();
        let mut parts = vec![Part::text(format!(
            "Task: {}\nObjects: {}\nSubtasks you gave so far: {}\nGripper: {}",
            graph.instruction,
            listing.join(", "),
            if self.said.is_empty() {
                "(none)".to_owned()
            } else {
                self.said[self.said.len().saturating_sub(MAX_REMINDED)..].join("; ")
            },
            if gripper_closed {
                "closed on an object"
            } else {
                "open or empty"
            }
        ))];
        for (view, image) in frames {
            let marks: Vec<(u32, &codegraph_core::Mask, &str)> = graph
                .nodes()
                .iter()
                .enumerate()
                .filter(|(_, n)| n.visible)
                .filter_map(|(k, n)| {
                    n.views
                        .get(view)
                        .map(|g| (k as u32 + 1, g.mask(), n.name.as_str()))
                })
                .collect();
            let marked = MarkedView::of_marks(view.clone(), &marks, *image)?;
            parts.push(Part::text(format!("View `{}`:", view.as_str())));
            parts.push(Part::png(&marked.png));
        }
        let mut transcript = vec![
            Message::new("system", SYSTEM),
            Message::parts("user", parts),
        ];
        let format = JsonSchemaFormat {
            name: VLM_LOOP_SCHEMA_NAME.into(),
            schema: vlm_loop_schema(),
            strict: true,
        };
        let (subtask, relevant, done) = complete_checked(
            self.chat.as_ref(),
            &mut transcript,
            Some(&format),
            |reply| parse_answer(reply, &marks),
        )
        .map_err(|e| EvalError::Vlm(e.to_string()))?;
        self.said.push(subtask.clone());
        Ok(PlanStep {
            subtask,
            relevant,
            done,
            task_memory: Vec::new(),
            elapsed_us: u64::try_from(started.elapsed().as_micros()).unwrap_or(u64::MAX),
            printed: String::new(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_are_checked_against_the_grammar_and_the_marks() {
        let marks: BTreeMap<u32, ObjectId> =
            [(1, ObjectId::new("cube_1")), (2, ObjectId::new("plate_1"))].into();
        assert_eq!(
            parse_answer(
                r#"{"subtask": "pick up the red cube", "relevant": [1, 1], "done": false}"#,
                &marks
            ),
            Ok((
                "pick up the red cube".into(),
                vec![ObjectId::new("cube_1")],
                false
            ))
        );
        assert_eq!(
            parse_answer(
                "```json\n{\"subtask\": \"x\", \"relevant\": [], \"done\": true}\n```",
                &marks
            ),
            Ok(("done".into(), Vec::new(), true))
        );
        for (bad, why) in [
            ("the cube", "not the JSON object"),
            (
                r#"{"subtask": "dance", "relevant": [1], "done": false}"#,
                "not in the grammar",
            ),
            (
                r#"{"subtask": "pick up the red cube", "relevant": [7], "done": false}"#,
                "object 7",
            ),
            (
                r#"{"subtask": "pick up the red cube", "relevant": [], "done": false}"#,
                "no object",
            ),
            (
                r#"{"subtask": "pick up the red cube", "relevant": [1], "done": false, "x": 1}"#,
                "not the JSON",
            ),
        ] {
            let e = parse_answer(bad, &marks).err().unwrap_or_default();
            assert!(e.contains(why), "{bad}: {e}");
        }
    }
}
