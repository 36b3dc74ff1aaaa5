//! `codegraph serve` end to end: a robot client -> `codegraph serve` (the real binary) -> a
//! recording upstream VLA written in Rust. The client is our Rust client and, in an ignored
//! test that `.ci/run` runs, the real openpi client (`CODEGRAPH_OPENPI_PYTHON` names a Python
//! with `openpi-client==0.1.2`).

#![allow(clippy::unwrap_used)]

use codegraph_eval::ground_truth_request;
use codegraph_policy::{encode, ClientConfig, NdArray, PolicyClient, Value};
use codegraph_sim::{Sim, SimConfig, Support, TaskKind, OBJECT_ID_BASE, ROBOT_ID_BASE, TABLE_ID};
use codegraph_test_support::{dies_after_one, recorder, repo, Listening};
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::process::Command;
use std::time::Duration;
use tungstenite::Message;

/// A Python interpreter with openpi-client 0.1.2 installed.
const OPENPI_PYTHON: &str = "CODEGRAPH_OPENPI_PYTHON";

/// A running `codegraph serve`; killed on drop.
type Serve = Listening;

fn serve(upstream: &str) -> Serve {
    let planner = repo().join("planners/pick_place_twice.py");
    listening(&[
        "serve",
        "--listen",
        "127.0.0.1:0",
        "--upstream",
        upstream,
        "--planner",
        &planner.to_string_lossy(),
    ])
}

/// Starts `codegraph ARGS` and waits for its "listening on ws://ADDR" line.
fn listening(args: &[&str]) -> Serve {
    Listening::start(env!("CARGO_BIN_EXE_codegraph"), args)
}

/// The first frame of Pick-and-Place Twice with clutter, as a robot would send it.
fn observation() -> (Value, codegraph_sim::Observation, Sim) {
    let config = SimConfig {
        clutter: 4,
        ..SimConfig::default()
    };
    let sim = Sim::new(TaskKind::PickPlaceTwice, 0, config).unwrap();
    let request = ground_truth_request(&sim, TaskKind::PickPlaceTwice.instruction());
    (request, sim.observe(), sim)
}

fn fast() -> ClientConfig {
    ClientConfig {
        connect_attempts: 3,
        backoff_ms: 100,
        infer_timeout: Duration::from_secs(20),
        ..ClientConfig::default()
    }
}

/// What the upstream must have seen: the subtask as prompt, no CodeGraph keys, and the
/// shoulder image blacked out except the relevant objects (the cube and the plate it stands
/// on) and the robot.
fn assert_forwarded_clean(seen: &Value, obs: &codegraph_sim::Observation, sim: &Sim) {
    let prompt = seen.get("prompt").and_then(Value::as_str).unwrap();
    assert_eq!(prompt, "pick up the red cube");
    let Value::Map(entries) = seen else {
        panic!("not a map")
    };
    assert!(
        entries.iter().all(|(k, _)| !k.starts_with("codegraph/")),
        "CodeGraph keys leaked upstream: {:?}",
        entries.iter().map(|(k, _)| k).collect::<Vec<_>>()
    );
    let Some(Value::NdArray(image)) = seen.get("observation/image") else {
        panic!("no image upstream")
    };
    assert_eq!(image.shape, vec![240, 320, 3]);
    let raw = &obs.shoulder;
    let cube = sim
        .objects()
        .iter()
        .position(|o| o.shape.class() == "cube" && o.colour.word() == "red")
        .map(|i| OBJECT_ID_BASE + i as u32)
        .unwrap();
    let plate = match sim.objects()[(cube - OBJECT_ID_BASE) as usize].support {
        Support::On(i) => OBJECT_ID_BASE + i as u32,
        other => panic!("the cube starts on {other:?}, not a plate"),
    };
    let (mut cube_px, mut cube_kept, mut other_kept) = (0, 0, 0);
    for (i, id) in raw.ids.iter().enumerate() {
        let (got, was) = (&image.data[3 * i..3 * i + 3], &raw.rgb[3 * i..3 * i + 3]);
        assert!(
            got == was || got == [0, 0, 0],
            "pixel {i} altered, not masked"
        );
        if *id == cube {
            cube_px += 1;
            cube_kept += usize::from(got == was);
        } else if *id == TABLE_ID || (*id != plate && (OBJECT_ID_BASE..ROBOT_ID_BASE).contains(id))
        {
            other_kept += usize::from(got != [0, 0, 0]);
        }
    }
    assert!(
        cube_px > 50 && cube_kept == cube_px,
        "{cube_kept}/{cube_px}"
    );
    assert_eq!(other_kept, 0, "table or other objects visible upstream");
}

