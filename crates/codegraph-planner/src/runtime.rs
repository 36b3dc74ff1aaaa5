//! The in-process planner runtime: compile once, call `policy(graph)` every step.
//!
//! Each call re-runs the compiled module from a clean interpreter state, so `task_memory` is the
//! only thing that survives between calls (a planner cannot hide state in globals) and a call
//! is a pure function of `(graph, task_memory)`.

use crate::error::{PlannerError, Result};
use crate::value::{monty_to_json, py_type, view_to_monty, ValueBudget};
use crate::view::GraphView;
use codegraph_core::ObjectId;
use monty::MontyRun;
use monty_types::{
    CompileOptions, ExcType, MontyException, MontyObject, PrintWriter, ResourceLimits,
    ResourceTracker,
};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// The prelude: the Python side of the graph API. Its docstring is the API documentation.
pub const PRELUDE: &str = include_str!("prelude.py");

/// The graph API documentation given to planner authors and to the LLM (the prelude's
/// docstring).
pub fn graph_api_doc() -> &'static str {
    PRELUDE.split("\"\"\"").nth(1).unwrap_or(PRELUDE).trim()
}

/// Per-call limits.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerLimits {
    /// Wall-clock budget of one call. Default 50 ms (good planners take microseconds). With
    /// `cpu_ms` set it is only a backstop against a planner that never returns.
    pub time_ms: u64,
    /// CPU-time budget of one call (the calling thread's CPU clock), when set: it decides
    /// timeouts, so machine load cannot change an outcome (`eval` sets it; `serve` and `plan`
    /// judge wall time, what a robot waits). Default none.
    pub cpu_ms: Option<u64>,
    /// Deepest call stack. Default 100.
    pub max_recursion_depth: usize,
    /// Memory budget of one call; enforced in the worker subprocess, which installs monty's
    /// counting allocator. Default 64 MiB.
    pub max_memory_bytes: u64,
    /// Most bytes of `print` output kept per call. Default 4096.
    pub max_output_bytes: usize,
    /// Longest subtask, in characters. Default 200.
    pub max_subtask_chars: usize,
    /// Most relevant ids. Default 32.
    pub max_relevant: usize,
}

impl Default for PlannerLimits {
    fn default() -> Self {
        Self::ONLINE
    }
}

impl PlannerLimits {
    /// What a robot waits for (`serve`, `plan`): 50 ms of wall time per call.
    pub const ONLINE: PlannerLimits = PlannerLimits {
        time_ms: 50,
        cpu_ms: None,
        max_recursion_depth: 100,
        max_memory_bytes: 64 << 20,
        max_output_bytes: 4096,
        max_subtask_chars: 200,
        max_relevant: 32,
    };

    /// Offline work (`eval`, `relabel`): 50 ms of the call's CPU time decides, so machine load
    /// can neither fail a call nor change an outcome; wall time is only a 10 s backstop
    /// against a planner that never returns. The other limits are [`Self::ONLINE`]'s.
    pub const OFFLINE: PlannerLimits = PlannerLimits {
        time_ms: 10_000,
        cpu_ms: Some(50),
        ..Self::ONLINE
    };

    /// Rejects zero and absurd limits.
    pub fn validate(&self) -> Result<()> {
        let checks = [
            (
                self.time_ms == 0 || self.time_ms > 60_000,
                "time_ms must be 1..=60000",
            ),
            (
                self.cpu_ms.is_some_and(|c| c == 0 || c > self.time_ms),
                "cpu_ms must be 1..=time_ms",
            ),
            (
                self.max_recursion_depth == 0 || self.max_recursion_depth > 10_000,
                "max_recursion_depth must be 1..=10000",
            ),
            (
                self.max_memory_bytes < 1 << 20 || self.max_memory_bytes > 16 << 30,
                "max_memory_bytes must be 1 MiB..=16 GiB",
            ),
            (
                self.max_subtask_chars == 0,
                "max_subtask_chars must be at least 1",
            ),
            (self.max_relevant == 0, "max_relevant must be at least 1"),
        ];
        match checks.iter().find(|(bad, _)| *bad) {
            Some((_, why)) => Err(PlannerError::InvalidLimits {
                reason: (*why).to_owned(),
            }),
            None => Ok(()),
        }
    }
}

