//! `codegraph-planner-worker`: runs planners for a host over stdin/stdout (see
//! `codegraph_planner::serve_worker`). Uses monty's counting allocator so the planner's memory
//! limit is enforced.

#[global_allocator]
static ALLOCATOR: monty_alloc::LimitedAllocator = monty_alloc::LimitedAllocator;

fn main() -> std::process::ExitCode {
    match codegraph_planner::serve_worker(std::io::stdin().lock(), std::io::stdout().lock()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(_) => std::process::ExitCode::from(1),
    }
}
