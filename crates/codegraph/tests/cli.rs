//! CLI output snapshots.

#![allow(clippy::unwrap_used)]

use codegraph_test_support::{FakeChat, TempDir};
use std::process::Command;

fn codegraph(args: &[&str]) -> (String, String, i32) {
    let out = Command::new(env!("CARGO_BIN_EXE_codegraph"))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run codegraph: {e}"));
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        out.status.code().unwrap_or(-1),
    )
}

#[test]
fn demo_writes_the_report_and_pictures() {
    let tmp = TempDir::new("demo");
    let dir = tmp.path().to_owned();
    let (stdout, stderr, code) =
        codegraph(&["demo", "--episodes", "1", "--out", &dir.to_string_lossy()]);
    assert_eq!(code, 0, "{stderr}");
    // The table is the result: on stdout (so `codegraph demo > table.md` keeps it).
    assert!(stdout.contains("| swap-cups | codegraph | 1 |"), "{stdout}");
    assert!(!stderr.contains("| swap-cups |"), "{stderr}");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    insta::assert_snapshot!(names.join("\n"));
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        report.contains("| pick-place-twice | codegraph | 1 | PnP Once |"),
        "{report}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().map(Vec::len), Some(12));
    // Table 3: codegraph and no-mask for each task at clutter 0 and 4 (the main run), and with
    // one kind of distractor at a time (8 of a colour or a class, the 2 identical ones).
    assert!(
        stdout.contains("| task | method | episodes | clutter 0 | clutter 4 | 8 colour only | 8 class only | 2 both only |"),
        "{stdout}"
    );
    assert!(
        report.contains("## Table 3: success by clutter level"),
        "{report}"
    );
    let cells = json["settings"]["table3"].as_array().unwrap();
    assert_eq!(cells.len(), 3 * 2 * 5);
    assert!(cells.iter().all(|c| c["episodes"] == 1));
    // The headline world is the realistic one, and the conditions say so.
    assert!(
        stdout.contains("Conditions: 1 episodes per cell (seeds 0-0), clutter 4 (distractors: every kind), noisy perception"),
        "{stdout}"
    );
    assert!(stdout.contains("grasp failure 5 %"), "{stdout}");
    let grasp_failure = json["settings"]["sim"]["grasp_failure"]
        .as_f64()
        .unwrap_or(0.0);
    assert!((grasp_failure - 0.05).abs() < 1e-6, "{grasp_failure}");
    let logs = std::fs::read_dir(dir.join("logs")).unwrap().count();
    assert_eq!(logs, 12);
    // A logged episode replays step for step.
    let log = dir.join("logs/place-and-stack_codegraph_seed0.jsonl");
    let (stdout, stderr, code) = codegraph(&["replay", &log.to_string_lossy()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.starts_with("reproduced:"), "{stdout}");
    // --key-frames: per subtask change the raw and masked shoulder views, the raw wrist view
    // and the graph, and the sheet.
    let frames = dir.join("frames");
    let (stdout, stderr, code) = codegraph(&[
        "replay",
        &log.to_string_lossy(),
        "--key-frames",
        &frames.to_string_lossy(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("reproduced:"), "{stdout}");
    let names: Vec<String> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let count = |suffix: &str| names.iter().filter(|n| n.ends_with(suffix)).count();
    assert!(count("_given.png") >= 2, "{names:?}");
    assert_eq!(count("_raw.png"), count("_given.png") + 1, "{names:?}");
    assert_eq!(count("_graph.json"), count("_raw.png"), "{names:?}");
    assert_eq!(count("_wrist.png"), count("_raw.png"), "{names:?}");
    assert!(names.iter().any(|n| n == "contact_sheet.svg"), "{names:?}");
    let graph = std::fs::read_to_string(frames.join("step00_graph.json")).unwrap();
    let graph: serde_json::Value = serde_json::from_str(&graph).unwrap();
    assert_eq!(graph["schema"], "codegraph.graph/v1", "{graph}");
    let png = std::fs::read(frames.join("step00_given.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
}

#[test]
fn eval_json_reports_each_task_and_method() {
    let (stdout, stderr, code) = codegraph(&[
        "eval",
        "--task",
        "pick-place-twice",
        "--method",
        "codegraph,markovian",
        "--episodes",
        "2",
        "--json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    // --json: stdout is one JSON document, nothing else.
    let doc: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let rows = doc["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for key in [
        "episodes",
        "success_rate",
        "milestone_rate",
        "mean_steps",
        "planner_us",
        "step_ms",
        "failures",
    ] {
        assert!(rows[0].get(key).is_some(), "missing {key}");
    }
    assert_eq!(rows[0]["success_rate"], 1.0);
    assert_eq!(rows[1]["method"], "markovian");
    let (stdout, stderr, code) = codegraph(&[
        "eval",
        "--task",
        "place-and-stack",
        "--method",
        "codegraph",
        "--episodes",
        "1",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.starts_with("| task | method |"),
        "table on stdout: {stdout}"
    );
    let (_, stderr, code) = codegraph(&["eval", "--method", "oracle"]);
    assert_eq!(code, 1);
    assert!(stderr.contains("unknown method `oracle`"), "{stderr}");
    for zero in ["--episodes", "--threads"] {
        let (_, stderr, code) = codegraph(&["eval", zero, "0"]);
        assert_eq!(code, 2, "{zero} 0");
        assert!(stderr.contains("must be at least 1"), "{stderr}");
    }
}

#[test]
fn bad_usage_exits_2() {
    let (_, stderr, code) = codegraph(&["frobnicate"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("unrecognized subcommand"), "{stderr}");
}

fn repo(path: &str) -> String {
    format!("{}/../../{path}", env!("CARGO_MANIFEST_DIR"))
}

/// A file in a temp dir that lives as long as the test binary.
fn temp_file(name: &str, text: &str) -> String {
    static DIR: std::sync::OnceLock<TempDir> = std::sync::OnceLock::new();
    let dir = DIR.get_or_init(|| TempDir::new("cli"));
    dir.write(name, text).to_string_lossy().into_owned()
}

#[test]
fn plan_json_in_the_worker() {
    let (stdout, stderr, code) = codegraph(&[
        "plan",
        "--planner",
        &repo("planners/swap_cups.py"),
        "--graph",
        &repo("examples/swap_cups_g0.json"),
        "--json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let mut doc: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert!(doc["elapsed_us"].as_u64().is_some());
    doc["elapsed_us"] = 0.into();
    insta::assert_json_snapshot!(doc);
}

#[test]
fn plan_human_output_with_memory() {
    let memory = temp_file(
        "memory.json",
        r#"[{"swap_plan": [["cup_2", "plate_3"], ["cup_1", "plate_2"], ["cup_2", "plate_1"]]}, {"done": 0}]"#,
    );
    let (stdout, stderr, code) = codegraph(&[
        "plan",
        "--planner",
        &repo("planners/swap_cups.py"),
        "--graph",
        &repo("examples/swap_cups_g0.json"),
        "--memory",
        &memory,
        "--in-process",
    ]);
    assert_eq!(code, 0, "{stderr}");
    insta::with_settings!({filters => vec![(r"elapsed: .*", "elapsed: [time]")]}, {
        insta::assert_snapshot!(stdout);
    });
}

#[test]
fn plan_errors_exit_1_with_the_traceback() {
    let planner = temp_file(
        "bad.py",
        "def policy(graph):\n    x = graph.get('nope').name\n    return (x, [])\n",
    );
    let (_, stderr, code) = codegraph(&[
        "plan",
        "--planner",
        &planner,
        "--graph",
        &repo("examples/swap_cups_g0.json"),
    ]);
    assert_eq!(code, 1);
    assert!(
        stderr.contains("AttributeError") && stderr.contains("line 2, in policy"),
        "{stderr}"
    );

    let graph = temp_file("g.json", r#"{"schema": "codegraph.graph/v9"}"#);
    let (_, stderr, code) = codegraph(&[
        "plan",
        "--planner",
        &repo("planners/swap_cups.py"),
        "--graph",
        &graph,
    ]);
    assert_eq!(code, 1);
    assert!(
        stderr.contains("not a codegraph.graph/v1 document"),
        "{stderr}"
    );

    let (_, stderr, code) = codegraph(&["plan", "--planner", "/nonexistent.py", "--graph", &graph]);
    assert_eq!(code, 1);
    assert!(
        stderr.contains("cannot read the planner /nonexistent.py"),
        "{stderr}"
    );
}

#[test]
fn sim_render_writes_both_views() {
    let tmp = TempDir::new("render");
    let dir = tmp.path().to_owned();
    let (_, stderr, code) = codegraph(&[
        "sim",
        "render",
        "--task",
        "swap-cups-blue",
        "--seed",
        "2",
        "--clutter",
        "3",
        "--out",
        &dir.to_string_lossy(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    insta::assert_snapshot!(names.join("\n"));
    for name in &names {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{name}");
    }
    let (_, stderr, code) = codegraph(&[
        "sim",
        "render",
        "--task",
        "juggle",
        "--out",
        &dir.to_string_lossy(),
    ]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("invalid value 'juggle'") && stderr.contains("swap-cups"),
        "{stderr}"
    );
    // A group renders every variant.
    let (_, stderr, code) = codegraph(&[
        "sim",
        "render",
        "--task",
        "swap-cups",
        "--out",
        &dir.join("group").to_string_lossy(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(std::fs::read_dir(dir.join("group")).unwrap().count(), 8);
}

#[test]
fn verify_passes_reference_planners_and_fails_broken_ones() {
    let (stdout, stderr, code) = codegraph(&[
        "verify",
        "--planner",
        &repo("planners/place_and_stack.py"),
        "--task",
        "place-and-stack",
    ]);
    assert_eq!(code, 0, "{stderr}");
    insta::assert_snapshot!(stdout);
    let broken = temp_file("loop.py", "def policy(graph):\n    return ('pick up the ' + graph.objects[0].name, [graph.objects[0].id])\n");
    let (stdout, stderr, code) = codegraph(&[
        "verify",
        "--planner",
        &broken,
        "--task",
        "pick-place-twice",
        "--json",
    ]);
    assert_eq!(code, 1);
    assert!(stderr.contains("checks failed"), "{stderr}");
    let doc: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let terminates = doc["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "terminates")
        .unwrap();
    assert_eq!(terminates["passed"], false);
}

#[test]
fn synth_without_an_endpoint_says_how_to_configure_one() {
    let out = Command::new(env!("CARGO_BIN_EXE_codegraph"))
        .args([
            "synth",
            "--instruction",
            "swap the cups",
            "--graph",
            &repo("examples/swap_cups_g0.json"),
            "--out",
            "/tmp/x.py",
        ])
        .env_remove("OPENAI_BASE_URL")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("no LLM endpoint configured") && stderr.contains("--base-url"),
        "{stderr}"
    );
}

#[test]
fn synth_writes_the_planner_and_its_report() {
    let planner = std::fs::read_to_string(repo("planners/swap_cups.py")).unwrap();
    let chat = FakeChat::answering(&format!("```python\n{planner}```"));
    let url = chat.url.clone();
    let tmp = TempDir::new("synth-cli");
    let dir = tmp.path().to_owned();
    // An unwritable --out fails before any LLM call.
    let (_, stderr, code) = codegraph(&[
        "synth",
        "--instruction",
        "swap the cups",
        "--graph",
        &repo("examples/swap_cups_g0.json"),
        "--out",
        "/proc/codegraph/planner.py",
        "--base-url",
        &url,
        "--model",
        "replay",
    ]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("cannot write /proc/codegraph/planner.py"),
        "{stderr}"
    );
    assert_eq!(
        chat.calls(),
        0,
        "no LLM call before the output is known to be writable"
    );
    let out = dir.join("swap.py");
    let (_, stderr, code) = codegraph(&[
        "synth",
        "--instruction",
        "swap the plates of the black cup and the blue cup, start with the blue cup",
        "--graph",
        &repo("examples/swap_cups_g0.json"),
        "--out",
        &out.to_string_lossy(),
        "--base-url",
        &url,
        "--model",
        "replay",
        "--task",
        "swap-cups",
        "--cache",
        &dir.join("cache").to_string_lossy(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(std::fs::read_to_string(&out)
        .unwrap()
        .contains("def policy(graph)"));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("swap.verify.json")).unwrap())
            .unwrap();
    assert_eq!(report["rounds"], 1);
    assert!(report["verification"]["checks"]
        .as_array()
        .unwrap()
        .iter()
        .all(|c| c["passed"] == true));
}

#[test]
fn serve_refuses_an_empty_api_key_instead_of_running_open() {
    for (flag, env) in [
        ("--api-key", "CODEGRAPH_API_KEY"),
        ("--upstream-api-key", "CODEGRAPH_UPSTREAM_API_KEY"),
    ] {
        let args = [
            "serve",
            "--upstream",
            "ws://127.0.0.1:1",
            "--reference-planners",
            flag,
            "",
        ];
        let out = Command::new(env!("CARGO_BIN_EXE_codegraph"))
            .args(args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(&format!("{flag} is empty")), "{stderr}");
        // The same from the environment variable.
        let out = Command::new(env!("CARGO_BIN_EXE_codegraph"))
            .args(&args[..4])
            .env(env, "")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(env), "{stderr}");
    }
}

#[test]
fn serve_refuses_bad_options_before_listening() {
    let broken = temp_file("broken.py", "def policy(graph)\n    return 1\n");
    let bad_threshold = temp_file("relations-nan.json", r#"{"near_max_distance": -1.0}"#);
    let unknown_field = temp_file("relations-typo.json", r#"{"container_class": ["tray"]}"#);
    let cases: [&[&str]; 7] = [
        &[
            "serve",
            "--upstream",
            "http://gpu-box:8000",
            "--planner",
            &broken,
        ],
        &[
            "serve",
            "--upstream",
            "ws://127.0.0.1:1",
            "--planner",
            &broken,
        ],
        &[
            "serve",
            "--upstream",
            "ws://127.0.0.1:1",
            "--planner",
            "/nonexistent/planner.py",
        ],
        &["serve", "--upstream", "ws://127.0.0.1:1"],
        &[
            "serve",
            "--upstream",
            "ws://127.0.0.1:1",
            "--reference-planners",
            "--log-dir",
            "/proc/codegraph/logs",
        ],
        &[
            "serve",
            "--upstream",
            "ws://127.0.0.1:1",
            "--reference-planners",
            "--relations",
            &bad_threshold,
        ],
        &[
            "serve",
            "--upstream",
            "ws://127.0.0.1:1",
            "--reference-planners",
            "--relations",
            &unknown_field,
        ],
    ];
    let mut report = String::new();
    for args in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_codegraph"))
            .args(args)
            .env_remove("OPENAI_BASE_URL")
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let hide = |t: &str| {
            t.replace(&broken, "BROKEN.py")
                .replace(&bad_threshold, "RELATIONS-NAN.json")
                .replace(&unknown_field, "RELATIONS-TYPO.json")
        };
        let stderr = hide(&String::from_utf8_lossy(&out.stderr));
        report.push_str(&format!(
            "$ codegraph {}\n{stderr}\n",
            hide(&args.join(" "))
        ));
    }
    insta::assert_snapshot!(report);
}

/// The plain place-and-stack planner (a test fixture of codegraph-eval).
fn plain_planner(file: &str) -> String {
    repo(&format!(
        "crates/codegraph-eval/tests/plain_planners/{file}"
    ))
}

fn read_json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The episode log's header line.
fn log_header(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap();
    serde_json::from_str(text.lines().next().unwrap()).unwrap()
}

#[test]
fn eval_runs_the_planner_it_is_given_and_names_it() {
    let tmp = TempDir::new("eval-planner");
    let planner = plain_planner("place_and_stack.py");
    let source = std::fs::read_to_string(&planner).unwrap();
    let out = tmp.join("out");
    let (_, stderr, code) = codegraph(&[
        "eval",
        "--task",
        "place-and-stack",
        "--method",
        "codegraph,vlm-loop",
        "--episodes",
        "1",
        "--planner",
        &planner,
        "--out",
        &out.to_string_lossy(),
    ]);
    // vlm-loop needs an endpoint; the error says so before any episode runs.
    assert_eq!(code, 1, "{stderr}");
    assert!(stderr.contains("--base-url"), "{stderr}");
    let (_, stderr, code) = codegraph(&[
        "eval",
        "--task",
        "place-and-stack",
        "--method",
        "codegraph,markovian",
        "--episodes",
        "2",
        "--planner",
        &planner,
        "--out",
        &out.to_string_lossy(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let hash = {
        // FNV-1a 64, as codegraph_planner::fingerprint computes it.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in source.bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
        format!("fnv1a64:{h:016x}")
    };
    let report = read_json(&out.join("report.json"));
    for row in report["rows"].as_array().unwrap() {
        assert_eq!(
            row["planners"],
            serde_json::json!([{"file": planner, "fingerprint": hash}]),
            "{row}"
        );
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains(&format!("{planner} ({hash})")), "{md}");
    let header = log_header(&out.join("logs/place-and-stack_codegraph_seed0.jsonl"));
    assert_eq!(header["planner"]["file"], planner.as_str(), "{header}");
    assert_eq!(header["planner"]["fingerprint"], hash.as_str());
    let errors = codegraph_test_support::schema_errors(
        &codegraph_test_support::schema("episode-log.v1.schema.json"),
        &header,
    );
    assert!(errors.is_empty(), "{errors:?}");
    // The reference planner is named too, by its path in the repository.
    let (stdout, stderr, code) = codegraph(&[
        "eval",
        "--task",
        "place-and-stack",
        "--method",
        "codegraph",
        "--episodes",
        "1",
        "--json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let doc: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(
        doc["rows"][0]["planners"][0]["file"],
        "planners/place_and_stack.py"
    );
    // Misuse is a one-line error naming the fix.
    let (_, stderr, code) = codegraph(&["eval", "--episodes", "1", "--planner", &planner]);
    assert_eq!(code, 1);
    assert!(stderr.contains("--planner TASK="), "{stderr}");
    let (_, stderr, code) = codegraph(&[
        "eval",
        "--task",
        "swap-cups",
        "--episodes",
        "1",
        "--planner",
        &format!("place-and-stack={planner}"),
    ]);
    assert_eq!(code, 1);
    assert!(stderr.contains("no selected task runs it"), "{stderr}");
    let (_, stderr, code) = codegraph(&[
        "eval",
        "--task",
        "swap-cups",
        "--planner",
        "/nonexistent/planner.py",
    ]);
    assert_eq!(code, 1);
    assert!(stderr.contains("/nonexistent/planner.py"), "{stderr}");
    // A planner that fails ends its episodes with the planner's error, not the run.
    let broken = tmp.write("broken.py", "def policy(graph):\n    return 1 / 0\n");
    let (stdout, stderr, code) = codegraph(&[
        "eval",
        "--task",
        "pick-place-twice",
        "--method",
        "codegraph",
        "--episodes",
        "1",
        "--planner",
        &broken.to_string_lossy(),
        "--json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let doc: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(doc["rows"][0]["success_rate"], 0.0, "{doc}");
    assert!(
        doc["rows"][0]["failures"]
            .to_string()
            .contains("planner_error"),
        "{doc}"
    );
}

#[test]
fn eval_tracker_config_switches_a_rule_off_and_says_so() {
    let tmp = TempDir::new("eval-tracker-config");
    let config = tmp.write(
        "tracker.json",
        r#"{"rules_off": ["identify_held", "merge"]}"#,
    );
    let (stdout, stderr, code) = codegraph(&[
        "eval",
        "--task",
        "place-and-stack",
        "--method",
        "codegraph",
        "--episodes",
        "1",
        "--tracker-config",
        &config.to_string_lossy(),
        "--json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let doc: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let tracker = &doc["settings"]["tracker"];
    assert_eq!(
        tracker["rules_off"],
        serde_json::json!(["identify_held", "merge"]),
        "{tracker}"
    );
    let conditions = doc["settings"]["conditions"].as_str().unwrap();
    assert!(
        conditions.contains("tracker rules off: identify_held, merge")
            && !conditions.contains("thresholds"),
        "{conditions}"
    );
    // A misspelt rule or a threshold out of range is a one-line error naming the file.
    for (name, text, says) in [
        ("typo.json", r#"{"identify_hold": false}"#, "identify_hold"),
        ("rule.json", r#"{"rules_off": ["sliver"]}"#, "sliver"),
        ("range.json", r#"{"min_score": 3.0}"#, "min_score"),
    ] {
        let bad = tmp.write(name, text);
        let (_, stderr, code) = codegraph(&[
            "eval",
            "--task",
            "place-and-stack",
            "--episodes",
            "1",
            "--tracker-config",
            &bad.to_string_lossy(),
        ]);
        assert_eq!(code, 1, "{stderr}");
        assert!(stderr.contains(name) && stderr.contains(says), "{stderr}");
    }
}

#[test]
fn eval_synth_writes_one_planner_per_instruction_and_runs_it() {
    let planner = std::fs::read_to_string(plain_planner("place_and_stack.py")).unwrap();
    let chat = FakeChat::answering(&codegraph_test_support::fenced(&planner));
    let url = chat.url.clone();
    let tmp = TempDir::new("eval-synth");
    let (out, cache) = (tmp.join("out"), tmp.join("cache"));
    let args = |out: &std::path::Path| {
        vec![
            "eval".to_owned(),
            "--task".into(),
            "place-and-stack".into(),
            "--method".into(),
            "codegraph".into(),
            "--episodes".into(),
            "2".into(),
            "--synth".into(),
            "--base-url".into(),
            url.clone(),
            "--model".into(),
            "replay".into(),
            "--synth-cache".into(),
            cache.to_string_lossy().into_owned(),
            "--out".into(),
            out.to_string_lossy().into_owned(),
        ]
    };
    let first: Vec<String> = args(&out);
    let (_, stderr, code) = codegraph(&first.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("synthesizing the place-and-stack planner"),
        "{stderr}"
    );
    assert_eq!(chat.calls(), 1, "one planner, verified in the first round");
    assert!(
        chat.requests()[0].contains("put the red cube into the cup nearest to it"),
        "the LLM is given the task's instruction"
    );
    let report = read_json(&out.join("report.json"));
    let synthesized = &report["settings"]["synthesized"];
    assert_eq!(synthesized.as_array().unwrap().len(), 1, "{synthesized}");
    assert_eq!(synthesized[0]["task"], "place-and-stack");
    assert_eq!(synthesized[0]["g0_seed"], 0);
    assert_eq!(synthesized[0]["rounds"], 1);
    let file = synthesized[0]["planner"]["file"]
        .as_str()
        .unwrap()
        .to_owned();
    assert!(file.starts_with(&*cache.to_string_lossy()), "{file}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), planner);
    assert_eq!(report["rows"][0]["planners"][0], synthesized[0]["planner"]);
    assert_eq!(report["rows"][0]["episodes"], 2);
    let header = log_header(&out.join("logs/place-and-stack_codegraph_seed1.jsonl"));
    assert_eq!(header["planner"], synthesized[0]["planner"]);
    // A second run takes the planner from the cache: no LLM call.
    let again = tmp.join("again");
    let second = args(&again);
    let (_, stderr, code) = codegraph(&second.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(chat.calls(), 1, "{stderr}");
    let report = read_json(&again.join("report.json"));
    assert_eq!(report["settings"]["synthesized"][0]["rounds"], 0);
    // Without an endpoint --synth says how to give one.
    let out = Command::new(env!("CARGO_BIN_EXE_codegraph"))
        .args(["eval", "--task", "place-and-stack", "--synth"])
        .env_remove("OPENAI_BASE_URL")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--base-url"));
}
