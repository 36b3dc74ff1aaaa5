//! A runtime killed mid-task resumes from its snapshot without repeating completed subtasks.
//! The test re-runs its own binary as the child (`CODEGRAPH_RESUME_CHILD=DIR`), which drives
//! `swap_cups.py` on a symbolic world persisted in DIR, one step per ~40 ms, until the parent
//! kills it; the parent then resumes in process.

#![allow(clippy::unwrap_used)]

mod world;

use world::WorldExt as _;

use codegraph_planner::{Planner, PlannerBackend, PlannerLimits, PlannerSession};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const CHILD_ENV: &str = "CODEGRAPH_RESUME_CHILD";

fn source() -> String {
    std::fs::read_to_string(format!(
        "{}/../../planners/swap_cups.py",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn initial_world() -> world::World {
    use world::obj;
    world::World::new(
        "swap the black cup and the blue cup, start with the blue cup",
        vec![
            obj("cup_1", "black cup", "cup", Some("black")),
            obj("cup_2", "blue cup", "cup", Some("blue")),
            obj("plate_1", "plate", "plate", None),
            obj("plate_2", "plate", "plate", None),
            obj("plate_3", "plate", "plate", None),
        ],
    )
    .place("cup_1", "on", "plate_1")
    .place("cup_2", "on", "plate_2")
}

/// The world's persisted form: parents and holding (the robot's physical state survives a
/// runtime crash; the planner's memory survives only through its snapshot).
fn save_world(dir: &Path, w: &world::World) {
    let state = serde_json::json!({"parents": w.parents, "holding": w.holding});
    // Atomically, as the kill can land mid-write (a torn file read back as empty JSON made this
    // test flaky).
    let tmp = dir.join("world.json.tmp");
    std::fs::write(&tmp, state.to_string()).unwrap();
    std::fs::rename(&tmp, dir.join("world.json")).unwrap();
}

fn load_world(dir: &Path) -> world::World {
    let mut w = initial_world();
    if let Ok(text) = std::fs::read_to_string(dir.join("world.json")) {
        let state: serde_json::Value = serde_json::from_str(&text).unwrap();
        w.parents = serde_json::from_value(state["parents"].clone()).unwrap();
        w.holding = serde_json::from_value(state["holding"].clone()).unwrap();
    }
    w
}

/// Runs steps until done; logs every issued subtask to `log.txt`. Returns the log lines.
fn run(dir: &Path, pause: Duration) -> Vec<String> {
    let source = source();
    let planner = Planner::compile(&source, "swap_cups.py", PlannerLimits::default()).unwrap();
    let mut session = PlannerSession::new(
        PlannerBackend::InProcess(Box::new(planner)),
        &source,
        Some(dir.join("planner.snapshot.json")),
    )
    .unwrap();
    let mut w = load_world(dir);
    for _ in 0..30 {
        let step = session.step_view(w.view()).unwrap();
        if step.done {
            break;
        }
        let mut log = std::fs::read_to_string(dir.join("log.txt")).unwrap_or_default();
        log.push_str(&step.subtask);
        log.push('\n');
        std::fs::write(dir.join("log.txt"), log).unwrap();
        w.apply_ok(&step, false);
        save_world(dir, &w);
        std::thread::sleep(pause);
    }
    std::fs::read_to_string(dir.join("log.txt"))
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect()
}

#[test]
fn child_task_runner() {
    // Only does work when spawned by `killed_runtime_resumes_without_repeating`.
    if let Ok(dir) = std::env::var(CHILD_ENV) {
        run(Path::new(&dir), Duration::from_millis(40));
    }
}

#[test]
fn killed_runtime_resumes_without_repeating() {
    let dir: PathBuf =
        std::env::temp_dir().join(format!("codegraph-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_task_runner", "--nocapture"])
        .env(CHILD_ENV, &dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once it has issued three subtasks (mid-task: the swap takes six).
    let started = Instant::now();
    loop {
        let lines = std::fs::read_to_string(dir.join("log.txt")).map_or(0, |t| t.lines().count());
        if lines >= 3 {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "child made no progress"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = std::fs::read_to_string(dir.join("log.txt"))
        .unwrap()
        .lines()
        .count();
    assert!(before < 6, "the child finished before it was killed");

    let mut log = run(&dir, Duration::ZERO);
    // A kill between logging a subtask and the world taking it re-issues that one subtask (it
    // was in flight, not completed): consecutive repeats are allowed, nothing else.
    log.dedup();
    let expected = [
        "pick up the blue cup",
        "put the blue cup on the plate",
        "pick up the black cup",
        "put the black cup on the plate",
        "pick up the blue cup",
        "put the blue cup on the plate",
    ];
    assert_eq!(log, expected, "resumed after {before} subtasks");
    let w = load_world(&dir);
    assert!(
        w.rests("cup_1", "on", "plate_2") && w.rests("cup_2", "on", "plate_1"),
        "{:?}",
        w.parents
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_snapshot_of_another_planner_is_refused() {
    let dir = std::env::temp_dir().join(format!("codegraph-resume-other-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("s.json");
    let good = "def policy(graph):\n    graph.task_memory.append(1)\n    return ('done', [])\n";
    let planner = Planner::compile(good, "a.py", PlannerLimits::default()).unwrap();
    let mut session = PlannerSession::new(
        PlannerBackend::InProcess(Box::new(planner)),
        good,
        Some(path.clone()),
    )
    .unwrap();
    session.step_view(initial_world().view()).unwrap();
    let other = "def policy(graph):\n    return ('done', [])\n";
    let planner = Planner::compile(other, "b.py", PlannerLimits::default()).unwrap();
    let err = PlannerSession::new(
        PlannerBackend::InProcess(Box::new(planner)),
        other,
        Some(path.clone()),
    )
    .unwrap_err();
    assert!(err.to_string().contains("another planner"), "{err}");
    std::fs::write(&path, "{ not json").unwrap();
    let planner = Planner::compile(good, "a.py", PlannerLimits::default()).unwrap();
    let err = PlannerSession::new(
        PlannerBackend::InProcess(Box::new(planner)),
        good,
        Some(path),
    )
    .unwrap_err();
    assert!(err.to_string().contains("snapshot"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_merge_renames_the_bound_plate_in_memory_and_snapshot() {
    let dir = std::env::temp_dir().join(format!("codegraph-resume-merge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("s.json");
    let source = source();
    let planner = Planner::compile(&source, "swap_cups.py", PlannerLimits::default()).unwrap();
    let mut session = PlannerSession::new(
        PlannerBackend::InProcess(Box::new(planner)),
        &source,
        Some(path.clone()),
    )
    .unwrap();
    let step = session.step_view(initial_world().view()).unwrap();
    let memory = serde_json::to_string(&step.task_memory).unwrap();
    assert!(memory.contains("plate_3"), "the buffer is bound: {memory}");
    let merged = [(
        codegraph_core::ObjectId::new("plate_3"),
        codegraph_core::ObjectId::new("plate_9"),
    )];
    session.rename_in_memory(&merged).unwrap();
    for text in [
        serde_json::to_string(&session.snapshot().task_memory).unwrap(),
        std::fs::read_to_string(&path).unwrap(),
    ] {
        assert!(
            text.contains("plate_9") && !text.contains("plate_3"),
            "{text}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
