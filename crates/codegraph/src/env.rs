//! Every environment variable the binary reads, in one place.

/// Overrides the planner worker executable (default: this binary with `planner-worker`).
pub(crate) const PLANNER_WORKER: &str = "CODEGRAPH_PLANNER_WORKER";

/// Log filter for the libraries' `tracing` output on stderr (default `info`), e.g. `debug` or
/// `codegraph_serve=debug`.
pub(crate) const LOG: &str = "RUST_LOG";
