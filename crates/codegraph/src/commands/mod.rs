//! Command implementations; `anyhow` lives here, at the binary edge.

mod demo;
mod eval;
mod plan;
mod sim;
mod synth;
mod verify;

use crate::cli::{Cli, Command, SimCommand};

pub(crate) fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Demo(args) => demo::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Replay(args) => eval::replay(&args),
        Command::Plan(args) => plan::run(&args),
        Command::Verify(args) => verify::run(&args),
        Command::Synth(args) => synth::run(&args),
        Command::Sim(SimCommand::Render(args)) => sim::render(&args),
        Command::PlannerWorker => {
            codegraph_planner::serve_worker(std::io::stdin().lock(), std::io::stdout().lock())?;
            Ok(())
        }
    }
}
