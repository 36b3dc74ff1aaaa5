//! YOLO-seg and the crop embedder on real models and photos (`../shared/`), on ONNX Runtime.
//! Each test skips with a printed reason where the models, images or runtime are absent.

use codegraph_core::{
    associate_views, decode_png_rgb, AssociationConfig, ImageRef, ViewDetections, ViewId,
};
use codegraph_perception::{
    EmbedderConfig, OnnxEmbedder, SegmentInput, Segmenter, YoloConfig, YoloLayout, YoloSegmenter,
};
use codegraph_test_support::{onnx_runtime, shared_file};

fn image(name: &str) -> Option<(u32, u32, Vec<u8>)> {
    let path = shared_file(&format!("images/{name}"))?;
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Some(decode_png_rgb(&bytes, 8192).unwrap_or_else(|e| panic!("{name}: {e}")))
}

fn yolov5() -> Option<YoloSegmenter> {
    onnx_runtime()?;
    let model = shared_file("models/yolov5s-seg-dyn.onnx")?;
    let mut config = YoloConfig::new(model);
    config.labels = shared_file("models/yolov5s-seg-dyn.names.json");
    Some(YoloSegmenter::load(config).unwrap_or_else(|e| panic!("{e}")))
}

#[test]
#[ignore = "needs ONNX Runtime (ORT_DYLIB_PATH) and ../shared (.ci/run installs both and runs it)"]
fn yolov5_finds_the_cup_in_coffee_png_with_a_plausible_mask() {
    let (Some(mut seg), Some((w, h, rgb))) = (yolov5(), image("coffee.png")) else {
        return;
    };
    let objects = seg
        .detect(ImageRef::new(w, h, &rgb).unwrap_or_else(|e| panic!("{e}")))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(seg.layout(), Some(YoloLayout::V5));
    for o in &objects {
        eprintln!(
            "{} {:.2} {:?} area {}",
            o.label,
            o.score,
            o.box_px,
            o.mask.area()
        );
    }
    let cup = objects
        .iter()
        .find(|o| o.label == "cup")
        .unwrap_or_else(|| panic!("no cup in coffee.png: {objects:?}"));
    assert!(cup.score > 0.5, "cup score {}", cup.score);
    // The cup and saucer fill the middle of the photo: the mask is a solid part of its box.
    let b = cup.box_px;
    let box_area = u64::from(b.x1 - b.x0) * u64::from(b.y1 - b.y0);
    let fill = cup.mask.area() as f64 / box_area as f64;
    assert!(
        (0.4..=0.98).contains(&fill),
        "mask fills {fill:.2} of its box"
    );
    assert!(
        box_area > u64::from(w * h) / 10,
        "a cup this close is big: {b:?}"
    );
    let c = cup.mask.centroid().unwrap_or_else(|| panic!("empty"));
    assert!(c.x > b.x0 as f32 && c.x < b.x1 as f32 && c.y > b.y0 as f32 && c.y < b.y1 as f32);
    let t = seg.timings();
    eprintln!(
        "coffee.png {w}x{h}: pre {:?} run {:?} post {:?}",
        t.preprocess, t.run, t.postprocess
    );
}

