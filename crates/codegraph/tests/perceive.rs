//! `codegraph perceive` and `codegraph serve --seg-model` end to end on real photos with the
//! real COCO YOLOv5s-seg (`../shared/`), on ONNX Runtime; skipped with a printed reason where
//! they are absent (and failing instead under `.ci/run`).

#![allow(clippy::unwrap_used)]

use codegraph_core::{decode_png_rgb, CocoRle, Mask, SemanticGraph};
use codegraph_policy::{ClientConfig, NdArray, PolicyClient, Value};
use codegraph_test_support::{
    onnx_runtime, recorder, schema, schema_errors, shared_file, FakeChat, Listening, TempDir,
};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

struct Models {
    yolo: PathBuf,
    labels: PathBuf,
    embedder: PathBuf,
    coffee: PathBuf,
}

fn models() -> Option<Models> {
    onnx_runtime()?;
    Some(Models {
        yolo: shared_file("models/yolov5s-seg-dyn.onnx")?,
        labels: shared_file("models/yolov5s-seg-dyn.names.json")?,
        embedder: shared_file("models/efficientnet-lite0-emb.onnx")?,
        coffee: shared_file("images/coffee.png")?,
    })
}

fn codegraph() -> Command {
    Command::new(env!("CARGO_BIN_EXE_codegraph"))
}

