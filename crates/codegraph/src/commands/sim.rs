//! `codegraph sim render`, `codegraph sim vla` and `codegraph sim relations`.

use crate::cli::{SimRelationsArgs, SimRenderArgs, SimVlaArgs};
use anyhow::Context;
use codegraph_sim::{Sim, SimConfig};

pub(crate) fn render(args: &SimRenderArgs) -> anyhow::Result<()> {
    for task in args.task.kinds() {
        render_task(args, task)?;
    }
    Ok(())
}

fn render_task(args: &SimRenderArgs, task: codegraph_sim::TaskKind) -> anyhow::Result<()> {
    let config = SimConfig {
        width: args.width,
        height: args.height,
        clutter: args.clutter,
        distractors: args.distractors,
        ..SimConfig::default()
    };
    let sim = Sim::new(task, args.seed, config)?;
    let obs = sim.observe();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    for (view, frame) in [("shoulder", &obs.shoulder), ("wrist", &obs.wrist)] {
        for (kind, bytes) in [("rgb", frame.rgb_png()?), ("ids", frame.ids_png()?)] {
            let path = args.out.join(format!(
                "{}_seed{}_{view}_{kind}.png",
                task.name(),
                args.seed
            ));
            std::fs::write(&path, bytes)
                .with_context(|| format!("cannot write {}", path.display()))?;
            eprintln!("wrote {}", path.display());
        }
    }
    Ok(())
}

/// Serves the scripted executor over openpi until killed.
pub(crate) fn vla(args: &SimVlaArgs) -> anyhow::Result<()> {
    let server = codegraph_policy::Server::bind(
        &args.listen,
        std::sync::Arc::new(codegraph_eval::ScriptedVla),
        codegraph_policy::ServerConfig::default(),
    )
    .with_context(|| format!("cannot listen on {}", args.listen))?;
    eprintln!(
        "scripted VLA (openpi): listening on ws://{} (action rows: x, y, z, yaw, gripper)",
        server.local_addr()?
    );
    server.run();
    Ok(())
}

/// Runs the relation benchmark and prints its table (or JSON).
pub(crate) fn relations(args: &SimRelationsArgs) -> anyhow::Result<()> {
    let relations = match &args.relations {
        Some(path) => super::serve::read_relations(path)?,
        None => codegraph_core::RelationConfig::default(),
    };
    anyhow::ensure!(args.scenes > 0, "--scenes must be at least 1");
    let config = codegraph_eval::RelationBenchConfig {
        scenes: args.scenes,
        seed: args.seed,
        relations,
    };
    let report = codegraph_eval::run_relation_benchmark(&config)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", codegraph_eval::relation_bench_table(&report));
    }
    Ok(())
}
