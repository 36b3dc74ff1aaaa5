//! Command implementations; `anyhow` lives here, at the binary edge.

mod demo;
mod eval;
mod perceive;
mod perception;
mod plan;
mod record;
mod relabel;
mod relations;
mod serve;
mod sim;
mod synth;
mod verify;

use crate::cli::{Cli, Command, SimCommand};
use anyhow::Context;
use codegraph_planner::WorkerCommand;

pub(crate) fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Demo(args) => demo::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Replay(args) => eval::replay(&args),
        Command::Plan(args) => plan::run(&args),
        Command::Perceive(args) => perceive::run(&args),
        Command::Verify(args) => verify::run(&args),
        Command::Synth(args) => synth::run(&args),
        Command::Serve(args) => serve::run(&args),
        Command::Relabel(args) => relabel::run(&args),
        Command::Relations(args) => relations::run(&args),
        Command::Sim(SimCommand::Render(args)) => sim::render(&args),
        Command::Sim(SimCommand::Vla(args)) => sim::vla(&args),
        Command::Sim(SimCommand::Relations(args)) => sim::relations(&args),
        Command::Sim(SimCommand::Record(args)) => record::run(&args),
        Command::PlannerWorker => {
            codegraph_planner::serve_worker(std::io::stdin().lock(), std::io::stdout().lock())?;
            Ok(())
        }
    }
}

/// How to start the sandbox worker: `CODEGRAPH_PLANNER_WORKER`, else this binary.
pub(crate) fn worker_command() -> anyhow::Result<WorkerCommand> {
    if let Some(program) = std::env::var_os(crate::env::PLANNER_WORKER) {
        return Ok(WorkerCommand {
            program: program.into(),
            args: Vec::new(),
        });
    }
    let program = std::env::current_exe().context("cannot locate the codegraph executable")?;
    Ok(WorkerCommand {
        program,
        args: vec!["planner-worker".into()],
    })
}

/// A planner file: `(file name for tracebacks, source)`.
pub(crate) fn read_planner(path: &std::path::Path) -> anyhow::Result<(String, String)> {
    let source = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the planner {}", path.display()))?;
    let name = path
        .file_name()
        .map_or_else(|| "planner.py".into(), |n| n.to_string_lossy().into_owned());
    Ok((name, source))
}

/// A `codegraph.graph/v1` file.
pub(crate) fn read_graph(path: &std::path::Path) -> anyhow::Result<codegraph_core::SemanticGraph> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the graph {}", path.display()))?;
    codegraph_core::SemanticGraph::from_json(&text)
        .with_context(|| format!("{} is not a codegraph.graph/v1 document", path.display()))
}

/// Creates `dir` if needed and proves it writable (a probe file written and removed), so a
/// command fails before its work, not after it.
pub(crate) fn ensure_writable_dir(dir: &std::path::Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let probe = dir.join(format!(".codegraph-write-probe-{}", std::process::id()));
    std::fs::write(&probe, b"").with_context(|| format!("cannot write into {}", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Proves a file can be written at `path` (its folder is writable, and it is not a folder).
pub(crate) fn ensure_writable_file(path: &std::path::Path) -> anyhow::Result<()> {
    if path.is_dir() {
        anyhow::bail!("{} is a folder, not a file", path.display());
    }
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or_else(|| std::path::Path::new("."));
    ensure_writable_dir(parent).with_context(|| format!("cannot write {}", path.display()))
}
