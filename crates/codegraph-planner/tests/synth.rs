//! Synthesis against a local HTTP server on 127.0.0.1 that replays recorded completions.

#![allow(clippy::unwrap_used)]

mod world;

use codegraph_planner::{synthesize, Endpoint, HttpChat, PlannerError, SynthRequest, TaskFamily};
use codegraph_test_support::{fenced, FakeChat, Reply};
use world::{obj, World, WorldExt};

/// Serves `replies` in order (the last one repeats); the base URL and the chat server, whose
/// `requests()` are the bodies seen.
fn serve(replies: Vec<Reply>) -> (String, FakeChat) {
    let chat = FakeChat::start(replies);
    (chat.url.clone(), chat)
}

fn completion(content: &str) -> Reply {
    Reply::completion(content)
}

fn client(url: &str, timeout_secs: u64) -> HttpChat {
    HttpChat::new(Endpoint {
        base_url: url.into(),
        model: "test-model".into(),
        api_key: None,
        timeout_secs,
        max_retries: 3,
        backoff_ms: 10,
    })
}

fn reference() -> String {
    std::fs::read_to_string(format!(
        "{}/../../planners/swap_cups.py",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn request() -> SynthRequest {
    let g0 = World::new(
        "swap the plates of the black cup and the blue cup, start with the blue cup",
        vec![
            obj("cup_1", "black cup", "cup", Some("black")),
            obj("cup_2", "blue cup", "cup", Some("blue")),
            obj("plate_1", "yellow plate", "plate", Some("yellow")),
            obj("plate_2", "pink plate", "plate", Some("pink")),
            obj("plate_3", "green plate", "plate", Some("green")),
        ],
    )
    .place("cup_1", "on", "plate_1")
    .place("cup_2", "on", "plate_3")
    .view();
    SynthRequest {
        instruction: g0.instruction.clone(),
        g0,
        task: Some(TaskFamily::SwapCups),
        max_rounds: 3,
        trials: 6,
        worker: None,
    }
}

#[test]
fn a_correct_planner_in_one_round() {
    let (url, seen) = serve(vec![completion(&fenced(&reference()))]);
    let out = synthesize(&client(&url, 5), &request(), None).unwrap();
    assert_eq!(out.rounds, 1);
    assert!(out.report.unwrap().passed());
    let first: serde_json::Value = serde_json::from_str(&seen.requests()[0]).unwrap();
    assert_eq!(first["model"], "test-model");
    let user = first["messages"][1]["content"].as_str().unwrap();
    assert!(
        user.contains("start with the blue cup")
            && user.contains("\"plate_3\"")
            && user.contains("pick_place_twice.py")
    );
    assert!(first["messages"][0]["content"]
        .as_str()
        .unwrap()
        .contains("graph.task_memory"));
}

#[test]
fn a_syntax_error_is_repaired_with_its_traceback() {
    let (url, seen) = serve(vec![
        completion(&fenced("def policy(graph)\n    return 1\n")),
        completion(&fenced(&reference())),
    ]);
    let out = synthesize(&client(&url, 5), &request(), None).unwrap();
    assert_eq!(out.rounds, 2);
    let second = &seen.requests()[1];
    assert!(
        second.contains("does not compile") && second.contains("SyntaxError"),
        "{second}"
    );
}

#[test]
fn a_planner_that_never_passes_fails_after_k_rounds() {
    // Declares the swap done one transfer early.
    let broken = reference().replace("    if k >= len(plan):\n", "    if k >= len(plan) - 1:\n");
    assert_ne!(broken, reference(), "the breakage must apply");
    let (url, seen) = serve(vec![completion(&fenced(&broken))]);
    let err = synthesize(&client(&url, 5), &request(), None).unwrap_err();
    assert!(
        matches!(&err, PlannerError::NoConvergence { rounds: 3, last } if last.contains("goal_reached")),
        "{err}"
    );
    assert_eq!(seen.requests().len(), 3);
}

#[test]
fn loops_and_imports_are_stopped_by_the_sandbox_and_repaired() {
    let (url, seen) = serve(vec![
        completion(&fenced(
            "def policy(graph):\n    while True:\n        pass\n",
        )),
        completion(&fenced(
            "import os\n\ndef policy(graph):\n    return (str(os.listdir('/')), [])\n",
        )),
        completion(&fenced(&reference())),
    ]);
    // Candidates run in the sandbox worker subprocess, as `codegraph synth` does.
    let mut req = request();
    req.worker = Some(codegraph_planner::WorkerCommand {
        program: env!("CARGO_BIN_EXE_codegraph-planner-worker").into(),
        args: vec![],
    });
    let out = synthesize(&client(&url, 5), &req, None).unwrap();
    assert_eq!(out.rounds, 3);
    let seen = seen.requests();
    assert!(seen[1].contains("time limit"), "{}", seen[1]);
    assert!(seen[2].contains("no filesystem"), "{}", seen[2]);
}

#[test]
fn malformed_responses_are_clear_errors() {
    for (body, expected) in [
        ("not json", "not JSON"),
        (r#"{"object": "error"}"#, "no choices[0].message.content"),
    ] {
        let (url, _) = serve(vec![Reply::raw(200, body)]);
        let err = synthesize(&client(&url, 5), &request(), None).unwrap_err();
        assert!(
            matches!(&err, PlannerError::Llm { reason } if reason.contains(expected)),
            "{err}"
        );
    }
    let (url, _) = serve(vec![Reply::raw(401, r#"{"error": "bad key"}"#)]);
    let err = synthesize(&client(&url, 5), &request(), None).unwrap_err();
    assert!(err.to_string().contains("401"), "{err}");
    let (url, _) = serve(vec![completion("I cannot help with that.")]);
    let err = synthesize(&client(&url, 5), &request(), None).unwrap_err();
    assert!(err.to_string().contains("no ```python code block"), "{err}");
}

#[test]
fn rate_limits_back_off_then_succeed() {
    let busy = Reply::raw(429, r#"{"error": "rate limited"}"#);
    let (url, seen) = serve(vec![busy.clone(), busy, completion(&fenced(&reference()))]);
    let out = synthesize(&client(&url, 5), &request(), None).unwrap();
    assert_eq!(out.rounds, 1);
    assert_eq!(seen.requests().len(), 3);
}

#[test]
fn timeouts_are_retried_then_reported() {
    let (url, seen) = serve(vec![Reply::raw(200, "{}").delayed(2_500)]);
    let err = synthesize(&client(&url, 1), &request(), None).unwrap_err();
    assert!(
        matches!(&err, PlannerError::Llm { reason } if reason.contains("gave up after 3 retries")),
        "{err}"
    );
    assert_eq!(seen.requests().len(), 4);
}

#[test]
fn no_endpoint_configured_is_a_clear_message() {
    std::env::remove_var(codegraph_planner::BASE_URL_ENV);
    let err = Endpoint::configure(None, None).unwrap_err();
    assert!(
        err.to_string().contains("no LLM endpoint configured")
            && err.to_string().contains("--base-url"),
        "{err}"
    );
}

#[test]
fn results_are_cached_by_instruction_graph_and_model() {
    let dir = std::env::temp_dir().join(format!("codegraph-synth-cache-{}", std::process::id()));
    let (url, seen) = serve(vec![completion(&fenced(&reference()))]);
    let chat = client(&url, 5);
    let first = synthesize(&chat, &request(), Some(&dir)).unwrap();
    let again = synthesize(&chat, &request(), Some(&dir)).unwrap();
    assert_eq!((first.rounds, again.rounds), (1, 0));
    assert_eq!(first.source, again.source);
    assert_eq!(
        seen.requests().len(),
        1,
        "the second call came from the cache"
    );
    let mut other = request();
    other.instruction.push_str(" carefully");
    let _ = synthesize(&chat, &other, Some(&dir)).unwrap();
    assert_eq!(
        seen.requests().len(),
        2,
        "another instruction is another key"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_new_instruction_gets_a_goal_written_and_checked() {
    let planner = "def policy(graph):\n    cube = graph.find('cube')[0]\n    plate = graph.find('plate', color='yellow')[0]\n    if graph.has(cube.id, 'on', plate.id) and graph.holding is None:\n        return ('done', [])\n    if graph.holding is not None:\n        return ('put the ' + cube.name + ' on the ' + plate.name, [cube.id, plate.id])\n    return ('pick up the ' + cube.name, [cube.id])\n";
    let without_goal = fenced(planner);
    let with_goal = fenced(&format!("{planner}\n\ndef goal(g0, g):\n    c = g.find('cube')[0]\n    p = g.find('plate', color='yellow')[0]\n    return g.has(c.id, 'on', p.id) and g.holding is None\n"));
    let (url, seen) = serve(vec![completion(&without_goal), completion(&with_goal)]);
    let g0 = World::new(
        "put the red cube on the yellow plate",
        vec![
            obj("cube_1", "red cube", "cube", Some("red")),
            obj("plate_1", "yellow plate", "plate", Some("yellow")),
            obj("plate_2", "green plate", "plate", Some("green")),
        ],
    )
    .place("cube_1", "on", "plate_2")
    .view();
    let request = SynthRequest {
        instruction: g0.instruction.clone(),
        g0,
        task: None,
        max_rounds: 3,
        trials: 4,
        worker: None,
    };
    let out = synthesize(&client(&url, 5), &request, None).unwrap();
    assert_eq!(out.rounds, 2);
    let report = out.report.unwrap();
    assert!(
        report.passed() && report.checks.iter().any(|c| c.name == "goal_consistent"),
        "{report:#?}"
    );
    let seen = seen.requests();
    assert!(
        seen[0].contains("Also define `goal(g0, g)`"),
        "the prompt asks for a goal"
    );
    assert!(
        seen[1].contains("must also define goal(g0, g)"),
        "{}",
        seen[1]
    );
}
