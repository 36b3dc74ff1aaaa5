//! `codegraph eval` and `codegraph replay`.

use crate::cli::{EvalArgs, ReplayArgs, WorldArgs};
use anyhow::{bail, Context};
use codegraph_eval::{
    assign_planners, configs, markdown, run_many_with, synthesize_planners, table, EpisodeConfig,
    EpisodeResult, ExecutorSpec, Method, PlannerOverride, Row, SynthSettings, SynthesizedPlanner,
};
use codegraph_planner::{Endpoint, HttpChat};
use codegraph_policy::{ClientConfig, PolicyClient};
use codegraph_sim::TaskKind;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

pub(crate) fn methods(name: &str, with_vlm: bool) -> anyhow::Result<Vec<Method>> {
    if name == "all" {
        let mut all = Method::ALL.to_vec();
        if with_vlm {
            all.push(Method::VlmLoop);
        }
        return Ok(all);
    }
    name.split(',')
        .map(|m| Method::parse(m.trim()).map_err(Into::into))
        .collect()
}

/// Gives the episodes the planners `--planner` names, then (`--synth`) synthesizes one per
/// task instruction for the rest; returns what was synthesized.
fn choose_planners(
    args: &EvalArgs,
    configs: &mut [EpisodeConfig],
) -> anyhow::Result<Vec<SynthesizedPlanner>> {
    let overrides = args
        .planners
        .planner
        .iter()
        .map(|p| PlannerOverride::parse(p, &args.task))
        .collect::<Result<Vec<_>, _>>()?;
    assign_planners(configs, &overrides)?;
    if !args.planners.synth {
        return Ok(Vec::new());
    }
    if args.base_url.is_none() && std::env::var_os(codegraph_planner::BASE_URL_ENV).is_none() {
        bail!("--synth writes planners with an LLM: pass --base-url URL (an OpenAI-compatible endpoint, e.g. http://localhost:8000/v1) and --model NAME");
    }
    let endpoint = Endpoint::configure(args.base_url.clone(), Some(args.model.clone()))?;
    let settings = SynthSettings {
        max_rounds: args.planners.synth_rounds,
        trials: 12,
        cache_dir: args.planners.synth_cache.clone(),
        worker: Some(super::worker_command()?),
    };
    let chat = HttpChat::new(endpoint);
    let done = synthesize_planners(configs, &chat, &settings, &|kind| {
        eprintln!(
            "synthesizing the {} planner with {} (up to {} rounds)",
            kind.name(),
            args.model,
            args.planners.synth_rounds
        );
    })?;
    for s in &done {
        let how = if s.rounds == 0 {
            "from the cache".to_owned()
        } else {
            format!("in {} round(s)", s.rounds)
        };
        eprintln!(
            "{}: {} ({how}, from G_0 of seed {})",
            s.task.name(),
            s.planner,
            s.g0_seed
        );
    }
    Ok(done)
}

