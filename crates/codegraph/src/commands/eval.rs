//! `codegraph eval` and `codegraph replay`.

use crate::cli::{EvalArgs, ReplayArgs};
use anyhow::{bail, Context};
use codegraph_policy::{ClientConfig, PolicyClient};
use codegraph_runtime::{
    markdown, run_many, table, EpisodeConfig, EpisodeResult, ExecutorSpec, Method, Row,
    SegmentationNoise,
};
use codegraph_sim::{SimConfig, TaskKind};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

/// The tasks a `--task` value names (swap-cups covers both variants).
pub(crate) fn tasks(name: &str) -> anyhow::Result<Vec<&'static str>> {
    let all = ["pick-place-twice", "place-and-stack", "swap-cups"];
    if name == "all" {
        return Ok(all.to_vec());
    }
    name.split(',')
        .map(|t| {
            all.iter()
                .copied()
                .find(|a| *a == t.trim())
                .with_context(|| {
                    format!(
                        "unknown task `{t}` (pick-place-twice, place-and-stack, swap-cups, all)"
                    )
                })
        })
        .collect()
}

pub(crate) fn methods(name: &str) -> anyhow::Result<Vec<Method>> {
    if name == "all" {
        return Ok(Method::ALL.to_vec());
    }
    name.split(',')
        .map(|m| Method::parse(m.trim()).map_err(Into::into))
        .collect()
}

/// Episode configs: per task and method, `episodes` seeds; swap-cups alternates its variants.
pub(crate) fn configs(
    tasks: &[&str],
    methods: &[Method],
    episodes: usize,
    seed: u64,
    base: &EpisodeConfig,
) -> Vec<EpisodeConfig> {
    let mut out = Vec::new();
    for task in tasks {
        for &method in methods {
            for k in 0..episodes {
                let kind = match *task {
                    "pick-place-twice" => TaskKind::PickPlaceTwice,
                    "place-and-stack" => TaskKind::PlaceAndStack,
                    _ if k % 2 == 0 => TaskKind::SwapCupsBlackFirst,
                    _ => TaskKind::SwapCupsBlueFirst,
                };
                out.push(EpisodeConfig {
                    task: kind,
                    seed: seed + k as u64,
                    method,
                    ..base.clone()
                });
            }
        }
    }
    out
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
    let results = run_many(configs, threads, log_dir, &|r| {
        bar.set_message(format!(
            "last: {} {} {}",
            r.config.task.name(),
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
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let tasks = tasks(&args.task)?;
    let methods = methods(&args.method)?;
    let mut base = EpisodeConfig::new(TaskKind::PickPlaceTwice, 0, Method::CodeGraph);
    base.sim = SimConfig {
        clutter: args.clutter,
        grasp_failure: args.grasp_failure,
        ..SimConfig::default()
    };
    base.sim.validate()?;
    base.noise = args.noisy.then(SegmentationNoise::default);
    base.max_steps = args.max_steps;
    base.keep_robot_visible = !args.hide_robot;
    base.executor = executor(args)?;
    let configs = configs(&tasks, &methods, args.episodes, args.seed, &base);
    let log_dir = args.out.as_ref().map(|o| o.join("logs"));
    if let Some(dir) = &log_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let results = run_with_progress(&configs, args.threads, log_dir.as_deref())?;
    let rows = table(&results);
    eprintln!("{}", markdown(&rows));
    let settings = serde_json::json!({"episodes": args.episodes, "seed": args.seed, "clutter": args.clutter, "noisy": args.noisy, "grasp_failure": args.grasp_failure, "max_steps": args.max_steps, "hide_robot": args.hide_robot, "executor": base.executor});
    if let Some(out) = &args.out {
        write_report(out, "CodeGraph evaluation", &rows, "", &settings)?;
        eprintln!("wrote {}/report.md, report.json and logs/", out.display());
    }
    if args.json {
        println!(
            "{}",
            serde_json::json!({"settings": settings, "rows": rows})
        );
    }
    Ok(())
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
            if kind == "serve" && (args.method != "codegraph" || args.noisy) {
                bail!("--executor serve runs CodeGraph in the server: use --method codegraph, without --noisy");
            }
            if args.horizon == 0 {
                bail!("--horizon must be at least 1");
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

pub(crate) fn replay(args: &ReplayArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.log)
        .with_context(|| format!("cannot read {}", args.log.display()))?;
    let report = codegraph_runtime::replay(&text, &args.log.display().to_string())?;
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
