//! `codegraph relations`: the relation benchmark on scenes another simulator rendered.

use crate::cli::RelationsArgs;
use anyhow::Context;

/// Loads the scenes, scores them, prints the table (or JSON), draws the disagreements.
pub(crate) fn run(args: &RelationsArgs) -> anyhow::Result<()> {
    let relations = match &args.relations {
        Some(path) => super::serve::read_relations(path)?,
        None => codegraph_core::RelationConfig::default(),
    };
    let scenes = codegraph_eval::load_scenes(&args.scenes)
        .with_context(|| format!("--scenes {}", args.scenes.display()))?;
    eprintln!(
        "scoring {} scenes from {}",
        scenes.len(),
        args.scenes.display()
    );
    let report = codegraph_eval::run_external_benchmark(&scenes, &relations, args.seed)?;
    if let Some(dir) = &args.pictures {
        let n = codegraph_eval::write_pictures(&scenes, &report, dir)?;
        eprintln!("wrote {n} pictures and {}", dir.join("index.md").display());
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", codegraph_eval::external_bench_table(&report));
    }
    Ok(())
}
