//! Planner synthesis with repair (paper section 3.3, plus the self-checks it names as future
//! work): prompt an LLM once with the instruction, the graph API, the task-relevant `G_0` and
//! the reference planners as examples; extract the code; compile; verify; on failure send the
//! traceback or failing check back and ask for a fix, up to K rounds; cache by
//! (instruction, `G_0` signature, model).

use crate::error::{PlannerError, Result};
use crate::runtime::{graph_api_doc, GoalCheck, PlannerLimits};
use crate::session::fingerprint;
use crate::verify::{verify, Goal, VerifyReport};
use crate::view::GraphView;
use codegraph_llm::{Chat, Message};
use codegraph_tasks::{TaskFamily, REFERENCE_PLANNERS};
use std::path::{Path, PathBuf};

/// What to synthesize.
#[derive(Clone, Debug)]
pub struct SynthRequest {
    /// The long-horizon instruction.
    pub instruction: String,
    /// The task-relevant initial graph.
    pub g0: GraphView,
    /// The goal to verify against, for the known tasks; otherwise the model also writes
    /// `goal(g0, g)`, which is checked for consistency and used instead.
    pub task: Option<TaskFamily>,
    /// Most rounds (the first attempt plus repairs).
    pub max_rounds: usize,
    /// Verification trials with injected failures.
    pub trials: usize,
    /// Run candidate planners in this worker subprocess (recommended: LLM code is untrusted);
    /// `None` runs them in process under the time and recursion limits only.
    pub worker: Option<crate::worker::WorkerCommand>,
}

/// A synthesized planner.
#[derive(Clone, Debug)]
pub struct SynthOutcome {
    /// Its source.
    pub source: String,
    /// Rounds used (0 when it came from the cache).
    pub rounds: usize,
    /// Its verification report, when a task goal was given.
    pub report: Option<VerifyReport>,
    /// The conversation.
    pub transcript: Vec<Message>,
    /// The cache file it is stored in, if caching.
    pub cached_at: Option<PathBuf>,
}

/// The first prompt.
pub fn prompt(request: &SynthRequest) -> Vec<Message> {
    let mut examples = String::new();
    for codegraph_tasks::ReferencePlanner { file, source } in REFERENCE_PLANNERS {
        examples.push_str(&format!("### {file}\n```python\n{source}```\n\n"));
    }
    let g0 = serde_json::to_string_pretty(&request.g0).unwrap_or_default();
    let goal = if request.task.is_none() {
        "\n\nAlso define `goal(g0, g)`: True when the task is complete in graph g, given the initial graph g0 (same API); it must be False for g0 itself."
    } else {
        ""
    };
    vec![
        Message::new(
            "system",
            format!(
                "You write CodeGraph planners: small Python programs run in a sandbox (no imports, no files) that define `policy(graph)`.\n\n{}\n\nFirst identify the task's roles and ordering constraints from G_0, then write a reactive program that binds roles once into graph.task_memory and never repeats a completed subtask. Answer with one ```python code block and nothing else.",
                graph_api_doc()
            ),
        ),
        Message::new(
            "user",
            format!("Reference planners for other tasks:\n\n{examples}Instruction: {}\n\nThe initial graph G_0 (what policy(graph) sees at step 0):\n```json\n{g0}\n```\n\nWrite the planner.{goal}", request.instruction),
        ),
    ]
}

/// The Python code in a reply: the first fenced block (```python or ```), else the whole reply
/// when it defines `policy`.
pub fn extract_code(reply: &str) -> Option<String> {
    let mut rest = reply;
    while let Some(start) = rest.find("```") {
        let after = &rest[start + 3..];
        let body_start = after.find('\n').map_or(0, |i| i + 1);
        let lang = after[..body_start].trim();
        let body = &after[body_start..];
        let Some(end) = body.find("```") else { break };
        if lang.is_empty() || lang.eq_ignore_ascii_case("python") || lang.eq_ignore_ascii_case("py")
        {
            return Some(body[..end].to_owned());
        }
        rest = &body[end + 3..];
    }
    reply.contains("def policy").then(|| reply.to_owned())
}