/// Runs episodes with a progress bar on stderr.
pub(crate) fn run_with_progress(
    configs: &[EpisodeConfig],
    threads: usize,
    log_dir: Option<&Path>,
) -> anyhow::Result<Vec<EpisodeResult>> {
    let bar = ProgressBar::new(configs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} episodes, {elapsed} elapsed, eta {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // A planner a config names (a user's file, a synthesized one) is untrusted: the sandbox.
    let worker = configs
        .iter()
        .any(|c| c.planner.is_some())
        .then(super::worker_command)
        .transpose()?;
    let results = run_many_with(configs, threads, log_dir, worker.as_ref(), &|r| {
        bar.set_message(format!(
            "last: {} {} {}",
            r.config.task.family().name(),
            r.config.method.name(),
            if r.success { "ok" } else { "failed" }
        ));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    Ok(results)
}

/// Writes report.md and report.json.
pub(crate) fn write_report(
    out: &Path,
    title: &str,
    rows: &[Row],
    extra_md: &str,
    settings: &serde_json::Value,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let md = format!("# {title}\n\n{}\n{extra_md}", markdown(rows));
    std::fs::write(out.join("report.md"), md)
        .with_context(|| format!("cannot write {}/report.md", out.display()))?;
    let json = serde_json::json!({"settings": settings, "rows": rows});
    std::fs::write(
        out.join("report.json"),
        serde_json::to_string_pretty(&json)?,
    )
    .with_context(|| format!("cannot write {}/report.json", out.display()))?;
    Ok(())
}

pub(crate) fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let methods = methods(
        &args.method,
        args.base_url.is_some() && !args.planners.synth,
    )?;
    let mut base = world_base(&args.world, args.clutter)?;
    if methods.contains(&Method::VlmLoop) {
        let Some(base_url) = &args.base_url else {
            bail!("--method vlm-loop asks a VLM every step: pass --base-url URL (an OpenAI-compatible endpoint, e.g. http://localhost:8000/v1) and --model NAME");
        };
        base.vlm = Some(codegraph_eval::VlmLoopSpec {
            base_url: base_url.clone(),
            model: args.model.clone(),
        });
    }
    base.max_steps = args.max_steps;
    base.init_frames = args.start.init_frames;
    base.settle_frames = args.start.settle_frames;
    base.look = !args.start.no_look;
    base.geometry = args.geometry;
    base.truth = args.truth;
    if let Some(path) = &args.tracker_config {
        base.tracker = Some(read_tracker_config(path)?);
    }
    base.keep_robot_visible = !args.hide_robot;
    base.executor = executor(args)?;
    if matches!(base.executor, ExecutorSpec::Serve { .. }) {
        // The server segments what the robot sends: here the simulator's id buffer.
        base.noise = None;
    }
    let mut configs = configs(&args.task, &methods, args.episodes, args.seed, &base);
    let log_dir = args.out.as_ref().map(|o| o.join("logs"));
    if let Some(dir) = &log_dir {
        super::ensure_writable_dir(dir)?;
    }
    let synthesized = choose_planners(args, &mut configs)?;
    let results = run_with_progress(&configs, args.threads, log_dir.as_deref())?;
    let rows = table(&results);
    let conditions = base.conditions(args.episodes, args.seed);
    let table2 = codegraph_eval::latency_markdown(&results);
    let settings = serde_json::json!({"episodes": args.episodes, "seed": args.seed, "clutter": args.clutter, "ideal": args.world.ideal, "distractors": base.sim.distractors, "sim": base.sim, "noise": base.noise, "max_steps": args.max_steps, "init_frames": args.start.init_frames, "settle_frames": args.start.settle_frames, "look": !args.start.no_look, "geometry": args.geometry, "truth": args.truth, "tracker": base.tracker, "hide_robot": args.hide_robot, "executor": base.executor, "conditions": conditions, "synthesized": synthesized});
    if let Some(out) = &args.out {
        write_report(
            out,
            "CodeGraph evaluation",
            &rows,
            &format!("\n{conditions}\n"),
            &settings,
        )?;
        eprintln!("wrote {}/report.md, report.json and logs/", out.display());
    }
    // Results on stdout (the table, or one JSON document with --json); progress on stderr.
    if args.json {
        println!(
            "{}",
            serde_json::json!({"settings": settings, "rows": rows})
        );
    } else {
        print!("{}", markdown(&rows));
        print!("\nTable 2, planning latency per step:\n\n{table2}");
        println!("\n{conditions}");
    }
    Ok(())
}

/// A `--tracker-config` file: a JSON `TrackerConfig` (unknown fields refused), validated.
fn read_tracker_config(path: &Path) -> anyhow::Result<codegraph_core::TrackerConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the tracker config {}", path.display()))?;
    let config: codegraph_core::TrackerConfig = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a tracker config", path.display()))?;
    config
        .validate()
        .with_context(|| format!("the tracker config {}", path.display()))?;
    Ok(config)
}

/// The base episode of `demo` and `eval`: the realistic world (or the ideal one), `clutter`
/// distractors of the kinds asked for.
pub(crate) fn world_base(world: &WorldArgs, clutter: usize) -> anyhow::Result<EpisodeConfig> {
    let mut base = if world.ideal {
        EpisodeConfig::new(TaskKind::PickPlaceTwice, 0, Method::CodeGraph)
    } else {
        EpisodeConfig::realistic(TaskKind::PickPlaceTwice, 0, Method::CodeGraph)
    };
    base.sim.clutter = clutter;
    base.sim.distractors = world.distractors;
    if let Some(p) = world.grasp_failure {
        base.sim.grasp_failure = p;
    }
    base.sim.validate()?;
    Ok(base)
}

/// The executor an `eval` asks for; a remote one is checked to be reachable first.
fn executor(args: &EvalArgs) -> anyhow::Result<ExecutorSpec> {
    match (args.executor.as_str(), &args.upstream) {
        ("scripted", None) => Ok(ExecutorSpec::Scripted),
        ("scripted", Some(_)) => bail!("--upstream needs --executor openpi or serve"),
        ("openpi" | "serve", None) => {
            bail!(
                "--executor {} needs --upstream ws://HOST:PORT",
                args.executor
            )
        }
        (kind @ ("openpi" | "serve"), Some(url)) => {
            if kind == "serve" && args.method != "codegraph" {
                bail!("--executor serve runs CodeGraph in the server: use --method codegraph");
            }
            let config = ClientConfig {
                connect_attempts: 3,
                backoff_ms: 250,
                ..ClientConfig::default()
            };
            let client = PolicyClient::connect(url, config)
                .with_context(|| format!("the openpi server {url} is not reachable"))?;
            eprintln!(
                "executor: openpi server {url} (metadata {:?}), horizon {}",
                client.metadata(),
                args.horizon
            );
            let (upstream, horizon) = (url.clone(), args.horizon);
            if kind == "openpi" {
                return Ok(ExecutorSpec::Openpi { upstream, horizon });
            }
            Ok(ExecutorSpec::Serve { upstream, horizon })
        }
        (other, _) => bail!("unknown executor `{other}` (scripted, openpi, serve)"),
    }
}

/// `replay --key-frames DIR`: per key frame `step<k>_raw.png` and `step<k>_given.png` (the
/// shoulder view, raw and as the executor got it), `step<k>_wrist.png` (the raw wrist view)
/// and `step<k>_graph.json` (the graph then: at the end, the one a failing planner refused),
/// and `contact_sheet.svg` over all of them.
fn write_key_frames(
    dir: &std::path::Path,
    report: &codegraph_eval::ReplayReport,
    frames: &[codegraph_eval::KeyFrame],
) -> anyhow::Result<()> {
    use codegraph_core::{encode_png, PngColour};
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for f in frames {
        let (w, h) = (f.raw.width, f.raw.height);
        let raw = encode_png(w, h, PngColour::Rgb, &f.raw.rgb)?;
        std::fs::write(dir.join(format!("step{:02}_raw.png", f.step)), raw)?;
        if let Some(wrist) = &f.wrist {
            let png = encode_png(wrist.width, wrist.height, PngColour::Rgb, &wrist.rgb)?;
            std::fs::write(dir.join(format!("step{:02}_wrist.png", f.step)), png)?;
        }
        if let Some(given) = &f.given {
            let png = encode_png(w, h, PngColour::Rgb, given)?;
            std::fs::write(dir.join(format!("step{:02}_given.png", f.step)), png)?;
        }
        let graph = serde_json::to_string_pretty(&f.graph.to_json_value()?)?;
        std::fs::write(dir.join(format!("step{:02}_graph.json", f.step)), graph)?;
    }
    let c = &report.config;
    let title = format!("{} {} seed {}", c.task.name(), c.method.name(), c.seed);
    let svg = codegraph_eval::contact_sheet_svg(&title, frames)?;
    std::fs::write(dir.join("contact_sheet.svg"), svg)?;
    println!("wrote {} key frames to {}", frames.len(), dir.display());
    Ok(())
}

pub(crate) fn replay(args: &ReplayArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.log)
        .with_context(|| format!("cannot read {}", args.log.display()))?;
    // A log's planner is as untrusted as any file: it runs in the sandbox worker.
    let mut frames = Vec::new();
    let report = codegraph_eval::replay_with_key_frames(
        &text,
        &args.log.display().to_string(),
        Some(super::worker_command()?),
        args.key_frames.is_some().then_some(&mut frames),
    )?;
    if let Some(dir) = &args.key_frames {
        write_key_frames(dir, &report, &frames)?;
    }
    match report.divergence {
        None => {
            println!(
                "reproduced: {} of {} steps identical ({} {} seed {})",
                report.matching_steps,
                report.logged_steps,
                report.config.task.name(),
                report.config.method.name(),
                report.config.seed
            );
            Ok(())
        }
        Some(d) => bail!(
            "not reproduced after {} identical steps: {d}",
            report.matching_steps
        ),
    }
}