/// What one call of `policy(graph)` decided.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanStep {
    /// The subtask instruction (`"done"` when finished).
    pub subtask: String,
    /// The objects the subtask needs (deduplicated, in the planner's order).
    pub relevant: Vec<ObjectId>,
    /// Whether the planner declared the task complete.
    pub done: bool,
    /// `graph.task_memory` after the call.
    pub task_memory: Vec<serde_json::Value>,
    /// Time inside the interpreter, in microseconds.
    pub elapsed_us: u64,
    /// What the planner printed (truncated to the output limit).
    pub printed: String,
}

/// A compiled planner.
#[derive(Debug)]
pub struct Planner {
    run: MontyRun,
    filename: String,
    source_lines: u32,
    limits: PlannerLimits,
}

impl Planner {
    /// Compiles planner source (once); `filename` appears in tracebacks.
    pub fn compile(source: &str, filename: &str, limits: PlannerLimits) -> Result<Self> {
        Self::compile_with(source, filename, limits, PRELUDE)
    }

    /// Compiles `source` followed by `prelude` (which ends with the entry expression).
    fn compile_with(
        source: &str,
        filename: &str,
        limits: PlannerLimits,
        prelude: &str,
    ) -> Result<Self> {
        limits.validate()?;
        let source_lines = u32::try_from(source.lines().count()).unwrap_or(u32::MAX);
        let code = format!("{source}\n{prelude}");
        let run = MontyRun::new(
            code,
            filename,
            vec!["__cg_input".to_owned()],
            CompileOptions::default(),
        )
        .map_err(|e| PlannerError::Compile {
            traceback: relabel(&e, filename, source_lines).to_string(),
        })?;
        Ok(Self {
            run,
            filename: filename.to_owned(),
            source_lines,
            limits,
        })
    }

    /// The limits it runs under.
    pub fn limits(&self) -> &PlannerLimits {
        &self.limits
    }

    /// Calls `policy(graph)` once and validates what it returns.
    pub fn step(&self, view: &GraphView) -> Result<PlanStep> {
        let (value, printed, elapsed_us) = self.run_input(view_to_monty(view))?;
        let (subtask, relevant, task_memory) = self.check_output(value, view)?;
        let done = subtask == "done";
        Ok(PlanStep {
            subtask,
            relevant,
            done,
            task_memory,
            elapsed_us,
            printed,
        })
    }

    /// Runs the compiled module once on `input` under the limits; returns its value, what it
    /// printed and the time spent.
    fn run_input(&self, input: MontyObject) -> Result<(MontyObject, String, u64)> {
        let limits = ResourceLimits {
            max_duration: Some(Duration::from_millis(self.limits.time_ms)),
            max_memory: usize::try_from(self.limits.max_memory_bytes).ok(),
            max_recursion_depth: self.limits.max_recursion_depth,
            ..ResourceLimits::default()
        };
        let mut printed = String::new();
        let started = Instant::now();
        let cpu_started = cpu_time::ThreadTime::now();
        let result = self.run.run(
            vec![input],
            ResourceTracker::new(limits),
            PrintWriter::CollectString(&mut printed, Some(self.limits.max_output_bytes)),
        );
        let cpu = cpu_started.elapsed();
        let elapsed_us = u64::try_from(started.elapsed().as_micros()).unwrap_or(u64::MAX);
        let value = result.map_err(|e| self.runtime_error(&e))?;
        if let Some(cpu_ms) = self.limits.cpu_ms {
            if cpu > Duration::from_millis(cpu_ms) {
                return Err(PlannerError::Timeout {
                    limit_ms: cpu_ms,
                    traceback: format!(
                        "the call used {:.1} ms of CPU time, over its {cpu_ms} ms budget",
                        cpu.as_secs_f64() * 1e3
                    ),
                });
            }
        }
        Ok((value, printed, elapsed_us))
    }