fn perceive(m: &Models, out: &Path, images: &[String], extra: &[&str]) -> std::process::Output {
    let mut cmd = codegraph();
    cmd.arg("perceive");
    for image in images {
        cmd.args(["--image", image]);
    }
    cmd.args(["--instruction", "put the spoon in the cup", "--out"])
        .arg(out)
        .arg("--model")
        .arg(&m.yolo)
        .arg("--labels")
        .arg(&m.labels)
        .arg("--embedder")
        .arg(&m.embedder)
        .args(["--embedder-preset", "efficientnet-lite0"])
        .args(extra);
    cmd.output().unwrap()
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
#[ignore = "needs ONNX Runtime (ORT_DYLIB_PATH) and ../shared (.ci/run installs both and runs it)"]
fn perceive_on_a_real_photo_writes_g0_som_and_every_detection() {
    let Some(m) = models() else { return };
    let dir = TempDir::new("perceive");
    let out = perceive(
        &m,
        dir.path(),
        &[format!("front={}", m.coffee.display())],
        &["--json"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["detections"].as_u64().unwrap() >= 3, "{summary}");
    // G_0: the instruction's cup and spoon, a valid codegraph.graph/v1 document.
    let graph_json = read_json(&dir.join("graph.json"));
    assert_eq!(
        schema_errors(&schema("graph.v1.schema.json"), &graph_json),
        Vec::<String>::new()
    );
    let graph = SemanticGraph::from_json(&graph_json.to_string()).unwrap();
    let mut classes: Vec<&str> = graph.nodes().iter().map(|n| n.class.as_str()).collect();
    classes.sort_unstable();
    assert_eq!(classes, ["cup", "spoon"], "{summary}");
    // Every detection, relevant or not, with a COCO RLE mask that decodes to its area.
    let det = read_json(&dir.join("detections.json"));
    assert_eq!(
        schema_errors(&schema("detections.v1.schema.json"), &det),
        Vec::<String>::new()
    );
    let objects = det["views"][0]["objects"].as_array().unwrap();
    let labels: Vec<&str> = objects
        .iter()
        .map(|o| o["label"].as_str().unwrap())
        .collect();
    assert!(labels.contains(&"dining table"), "{labels:?}");
    for o in objects {
        let rle: CocoRle = serde_json::from_value(o["segmentation"].clone()).unwrap();
        assert_eq!(rle.size, [400, 600]);
        let mask = Mask::from_coco_rle(&rle).unwrap();
        assert_eq!(mask.area(), o["area"].as_u64().unwrap());
        let relevant = o["relevant"].as_bool().unwrap();
        assert_eq!(
            relevant,
            o["label"] == "cup" || o["label"] == "spoon",
            "{o}"
        );
    }
    // The Set-of-Mark image: the photo's size, with the marks drawn.
    let som = std::fs::read(dir.join("som_front.png")).unwrap();
    let (w, h, rgb) = decode_png_rgb(&som, 4096).unwrap();
    let (_, _, photo) = decode_png_rgb(&std::fs::read(&m.coffee).unwrap(), 4096).unwrap();
    assert_eq!((w, h), (600, 400));
    let changed = rgb
        .chunks(3)
        .zip(photo.chunks(3))
        .filter(|(a, b)| a != b)
        .count();
    assert!(changed > 10_000, "marks drawn on {changed} pixels");
    assert!(summary["timings"][0]["run_ms"].as_f64().unwrap() > 0.0);
}

/// The same photo as a JPEG (quality 92, as cameras write them): read, segmented, and the same
/// G_0 as from the PNG.
#[test]
#[ignore = "needs ONNX Runtime (ORT_DYLIB_PATH) and ../shared (.ci/run installs both and runs it)"]
fn perceive_reads_a_jpeg_photo_as_it_reads_the_png() {
    let Some(m) = models() else { return };
    let dir = TempDir::new("perceive-jpeg");
    let (w, h, rgb) = decode_png_rgb(&std::fs::read(&m.coffee).unwrap(), 4096).unwrap();
    let jpeg = dir.join("coffee.jpg");
    let mut bytes = Vec::new();
    jpeg_encoder::Encoder::new(&mut bytes, 92)
        .encode(&rgb, w as u16, h as u16, jpeg_encoder::ColorType::Rgb)
        .unwrap();
    std::fs::write(&jpeg, bytes).unwrap();
    let out = perceive(
        &m,
        &dir.join("out"),
        &[format!("front={}", jpeg.display())],
        &["--json"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let graph =
        SemanticGraph::from_json(&read_json(&dir.join("out/graph.json")).to_string()).unwrap();
    let mut classes: Vec<&str> = graph.nodes().iter().map(|n| n.class.as_str()).collect();
    classes.sort_unstable();
    assert_eq!(classes, ["cup", "spoon"]);
    let som = std::fs::read(dir.join("out/som_front.png")).unwrap();
    assert_eq!(decode_png_rgb(&som, 4096).unwrap().0, 600);
}

#[test]
#[ignore = "needs ONNX Runtime (ORT_DYLIB_PATH) and ../shared (.ci/run installs both and runs it)"]
fn perceive_asks_the_vlm_and_keeps_what_it_picked() {
    let Some(m) = models() else { return };
    // Mark 1 is the best detection (the cup): the VLM picks only it, with a colour.
    let chat = FakeChat::answering(
        r#"{"relevant": [{"id": 1, "name": "white cup", "attributes": {"color": "white"}}]}"#,
    );
    let dir = TempDir::new("perceive-vlm");
    let cache = dir.join("cache");
    let out = perceive(
        &m,
        &dir.join("out"),
        &[format!("front={}", m.coffee.display())],
        &[
            "--vlm-base-url",
            &chat.url,
            "--vlm-model",
            "stub",
            "--vlm-cache",
            cache.to_str().unwrap(),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let graph =
        SemanticGraph::from_json(&std::fs::read_to_string(dir.join("out/graph.json")).unwrap())
            .unwrap();
    let nodes: Vec<(&str, Option<&String>)> = graph
        .nodes()
        .iter()
        .map(|n| (n.class.as_str(), n.attributes.get("color")))
        .collect();
    assert_eq!(nodes, [("cup", Some(&"white".to_owned()))]);
    let body: serde_json::Value = serde_json::from_str(&chat.requests()[0]).unwrap();
    assert_eq!(body["model"], "stub");
    let parts = body["messages"][1]["content"].as_array().unwrap();
    assert!(parts.iter().any(|p| p["type"] == "image_url"));
    assert!(parts
        .iter()
        .any(|p| p["text"].as_str().is_some_and(|t| t.contains("1: cup"))));
}

#[test]
fn a_missing_onnx_runtime_is_a_one_line_error_naming_the_fix() {
    let dir = TempDir::new("perceive-no-ort");
    let image = dir.join("x.png");
    std::fs::write(
        &image,
        codegraph_core::encode_png(2, 2, codegraph_core::PngColour::Rgb, &[0; 12]).unwrap(),
    )
    .unwrap();
    let out = codegraph()
        .args(["perceive", "--image"])
        .arg(format!("front={}", image.display()))
        .args(["--instruction", "x", "--out"])
        .arg(dir.join("out"))
        .args(["--model", "/nonexistent/model.onnx"])
        .env("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("cannot load ONNX Runtime") && stderr.contains("pip install onnxruntime"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}

/// A planner for any instruction with a spoon: pick it up; it names what is held instead
/// when something is.
const SPOON_PLANNER: &str = r#"
def policy(graph):
    if graph.holding is not None:
        return ("pick up the " + graph.holding.cls, [graph.holding.id])
    spoons = graph.find("spoon")
    if not spoons:
        return ("done", [])
    return ("pick up the spoon", [spoons[0].id])
"#;

/// A running serve, its recording upstream, what the upstream saw, a client, and a request
/// image (width, height, RGB).
type ServeRig = (
    Listening,
    codegraph_policy::ServerHandle,
    codegraph_test_support::Seen,
    PolicyClient,
    (u32, u32, Vec<u8>),
);

/// `codegraph serve --seg-model` with `SPOON_PLANNER` in front of a recording upstream, a
/// client for it, and coffee.png as a request image.
fn serve_with_seg_model(m: &Models, dir: &TempDir) -> ServeRig {
    serve_with_seg_model_and(m, dir, &[])
}

/// [`serve_with_seg_model`] with `extra` serve flags.
fn serve_with_seg_model_and(m: &Models, dir: &TempDir, extra: &[&str]) -> ServeRig {
    let planner = dir.write("spoon.py", SPOON_PLANNER);
    let (upstream, seen) = recorder();
    let url = upstream.url();
    let server = Listening::start(
        env!("CARGO_BIN_EXE_codegraph"),
        &[
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--upstream",
            &url,
            "--planner",
            planner.to_str().unwrap(),
            "--seg-model",
            m.yolo.to_str().unwrap(),
            "--seg-labels",
            m.labels.to_str().unwrap(),
        ]
        .into_iter()
        .chain(extra.iter().copied())
        .collect::<Vec<_>>(),
    );
    let config = ClientConfig {
        infer_timeout: Duration::from_mins(1),
        ..ClientConfig::default()
    };
    let client = PolicyClient::connect(&server.url, config).unwrap();
    let photo = decode_png_rgb(&std::fs::read(&m.coffee).unwrap(), 4096).unwrap();
    (server, upstream, seen, client, photo)
}

/// An openpi request of `photo` as both LIBERO views, the prompt and `extra` keys.
fn photo_request(photo: &(u32, u32, Vec<u8>), extra: Vec<(String, Value)>) -> Value {
    views_request(photo, photo, extra)
}

/// An openpi request of `agent` and `wrist` as the LIBERO views, the prompt and `extra` keys.
fn views_request(
    agent: &(u32, u32, Vec<u8>),
    wrist: &(u32, u32, Vec<u8>),
    extra: Vec<(String, Value)>,
) -> Value {
    let image = |(w, h, rgb): &(u32, u32, Vec<u8>)| {
        Value::NdArray(NdArray::from_u8(
            vec![*h as usize, *w as usize, 3],
            rgb.clone(),
        ))
    };
    let mut entries = vec![
        ("observation/image".into(), image(agent)),
        ("observation/wrist_image".into(), image(wrist)),
        (
            "prompt".into(),
            Value::Str("put the spoon in the cup".into()),
        ),
    ];
    entries.extend(extra);
    Value::Map(entries)
}

#[test]
#[ignore = "needs ONNX Runtime (ORT_DYLIB_PATH) and ../shared (.ci/run installs both and runs it)"]
fn serve_with_seg_model_segments_requests_that_carry_no_segmentation() {
    let Some(m) = models() else { return };
    let dir = TempDir::new("serve-seg");
    let (_server, _upstream, seen, mut client, photo) = serve_with_seg_model(&m, &dir);
    let (w, h, rgb) = photo.clone();
    let request = photo_request(&photo, Vec::new());
    let response = client.infer(&request).unwrap();
    let entry = codegraph_serve::ServeEntry::from_response(&response).unwrap();
    assert_eq!(entry.subtask, "pick up the spoon");
    let seen = seen.lock().unwrap();
    let Some(Value::NdArray(sent)) = seen[0].get("observation/image") else {
        panic!("no image upstream")
    };
    // Only the spoon is left: a few thousand pixels, all unchanged; the rest black.
    let kept: Vec<usize> = (0..(w * h) as usize)
        .filter(|&i| sent.data[3 * i..3 * i + 3] != [0, 0, 0])
        .collect();
    assert!(
        (2_000..12_000).contains(&kept.len()),
        "{} pixels kept",
        kept.len()
    );
    assert!(kept
        .iter()
        .all(|&i| sent.data[3 * i..3 * i + 3] == rgb[3 * i..3 * i + 3]));
    // The spoon lies right of and below the cup's centre in coffee.png.
    let cx = kept.iter().map(|&i| (i % w as usize) as f64).sum::<f64>() / kept.len() as f64;
    assert!(cx > 300.0, "spoon centroid x {cx}");
}

/// Two sessions, both views at once, the embedder on demand: the robot gets what one session
/// without an embedder gives it, request after request.
#[test]
#[ignore = "needs ONNX Runtime (ORT_DYLIB_PATH) and ../shared (.ci/run installs both and runs it)"]
fn serve_with_sessions_parallel_views_and_an_embedder_answers_as_one_session_does() {
    let Some(m) = models() else { return };
    let dir = TempDir::new("serve-sessions");
    let embedder = m.embedder.to_str().unwrap();
    // One runtime thread in both: a run's floats may differ in the last bits with another
    // thread count, and a mask pixel on the 0.5 boundary with them.
    let variants: [&[&str]; 2] = [
        &["--ort-threads", "1"],
        &[
            "--seg-sessions",
            "2",
            "--parallel-views",
            "2",
            "--ort-threads",
            "1",
            "--embedder",
            embedder,
            "--embedder-preset",
            "efficientnet-lite0",
        ],
    ];
    let mut answers = Vec::new();
    for extra in variants {
        let (_server, _upstream, seen, mut client, photo) =
            serve_with_seg_model_and(&m, &dir, extra);
        let request = photo_request(&photo, Vec::new());
        let subtasks: Vec<String> = (0..3)
            .map(|_| {
                let response = client.infer(&request).unwrap();
                codegraph_serve::ServeEntry::from_response(&response)
                    .unwrap()
                    .subtask
            })
            .collect();
        let seen = seen.lock().unwrap();
        let images: Vec<Vec<u8>> = seen
            .iter()
            .map(|r| match r.get("observation/wrist_image") {
                Some(Value::NdArray(a)) => a.data.to_vec(),
                _ => panic!("no wrist image upstream"),
            })
            .collect();
        answers.push((subtasks, images));
    }
    assert_eq!(answers[0].0, ["pick up the spoon"; 3]);
    assert_eq!(answers[0], answers[1]);
}

#[test]
#[ignore = "needs ONNX Runtime (ORT_DYLIB_PATH) and ../shared (.ci/run installs both and runs it)"]
fn a_robot_that_sends_only_images_and_the_gripper_state_gets_holding_from_the_wrist_view() {
    let Some(m) = models() else { return };
    let dir = TempDir::new("serve-wrist");
    // The wrist camera sees the cup filling the centre of its lower half (coffee.png cropped to
    // x 44-544, y 0-300 around the cup, whose box is x 169-419, y 21-278); no finger ids.
    let (_server, _upstream, _seen, mut client, photo) = serve_with_seg_model(&m, &dir);
    let (w, _, rgb) = &photo;
    let wrist: Vec<u8> = (0..300usize)
        .flat_map(|y| {
            let row = (y * *w as usize + 44) * 3;
            rgb[row..row + 500 * 3].to_vec()
        })
        .collect();
    let wrist = (500, 300, wrist);
    let request = |closed: bool, episode: &str| {
        views_request(
            &photo,
            &wrist,
            vec![
                ("codegraph/gripper_closed".into(), Value::Bool(closed)),
                ("codegraph/episode".into(), Value::Str(episode.into())),
            ],
        )
    };
    let subtask = |client: &mut PolicyClient, closed, episode| {
        let response = client.infer(&request(closed, episode)).unwrap();
        codegraph_serve::ServeEntry::from_response(&response)
            .unwrap()
            .subtask
    };
    assert_eq!(subtask(&mut client, false, "open"), "pick up the spoon");
    assert_eq!(
        subtask(&mut client, true, "closed"),
        "pick up the cup",
        "the cup is held"
    );
}

/// Hostile or mistaken arguments fail at once, before any model is loaded (no ONNX Runtime
/// needed): nothing is read without bound, nothing is written outside `--out`.
#[test]
fn perceive_refuses_unbounded_inputs_and_escaping_view_names() {
    let tmp = TempDir::new("perceive-hostile");
    let out = tmp.join("out");
    let out = out.to_string_lossy();
    let png = tmp.join("tiny.png");
    std::fs::write(
        &png,
        codegraph_core::encode_png(2, 2, codegraph_core::PngColour::Rgb, &[0; 12]).unwrap(),
    )
    .unwrap();
    let png = format!("v={}", png.display());
    let gif = tmp.join("photo.gif");
    std::fs::write(&gif, b"GIF89a\x02\x00\x02\x00").unwrap();
    let gif = format!("v={}", gif.display());
    // (arguments, what stderr says, exit code: 1 for ours, 2 for the argument parser's).
    let cases: [(&[&str], &str, i32); 8] = [
        (&["--image", "v=/dev/zero"], "not a regular file", 1),
        (
            &["--image", &gif],
            "not a PNG or JPEG CodeGraph can read",
            1,
        ),
        (&["--image", "../escape=/dev/null"], "view name", 1),
        (&["--image", &png, "--conf", "NaN"], "--conf", 1),
        (&["--image", &png, "--conf", "1.5"], "--conf", 1),
        (
            &["--image", &png, "--input-size", "8192x8192"],
            "--input-size",
            1,
        ),
        (
            &["--image", &png, "--input-size", "0x640"],
            "--input-size",
            1,
        ),
        // Out-of-range ONNX Runtime threads.
        (&["--image", &png, "--ort-threads", "0"], "--ort-threads", 2),
    ];
    for (args, says, code) in cases {
        let output = codegraph()
            .args([
                "perceive",
                "--instruction",
                "x",
                "--model",
                "/nonexistent.onnx",
            ])
            .args(["--out", &out])
            .args(args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(code), "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
    }
    assert!(!tmp.join("escape").exists() && !tmp.join("out").exists());
}