/// Cache key: instruction, the `G_0` signature (objects, attributes, edges, holding) and model.
pub fn cache_key(request: &SynthRequest, model: &str) -> String {
    let g = &request.g0;
    let mut signature = format!("{}\n{model}\n", request.instruction);
    for o in &g.objects {
        signature.push_str(&format!("{} {} {:?}\n", o.id, o.cls, o.attrs));
    }
    for e in &g.edges {
        signature.push_str(&format!("{} {} {}\n", e.src, e.rel, e.dst));
    }
    signature.push_str(&format!("{:?}", g.holding));
    fingerprint(&signature).replace(':', "_")
}

/// What is wrong with `source`, in words to send back to the model; `None` when it passes.
fn problems(source: &str, request: &SynthRequest) -> (Option<String>, Option<VerifyReport>) {
    let mut backend = match crate::PlannerBackend::start(
        request.worker.clone(),
        source,
        "planner.py",
        PlannerLimits::default(),
    ) {
        Ok(b) => b,
        Err(e) => return (Some(e.to_string()), None),
    };
    let custom;
    let goal = match request.task {
        Some(task) => Goal::Known(task),
        None => match GoalCheck::compile(source, "planner.py", PlannerLimits::default()) {
            Ok(g) if source.contains("def goal(") => {
                custom = g;
                Goal::Custom(&custom)
            }
            Ok(_) => {
                return (
                    Some("The program must also define goal(g0, g) -> bool.".into()),
                    None,
                )
            }
            Err(e) => return (Some(e.to_string()), None),
        },
    };
    let report = verify(&mut backend, &request.g0, goal, request.trials, 40);
    let failed: Vec<String> = report
        .checks
        .iter()
        .filter(|c| !c.passed)
        .map(|c| {
            format!(
                "check `{}` failed: {}\n{}",
                c.name,
                c.detail,
                c.trace.join("\n")
            )
        })
        .collect();
    (
        (!failed.is_empty()).then(|| failed.join("\n\n")),
        Some(report),
    )
}

/// Synthesizes (or loads from `cache_dir`) a planner that passes its checks.
pub fn synthesize(
    chat: &dyn Chat,
    request: &SynthRequest,
    cache_dir: Option<&Path>,
) -> Result<SynthOutcome> {
    let cached_at = cache_dir.map(|d| d.join(format!("{}.py", cache_key(request, chat.model()))));
    if let Some(path) = &cached_at {
        if let Ok(source) = std::fs::read_to_string(path) {
            if let (None, report) = problems(&source, request) {
                return Ok(SynthOutcome {
                    source,
                    rounds: 0,
                    report,
                    transcript: Vec::new(),
                    cached_at,
                });
            }
        }
    }
    let mut transcript = prompt(request);
    let mut last = String::from("no attempt");
    for round in 1..=request.max_rounds.max(1) {
        let reply = chat.complete(&transcript)?;
        transcript.push(Message::new("assistant", reply.clone()));
        let feedback = match extract_code(&reply) {
            None => "The reply contained no ```python code block defining policy(graph). Answer with the whole program in one ```python block.".to_owned(),
            Some(source) => match problems(&source, request) {
                (None, report) => {
                    if let Some(path) = &cached_at {
                        if let Some(dir) = path.parent() {
                            std::fs::create_dir_all(dir).map_err(|e| PlannerError::Llm { reason: format!("cache {}: {e}", dir.display()) })?;
                        }
                        std::fs::write(path, &source).map_err(|e| PlannerError::Llm { reason: format!("cache {}: {e}", path.display()) })?;
                    }
                    return Ok(SynthOutcome { source, rounds: round, report, transcript, cached_at });
                }
                (Some(problem), _) => format!("Your planner does not pass its checks:\n\n{problem}\n\nFix it and answer with the whole corrected program in one ```python block."),
            },
        };
        last = feedback.lines().take(3).collect::<Vec<_>>().join(" ");
        transcript.push(Message::new("user", feedback));
    }
    Err(PlannerError::NoConvergence {
        rounds: request.max_rounds.max(1),
        last,
    })
}
