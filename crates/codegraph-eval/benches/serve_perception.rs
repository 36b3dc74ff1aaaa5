//! `cargo bench -p codegraph-eval --bench serve_perception`: the whole serve step with real
//! perception. Each request carries two 256x256 views and no segmentation (the coffee photo and
//! the astronaut photo from `../shared/images`, resized), so `codegraph serve --seg-model`
//! segments both with YOLOv5s-seg (real COCO weights, `../shared/models`) on ONNX Runtime, then
//! tracks, plans and masks, and forwards to a trivial upstream over loopback websockets.
//!
//! Reported per setting (ONNX Runtime threads, embedder, clients): p50 / p99 of a request's
//! round trip, requests per second in all, and the p50 as a ratio to ONNX Runtime's own run
//! time for the two views (the same model and options, run directly, in the same process and
//! run). Needs `ORT_DYLIB_PATH` and `../shared`; without them it says so and measures nothing.
//! Divan does not report percentiles, hence a plain main.

#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

// Only the server helpers: the simulator request and serve are the other benches'.
#[allow(dead_code)]
#[path = "support/mod.rs"]
mod support;

use codegraph_core::{decode_png_rgb, ImageRef};
use codegraph_eval::sim_request;
use codegraph_perception::{
    EmbedderConfig, Letterbox, OnnxEmbedder, OnnxModel, OnnxOptions, Segmenter, YoloConfig,
    YoloSegmenter,
};
use codegraph_policy::{ClientConfig, PolicyClient, Proxy, Transform, Value};
use codegraph_serve::{
    CodeGraphServe, PlannerSource, ServeConfig, ServePerception, ENTRY_KEY, EPISODE_KEY,
};
use codegraph_sim::Proprio;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

const SIDE_PX: u32 = 256;

const PLANNER: &str = r#"
def policy(graph):
    cups = graph.find("cup")
    if not cups:
        return ("look for the cup", [])
    return ("pick up the " + cups[0].name, [cups[0].id])
"#;

fn shared(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared")
        .join(rel)
}

/// A photo of `../shared/images`, resized (nearest) to 256x256.
fn view(file: &str) -> Vec<u8> {
    let bytes = std::fs::read(shared(&format!("images/{file}"))).unwrap();
    let (w, h, rgb) = decode_png_rgb(&bytes, 4096).unwrap();
    let mut out = Vec::with_capacity((SIDE_PX * SIDE_PX * 3) as usize);
    for y in 0..SIDE_PX {
        for x in 0..SIDE_PX {
            let i = (((y * h / SIDE_PX) * w + x * w / SIDE_PX) * 3) as usize;
            out.extend_from_slice(&rgb[i..i + 3]);
        }
    }
    out
}

struct Setting {
    threads: Option<usize>,
    embedder: bool,
    parallel_views: usize,
}

impl Setting {
    fn options(&self) -> OnnxOptions {
        let defaults = OnnxOptions::default();
        OnnxOptions {
            intra_threads: self.threads.unwrap_or(defaults.intra_threads),
            ..defaults
        }
    }

    fn name(&self) -> String {
        format!(
            "{}{}{}",
            self.threads
                .map_or("defaults".to_owned(), |t| format!("--ort-threads {t}")),
            if self.embedder {
                ", --embedder efficientnet-lite0"
            } else {
                ""
            },
            if self.parallel_views > 1 {
                format!(", --parallel-views {}", self.parallel_views)
            } else {
                String::new()
            }
        )
    }

    /// The sessions serve loads for this setting (as `codegraph serve` sizes its pool).
    fn sessions(&self) -> usize {
        let cores = OnnxOptions::default().intra_threads.max(1);
        (cores / self.threads.unwrap_or(cores).max(1))
            .max(self.parallel_views)
            .max(1)
    }
}

fn segmenter(setting: &Setting) -> YoloSegmenter {
    let mut config = YoloConfig::new(shared("models/yolov5s-seg-dyn.onnx"));
    config.labels = Some(shared("models/yolov5s-seg-dyn.names.json"));
    config.onnx = setting.options();
    let mut segmenter = YoloSegmenter::load(config).unwrap();
    if setting.embedder {
        let mut config =
            EmbedderConfig::efficientnet_lite0(shared("models/efficientnet-lite0-emb.onnx"));
        config.onnx = setting.options();
        segmenter = segmenter.with_embedder(OnnxEmbedder::load(config).unwrap());
    }
    segmenter.on_demand_appearance()
}

/// ONNX Runtime's own run for the two views: the YOLO model alone, with the setting's
/// options, on the letterboxed views.
struct OrtRun {
    model: OnnxModel,
    inputs: Vec<Vec<f32>>,
}