#[test]
fn the_upstream_sees_masked_images_and_the_subtask() {
    let (upstream, seen) = recorder();
    let server = serve(&upstream.url());
    let (request, obs, sim) = observation();
    let mut client = PolicyClient::connect(&server.url, fast()).unwrap();
    assert_eq!(
        client.metadata().get("model"),
        Some(&Value::Str("recorder".into()))
    );
    for step in 0..3 {
        let response = client.infer(&request).unwrap();
        assert_eq!(codegraph_policy::actions(&response).unwrap().len(), 10);
        let entry = response.get("codegraph").unwrap();
        assert_eq!(entry.get("step"), Some(&Value::Int(step)));
        assert_eq!(
            entry.get("subtask").and_then(Value::as_str),
            Some("pick up the red cube")
        );
        let timing = entry.get("timing_ms").unwrap();
        for stage in ["perception", "graph", "planner", "prompt", "upstream"] {
            assert!(
                timing.get(stage).and_then(Value::as_f64).is_some(),
                "{stage}"
            );
        }
    }
    let seen = seen.lock().unwrap();
    assert_eq!(seen.len(), 3);
    for s in seen.iter() {
        assert_forwarded_clean(s, &obs, &sim);
    }
    drop(seen);
    // The wire contract of the response entry and the metadata (what varies filtered).
    let response = client.infer(&request).unwrap();
    let entry = response.get("codegraph").unwrap();
    let contract = format!("metadata: {:?}\nentry: {entry:?}", client.metadata());
    insta::with_settings!({filters => vec![
        (r"Float\([0-9.e+-]+\)", "Float([ms])"),
        (r"ws://127\.0\.0\.1:\d+", "ws://UPSTREAM"),
    ]}, {
        insta::assert_snapshot!(contract);
    });
}