    fn runtime_error(&self, e: &MontyException) -> PlannerError {
        let traceback = relabel(e, &self.filename, self.source_lines).to_string();
        match e.exc_type() {
            ExcType::TimeoutError => PlannerError::Timeout {
                limit_ms: self.limits.time_ms,
                traceback,
            },
            ExcType::MemoryError => PlannerError::Memory {
                limit_bytes: self.limits.max_memory_bytes,
                traceback,
            },
            ExcType::RecursionError => PlannerError::Recursion {
                limit: self.limits.max_recursion_depth,
                traceback,
            },
            ExcType::NotImplementedError
                if e.message().is_some_and(|m| m.starts_with("OS function")) =>
            {
                let message = e.message().unwrap_or_default();
                let operation = message.split('\'').nth(1).unwrap_or(message).to_owned();
                PlannerError::Forbidden {
                    operation,
                    traceback,
                }
            }
            kind => {
                let mut message = e.message().unwrap_or_default().to_owned();
                if kind == ExcType::NameError && message.contains("'policy'") {
                    message.push_str(" (a planner must define `def policy(graph):`)");
                }
                let line = e
                    .traceback()
                    .iter()
                    .rev()
                    .find(|f| f.start.line <= self.source_lines)
                    .map(|f| f.start.line);
                PlannerError::Exception {
                    kind: format!("{kind:?}"),
                    message,
                    line,
                    traceback,
                }
            }
        }
    }

    fn check_output(
        &self,
        value: MontyObject,
        view: &GraphView,
    ) -> Result<(String, Vec<ObjectId>, Vec<serde_json::Value>)> {
        let invalid = |reason: String| PlannerError::InvalidOutput { reason };
        let MontyObject::Tuple(mut pair) = value else {
            return Err(invalid(
                "internal: the prelude did not return (output, task_memory)".into(),
            ));
        };
        let (Some(memory), Some(out)) = (pair.pop(), pair.pop()) else {
            return Err(invalid(
                "internal: the prelude did not return (output, task_memory)".into(),
            ));
        };
        let items = match out {
            MontyObject::Tuple(items) | MontyObject::List(items) if items.len() == 2 => items,
            other => {
                return Err(invalid(format!(
                    "it must return a tuple (subtask: str, relevant: list[str]), e.g. (\"pick up the cube\", [\"cube_1\"]); it returned {}{}",
                    py_type(&other),
                    match &other {
                        MontyObject::Tuple(v) | MontyObject::List(v) => format!(" of length {}", v.len()),
                        _ => String::new(),
                    }
                )))
            }
        };
        let mut items = items.into_iter();
        let (Some(subtask), Some(relevant)) = (items.next(), items.next()) else {
            return Err(invalid("it must return two items".into()));
        };
        let MontyObject::String(subtask) = subtask else {
            return Err(invalid(format!(
                "the subtask (first item) must be a str, not {}",
                py_type(&subtask)
            )));
        };
        let subtask = subtask.trim().to_owned();
        if subtask.is_empty() {
            return Err(invalid(
                "the subtask is empty; return (\"done\", []) when the task is complete".into(),
            ));
        }
        let chars = subtask.chars().count();
        if chars > self.limits.max_subtask_chars {
            return Err(invalid(format!(
                "the subtask is {chars} characters long; keep it under {} (a short imperative like \"pick up the black cup\")",
                self.limits.max_subtask_chars
            )));
        }
        // The one prompt check (no control characters or newlines, bounded): a subtask that
        // fails it never reaches a VLA.
        if let Err(e) = codegraph_core::Subtask::parse(&subtask) {
            return Err(invalid(e.to_string()));
        }
        let ids = match relevant {
            MontyObject::List(v) | MontyObject::Tuple(v) => v,
            other => {
                return Err(invalid(format!(
                    "relevant (second item) must be a list of object ids (str), not {}",
                    py_type(&other)
                )))
            }
        };
        if ids.len() > self.limits.max_relevant {
            return Err(invalid(format!(
                "relevant lists {} ids; at most {} are allowed",
                ids.len(),
                self.limits.max_relevant
            )));
        }
        let mut relevant: Vec<ObjectId> = Vec::with_capacity(ids.len());
        for id in ids {
            let MontyObject::String(id) = id else {
                return Err(invalid(format!(
                    "relevant must hold object ids as str (use obj.id, not the Obj itself); found {}",
                    py_type(&id)
                )));
            };
            if !view.contains(&id) {
                let known: Vec<&str> = view.objects.iter().map(|o| o.id.as_str()).collect();
                return Err(PlannerError::UnknownId {
                    id,
                    known: known.join(", "),
                });
            }
            if !relevant.iter().any(|r| r.as_str() == id) {
                relevant.push(ObjectId::new(id));
            }
        }
        let task_memory = match memory {
            MontyObject::List(_) | MontyObject::Tuple(_) => {
                match monty_to_json(memory, ValueBudget::default()) {
                    Ok(serde_json::Value::Array(items)) => items,
                    Ok(_) => Vec::new(),
                    Err(reason) => return Err(PlannerError::TaskMemory { reason }),
                }
            }
            other => {
                return Err(PlannerError::TaskMemory {
                    reason: format!(
                        "graph.task_memory must stay a list; it was set to {}",
                        py_type(&other)
                    ),
                })
            }
        };
        Ok((subtask, relevant, task_memory))
    }
}

