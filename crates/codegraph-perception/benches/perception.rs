//! Perception per frame, split as the issue asks: letterbox pre-processing, the ONNX Runtime run,
//! and post-processing (decode, NMS, masks), for YOLOv5s-seg (real weights, dynamic input) and
//! the YOLOv8-layout model (random weights, fixed 256x320), on a real photo at 480x640 and
//! 256x320; and the crop embedder per crop. Needs `ORT_DYLIB_PATH` and `../shared/models`;
//! without them it says so and measures nothing.
//!
//! `cargo bench -p codegraph-perception --bench perception`

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use codegraph_core::{decode_png_rgb, ImageRef, Mask};
use codegraph_perception::{
    decode_outputs, EmbedderConfig, Letterbox, OnnxEmbedder, OnnxModel, OnnxOptions, TensorView,
    YoloConfig, YoloLayout,
};
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

fn shared(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared")
        .join(rel)
}

struct Frame {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

/// The motorcycle photo at its own 640x480, and resized (nearest) to 320x256.
fn frames() -> &'static [Frame; 2] {
    static FRAMES: OnceLock<[Frame; 2]> = OnceLock::new();
    FRAMES.get_or_init(|| {
        let bytes = std::fs::read(shared("images/motorcycle_left_640x480.png")).unwrap();
        let (w, h, rgb) = decode_png_rgb(&bytes, 4096).unwrap();
        let (sw, sh) = (320u32, 256u32);
        let mut small = Vec::with_capacity((sw * sh * 3) as usize);
        for y in 0..sh {
            for x in 0..sw {
                let (px, py) = (x * w / sw, y * h / sh);
                let i = ((py * w + px) * 3) as usize;
                small.extend_from_slice(&rgb[i..i + 3]);
            }
        }
        [
            Frame {
                width: w,
                height: h,
                rgb,
            },
            Frame {
                width: sw,
                height: sh,
                rgb: small,
            },
        ]
    })
}

struct Yolo {
    model: Mutex<OnnxModel>,
    config: YoloConfig,
    labels: Vec<String>,
    fixed: Option<(u32, u32)>,
}

fn yolo(file: &str) -> &'static Yolo {
    static MODELS: OnceLock<Mutex<Vec<(String, &'static Yolo)>>> = OnceLock::new();
    let models = MODELS.get_or_init(Mutex::default);
    let mut models = models.lock().unwrap();
    if let Some((_, m)) = models.iter().find(|(f, _)| f == file) {
        return m;
    }
    let config = YoloConfig::new(shared(&format!("models/{file}")));
    let model = OnnxModel::load(&config.model, &OnnxOptions::default()).unwrap();
    let labels = match model.metadata().get("names") {
        Some(n) => codegraph_perception::parse_names_metadata(n).unwrap(),
        None => {
            codegraph_perception::read_labels_file(&shared("models/yolov5s-seg-dyn.names.json"))
                .unwrap()
        }
    };
    let fixed = match model.inputs()[0].shape.as_slice() {
        [_, _, Some(h), Some(w)] => Some((*w as u32, *h as u32)),
        _ => None,
    };
    let m: &'static Yolo = Box::leak(Box::new(Yolo {
        model: Mutex::new(model),
        config,
        labels,
        fixed,
    }));
    models.push((file.to_owned(), m));
    m
}

/// (model file, frame index) cases: both models at both frame sizes.
const CASES: [(&str, usize); 4] = [
    ("yolov5s-seg-dyn.onnx", 0),
    ("yolov5s-seg-dyn.onnx", 1),
    ("yolov8n-seg-random-256x320.onnx", 0),
    ("yolov8n-seg-random-256x320.onnx", 1),
];

fn case_name(i: usize) -> String {
    let (file, f) = CASES[i];
    let frame = &frames()[f];
    format!("{} {}x{}", &file[..7], frame.height, frame.width)
}

fn letterbox_of(y: &Yolo, frame: &Frame) -> Letterbox {
    let input = y.fixed.unwrap_or((frame.width, frame.height));
    Letterbox::new((frame.width, frame.height), input)
}

#[divan::bench(args = [0, 1, 2, 3], name = "1 preprocess")]
fn preprocess(bencher: divan::Bencher, case: usize) {
    let (file, f) = CASES[case];
    let (y, frame) = (yolo(file), &frames()[f]);
    let image = ImageRef::new(frame.width, frame.height, &frame.rgb).unwrap();
    let lb = letterbox_of(y, frame);
    let mut out = Vec::new();
    println!("{}", case_name(case));
    bencher.bench_local(|| lb.write_chw(image, &mut out));
}

