//! The one error type of `codegraph-planner`.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Everything that can go wrong compiling, running or checking a planner. Variants that come
/// from planner code carry its traceback (CPython format, with the planner's file and line).
#[derive(Debug, Error, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "error", rename_all = "snake_case")]
#[non_exhaustive]
pub enum PlannerError {
    /// The planner does not parse or compile.
    #[error("planner does not compile:\n{traceback}")]
    Compile {
        /// The SyntaxError traceback.
        traceback: String,
    },
    /// The planner raised an exception (including NameError for `open`, ImportError for
    /// `import os`, and errors in helpers).
    #[error("planner raised {kind}: {message}\n{traceback}")]
    Exception {
        /// Exception type, e.g. `KeyError`.
        kind: String,
        /// Its message.
        message: String,
        /// 1-based line in the planner file of the innermost planner frame, if any.
        line: Option<u32>,
        /// The whole traceback.
        traceback: String,
    },
    /// The planner tried to reach the filesystem, environment or OS, which planners cannot.
    #[error("planners have no filesystem, environment or OS access (it called {operation})\n{traceback}")]
    Forbidden {
        /// The OS function it called, e.g. `open`.
        operation: String,
        /// Where.
        traceback: String,
    },
    /// The planner ran longer than its time limit.
    #[error("planner exceeded its time limit of {limit_ms} ms\n{traceback}")]
    Timeout {
        /// The limit.
        limit_ms: u64,
        /// Where it was stopped.
        traceback: String,
    },
    /// The planner used more memory than its limit (or printed more than its output limit).
    #[error("planner exceeded its memory limit of {limit_bytes} bytes\n{traceback}")]
    Memory {
        /// The limit.
        limit_bytes: u64,
        /// Where it was stopped.
        traceback: String,
    },
    /// The planner recursed deeper than its limit.
    #[error("planner exceeded the recursion limit of {limit}\n{traceback}")]
    Recursion {
        /// The limit.
        limit: usize,
        /// Where it was stopped.
        traceback: String,
    },
    /// `policy(graph)` returned something other than `(subtask, relevant)` as specified.
    #[error("policy(graph) returned an invalid value: {reason}")]
    InvalidOutput {
        /// What is wrong, in the planner author's terms.
        reason: String,
    },
    /// The planner named an object id the graph does not have.
    #[error("policy(graph) returned unknown object id `{id}` in relevant (known ids: {known})")]
    UnknownId {
        /// The id.
        id: String,
        /// The ids it could have used.
        known: String,
    },
    /// `graph.task_memory` holds something that cannot be persisted.
    #[error("graph.task_memory cannot be saved: {reason}")]
    TaskMemory {
        /// What is wrong.
        reason: String,
    },
    /// The worker process failed or spoke out of protocol.
    #[error("planner worker failed: {reason}")]
    Worker {
        /// What happened.
        reason: String,
    },
    /// A snapshot that cannot be read or written.
    #[error("planner snapshot {path}: {reason}")]
    Snapshot {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// The LLM endpoint failed or is not configured.
    #[error("LLM: {reason}")]
    Llm {
        /// What happened.
        reason: String,
    },
    /// Synthesis did not produce a planner that passes its checks.
    #[error("synthesis did not converge after {rounds} rounds: {last}")]
    NoConvergence {
        /// Rounds tried.
        rounds: usize,
        /// The last failure sent back to the model.
        last: String,
    },
    /// A limit that is zero or absurd.
    #[error("invalid planner limits: {reason}")]
    InvalidLimits {
        /// Which limit and why.
        reason: String,
    },
}

impl PlannerError {
    /// The planner's traceback, when the error came from planner code.
    pub fn traceback(&self) -> Option<&str> {
        match self {
            Self::Compile { traceback }
            | Self::Exception { traceback, .. }
            | Self::Forbidden { traceback, .. }
            | Self::Timeout { traceback, .. }
            | Self::Memory { traceback, .. }
            | Self::Recursion { traceback, .. } => Some(traceback),
            _ => None,
        }
    }
}

/// Result alias for the planner crate.
pub type Result<T, E = PlannerError> = std::result::Result<T, E>;

impl From<codegraph_llm::LlmError> for PlannerError {
    fn from(e: codegraph_llm::LlmError) -> Self {
        Self::Llm {
            reason: e.reason().to_owned(),
        }
    }
}
