//! `codegraph plan`: one planner step on a graph file.

use super::worker_command;
use crate::cli::PlanArgs;
use anyhow::{bail, Context};
use codegraph_core::SemanticGraph;
use codegraph_planner::{GraphView, Planner, PlannerLimits, WorkerPlanner};

pub(crate) fn run(args: &PlanArgs) -> anyhow::Result<()> {
    let source = std::fs::read_to_string(&args.planner)
        .with_context(|| format!("cannot read the planner {}", args.planner.display()))?;
    let text = std::fs::read_to_string(&args.graph)
        .with_context(|| format!("cannot read the graph {}", args.graph.display()))?;
    let graph = SemanticGraph::from_json(&text).with_context(|| {
        format!(
            "{} is not a codegraph.graph/v1 document",
            args.graph.display()
        )
    })?;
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
    let filename = args
        .planner
        .file_name()
        .map_or_else(|| "planner.py".into(), |n| n.to_string_lossy().into_owned());
    let limits = PlannerLimits {
        time_ms: args.time_limit_ms,
        ..PlannerLimits::default()
    };
    let step = if args.in_process {
        Planner::compile(&source, &filename, limits)?.step(&view)?
    } else {
        WorkerPlanner::spawn(worker_command()?, &source, &filename, limits)?.step(&view)?
    };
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
