//! Command implementations; `anyhow` lives here, at the binary edge.

mod demo;

use crate::cli::{Cli, Command};

pub(crate) fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Demo(args) => demo::run(&args),
    }
}