impl OrtRun {
    fn new(setting: &Setting, views: &[Vec<u8>; 2]) -> Self {
        let model =
            OnnxModel::load(&shared("models/yolov5s-seg-dyn.onnx"), &setting.options()).unwrap();
        let inputs = views
            .iter()
            .map(|rgb| {
                let lb = Letterbox::new((SIDE_PX, SIDE_PX), (SIDE_PX, SIDE_PX));
                let mut input = Vec::new();
                lb.write_chw(ImageRef::new(SIDE_PX, SIDE_PX, rgb).unwrap(), &mut input);
                input
            })
            .collect();
        Self { model, inputs }
    }

    /// `n` timings (ms) of running both views, after a warm-up.
    fn sample(&mut self, n: usize) -> Vec<f64> {
        let shape = [1, 3, SIDE_PX as usize, SIDE_PX as usize];
        (0..n + 2)
            .map(|_| {
                let started = Instant::now();
                for input in &self.inputs {
                    self.model.run(input, &shape, |_| Ok(())).unwrap();
                }
                started.elapsed().as_secs_f64() * 1e3
            })
            .skip(2)
            .collect()
    }
}

/// ONNX Runtime alone, one thread per session: runs of both views per second with one
/// session, and with two sessions at once on two threads: the most two robots can gain over
/// one on this machine, whatever serve does around the runs.
fn ort_concurrency(views: &[Vec<u8>; 2], n: usize) -> (f64, f64) {
    let one_thread = Setting {
        threads: Some(1),
        embedder: false,
        parallel_views: 1,
    };
    let mut runs = [
        OrtRun::new(&one_thread, views),
        OrtRun::new(&one_thread, views),
    ];
    // Alternated twice, as the serve rows are.
    let (mut alone_secs, mut together_secs) = (0.0, 0.0);
    for _round in 0..2 {
        let started = Instant::now();
        runs[0].sample(n);
        alone_secs += started.elapsed().as_secs_f64();
        let started = Instant::now();
        std::thread::scope(|scope| {
            for run in &mut runs {
                scope.spawn(|| run.sample(n));
            }
        });
        together_secs += started.elapsed().as_secs_f64();
    }
    (2.0 * n as f64 / alone_secs, 4.0 * n as f64 / together_secs)
}

fn request(views: &[Vec<u8>; 2]) -> Value {
    let proprio = Proprio {
        joints: [0.0; 6],
        tcp_position: glam::Vec3::ZERO,
        gripper_width: 0.08,
        gripper_closed: false,
    };
    sim_request(
        [&views[0], &views[1]],
        SIDE_PX,
        SIDE_PX,
        &proprio,
        "pick up the cup",
    )
}

/// The stages serve times (ms) as its response's entry reports them.
const STAGES: [&str; 4] = ["perception", "graph", "planner", "prompt"];

fn stage_ms(response: &Value) -> [f64; 4] {
    let entry = response.get(ENTRY_KEY).map(codegraph_serve::to_json);
    STAGES.map(|stage| {
        entry
            .as_ref()
            .and_then(|e| e["timing_ms"][stage].as_f64())
            .unwrap_or(f64::NAN)
    })
}

/// One request's round trip (ms) and its serve stages (ms).
type Sample = (f64, [f64; 4]);

