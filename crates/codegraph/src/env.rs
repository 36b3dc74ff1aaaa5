//! Every environment variable the binary reads, in one place.

/// Overrides the planner worker executable (default: this binary with `planner-worker`).
pub(crate) const PLANNER_WORKER: &str = "CODEGRAPH_PLANNER_WORKER";
