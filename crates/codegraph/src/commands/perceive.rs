//! `codegraph perceive`: G_0 from real photos (segment, embed, pick the relevant objects).

use super::perception::{check_onnx_args, load_segmenter};
use crate::cli::PerceiveArgs;
use anyhow::{bail, Context};
use codegraph_core::{
    decode_image_rgb, GraphTracker, ImageRef, Observation, RelevanceFilter, TrackerConfig, ViewId,
};
use codegraph_perception::{
    apply_selection, mark_ids, InstructionRelevance, MarkedView, Relevance, SegmentInput,
    Segmenter, VlmRelevance,
};
use codegraph_planner::HttpChat;
use std::path::PathBuf;
use std::time::Instant;

struct View {
    id: ViewId,
    path: PathBuf,
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

fn read_views(specs: &[String]) -> anyhow::Result<Vec<View>> {
    let mut views: Vec<View> = Vec::new();
    for spec in specs {
        let (name, path) = spec
            .split_once('=')
            .filter(|(n, p)| !n.trim().is_empty() && !p.is_empty())
            .with_context(|| format!("--image {spec}: expected VIEW=PATH, e.g. front=front.png"))?;
        let name = name.trim();
        // The name becomes part of file names under --out (`som_<view>.png`).
        if !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            bail!("--image {spec}: a view name is letters, digits, `_` and `-` only");
        }
        if views.iter().any(|v| v.id.as_str() == name) {
            bail!("--image {spec}: view `{name}` is given twice");
        }
        let path = PathBuf::from(path);
        let bytes = read_image_file(&path)?;
        let (width, height, rgb) = decode_image_rgb(&bytes, MAX_IMAGE_SIDE_PX)
            .with_context(|| format!("{}: not a PNG or JPEG CodeGraph can read", path.display()))?;
        views.push(View {
            id: ViewId::new(name),
            path,
            width,
            height,
            rgb,
        });
    }
    Ok(views)
}

/// Largest image side `perceive` decodes (a 16384 px square peaked at 1.85 GB).
const MAX_IMAGE_SIDE_PX: u32 = 8192;

/// Largest image file `perceive` reads.
const MAX_IMAGE_FILE_BYTES: u64 = 256 << 20;

/// The bytes of a regular file of at most [`MAX_IMAGE_FILE_BYTES`] (not a device or a FIFO,
/// whose reading would never end).
fn read_image_file(path: &std::path::Path) -> anyhow::Result<Vec<u8>> {
    use std::io::Read;
    let meta =
        std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
    if !meta.is_file() {
        bail!("{}: not a regular file", path.display());
    }
    if meta.len() > MAX_IMAGE_FILE_BYTES {
        bail!(
            "{}: {} bytes, more than the {MAX_IMAGE_FILE_BYTES} an image may have",
            path.display(),
            meta.len()
        );
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_IMAGE_FILE_BYTES + 1).read_to_end(&mut bytes))
        .with_context(|| format!("cannot read {}", path.display()))?;
    if bytes.len() as u64 > MAX_IMAGE_FILE_BYTES {
        bail!("{}: grew past {MAX_IMAGE_FILE_BYTES} bytes", path.display());
    }
    Ok(bytes)
}