#[test]
fn failures_are_reported_to_the_client_and_the_server_stays_up() {
    let (request, _, _) = observation();
    // Upstream down at start.
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let server = serve(&format!("ws://127.0.0.1:{port}"));
    let mut client = PolicyClient::connect(&server.url, fast()).unwrap();
    let err = client.infer(&request).unwrap_err().to_string();
    assert!(err.contains("unavailable"), "{err}");

    // An upstream that accepts TCP and never answers: the client still gets metadata, and its
    // first request the openpi error, within the connect deadline (not a slot held forever).
    let silent = TcpListener::bind("127.0.0.1:0").unwrap();
    let planner = repo().join("planners/pick_place_twice.py");
    let server = listening(&[
        "serve",
        "--listen",
        "127.0.0.1:0",
        "--upstream",
        &format!("ws://{}", silent.local_addr().unwrap()),
        "--planner",
        &planner.to_string_lossy(),
        "--upstream-connect-timeout-secs",
        "1",
    ]);
    let mut client = PolicyClient::connect(&server.url, fast()).unwrap();
    let err = client.infer(&request).unwrap_err().to_string();
    assert!(
        err.contains("unavailable") && err.contains("handshake did not complete"),
        "{err}"
    );
    drop((client, server, silent));

    // Upstream dying mid-run.
    let server = serve(&dies_after_one());
    let mut client = PolicyClient::connect(&server.url, fast()).unwrap();
    assert!(client.infer(&request).is_ok());
    let err = client.infer(&request).unwrap_err().to_string();
    assert!(err.contains("unavailable"), "{err}");

    // A request without segmentation, and one with a wrong image.
    let (upstream, _) = recorder();
    let server = serve(&upstream.url());
    let mut client = PolicyClient::connect(&server.url, fast()).unwrap();
    let mut bare = request.clone();
    bare.remove("codegraph/segmentation");
    let err = client.infer(&bare).unwrap_err().to_string();
    assert!(err.contains("codegraph/segmentation"), "{err}");
    let mut client = PolicyClient::connect(&server.url, fast()).unwrap();
    let mut wrong = request.clone();
    wrong.insert(
        "observation/image",
        Value::NdArray(NdArray::from_f32(vec![2, 2], &[0.0; 4])),
    );
    let err = client.infer(&wrong).unwrap_err().to_string();
    assert!(err.contains("uint8 (H, W, 3)"), "{err}");

    // Garbage, then a health check and a good client on the same server.
    let (mut ws, _) = tungstenite::connect(&server.url).unwrap();
    ws.read().unwrap();
    ws.send(Message::binary(vec![0x92, 0x01])).unwrap();
    let mut text = String::new();
    let mut code = None;
    while let Ok(msg) = ws.read() {
        match msg {
            Message::Text(t) => text = t.to_string(),
            Message::Close(f) => code = f.map(|f| u16::from(f.code)),
            _ => {}
        }
    }
    assert!(text.contains("malformed msgpack"), "{text}");
    assert_eq!(code, Some(1011));
    let mut s = TcpStream::connect(&server.addr).unwrap();
    write!(s, "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    let mut health = String::new();
    s.read_to_string(&mut health).unwrap();
    assert!(health.starts_with("HTTP/1.1 200 OK") && health.ends_with("OK\n"));
    let mut client = PolicyClient::connect(&server.url, fast()).unwrap();
    assert!(client.infer(&request).is_ok());
}

#[test]
fn two_clients_have_their_own_graphs() {
    let (upstream, seen) = recorder();
    let server = serve(&upstream.url());
    let (request, _, _) = observation();
    let threads: Vec<_> = (0..2)
        .map(|_| {
            let (url, request) = (server.url.clone(), request.clone());
            std::thread::spawn(move || {
                let mut c = PolicyClient::connect(&url, fast()).unwrap();
                (0..2)
                    .map(|_| {
                        let r = c.infer(&request).unwrap();
                        r.get("codegraph").unwrap().get("step").cloned().unwrap()
                    })
                    .collect::<Vec<_>>()
            })
        })
        .collect();
    for t in threads {
        assert_eq!(t.join().unwrap(), vec![Value::Int(0), Value::Int(1)]);
    }
    assert_eq!(seen.lock().unwrap().len(), 4);
}

/// Runs a scenario of `tests/openpi/client.py` with the real openpi client.
fn python_client(python: &str, scenario: &str, url: &str) -> serde_json::Value {
    let (request, _, _) = observation();
    let obs = std::env::temp_dir().join(format!(
        "codegraph-openpi-{}-{scenario}.msgpack",
        std::process::id()
    ));
    std::fs::write(&obs, encode(&request)).unwrap();
    let script = repo().join("crates/codegraph/tests/openpi/client.py");
    let out = Command::new(python)
        .arg(script)
        .args([scenario, url])
        .arg(&obs)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&obs);
    assert!(
        out.status.success(),
        "{scenario}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
#[ignore = "needs CODEGRAPH_OPENPI_PYTHON, a Python with openpi-client==0.1.2 (.ci/run makes one and runs it)"]
fn the_real_openpi_client_drives_codegraph_serve() {
    let python = std::env::var(OPENPI_PYTHON).unwrap_or_else(|_| {
        panic!(
            "set {OPENPI_PYTHON} to a Python with openpi-client==0.1.2 \
             (crates/codegraph/tests/openpi/requirements.txt)"
        )
    });
    let (request, obs, sim) = observation();
    drop(request);

    // The broker: 25 ticks at H = 10 are 3 inferences; each tick gets one (7,) row.
    let (upstream, seen) = recorder();
    let server = serve(&upstream.url());
    let out = python_client(&python, "run", &server.url);
    assert_eq!(out["metadata"]["model"], "recorder", "{out}");
    assert_eq!(out["row_shapes"], serde_json::json!([[7]]), "{out}");
    assert_eq!(out["steps"], serde_json::json!([0, 1, 2]), "{out}");
    assert_eq!(out["last"]["subtask"], "pick up the red cube", "{out}");
    {
        let seen = seen.lock().unwrap();
        assert_eq!(seen.len(), 3);
        for s in seen.iter() {
            assert_forwarded_clean(s, &obs, &sim);
        }
    }

    // openpi's api_key: refused without it, served with it.
    let planner = repo().join("planners/pick_place_twice.py");
    let locked = listening(&[
        "serve",
        "--listen",
        "127.0.0.1:0",
        "--upstream",
        &upstream.url(),
        "--planner",
        &planner.to_string_lossy(),
        "--api-key",
        "k3y",
    ]);
    let out = python_client(&python, "auth:k3y", &locked.url);
    assert!(
        out["without_key"].as_str().unwrap().contains("401"),
        "{out}"
    );
    assert_eq!(out["with_key"]["subtask"], "pick up the red cube", "{out}");
    drop(locked);

    // Two clients at once.
    let out = python_client(&python, "two", &server.url);
    assert_eq!(out["steps"], serde_json::json!([[0, 1], [0, 1]]), "{out}");

    // Garbage: each bad frame gets a text error, then close 1011.
    let out = python_client(&python, "garbage", &server.url);
    let replies = out["replies"].as_array().unwrap();
    assert_eq!(replies.len(), 3);
    for (reply, expected) in
        replies
            .iter()
            .zip(["malformed msgpack", "binary msgpack", "expected a dict"])
    {
        assert!(
            reply["text"].as_str().unwrap().contains(expected),
            "{reply}"
        );
        assert_eq!(reply["close_code"], 1011, "{reply}");
    }

    // Upstream down at start, and upstream dying mid-run.
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let down = serve(&format!("ws://127.0.0.1:{port}"));
    let out = python_client(&python, "expect-error", &down.url);
    let err = out["error"].as_str().unwrap();
    assert!(
        err.starts_with("Error in inference server:") && err.contains("unavailable"),
        "{err}"
    );
    let dying = serve(&dies_after_one());
    let out = python_client(&python, "die", &dying.url);
    assert!(
        out["error"].as_str().unwrap().contains("unavailable"),
        "{out}"
    );
}

/// Per row: task, method, success rate, milestone rate, mean steps.
fn summary(doc: &serde_json::Value) -> Vec<(String, String, f64, f64, f64)> {
    doc["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["task"].as_str().unwrap().to_owned(),
                r["method"].as_str().unwrap().to_owned(),
                r["success_rate"].as_f64().unwrap(),
                r["milestone_rate"].as_f64().unwrap(),
                r["mean_steps"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn eval_json(extra: &[&str]) -> serde_json::Value {
    eval_json_of("pick-place-twice,swap-cups", "codegraph,no-mask", extra)
}

fn eval_json_of(tasks: &str, methods: &str, extra: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_codegraph"))
        .args([
            "eval",
            "--task",
            tasks,
            "--method",
            methods,
            "--episodes",
            "2",
            "--clutter",
            "4",
            "--json",
        ])
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn eval_with_a_remote_vla_over_openpi_matches_the_in_process_executor() {
    let vla = listening(&["sim", "vla", "--listen", "127.0.0.1:0"]);
    let remote = eval_json(&["--executor", "openpi", "--upstream", &vla.url]);
    let local = eval_json(&[]);
    assert_eq!(summary(&remote), summary(&local));
    assert!(summary(&remote).iter().any(|r| r.2 > 0.0), "{remote}");
    assert_eq!(remote["settings"]["executor"]["kind"], "openpi");

    // Bad executor options fail loudly.
    for (args, expected) in [
        (vec!["--executor", "openpi"], "needs --upstream"),
        (vec!["--executor", "vla"], "unknown executor"),
        (
            vec!["--executor", "serve", "--upstream", "ws://127.0.0.1:1"],
            "use --method codegraph",
        ),
        (
            vec!["--executor", "openpi", "--upstream", "ws://127.0.0.1:1"],
            "not reachable",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_codegraph"))
            .args(["eval", "--episodes", "1"])
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && stderr.contains(expected),
            "{args:?}: {stderr}"
        );
    }
}

#[test]
fn eval_as_the_robot_client_of_codegraph_serve_matches_in_process() {
    // The deployed topology: simulator (robot) -> codegraph serve -> VLA (scripted, over openpi).
    let vla = listening(&["sim", "vla", "--listen", "127.0.0.1:0"]);
    let server = serve(&vla.url);
    let served = eval_json_of(
        "pick-place-twice",
        "codegraph",
        &[
            "--ideal",
            "--distractors",
            "colour",
            "--executor",
            "serve",
            "--upstream",
            &server.url,
        ],
    );
    // The server sees the simulator's exact segmentation: compare with the ideal world. (With
    // identical distractors the two part ways: serve confirms G_0 over one frame, eval over
    // three, and a second red cube beside the first can swap identities in one and not the
    // other.)
    let local = eval_json_of(
        "pick-place-twice",
        "codegraph",
        &["--ideal", "--distractors", "colour"],
    );
    assert_eq!(summary(&served), summary(&local));
    assert!(summary(&served)[0].2 > 0.99, "{served}");
    assert_eq!(served["settings"]["executor"]["kind"], "serve");
}

/// A robot on Pick-and-Place Twice (seed 3) through a `codegraph serve` binary in front of the
/// scripted VLA; `kill -9` of serve after `crash_after` requests, then a new serve on the same
/// `serve_args`. Returns `(step, subtask, resumed)` per request and whether the task succeeded.
fn robot_through_serve(
    serve_args: &[&str],
    episode: &str,
    crash_after: Option<usize>,
) -> (Vec<(u64, String, bool)>, bool) {
    use codegraph_eval::{actions_from_rows, ScriptedVla};
    let vla = codegraph_policy::Server::bind(
        "127.0.0.1:0",
        std::sync::Arc::new(ScriptedVla),
        codegraph_policy::ServerConfig::default(),
    )
    .unwrap()
    .spawn()
    .unwrap();
    let upstream = vla.url();
    let start = || {
        let mut args = vec!["serve", "--listen", "127.0.0.1:0", "--upstream", &upstream];
        args.extend_from_slice(serve_args);
        listening(&args)
    };
    let task = TaskKind::PickPlaceTwice;
    let mut sim = Sim::new(task, 3, SimConfig::default()).unwrap();
    let mut serve = start();
    let mut client = PolicyClient::connect(&serve.url, fast()).unwrap();
    let mut steps = Vec::new();
    for i in 0..200 {
        if Some(i) == crash_after {
            serve.child.kill().unwrap(); // SIGKILL: no chance to save anything on the way out
            serve.child.wait().unwrap();
            serve = start();
            client = PolicyClient::connect(&serve.url, fast()).unwrap();
        }
        let mut request = ground_truth_request(&sim, task.instruction());
        request.insert(codegraph_serve::EPISODE_KEY, Value::Str(episode.into()));
        let response = client.infer(&request).unwrap();
        let entry = codegraph_serve::ServeEntry::from_response(&response).unwrap();
        steps.push((entry.step, entry.subtask.clone(), entry.resumed));
        if entry.done {
            break;
        }
        let rows = codegraph_policy::actions(&response).unwrap();
        for action in actions_from_rows(&rows).unwrap() {
            sim.step(&action);
        }
    }
    (steps, codegraph_sim::progress(&sim).success)
}

#[test]
fn kill_9_of_serve_with_a_state_dir_loses_no_task() {
    let dir = codegraph_test_support::TempDir::new("serve-state");
    let state = dir.path().to_string_lossy().into_owned();
    let args = ["--reference-planners", "--state-dir", &state];
    let (straight, ok) = robot_through_serve(&args, "straight", None);
    assert!(ok, "the uninterrupted run must succeed: {straight:?}");
    let first = &straight[0].1;
    let crash_after = straight.iter().position(|s| &s.1 != first).unwrap() + 2;
    let (resumed, ok) = robot_through_serve(&args, "crashed", Some(crash_after));
    let mut expected = straight.clone();
    expected[crash_after].2 = true;
    assert_eq!(
        resumed, expected,
        "resumed at the same step, no subtask repeated"
    );
    assert!(ok);
    // Without --state-dir the same kill starts the task over at step 0 with the first subtask.
    let (lost, _) = robot_through_serve(&["--reference-planners"], "lost", Some(crash_after));
    assert_eq!(lost[crash_after], (0, first.clone(), false));
}