/// A planner's `goal(g0, g)`: whether the task is complete in `g`, given the initial `g0`
/// (written by the LLM for instructions without a built-in goal).
#[derive(Debug)]
pub struct GoalCheck(Planner);

impl GoalCheck {
    /// Compiles the `goal` function of a planner's source.
    pub fn compile(source: &str, filename: &str, limits: PlannerLimits) -> Result<Self> {
        let classes = PRELUDE.split("def __cg_call").next().unwrap_or(PRELUDE);
        let prelude = format!("{classes}def __cg_goal(data):\n    return goal(_CgGraph(data[0]), _CgGraph(data[1]))\n\n\n__cg_goal(__cg_input)\n");
        Planner::compile_with(source, filename, limits, &prelude).map(Self)
    }

    /// `goal(g0, g)`.
    pub fn holds(&self, g0: &GraphView, g: &GraphView) -> Result<bool> {
        let input = MontyObject::Tuple(vec![view_to_monty(g0), view_to_monty(g)]);
        let (value, _, _) = self.0.run_input(input)?;
        match value {
            MontyObject::Bool(b) => Ok(b),
            other => Err(PlannerError::InvalidOutput {
                reason: format!("goal(g0, g) must return a bool, not {}", py_type(&other)),
            }),
        }
    }
}

