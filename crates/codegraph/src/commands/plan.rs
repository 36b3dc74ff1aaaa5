//! `codegraph plan`: one planner step on a graph file.

use super::worker_command;
use crate::cli::PlanArgs;
use anyhow::{bail, Context};
use codegraph_planner::{GraphView, PlannerBackend, PlannerLimits};

pub(crate) fn run(args: &PlanArgs) -> anyhow::Result<()> {
    let (filename, source) = super::read_planner(&args.planner)?;
    let graph = super::read_graph(&args.graph)?;
    let mut view = GraphView::of(&graph);
    if let Some(path) = &args.memory {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let memory: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{} is not JSON", path.display()))?;
        let serde_json::Value::Array(items) = memory else {
            bail!("{} must hold a JSON list (the task memory)", path.display());
        };
        view.task_memory = items;
    }
    let limits = PlannerLimits {
        time_ms: args.time_limit_ms,
        ..PlannerLimits::default()
    };
    let worker = if args.in_process {
        None
    } else {
        Some(worker_command()?)
    };
    let step = PlannerBackend::start(worker, &source, &filename, limits)?.step(&view)?;
    if !step.printed.is_empty() {
        eprint!("{}", step.printed);
    }
    if args.json {
        let doc = serde_json::json!({
            "subtask": step.subtask,
            "relevant": step.relevant,
            "done": step.done,
            "task_memory": step.task_memory,
            "elapsed_us": step.elapsed_us,
        });
        println!("{doc}");
    } else {
        let relevant: Vec<&str> = step
            .relevant
            .iter()
            .map(codegraph_core::ObjectId::as_str)
            .collect();
        println!("subtask:     {}", step.subtask);
        println!("relevant:    {}", relevant.join(", "));
        println!("done:        {}", step.done);
        println!(
            "task_memory: {}",
            serde_json::Value::Array(step.task_memory)
        );
        println!("elapsed:     {} us", step.elapsed_us);
    }
    Ok(())
}
