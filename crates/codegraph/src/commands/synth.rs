//! `codegraph synth`.

use crate::cli::SynthArgs;
use anyhow::Context;
use codegraph_planner::{synthesize, Endpoint, GraphView, HttpChat, SynthRequest};
use codegraph_sim::TaskSelection;

pub(crate) fn run(args: &SynthArgs) -> anyhow::Result<()> {
    let g0 = super::read_graph(&args.graph)?;
    // Before any LLM call: a planner that cannot be saved is work thrown away.
    super::ensure_writable_file(&args.out)?;
    let task = match args.task {
        Some(TaskSelection::All) => {
            anyhow::bail!("--task all: synthesis verifies against one task's goal; name one")
        }
        Some(t) => t.families().first().copied(),
        None => None,
    };
    let endpoint = Endpoint::configure(args.base_url.clone(), args.model.clone())?;
    eprintln!(
        "synthesizing with {} at {} (up to {} rounds)",
        endpoint.model, endpoint.base_url, args.rounds
    );
    let mut view = GraphView::of(&g0);
    view.instruction.clone_from(&args.instruction);
    let request = SynthRequest {
        instruction: args.instruction.clone(),
        g0: view,
        task,
        max_rounds: args.rounds,
        trials: 12,
        // LLM-written code is untrusted: candidates run in the sandbox worker.
        worker: Some(super::worker_command()?),
    };
    let outcome = synthesize(&HttpChat::new(endpoint), &request, Some(&args.cache))?;
    std::fs::write(&args.out, &outcome.source)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let report_path = args.out.with_extension("verify.json");
    let report = serde_json::json!({
        "rounds": outcome.rounds,
        "from_cache": outcome.rounds == 0,
        "verification": outcome.report,
        "transcript": outcome.transcript,
    });
    std::fs::write(&report_path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("cannot write {}", report_path.display()))?;
    let how = if outcome.rounds == 0 {
        "from the cache".to_owned()
    } else {
        format!("in {} round(s)", outcome.rounds)
    };
    eprintln!(
        "wrote {} ({how}) and {}",
        args.out.display(),
        report_path.display()
    );
    Ok(())
}