/// Runs `bench/yolo_reference.py` (onnxruntime + numpy) on the same image and compares.
fn compare_with_reference(
    seg: &mut YoloSegmenter,
    name: &str,
    layout: &str,
    conf: f32,
    check_masks: bool,
) -> usize {
    let Some((w, h, rgb)) = image(name) else {
        return 0;
    };
    let python = std::env::var("CODEGRAPH_PYTHON").unwrap_or_else(|_| "python3".into());
    let dir = codegraph_test_support::TempDir::new("yolo-ref");
    let raw = dir.join("image.rgb");
    std::fs::write(&raw, &rgb).unwrap_or_else(|e| panic!("{e}"));
    let (iw, ih) = seg.input_size_for((w, h));
    let objects = seg
        .detect(ImageRef::new(w, h, &rgb).unwrap_or_else(|e| panic!("{e}")))
        .unwrap_or_else(|e| panic!("{e}"));
    let model = seg.model_path().to_owned();
    let out = std::process::Command::new(&python)
        .arg(codegraph_test_support::repo().join("bench/yolo_reference.py"))
        .arg(&model)
        .arg(&raw)
        .args([w, h, iw, ih].map(|v| v.to_string()))
        .arg(layout)
        .arg(seg.labels().len().to_string())
        .arg(conf.to_string())
        .arg("0.45")
        .output()
        .unwrap_or_else(|e| panic!("{python}: {e}"));
    assert!(
        out.status.success(),
        "reference failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let reference: Vec<serde_json::Value> =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "{name}: {} ours, {} reference",
        objects.len(),
        reference.len()
    );
    assert_eq!(objects.len(), reference.len(), "same detections");
    for (o, r) in objects.iter().zip(&reference) {
        assert_eq!(
            o.class_index as u64,
            r["class"].as_u64().unwrap_or(u64::MAX)
        );
        let score = r["score"].as_f64().unwrap_or(f64::NAN);
        assert!(
            (f64::from(o.score) - score).abs() < 2e-3,
            "{} vs {score}",
            o.score
        );
        let rb: Vec<f64> = r["box"]
            .as_array()
            .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
            .unwrap_or_default();
        let b = o.box_px;
        for (ours, theirs) in [b.x0, b.y0, b.x1, b.y1].iter().zip(&rb) {
            assert!(
                (f64::from(*ours) - theirs).abs() <= 1.5,
                "box {b:?} vs {rb:?}"
            );
        }
        let bits = <base64::engine::GeneralPurpose as base64::Engine>::decode(
            &base64::engine::general_purpose::STANDARD,
            r["mask"].as_str().unwrap_or_default(),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let theirs = codegraph_core::Mask::from_fn(w, h, |x, y| {
            let i = (y * w + x) as usize;
            bits[i / 8] >> (7 - i % 8) & 1 == 1
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let iou = o.mask.iou(&theirs).unwrap_or(0.0);
        eprintln!(
            "  {} {:.3} mask IoU {iou:.4} ({} vs {} px)",
            o.label,
            o.score,
            o.mask.area(),
            theirs.area()
        );
        if check_masks {
            assert!(
                iou > 0.97 || (o.mask.area() < 200 && iou > 0.8),
                "mask IoU {iou}"
            );
        }
    }
    objects.len()
}

#[test]
#[ignore = "needs CODEGRAPH_PYTHON with numpy and onnxruntime (.ci/run makes one and runs it)"]
fn decode_matches_an_independent_numpy_reference() {
    let Some(mut v5) = yolov5() else { return };
    let mut n = 0;
    for name in ["coffee.png", "astronaut.png", "motorcycle_left_640x480.png"] {
        n += compare_with_reference(&mut v5, name, "v5", 0.25, true);
    }
    assert!(n >= 5, "the real model finds objects in these photos ({n})");
    // The v8 layout. Random weights: class scores stay under 2e-4, hence the threshold, and
    // every mask probability is within 1e-2 of 0.5, so masks are compared for shape only.
    let Some(model) = shared_file("models/yolov8n-seg-random-256x320.onnx") else {
        return;
    };
    let mut config = YoloConfig::new(model);
    config.conf_threshold = 5e-5;
    let mut v8 = YoloSegmenter::load(config).unwrap_or_else(|e| panic!("{e}"));
    let n = compare_with_reference(&mut v8, "motorcycle_left_640x480.png", "v8", 5e-5, false);
    assert_eq!(v8.layout(), Some(YoloLayout::V8));
    assert!(n > 0, "the v8 decode produced nothing to compare");
}

#[test]
#[ignore = "needs ONNX Runtime (ORT_DYLIB_PATH) and ../shared (.ci/run installs both and runs it)"]
fn the_motorcycle_stereo_pair_associates_across_views_by_crop_embedding() {
    let Some(mut seg) = yolov5() else { return };
    let (Some(left), Some(right)) = (
        image("motorcycle_left_640x480.png"),
        image("motorcycle_right_640x480.png"),
    ) else {
        return;
    };
    let Some(model) = shared_file("models/efficientnet-lite0-emb.onnx") else {
        return;
    };
    let embedder = OnnxEmbedder::load(EmbedderConfig::efficientnet_lite0(model))
        .unwrap_or_else(|e| panic!("{e}"));
    let mut seg = {
        seg = seg.with_embedder(embedder);
        seg
    };
    let views: Vec<ViewDetections> = [("left", &left), ("right", &right)]
        .into_iter()
        .map(|(name, (w, h, rgb))| {
            let view = ViewId::new(name);
            let input = SegmentInput {
                view: &view,
                image: ImageRef::new(*w, *h, rgb).unwrap_or_else(|e| panic!("{e}")),
                step: 0,
                given: None,
            };
            seg.segment(&input)
                .unwrap_or_else(|e| panic!("{e}"))
                .detections
        })
        .collect();
    let bike = |v: &ViewDetections| {
        v.detections
            .iter()
            .position(|d| d.label == "motorcycle")
            .unwrap_or_else(|| panic!("no motorcycle in {}", v.view.as_str()))
    };
    let (l, r) = (bike(&views[0]), bike(&views[1]));
    let (a, b) = (
        views[0].detections[l].embedding.clone().unwrap_or_default(),
        views[1].detections[r].embedding.clone().unwrap_or_default(),
    );
    assert_eq!(a.len(), 1280, "EfficientNet-Lite0's pooled features");
    let cosine: f32 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    eprintln!("motorcycle left/right cosine {cosine:.3}");
    assert!(cosine > 0.9, "cosine {cosine}");
    let clusters =
        associate_views(&views, &AssociationConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        clusters
            .iter()
            .any(|c| c.members.get(&0) == Some(&l) && c.members.get(&1) == Some(&r)),
        "the two motorcycles are one object: {clusters:?}"
    );
}

#[test]
#[ignore = "needs ONNX Runtime (ORT_DYLIB_PATH) and ../shared (.ci/run installs both and runs it)"]
fn a_wrong_model_or_input_size_is_a_one_line_error() {
    if onnx_runtime().is_none() {
        return;
    }
    let Some(v8) = shared_file("models/yolov8n-seg-random-256x320.onnx") else {
        return;
    };
    let mut config = YoloConfig::new(&v8);
    config.input_wh = Some((640, 480));
    let e = YoloSegmenter::load(config)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("wrong input size") && e.contains("320x256"),
        "{e}"
    );
    assert!(!e.contains('\n'), "{e}");
    let Some(embedder) = shared_file("models/efficientnet-lite0-emb.onnx") else {
        return;
    };
    let e = YoloSegmenter::load(YoloConfig::new(&embedder))
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("YOLO-seg") || e.contains("two outputs") || e.contains("[1, 3, H, W]"),
        "{e}"
    );
    // A labels file that does not fit the outputs: the layout cannot be told, said at once.
    let dir = codegraph_test_support::TempDir::new("labels");
    let mut config = YoloConfig::new(&v8);
    config.labels = Some(dir.write("labels.txt", "cup\nplate\ncube\n"));
    let mut seg = YoloSegmenter::load(config).unwrap_or_else(|e| panic!("{e}"));
    let rgb = vec![0u8; 320 * 256 * 3];
    let e = seg
        .detect(ImageRef::new(320, 256, &rgb).unwrap_or_else(|e| panic!("{e}")))
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("neither YOLOv5-seg") && e.contains("nc = 3 labels"),
        "{e}"
    );
    assert!(!e.contains('\n'), "{e}");
    let e = YoloSegmenter::load(YoloConfig::new("/nonexistent/model.onnx"))
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("no such file"), "{e}");
}

