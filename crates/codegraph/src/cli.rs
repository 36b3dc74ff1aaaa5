//! Clap definitions only; the command code lives in `commands/`.

use clap::{Parser, Subcommand};

/// CodeGraph: semantic-graph state and code-as-planner for long-horizon VLA manipulation.
#[derive(Debug, Parser)]
#[command(name = "codegraph", version, about, propagate_version = true)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Run the paper's three tasks in the built-in simulator and write a report.
    Demo(DemoArgs),
}

#[derive(Debug, clap::Args)]
pub(crate) struct DemoArgs {
    /// Where the report and pictures go.
    #[arg(long, default_value = "codegraph-out")]
    pub(crate) out: std::path::PathBuf,
}