pub(crate) fn run(args: &PerceiveArgs) -> anyhow::Result<()> {
    check_onnx_args(&args.onnx)?;
    let views = read_views(&args.images)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut segmenter = load_segmenter(
        &args.model,
        args.labels.as_deref(),
        args.embedder.as_deref(),
        &args.onnx,
    )?;
    let images: Vec<ImageRef<'_>> = views
        .iter()
        .map(|v| ImageRef::new(v.width, v.height, &v.rgb))
        .collect::<Result<_, _>>()?;
    let mut detections = Vec::new();
    let mut timings = Vec::new();
    for (v, image) in views.iter().zip(&images) {
        let started = Instant::now();
        let mut segmented = segmenter
            .segment(&SegmentInput {
                view: &v.id,
                image: *image,
                step: 0,
                given: None,
            })
            .with_context(|| format!("segmenting {}", v.path.display()))?;
        segmented.detections.geometry.wrist = v.id.is_wrist();
        let t = segmenter.timings();
        timings.push(serde_json::json!({
            "view": v.id.as_str(),
            "preprocess_ms": t.preprocess.as_secs_f64() * 1e3,
            "run_ms": t.run.as_secs_f64() * 1e3,
            "postprocess_ms": t.postprocess.as_secs_f64() * 1e3,
            "total_ms": started.elapsed().as_secs_f64() * 1e3,
        }));
        detections.push(segmented.detections);
    }
    // Set-of-Mark images: what the VLM sees (written with or without one).
    let ids = mark_ids(&detections);
    let mut marked = Vec::new();
    for ((v, image), (dets, ids)) in views.iter().zip(&images).zip(detections.iter().zip(&ids)) {
        let view = MarkedView::draw(dets, ids, *image)?;
        let path = args.out.join(format!("som_{}.png", v.id.as_str()));
        std::fs::write(&path, &view.png)
            .with_context(|| format!("cannot write {}", path.display()))?;
        marked.push(view);
    }
    let all = detections.clone();
    let mut observation = Observation {
        views: detections,
        gripper_closed: false,
    };
    let (relevance, picked) = match super::perception::vlm_endpoint(&args.vlm)? {
        Some(endpoint) => {
            let chat = HttpChat::new(endpoint);
            let picked = VlmRelevance::new(&chat, Some(args.vlm.vlm_cache.clone()))
                .select(&args.instruction, &marked)?;
            let rule = apply_selection(&mut observation.views, &ids, &picked);
            (Relevance::Selected(rule), Some(picked))
        }
        None => (
            Relevance::Instruction(
                InstructionRelevance::new(&args.instruction)
                    .distinguishing(segmenter.labels().iter().map(String::as_str)),
            ),
            None,
        ),
    };
    let tracker = GraphTracker::init(
        &args.instruction,
        views.iter().map(|v| v.id.clone()).collect(),
        &observation,
        &relevance,
        TrackerConfig::default(),
    )?;
    let graph = tracker.graph();
    let graph_path = args.out.join("graph.json");
    std::fs::write(&graph_path, graph.to_json_pretty()?)
        .with_context(|| format!("cannot write {}", graph_path.display()))?;

    // Everything the segmenter found, relevant or not.
    let picked_ids: Option<std::collections::BTreeSet<u32>> =
        picked.as_ref().map(|p| p.iter().map(|o| o.id).collect());
    let views_json: Vec<serde_json::Value> = all
        .iter()
        .zip(&ids)
        .zip(&views)
        .map(|((dets, ids), v)| {
            let objects: Vec<serde_json::Value> = dets
                .detections
                .iter()
                .zip(ids)
                .map(|(d, &id)| {
                    let relevant = match &picked_ids {
                        Some(p) => p.contains(&id),
                        None => relevance.is_relevant(d),
                    };
                    let rle = d.mask.to_coco_rle();
                    let b = d
                        .mask
                        .bbox()
                        .unwrap_or(codegraph_core::PixelBox::new(0, 0, 0, 0));
                    serde_json::json!({
                        "mark": id,
                        "label": d.label,
                        "score": d.score,
                        "attributes": d.attributes,
                        "bbox_xywh": [b.x0, b.y0, b.x1 - b.x0, b.y1 - b.y0],
                        "area": d.mask.area(),
                        "segmentation": {"size": rle.size, "counts": rle.counts},
                        "relevant": relevant,
                    })
                })
                .collect();
            serde_json::json!({
                "view": v.id.as_str(),
                "image": v.path.display().to_string(),
                "width": v.width,
                "height": v.height,
                "objects": objects,
            })
        })
        .collect();
    let doc = serde_json::json!({
        "schema": "codegraph.detections/v1",
        "instruction": args.instruction,
        "model": args.model.display().to_string(),
        "labels": segmenter.labels().len(),
        "layout": segmenter.layout().map(|l| format!("{l:?}")),
        "relevance": if picked.is_some() { "vlm" } else { "instruction" },
        "views": views_json,
        "timings": timings,
    });
    let det_path = args.out.join("detections.json");
    std::fs::write(&det_path, serde_json::to_string_pretty(&doc)?)
        .with_context(|| format!("cannot write {}", det_path.display()))?;

    if args.json {
        let nodes: Vec<serde_json::Value> = graph
            .nodes()
            .iter()
            .map(|n| serde_json::json!({"id": n.id.as_str(), "class": n.class, "attributes": n.attributes}))
            .collect();
        let edges: Vec<String> = graph.edges().iter().map(ToString::to_string).collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "out": args.out.display().to_string(),
                "detections": all.iter().map(|v| v.detections.len()).sum::<usize>(),
                "nodes": nodes,
                "edges": edges,
                "timings": doc["timings"],
            }))?
        );
        return Ok(());
    }
    for (v, dets) in views.iter().zip(&all) {
        let labels: Vec<String> = dets
            .detections
            .iter()
            .map(|d| format!("{} {:.2}", d.label, d.score))
            .collect();
        println!(
            "{}: {} detections ({})",
            v.id.as_str(),
            labels.len(),
            labels.join(", ")
        );
    }
    println!("G_0: {} relevant objects", graph.nodes().len());
    for n in graph.nodes() {
        let attrs: Vec<String> = n
            .attributes
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        println!("  {} ({}) {}", n.id.as_str(), n.class, attrs.join(" "));
    }
    for e in graph.edges() {
        println!("  {e}");
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
