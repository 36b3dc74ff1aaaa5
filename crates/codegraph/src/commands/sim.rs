//! `codegraph sim render`.

use crate::cli::SimRenderArgs;
use anyhow::Context;
use codegraph_sim::{Sim, SimConfig, TaskKind};

pub(crate) fn render(args: &SimRenderArgs) -> anyhow::Result<()> {
    let task = TaskKind::parse(&args.task)?;
    let config = SimConfig {
        width: args.width,
        height: args.height,
        clutter: args.clutter,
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
