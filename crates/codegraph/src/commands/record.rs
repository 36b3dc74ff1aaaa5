//! `codegraph sim record`: closed-loop demonstrations as a LeRobot dataset.

use crate::cli::SimRecordArgs;
use crate::commands::eval::world_base;
use anyhow::{bail, Context};
use codegraph_eval::{record_episode, run_episode, sim_dataset_info, Method};
use codegraph_lerobot::{CodebaseVersion, DatasetWriter};
use indicatif::{ProgressBar, ProgressStyle};

pub(crate) fn run(args: &SimRecordArgs) -> anyhow::Result<()> {
    let version = CodebaseVersion::parse(&args.format)
        .with_context(|| format!("--format {}: use lerobot-v2.1 or lerobot-v3.0", args.format))?;
    let mut base = world_base(&args.world, args.clutter)?;
    base.method = Method::CodeGraph;
    let info = sim_dataset_info(
        version,
        base.sim.width as usize,
        base.sim.height as usize,
        args.with_ids,
    );
    let mut writer = DatasetWriter::create(&args.out, info)?;
    let already = writer.records().count();
    let max_attempts = args.max_attempts.unwrap_or(3 * args.episodes.max(1));
    let kinds = args.task.kinds();
    let bar = ProgressBar::new(args.episodes as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} episodes {msg} [{elapsed_precise}, eta {eta}]",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(already.min(args.episodes) as u64);
    let (mut recorded, mut failed, mut frames) = (0usize, 0usize, 0u64);
    let started = std::time::Instant::now();
    for attempt in 0..max_attempts {
        if recorded == args.episodes {
            break;
        }
        let mut config = base.clone();
        config.task = kinds[attempt % kinds.len()];
        config.seed = args.seed + attempt as u64;
        let index = recorded as u64;
        let success = if writer.is_done(index) {
            // Resuming: re-run without recording to know which seeds failed before.
            run_episode(&config, None, None)?.success
        } else {
            let result = record_episode(&config, &mut writer, index, args.with_ids)?;
            if result.success {
                frames += writer.records().last().map_or(0, |r| r.length);
            }
            result.success
        };
        if success {
            recorded += 1;
            bar.set_position(recorded as u64);
        } else {
            failed += 1;
        }
        let fps = frames as f64 / started.elapsed().as_secs_f64().max(1e-9);
        bar.set_message(format!("({failed} failed, {fps:.0} frames/s)"));
    }
    bar.finish_and_clear();
    let info = writer.finish()?;
    eprintln!(
        "recorded {recorded} episodes ({} frames, {} tasks) to {} as LeRobot {version}; {failed} failed attempts not kept",
        info.total_frames,
        info.total_tasks,
        args.out.display()
    );
    if recorded < args.episodes {
        bail!(
            "only {recorded} of {} episodes succeeded in {max_attempts} attempts (raise --max-attempts)",
            args.episodes
        );
    }
    Ok(())
}
