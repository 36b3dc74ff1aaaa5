//! Loading the perception models from command-line flags (shared by `perceive` and `serve`).

use crate::cli::{OnnxArgs, VlmArgs};
use anyhow::Context;
use codegraph_perception::{EmbedderConfig, OnnxEmbedder, OnnxOptions, YoloConfig, YoloSegmenter};
use std::path::Path;

fn onnx_options(args: &OnnxArgs) -> OnnxOptions {
    let defaults = OnnxOptions::default();
    OnnxOptions {
        provider: args.ort_provider,
        intra_threads: args.ort_threads.map_or(defaults.intra_threads, usize::from),
        ..defaults
    }
}

/// Largest model input side `--input-size` may ask for: YOLO-seg models are trained at 640;
/// 8192x8192 ran for minutes at 5.9 GB.
const MAX_INPUT_SIDE_PX: u32 = 2048;

/// `WxH` -> `(W, H)`, each side in `32..=MAX_INPUT_SIDE_PX`.
fn parse_size(text: &str) -> anyhow::Result<(u32, u32)> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .with_context(|| format!("--input-size {text}: expected WxH, e.g. 640x480"))?;
    let side = |s: &str| -> anyhow::Result<u32> {
        let n: u32 = s
            .trim()
            .parse()
            .with_context(|| format!("--input-size {text}"))?;
        if !(32..=MAX_INPUT_SIDE_PX).contains(&n) {
            anyhow::bail!("--input-size {text}: each side must be 32 to {MAX_INPUT_SIDE_PX} px");
        }
        Ok(n)
    };
    Ok((side(w)?, side(h)?))
}

/// Checks the segmenter's flags before anything is read or loaded.
pub(crate) fn check_onnx_args(args: &OnnxArgs) -> anyhow::Result<()> {
    if !(args.conf.is_finite() && (0.0..=1.0).contains(&args.conf)) {
        anyhow::bail!("--conf {}: a confidence between 0 and 1", args.conf);
    }
    if let Some(size) = &args.input_size {
        parse_size(size)?;
    }
    Ok(())
}

/// The YOLO-seg segmenter of `model` (with `labels` and `embedder` if given).
pub(crate) fn load_segmenter(
    model: &Path,
    labels: Option<&Path>,
    embedder: Option<&Path>,
    args: &OnnxArgs,
) -> anyhow::Result<YoloSegmenter> {
    check_onnx_args(args)?;
    let mut config = YoloConfig::new(model);
    config.labels = labels.map(Path::to_owned);
    config.conf_threshold = args.conf;
    config.input_wh = args.input_size.as_deref().map(parse_size).transpose()?;
    config.onnx = onnx_options(args);
    let mut segmenter = YoloSegmenter::load(config)?;
    if let Some(path) = embedder {
        let mut config = match args.embedder_preset.as_str() {
            "efficientnet-lite0" => EmbedderConfig::efficientnet_lite0(path),
            _ => EmbedderConfig::clip(path),
        };
        if let Some(output) = &args.embedder_output {
            config.output = Some(output.clone());
        }
        config.onnx = onnx_options(args);
        segmenter = segmenter.with_embedder(OnnxEmbedder::load(config)?);
    }
    Ok(segmenter)
}

/// The VLM endpoint of `--vlm-base-url`, if given.
pub(crate) fn vlm_endpoint(args: &VlmArgs) -> anyhow::Result<Option<codegraph_planner::Endpoint>> {
    args.vlm_base_url
        .as_ref()
        .map(|url| {
            codegraph_planner::Endpoint::configure_for(
                "--vlm-base-url",
                Some(url.clone()),
                args.vlm_model.clone(),
            )
        })
        .transpose()
        .map_err(Into::into)
}

/// The segmenter of `--seg-model` (serve, relabel), if given.
pub(crate) fn seg_model_segmenter(
    seg: &crate::cli::SegModelArgs,
    onnx: &OnnxArgs,
) -> anyhow::Result<Option<YoloSegmenter>> {
    seg.seg_model
        .as_deref()
        .map(|model| {
            load_segmenter(
                model,
                seg.seg_labels.as_deref(),
                seg.embedder.as_deref(),
                onnx,
            )
            .context("--seg-model")
        })
        .transpose()
}

/// How many --seg-model sessions serve loads: `--seg-sessions`, else the machine's cores
/// divided by the threads per run (`--ort-threads`, default all cores), at least
/// `--parallel-views` (a request leases that many at once).
pub(crate) fn serve_sessions(
    sessions: Option<u16>,
    parallel_views: u16,
    ort_threads: Option<u16>,
) -> usize {
    let cores = OnnxOptions::default().intra_threads.max(1);
    let threads = ort_threads.map_or(cores, usize::from).max(1);
    sessions.map_or_else(
        || (cores / threads).max(usize::from(parallel_views)).max(1),
        usize::from,
    )
}

/// A planner file read and compiled now, so a broken one fails before any work starts.
pub(crate) fn compiled_planner_file(path: &Path) -> anyhow::Result<codegraph_serve::PlannerSource> {
    let (name, source) = super::read_planner(path)?;
    codegraph_planner::Planner::compile(
        &source,
        &name,
        codegraph_planner::PlannerLimits::default(),
    )
    .with_context(|| format!("the planner {} does not compile", path.display()))?;
    Ok(codegraph_serve::PlannerSource::File(name, source))
}