/// Renames prelude frames (lines past the planner's source) so tracebacks point at planner
/// lines only.
fn relabel(e: &MontyException, filename: &str, source_lines: u32) -> MontyException {
    let frames = e
        .traceback()
        .iter()
        .map(|f| {
            let mut f = f.clone();
            if f.filename == filename && f.start.line > source_lines {
                "<codegraph prelude>".clone_into(&mut f.filename);
                f.start.line -= source_lines + 1;
                f.end.line = f.end.line.saturating_sub(source_lines + 1);
            }
            f
        })
        .collect();
    MontyException::with_traceback(e.exc_type(), e.message().map(str::to_owned), frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cpu_budget_decides_and_wall_time_is_only_a_backstop() {
        let source = "def policy(graph):\n    x = 0\n    for i in range(3000000):\n        x = x + i\n    return ('done', [])\n";
        let limits = PlannerLimits {
            time_ms: 20_000,
            cpu_ms: Some(5),
            ..PlannerLimits::default()
        };
        let planner =
            Planner::compile(source, "busy.py", limits.clone()).unwrap_or_else(|e| panic!("{e}"));
        let graph = crate::GraphView::of(&codegraph_core::SemanticGraph::new("x", Vec::new()));
        match planner.step(&graph) {
            Err(PlannerError::Timeout {
                limit_ms: 5,
                traceback,
            }) => {
                assert!(traceback.contains("CPU time"), "{traceback}");
            }
            other => panic!("expected a CPU-time timeout, got {other:?}"),
        }
        let quick = "def policy(graph):\n    return ('done', [])\n";
        let planner = Planner::compile(quick, "quick.py", limits).unwrap_or_else(|e| panic!("{e}"));
        assert!(planner.step(&graph).is_ok());
        let bad = PlannerLimits {
            cpu_ms: Some(100),
            time_ms: 50,
            ..PlannerLimits::default()
        };
        assert!(
            bad.validate().is_err(),
            "a CPU budget over the wall backstop"
        );
    }

    #[test]
    fn the_api_doc_is_the_prelude_docstring() {
        let doc = graph_api_doc();
        assert!(doc.starts_with("CodeGraph planner API"));
        for needle in [
            "policy(graph)",
            "graph.task_memory",
            "Obj:",
            "Edge:",
            "(\"done\", [])",
        ] {
            assert!(doc.contains(needle), "{needle}");
        }
    }

    #[test]
    fn limits_are_validated() {
        assert!(PlannerLimits::default().validate().is_ok());
        for bad in [
            PlannerLimits {
                time_ms: 0,
                ..PlannerLimits::default()
            },
            PlannerLimits {
                max_recursion_depth: 0,
                ..PlannerLimits::default()
            },
            PlannerLimits {
                max_memory_bytes: 10,
                ..PlannerLimits::default()
            },
        ] {
            assert!(matches!(
                Planner::compile("", "x.py", bad),
                Err(PlannerError::InvalidLimits { .. })
            ));
        }
    }

    #[test]
    fn memory_by_key_the_placed_predicate_picks_and_held_steps() {
        use crate::view::{EdgeView, ObjView};
        let source = r#"
def policy(graph):
    graph.task_memory.append("note")
    graph.task_memory.append({"plan": [1], "other": 2})
    before = graph.memory("k", "none")
    graph.remember("k", 1)
    graph.remember("k", graph.memory("k") + 1)
    flags = [graph.placed("cube_1", "on", "plate_1"), graph.placed("cube_2", "on", "plate_1"),
             graph.is_held("cube_2"), graph.is_held("plate_1"), graph.memory("plan"),
             list(graph.pick("cube_1")), graph.get("cube_1").held_at, graph.get("cube_2").held_at,
             graph.get("cube_2").held_for]
    graph.remember("flags", flags)
    return ("memory " + str(before), [])
"#;
        let p = Planner::compile(source, "p.py", PlannerLimits::default()).unwrap();
        let obj =
            |id: &str, cls: &str| ObjView::new(id, id, cls, std::collections::BTreeMap::default());
        let on = |src: &str| EdgeView {
            src: src.into(),
            rel: "on".into(),
            dst: "plate_1".into(),
        };
        let view = GraphView {
            step: 1,
            instruction: String::new(),
            objects: vec![
                obj("cube_1", "cube"),
                ObjView {
                    held_at: Some(1),
                    held_for: 2,
                    ..obj("cube_2", "cube")
                },
                obj("plate_1", "plate"),
            ],
            edges: vec![on("cube_1"), on("cube_2")],
            holding: Some("cube_2".into()),
            task_memory: vec![serde_json::json!({"k": 0})],
            seed: 0,
            history: Vec::new(),
        };
        let step = p.step(&view).unwrap();
        assert_eq!(step.subtask, "memory 0", "memory reads the stored value");
        assert_eq!(
            step.task_memory,
            vec![
                serde_json::json!("note"),
                serde_json::json!({"plan": [1], "other": 2}),
                serde_json::json!({"k": 2}),
                serde_json::json!({"flags": [
                    true, false, true, false, [1],
                    ["pick up the cube_1", ["cube_1", "plate_1"]], null, 1, 2
                ]}),
            ],
            "one entry per remembered key, other entries kept in order"
        );
    }

    #[test]
    fn printed_output_is_kept_and_done_is_recognized() {
        let p = Planner::compile(
            "def policy(graph):\n    print('hi', graph.step)\n    return (' done ', [])\n",
            "p.py",
            PlannerLimits::default(),
        )
        .unwrap();
        let view = GraphView {
            step: 4,
            instruction: String::new(),
            objects: vec![],
            edges: vec![],
            holding: None,
            task_memory: vec![],
            seed: 0,
            history: Vec::new(),
        };
        let step = p.step(&view).unwrap();
        assert!(step.done);
        assert_eq!(step.printed, "hi 4\n");
    }
}