#[test]
#[ignore = "needs ONNX Runtime (ORT_DYLIB_PATH) and ../shared (.ci/run installs both and runs it)"]
fn the_v8_layout_runs_end_to_end_on_a_photo() {
    if onnx_runtime().is_none() {
        return;
    }
    let (Some(model), Some((w, h, rgb))) = (
        shared_file("models/yolov8n-seg-random-256x320.onnx"),
        image("motorcycle_left_640x480.png"),
    ) else {
        return;
    };
    // Random weights: class scores stay under 2e-4 (see the reference test).
    let mut config = YoloConfig::new(model);
    config.conf_threshold = 5e-5;
    let mut seg = YoloSegmenter::load(config).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(seg.labels().len(), 80, "names from the model's metadata");
    assert_eq!(
        seg.input_size_for((w, h)),
        (320, 256),
        "the model's fixed size"
    );
    let objects = seg
        .detect(ImageRef::new(w, h, &rgb).unwrap_or_else(|e| panic!("{e}")))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(seg.layout(), Some(YoloLayout::V8));
    assert!(!objects.is_empty());
    for o in &objects {
        assert_eq!(o.mask.size(), (w, h), "masks at the image's resolution");
        assert!(o.mask.area() > 0 && o.box_px.x1 <= w && o.box_px.y1 <= h);
        assert!(o.score > 5e-5 && o.score < 1.0);
    }
}

