//! `codegraph verify`.

use crate::cli::VerifyArgs;
use anyhow::{bail, Context};
use codegraph_planner::{verify, GraphView, PlannerLimits, TaskGoal, WorkerPlanner};
use codegraph_sim::{SimConfig, TaskKind};

pub(crate) fn run(args: &VerifyArgs) -> anyhow::Result<()> {
    let goal = TaskGoal::parse(&args.task)
        .with_context(|| format!("unknown task `{}` (pick-place-twice, place-and-stack, swap-cups-black, swap-cups-blue)", args.task))?;
    let (filename, source) = super::read_planner(&args.planner)?;
    let g0 = if let Some(path) = &args.graph {
        super::read_graph(path)?
    } else {
        let task = if args.task == "swap-cups" {
            TaskKind::SwapCupsBlackFirst
        } else {
            TaskKind::parse(&args.task)?
        };
        codegraph_runtime::initial_graph(task, 0, SimConfig::default())?
    };
    // Untrusted until verified: run it in the sandbox worker.
    let mut planner = WorkerPlanner::spawn(
        super::worker_command()?,
        &source,
        &filename,
        PlannerLimits::default(),
    )?;
    let report = verify(
        &mut planner,
        &GraphView::of(&g0),
        codegraph_planner::Goal::Known(goal),
        args.trials,
        args.budget,
    );
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        for c in &report.checks {
            println!(
                "{} {:<24} {}",
                if c.passed { "PASS" } else { "FAIL" },
                c.name,
                c.detail
            );
            for line in &c.trace {
                println!("       {line}");
            }
        }
    }
    if !report.passed() {
        bail!(
            "{} of {} checks failed",
            report.checks.iter().filter(|c| !c.passed).count(),
            report.checks.len()
        );
    }
    Ok(())
}
