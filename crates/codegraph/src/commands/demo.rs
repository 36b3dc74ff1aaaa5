//! `codegraph demo`: the paper's three tasks x three methods on the built-in simulator, with a
//! Table-1-style report and pictures under `codegraph-out/`.

use super::eval::{run_with_progress, write_report};
use crate::cli::DemoArgs;
use codegraph_eval::{
    configs, contact_sheet_svg, run_episode, success_chart_svg, table, EpisodeConfig, Method,
};
use codegraph_sim::{SimConfig, TaskFamily, TaskKind, TaskSelection};
use std::fmt::Write as _;

pub(crate) fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let out = &args.out;
    let logs = out.join("logs");
    super::ensure_writable_dir(&logs)?;
    let mut base = EpisodeConfig::new(TaskKind::PickPlaceTwice, 0, Method::CodeGraph);
    base.sim = SimConfig {
        clutter: args.clutter,
        ..SimConfig::default()
    };
    let configs = configs(&[TaskSelection::All], &Method::ALL, args.episodes, 0, &base);
    eprintln!(
        "codegraph demo: {} episodes ({} tasks x {} methods x {}), clutter {}, {} threads",
        configs.len(),
        TaskFamily::ALL.len(),
        Method::ALL.len(),
        args.episodes,
        args.clutter,
        args.threads
    );
    let results = run_with_progress(&configs, args.threads, Some(&logs))?;
    let rows = table(&results);
    let mut pictures =
        String::from("\n## Pictures\n\n![success by method](success_by_method.svg)\n\n");
    std::fs::write(out.join("success_by_method.svg"), success_chart_svg(&rows))?;
    for task in [
        TaskKind::PickPlaceTwice,
        TaskKind::PlaceAndStack,
        TaskKind::SwapCupsBlueFirst,
    ] {
        let mut config = base.clone();
        config.task = task;
        config.seed = u64::from(task == TaskKind::SwapCupsBlueFirst);
        let mut frames = Vec::new();
        let r = run_episode(&config, None, Some(&mut frames))?;
        let title = format!(
            "{} (codegraph, seed {}): {}",
            task.family().name(),
            config.seed,
            if r.success { "success" } else { "failed" }
        );
        let file = format!("contact_sheet_{}.svg", task.family().name());
        std::fs::write(out.join(&file), contact_sheet_svg(&title, &frames)?)?;
        let _ = write!(
            pictures,
            "### {}

`{}`

![{}]({file})

",
            task.family().name(),
            task.instruction(),
            task.family().name()
        );
    }
    let notes = format!(
        "\nMethods: **codegraph** (persistent semantic graph, task memory, clutter-free masked images, subtask language); **markovian** (the same perception, planner code and executor, but the graph is rebuilt from the latest observation and task memory is dropped every step); **no-mask** (codegraph, but the executor sees the raw images). Episode logs are in `logs/` (`codegraph replay LOG` reproduces one).\n{pictures}"
    );
    let settings = serde_json::json!({"episodes": args.episodes, "clutter": args.clutter});
    write_report(
        out,
        "CodeGraph demo: the paper's Table 1 in simulation",
        &rows,
        &notes,
        &settings,
    )?;
    print!("{}", codegraph_eval::markdown(&rows));
    eprintln!(
        "wrote {}/report.md, report.json, success_by_method.svg, contact sheets and logs/",
        out.display()
    );
    Ok(())
}