/// The coffee and astronaut photos resized (nearest) to 256x256: two views of one size.
fn two_views() -> Option<[(u32, u32, Vec<u8>); 2]> {
    let resize = |(w, h, rgb): (u32, u32, Vec<u8>)| {
        let side = 256u32;
        let out: Vec<u8> = (0..side * side)
            .flat_map(|i| {
                let (x, y) = (i % side * w / side, i / side * h / side);
                let at = ((y * w + x) * 3) as usize;
                rgb[at..at + 3].to_vec()
            })
            .collect();
        (side, side, out)
    };
    Some([
        resize(image("coffee.png")?),
        resize(image("astronaut.png")?),
    ])
}

/// A model with a dynamic batch axis (the shared YOLOv5s-seg, its batch axis made dynamic by
/// tools/onnx_dynamic_batch.py) runs two views in one run and finds in each what a run of its
/// own finds; the fixed-batch original runs them one by one.
#[test]
#[ignore = "needs ONNX Runtime, ../shared and CODEGRAPH_PYTHON with onnx (.ci/run makes one and runs it)"]
fn views_of_one_size_share_one_run_when_the_model_takes_a_batch() {
    let (Some(mut fixed), Some(views)) = (yolov5(), two_views()) else {
        return;
    };
    assert!(!fixed.takes_a_batch());
    let python = std::env::var("CODEGRAPH_PYTHON").unwrap_or_else(|_| "python3".into());
    let dir = codegraph_test_support::TempDir::new("yolo-batch");
    let batched = dir.join("yolov5s-seg-batch.onnx");
    let out = std::process::Command::new(&python)
        .arg(codegraph_test_support::repo().join("tools/onnx_dynamic_batch.py"))
        .arg(fixed.model_path())
        .arg(&batched)
        .output()
        .unwrap_or_else(|e| panic!("{python}: {e}"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut config = YoloConfig::new(&batched);
    config.labels = shared_file("models/yolov5s-seg-dyn.names.json");
    let mut batch = YoloSegmenter::load(config).unwrap_or_else(|e| panic!("{e}"));
    assert!(batch.takes_a_batch());
    let images: Vec<ImageRef<'_>> = views
        .iter()
        .map(|(w, h, rgb)| ImageRef::new(*w, *h, rgb).unwrap_or_else(|e| panic!("{e}")))
        .collect();
    let together = batch.detect_many(&images).unwrap_or_else(|e| panic!("{e}"));
    let alone: Vec<_> = images
        .iter()
        .map(|i| fixed.detect(*i).unwrap_or_else(|e| panic!("{e}")))
        .collect();
    assert!(together.iter().any(|o| !o.is_empty()), "{together:?}");
    for (t, a) in together.iter().zip(&alone) {
        let labels = |o: &[codegraph_perception::SegmentedObject]| -> Vec<String> {
            o.iter().map(|o| o.label.clone()).collect()
        };
        assert_eq!(labels(t), labels(a));
        for (t, a) in t.iter().zip(a) {
            assert!(
                (t.score - a.score).abs() < 1e-3,
                "{} vs {}",
                t.score,
                a.score
            );
            let iou = t.mask.iou(&a.mask).unwrap_or(0.0);
            assert!(iou > 0.99, "{} mask IoU {iou}", t.label);
        }
    }
    // The fixed model through the same call: one run per view, the same answer.
    let one_by_one = fixed.detect_many(&images).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(one_by_one.len(), 2);
    assert_eq!(one_by_one[0].len(), alone[0].len());
}