/// `clients` closed-loop clients of `url`, each on its own connection with two untimed
/// requests first (its task's `G_0` and planner start), then all at once `total` requests in
/// all: (the samples, the seconds the timed requests took).
fn run(url: &str, request: &Value, clients: usize, total: usize) -> (Vec<Sample>, f64) {
    let start = Arc::new(std::sync::Barrier::new(clients + 1));
    let threads: Vec<_> = (0..clients)
        .map(|c| {
            let (url, mut request) = (url.to_owned(), request.clone());
            if let Value::Map(entries) = &mut request {
                entries.push((EPISODE_KEY.into(), Value::Int(c as i64)));
            }
            let per_client = total.div_ceil(clients);
            let start = Arc::clone(&start);
            std::thread::spawn(move || {
                let mut client = PolicyClient::connect(&url, ClientConfig::default()).unwrap();
                for _ in 0..2 {
                    client.infer(&request).unwrap();
                }
                start.wait();
                (0..per_client)
                    .map(|_| {
                        let sent = Instant::now();
                        let response = client.infer(&request).unwrap();
                        (sent.elapsed().as_secs_f64() * 1e3, stage_ms(&response))
                    })
                    .collect::<Vec<_>>()
            })
        })
        .collect();
    start.wait();
    let started = Instant::now();
    let samples: Vec<Sample> = threads
        .into_iter()
        .flat_map(|t| t.join().unwrap())
        .collect();
    (samples, started.elapsed().as_secs_f64())
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

fn main() {
    let ort = std::env::var_os(codegraph_perception::ORT_DYLIB_PATH_ENV);
    if ort.is_none() || !shared("models/yolov5s-seg-dyn.onnx").is_file() {
        println!("serve_perception: needs ORT_DYLIB_PATH and ../shared/models; nothing measured");
        return;
    }
    // `cargo test --benches` runs this with `--bench` absent: keep that run short.
    let quick = !std::env::args().any(|a| a == "--bench");
    let total = if quick { 4 } else { 160 };
    let views = [view("coffee.png"), view("astronaut.png")];
    let request = request(&views);
    println!(
        "| setting | sessions | clients | requests | ORT run, two views, ms | serve p50 / p99 ms | p50 / ORT run | requests/s (x one client's) | mean perception / graph / planner / prompt ms |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let setting = |threads, embedder, parallel_views| Setting {
        threads,
        embedder,
        parallel_views,
    };
    for setting in [
        setting(None, false, 1),
        setting(None, true, 1),
        setting(Some(1), false, 1),
        setting(Some(1), false, 2),
    ] {
        let mut ort = OrtRun::new(&setting, &views);
        let ort_n = if quick { 2 } else { 20 };
        let segmenters = (0..setting.sessions())
            .map(|_| Box::new(segmenter(&setting)) as Box<dyn Segmenter>)
            .collect();
        let perception = ServePerception::default()
            .with_segmenters(segmenters)
            .with_parallel_views(setting.parallel_views);
        let mut config =
            ServeConfig::new(PlannerSource::File("bench.py".into(), PLANNER.into()), None);
        config.perception = Arc::new(perception);
        let serve = CodeGraphServe::new(config);
        let upstream = support::spawn(support::Fixed);
        let proxy = support::spawn(Proxy::new(
            upstream.url(),
            ClientConfig::default(),
            ENTRY_KEY,
            Box::new(move || Box::new(serve.transform()) as Box<dyn Transform>),
        ));
        // Two rounds of 1, 2 and 8 clients, pooled per client count: this machine's speed
        // drifts over minutes, and each count then sees the same drift.
        let counts = [1usize, 2, 8];
        let mut pooled: Vec<(Vec<Sample>, f64, Vec<f64>)> = counts
            .iter()
            .map(|_| (Vec::new(), 0.0, Vec::new()))
            .collect();
        for _round in 0..2 {
            for (&clients, pool) in counts.iter().zip(&mut pooled) {
                // ONNX Runtime's own time just before and after: the ratio's two sides are
                // measured under the same machine conditions.
                pool.2.extend(ort.sample(ort_n));
                let (samples, secs) = run(&proxy.url(), &request, clients, total / 2);
                pool.0.extend(samples);
                pool.1 += secs;
                pool.2.extend(ort.sample(ort_n));
            }
        }
        let mut one_client_rate = f64::NAN;
        for (&clients, (samples, secs, ort_samples)) in counts.iter().zip(&mut pooled) {
            ort_samples.sort_by(f64::total_cmp);
            let ort_ms = percentile(ort_samples, 0.5);
            let n = samples.len().max(1) as f64;
            let stages: [f64; 4] =
                std::array::from_fn(|i| samples.iter().map(|(_, s)| s[i]).sum::<f64>() / n);
            let mut latencies: Vec<f64> = samples.iter().map(|(l, _)| *l).collect();
            latencies.sort_by(f64::total_cmp);
            let (p50, p99) = (percentile(&latencies, 0.5), percentile(&latencies, 0.99));
            let rate = latencies.len() as f64 / *secs;
            if clients == 1 {
                one_client_rate = rate;
            }
            println!(
                "| {} | {} | {clients} | {} | {ort_ms:.1} | {p50:.1} / {p99:.1} | {:.2} | {rate:.2} ({:.2}x) | {} |",
                setting.name(),
                setting.sessions(),
                latencies.len(),
                p50 / ort_ms,
                rate / one_client_rate,
                stages.map(|ms| format!("{ms:.1}")).join(" / "),
            );
        }
    }
    let (alone, together) = ort_concurrency(&views, if quick { 2 } else { 60 });
    println!(
        "\nONNX Runtime alone, 1 thread per session: {alone:.2} runs of both views/s with one \
         session, {together:.2} with two at once ({:.2}x)",
        together / alone
    );
}
