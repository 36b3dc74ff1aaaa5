//! CodeGraph's Code-as-Planner runtime (paper section 3.3): planners are small Python programs
//! defining `policy(graph)`, run by the embedded `monty` interpreter with time, recursion,
//! memory and output limits, no filesystem, network or environment access, and validated
//! output. `task_memory` is the planner's only persistent state; it is snapshotted after every
//! step so a crashed runtime resumes without repeating completed subtasks.

mod error;
mod retry;
mod runtime;
mod session;
mod synth;
mod value;
mod verify;
mod view;
mod worker;
mod world;

pub use codegraph_llm::{
    Chat, Endpoint, HttpChat, JsonSchemaFormat, LlmError, Message, Part, API_KEY_ENV, BASE_URL_ENV,
};
pub use codegraph_tasks::{TaskFamily, TaskKind, REFERENCE_PLANNERS};
pub use error::{PlannerError, Result};
pub use retry::{Planned, RaiseStreak, PLANNER_RETRY_STEPS};
pub use runtime::{graph_api_doc, GoalCheck, PlanStep, Planner, PlannerLimits, PRELUDE};
pub use session::{
    fingerprint, write_atomically, PlannerBackend, PlannerSession, PlannerSnapshot, PolicyStep,
    SNAPSHOT_SCHEMA,
};
pub use synth::{cache_key, extract_code, prompt, synthesize, SynthOutcome, SynthRequest};
pub use verify::{verify, Check, Goal, VerifyReport};
pub use view::{EdgeView, GraphView, ObjView, PastGraph};
pub use worker::{serve_worker, WorkerCommand, WorkerPlanner};
pub use world::{Infeasible, SymbolicWorld};
