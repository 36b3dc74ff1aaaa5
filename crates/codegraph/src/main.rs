//! `codegraph`: the command-line interface (see `codegraph --help`).

mod cli;
mod commands;
mod env;

/// monty's counting allocator: inert in normal runs, it enforces planner memory limits when
/// this binary serves as the sandbox worker (`planner-worker`).
#[global_allocator]
static ALLOCATOR: monty_alloc::LimitedAllocator = monty_alloc::LimitedAllocator;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    match commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(1)
        }
    }
}
