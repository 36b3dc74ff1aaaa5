//! `codegraph verify`.

use crate::cli::VerifyArgs;
use anyhow::bail;
use codegraph_planner::{verify, GraphView, PlannerLimits, WorkerPlanner};
use codegraph_sim::{SimConfig, TaskSelection};

pub(crate) fn run(args: &VerifyArgs) -> anyhow::Result<()> {
    let Some(&family) = args
        .task
        .families()
        .first()
        .filter(|_| args.task != TaskSelection::All)
    else {
        bail!("--task all: verify checks one task's goal; name one");
    };
    let (filename, source) = super::read_planner(&args.planner)?;
    let g0 = if let Some(path) = &args.graph {
        super::read_graph(path)?
    } else {
        codegraph_eval::initial_graph(args.task.kind_for(family, 0), 0, SimConfig::default())?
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
        codegraph_planner::Goal::Known(family),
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
