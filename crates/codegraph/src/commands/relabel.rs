//! `codegraph relabel` and `codegraph relabel merge`.

use crate::cli::{RelabelArgs, RelabelCommand};
use anyhow::{bail, Context};
use codegraph_planner::Endpoint;
use codegraph_relabel::{merge, relabel, GripperRule, RelabelConfig, Shard};
use codegraph_serve::{PlannerSource, ServeConfig, ServePerception};
use indicatif::{ProgressBar, ProgressStyle};
use std::sync::Arc;

pub(crate) fn run(args: &RelabelArgs) -> anyhow::Result<()> {
    if let Some(RelabelCommand::Merge(m)) = &args.command {
        let info = merge(&m.out, &m.shards)?;
        eprintln!(
            "merged {} shards into {}: {} episodes, {} frames, {} tasks",
            m.shards.len(),
            m.out.display(),
            info.total_episodes,
            info.total_frames,
            info.total_tasks
        );
        return Ok(());
    }
    let (Some(dataset), Some(out)) = (&args.dataset, &args.out) else {
        bail!("relabel needs --dataset IN and --out OUT (or: relabel merge OUT SHARD...)");
    };
    if args.force && out.join(codegraph_lerobot::PROGRESS_DIR).is_dir() {
        std::fs::remove_dir_all(out)
            .with_context(|| format!("--force: cannot delete {}", out.display()))?;
    }
    let planner = match (&args.planner, &args.base_url) {
        (Some(path), _) => super::perception::compiled_planner_file(path)?,
        (None, Some(_)) => PlannerSource::Synthesize {
            endpoint: Endpoint::configure(args.base_url.clone(), args.model.clone())?,
            cache_dir: Some(args.cache.clone()),
        },
        (None, None) => codegraph_eval::reference_planners(),
    };
    let worker = if args.in_process {
        None
    } else {
        Some(super::worker_command()?)
    };
    let mut config = ServeConfig::new(planner, worker);
    let mut perception = ServePerception::default();
    let input = codegraph_lerobot::Dataset::open(dataset)?;
    let mut segmentation_key = args.segmentation_key.clone();
    if let Some(segmenter) = super::perception::seg_model_segmenter(&args.seg, &args.onnx)? {
        perception = perception.with_segmenter(Box::new(segmenter));
    } else if segmentation_key.is_none() {
        // The segmentation the dataset carries (`sim record --with-ids`), if it is unambiguous.
        let Some(found) = codegraph_relabel::carried_segmentation(&input.info.features) else {
            bail!("relabel needs a segmentation: this dataset carries none (features KEY.objects and KEY.<camera>); pass --segmentation-key KEY or --seg-model ONNX");
        };
        eprintln!("segmentation: the dataset's own ids, {found}.<camera> and {found}.objects (--segmentation-key {found})");
        segmentation_key = Some(found);
    }
    config.perception = Arc::new(perception);
    let gripper = match (args.gripper_index, input.info.robot_type.as_deref()) {
        (Some(index), _) => GripperRule::AtLeast {
            index,
            threshold: 0.5,
        },
        (None, Some(codegraph_eval::SIM_ROBOT_TYPE)) => GripperRule::Grasping {
            closed: 7,
            width: 6,
            min_width: codegraph_sim::Proprio::GRASPED_MIN_WIDTH_M,
        },
        (None, _) => GripperRule::Unknown,
    };
    let shard = Shard {
        index: args.shard_index,
        count: args.num_shards,
    };
    let episodes = codegraph_relabel::shard_range(input.episodes.len(), shard).len();
    let relabel_config = RelabelConfig {
        input: dataset.clone(),
        output: out.clone(),
        serve: config,
        cameras: args.cameras.clone(),
        segmentation_key,
        horizon: args.horizon,
        shard,
        gripper,
        interrupted: interrupt_flag()?,
    };
    let bar = ProgressBar::new(episodes as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} episodes {msg} [{elapsed_precise}, eta {eta}]",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let fps = f64::from(input.info.fps);
    let report = relabel(&relabel_config, &mut |p| {
        bar.set_position(p.episodes_done as u64);
        let rate = p.frames as f64 / p.elapsed_s.max(1e-9);
        bar.set_message(format!("{rate:.0} frames/s ({:.1}x real time)", rate / fps));
    })?;
    bar.finish_and_clear();
    let rate = report.frames as f64 / report.elapsed_s.max(1e-9);
    eprintln!(
        "relabelled {} episodes ({} already done) into {}: {} frames at {rate:.0} frames/s ({:.1}x the dataset's {fps} fps), {} distinct subtasks",
        report.written,
        report.skipped,
        out.display(),
        report.frames,
        rate / fps,
        report.tasks
    );
    Ok(())
}

/// A flag SIGINT and SIGTERM set, so relabel stops between frames and its ffmpeg children
/// die with it (a signal's default action would end the process without running the
/// destructors that kill them). A second signal ends the process at once.
fn interrupt_flag() -> anyhow::Result<Arc<std::sync::atomic::AtomicBool>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = Arc::new(std::sync::atomic::AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(signal, 1, Arc::clone(&flag))
            .context("cannot handle signals")?;
        signal_hook::flag::register(signal, Arc::clone(&flag)).context("cannot handle signals")?;
    }
    Ok(flag)
}