/// The case's model, frame, letterbox and model input (planar RGB and its shape).
fn input_of(case: usize) -> (&'static Yolo, Letterbox, Vec<f32>, [usize; 4]) {
    let (file, f) = CASES[case];
    let (y, frame) = (yolo(file), &frames()[f]);
    let image = ImageRef::new(frame.width, frame.height, &frame.rgb).unwrap();
    let lb = letterbox_of(y, frame);
    let mut input = Vec::new();
    lb.write_chw(image, &mut input);
    let shape = [1, 3, lb.input_wh.1 as usize, lb.input_wh.0 as usize];
    (y, lb, input, shape)
}

#[divan::bench(args = [0, 1, 2, 3], name = "2 ort run")]
fn ort_run(bencher: divan::Bencher, case: usize) {
    let (y, _, input, shape) = input_of(case);
    let mut model = y.model.lock().unwrap();
    bencher.bench_local(|| model.run(&input, &shape, |_| Ok(())).unwrap());
}

#[divan::bench(args = [0, 1, 2, 3], name = "3 postprocess")]
fn postprocess(bencher: divan::Bencher, case: usize) {
    let (y, lb, input, shape) = input_of(case);
    let file = CASES[case].0;
    let outputs: Vec<(String, Vec<usize>, Vec<f32>)> = y
        .model
        .lock()
        .unwrap()
        .run(&input, &shape, |outs| {
            Ok(outs
                .iter()
                .map(|o| (o.name.to_owned(), o.shape.to_vec(), o.data.to_vec()))
                .collect())
        })
        .unwrap();
    let views: Vec<TensorView<'_>> = outputs
        .iter()
        .map(|(name, shape, data)| TensorView { name, shape, data })
        .collect();
    let mut config = y.config.clone();
    if file.contains("random") {
        config.conf_threshold = 5e-5; // random weights: see tests/yolo.rs
    }
    let mut layout: Option<YoloLayout> = None;
    let mut scratch = Vec::new();
    let n = decode_outputs(&views, &lb, &y.labels, &config, &mut layout, &mut scratch)
        .unwrap()
        .len();
    println!("{}: {n} detections", case_name(case));
    bencher.bench_local(|| {
        decode_outputs(&views, &lb, &y.labels, &config, &mut layout, &mut scratch).unwrap()
    });
}

fn embedder() -> &'static Mutex<OnnxEmbedder> {
    static E: OnceLock<Mutex<OnnxEmbedder>> = OnceLock::new();
    E.get_or_init(|| {
        let config =
            EmbedderConfig::efficientnet_lite0(shared("models/efficientnet-lite0-emb.onnx"));
        Mutex::new(OnnxEmbedder::load(config).unwrap())
    })
}

/// Crops per call: one, and a frame's worth (8) batched; divide the latter by 8 per crop.
#[divan::bench(args = [1, 8], name = "4 embed crops")]
fn embed(bencher: divan::Bencher, crops: usize) {
    let frame = &frames()[0];
    let image = ImageRef::new(frame.width, frame.height, &frame.rgb).unwrap();
    let masks: Vec<Mask> = (0..crops as u32)
        .map(|k| {
            Mask::from_fn(frame.width, frame.height, |x, y| {
                (40 + 60 * k..100 + 60 * k).contains(&x) && (100..300).contains(&y)
            })
            .unwrap()
        })
        .collect();
    let refs: Vec<&Mask> = masks.iter().collect();
    let mut e = embedder().lock().unwrap();
    bencher.bench_local(|| e.embed(image, &refs).unwrap());
}

fn main() {
    let missing: Vec<String> = [
        "models/yolov5s-seg-dyn.onnx",
        "models/yolov8n-seg-random-256x320.onnx",
        "models/efficientnet-lite0-emb.onnx",
        "images/motorcycle_left_640x480.png",
    ]
    .iter()
    .map(|r| shared(r))
    .filter(|p| !p.is_file())
    .map(|p| p.display().to_string())
    .collect();
    if !missing.is_empty() || std::env::var_os(codegraph_perception::ORT_DYLIB_PATH_ENV).is_none() {
        println!("perception benchmarks skipped: need ORT_DYLIB_PATH and {missing:?}");
        return;
    }
    divan::main();
}
