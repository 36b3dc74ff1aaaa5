//! `codegraph demo`: the paper's three tasks x three methods on the built-in simulator, with a
//! Table-1-style report and pictures under `codegraph-out/`.

use super::eval::{run_with_progress, write_report};
use crate::cli::DemoArgs;
use codegraph_eval::{
    clutter_cells, clutter_markdown, configs, contact_sheet_svg, run_episode, success_chart_svg,
    table, EpisodeConfig, Method, CLUTTER_METHODS,
};
use codegraph_sim::{DistractorKind, TaskFamily, TaskKind, TaskSelection, MAX_IDENTICAL};
use std::fmt::Write as _;

pub(crate) fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let out = &args.out;
    let logs = out.join("logs");
    super::ensure_writable_dir(&logs)?;
    let base = super::eval::world_base(&args.world, args.clutter)?;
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
    // Table 3: the same seeds at other clutter levels, masked (codegraph) vs raw (no-mask).
    let mut cells = clutter_cells(&results, args.clutter, base.sim.distractors);
    let others: Vec<usize> = args
        .clutter_levels
        .iter()
        .copied()
        .filter(|l| *l != args.clutter)
        .collect();
    // ... and at one level, one kind of distractor at a time.
    let kinds: Vec<DistractorKind> = if args.kinds_level > 0 && base.sim.distractors.is_none() {
        DistractorKind::ALL.to_vec()
    } else {
        Vec::new()
    };
    let mut sweep = configs_at(&base, &others, args.episodes);
    // Identical copies of task objects are capped (`MAX_IDENTICAL`): their column is at that.
    let kind_level = |kind: DistractorKind| match kind {
        DistractorKind::Both => args.kinds_level.min(MAX_IDENTICAL),
        _ => args.kinds_level,
    };
    for kind in &kinds {
        let mut only = base.clone();
        only.sim.distractors = Some(*kind);
        sweep.extend(configs_at(&only, &[kind_level(*kind)], args.episodes));
    }
    if !sweep.is_empty() {
        let swept = run_with_progress(&sweep, args.threads, None)?;
        for l in &others {
            cells.extend(clutter_cells(&swept, *l, base.sim.distractors));
        }
        for kind in &kinds {
            cells.extend(clutter_cells(&swept, kind_level(*kind), Some(*kind)));
        }
    }
    let table3 = clutter_markdown(&cells);
    let conditions = base.conditions(args.episodes, 0);
    let table2 = codegraph_eval::latency_markdown(&results);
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
        "\n{conditions}\n\n## Table 2: planning latency per step\n\n{table2}\n## Table 3: success by clutter level\n\nThe clutter-free cue (codegraph) against raw images (no-mask), same seeds and layouts at every level; the last columns bring one kind of distractor at a time: *colour* (a task object's colour, another class: a red bowl, a disc in a plate's colour), *class* (its class, another colour), *both* (a second red cube off the plates, a second black and a second blue cup on the table, at most two per scene: only relations tell them apart; place-and-stack gets colour distractors instead, since a second loose red cube would make its instruction ambiguous).\n\n{table3}\nMethods: **codegraph** (persistent semantic graph, task memory, clutter-free masked images, subtask language); **markovian** (the same perception, planner code and executor, but the graph is rebuilt from the latest observation and task memory is dropped every step); **history** (markovian, but the planner also sees the last 4 rebuilt graphs, 1 s apart: the paper's multi-frame baseline); **no-mask** (codegraph, but the executor sees the raw images). Episode logs are in `logs/` (`codegraph replay LOG` reproduces one).\n{pictures}"
    );
    let settings = serde_json::json!({"episodes": args.episodes, "clutter": args.clutter, "ideal": args.world.ideal, "sim": base.sim, "noise": base.noise, "conditions": conditions, "table3": cells});
    write_report(
        out,
        "CodeGraph demo: the paper's Table 1 in simulation",
        &rows,
        &notes,
        &settings,
    )?;
    print!("{}", codegraph_eval::markdown(&rows));
    print!("\nTable 2, planning latency per step:\n\n{table2}");
    if !cells.is_empty() {
        print!("\nTable 3, success by clutter level and distractor kind (codegraph vs no-mask):\n\n{table3}");
    }
    println!("\n{conditions}");
    eprintln!(
        "wrote {}/report.md, report.json, success_by_method.svg, contact sheets and logs/",
        out.display()
    );
    Ok(())
}

/// Table 3's runs: every task x codegraph and no-mask at each of `levels`, seeds 0...
fn configs_at(base: &EpisodeConfig, levels: &[usize], episodes: usize) -> Vec<EpisodeConfig> {
    levels
        .iter()
        .flat_map(|&clutter| {
            let mut level = base.clone();
            level.sim.clutter = clutter;
            configs(&[TaskSelection::All], &CLUTTER_METHODS, episodes, 0, &level)
        })
        .collect()
}
