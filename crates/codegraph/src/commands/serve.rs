//! `codegraph serve`: the CodeGraph proxy in front of a real VLA server.

use crate::cli::ServeArgs;
use anyhow::Context;
use codegraph_planner::Endpoint;
use codegraph_policy::{ClientConfig, Proxy, Server, ServerConfig, Transform};
use codegraph_serve::{
    CodeGraphServe, PlannerSource, ServeConfig, ServePerception, StateDirConfig, ViewKeys,
    VlmSettings, ENTRY_KEY,
};
use std::sync::Arc;
use std::time::Duration;

/// A `RelationConfig` from a JSON file (absent fields default), validated.
pub(crate) fn read_relations(
    path: &std::path::Path,
) -> anyhow::Result<codegraph_core::RelationConfig> {
    let text = std::fs::read_to_string(path)?;
    let config: codegraph_core::RelationConfig = serde_json::from_str(&text)?;
    config.validate()?;
    Ok(config)
}

fn mib(n: u64) -> usize {
    usize::try_from(n.saturating_mul(1 << 20)).unwrap_or(usize::MAX)
}

pub(crate) fn run(args: &ServeArgs) -> anyhow::Result<()> {
    // An empty key is a mistake (`--api-key "$KEY"` with KEY unset), never "no key": running
    // open by accident would let anyone who reaches the port drive the robot.
    for (flag, env, key) in [
        ("--api-key", crate::env::API_KEY, &args.api_key),
        (
            "--upstream-api-key",
            crate::env::UPSTREAM_API_KEY,
            &args.upstream_api_key,
        ),
    ] {
        if key.as_deref().is_some_and(|k| k.trim().is_empty()) {
            anyhow::bail!(
                "{flag} is empty (from the command line or {env}): give the key, or leave it out to run without one"
            );
        }
    }
    if !args.upstream.starts_with("ws://") {
        anyhow::bail!(
            "--upstream must be a ws:// URL of an openpi policy server, got `{}`",
            args.upstream
        );
    }
    let planner = match &args.planner {
        None if args.reference_planners => codegraph_eval::reference_planners(),
        Some(path) => super::perception::compiled_planner_file(path)?,
        None => PlannerSource::Synthesize {
            endpoint: Endpoint::configure(args.base_url.clone(), args.model.clone()).context(
                "no --planner given, so planners are synthesized, which needs an LLM endpoint",
            )?,
            cache_dir: Some(args.cache.clone()),
        },
    };
    let worker = if args.in_process {
        None
    } else {
        Some(super::worker_command()?)
    };
    let mut config = ServeConfig::new(planner, worker);
    config.keys = args.views.as_deref().map(ViewKeys::parse).transpose()?;
    config.keep_robot_visible = !args.hide_robot;
    if let Some(path) = &args.relations {
        config.tracker.relations =
            read_relations(path).with_context(|| format!("--relations {}", path.display()))?;
    }
    if let Some(dir) = &args.log_dir {
        super::ensure_writable_dir(dir).context("--log-dir")?;
    }
    config.log_dir.clone_from(&args.log_dir);
    let mut perception = ServePerception::default();
    if let Some(model) = &args.seg.seg_model {
        let sessions = super::perception::serve_sessions(
            args.seg_sessions,
            args.parallel_views,
            args.onnx.ort_threads,
        );
        let mut segmenters: Vec<Box<dyn codegraph_perception::Segmenter>> = Vec::new();
        for _ in 0..sessions {
            let Some(segmenter) = super::perception::seg_model_segmenter(&args.seg, &args.onnx)?
            else {
                break;
            };
            if segmenters.is_empty() {
                tracing::info!(
                    "segmenting requests without codegraph/segmentation with {} ({} classes; \
                     {sessions} sessions, {} views of a request at once)",
                    model.display(),
                    segmenter.labels().len(),
                    args.parallel_views
                );
            }
            segmenters.push(Box::new(segmenter.on_demand_appearance()));
        }
        perception = perception
            .with_segmenters(segmenters)
            .with_parallel_views(usize::from(args.parallel_views));
    }
    if let Some(endpoint) = super::perception::vlm_endpoint(&args.vlm)? {
        perception = perception.with_vlm(VlmSettings {
            endpoint,
            cache_dir: Some(args.vlm.vlm_cache.clone()),
        });
    }
    config.perception = Arc::new(perception);
    let mut serve = CodeGraphServe::new(config);
    if let Some(dir) = &args.state_dir {
        super::ensure_writable_dir(dir).context("--state-dir")?;
        serve = serve
            .with_state_dir(StateDirConfig {
                dir: dir.clone(),
                ttl: Duration::from_secs(args.state_ttl_secs),
                max_bytes: args.state_max_mb.saturating_mul(1 << 20),
            })
            .context("--state-dir")?;
    }
    let client = ClientConfig {
        connect_attempts: 3,
        backoff_ms: 250,
        infer_timeout: Duration::from_secs(args.upstream_timeout_secs),
        connect_timeout: Duration::from_secs(args.upstream_connect_timeout_secs),
        api_key: args.upstream_api_key.clone(),
        ..ClientConfig::default()
    };
    let api_key = args.api_key.clone();
    let proxy = Proxy::new(
        &args.upstream,
        client,
        ENTRY_KEY,
        Box::new(move || Box::new(serve.transform()) as Box<dyn Transform>),
    );
    let server = Server::bind(
        &args.listen,
        Arc::new(proxy),
        ServerConfig {
            max_clients: args.max_clients,
            api_key: api_key.clone(),
            idle_timeout: (args.idle_timeout_secs > 0)
                .then(|| Duration::from_secs(args.idle_timeout_secs)),
            handshake_timeout: Duration::from_secs(args.handshake_timeout_secs),
            max_connections_per_address: usize::try_from(args.max_connections_per_address)
                .unwrap_or(usize::MAX),
            max_inflight_bytes: mib(args.max_inflight_mb),
            limits: codegraph_policy::CodecLimits {
                max_bytes: mib(args.max_frame_mb),
                ..codegraph_policy::CodecLimits::default()
            },
            ..ServerConfig::default()
        },
    )
    .with_context(|| format!("cannot listen on {}", args.listen))?;
    let addr = server.local_addr()?;
    if api_key.is_none() && !addr.ip().is_loopback() {
        eprintln!(
            "codegraph serve: warning: listening on {addr} without --api-key: anyone who can reach this address can drive the robot's policy"
        );
    }
    eprintln!(
        "codegraph serve: listening on ws://{addr} (GET /healthz){}, forwarding to {}",
        if api_key.is_some() {
            ", clients need the API key"
        } else {
            ""
        },
        args.upstream
    );
    server.run();
    Ok(())
}
