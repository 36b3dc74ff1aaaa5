//! Task boundaries and persistence of the serve transform (`codegraph-serve`) on simulator
//! requests: episode ids and resets, parking on a dropped connection, and `--state-dir`
//! (freeze after every request, thaw after a crash, expiry, damaged files).

mod common;

use codegraph_eval::ground_truth_request;
use codegraph_policy::Value;
use codegraph_serve::{
    CodeGraphServe, CodeGraphTransform, PlannerSource, ServeConfig, StateDirConfig, EPISODE_KEY,
    RESET_KEY,
};
use codegraph_sim::{Sim, SimConfig, TaskKind};
use codegraph_test_support::TempDir;
use common::{error, reference_planner, request, transform};

fn step_of(t: &mut CodeGraphTransform, extra: &[(&str, Value)]) -> (u64, bool) {
    let mut r = request(TaskKind::PickPlaceTwice);
    for (k, v) in extra {
        r.insert(k, v.clone());
    }
    let entry = t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
    (entry.step, entry.resumed)
}

#[test]
fn reset_and_episode_ids_start_new_tasks() {
    let mut t = transform();
    let id = |s: &str| (EPISODE_KEY, Value::Str(s.into()));
    assert_eq!(step_of(&mut t, &[id("a")]).0, 0);
    assert_eq!(step_of(&mut t, &[id("a")]).0, 1);
    assert_eq!(step_of(&mut t, &[]).0, 2, "no id: the same task");
    assert_eq!(step_of(&mut t, &[id("b")]).0, 0, "a new id");
    assert_eq!(step_of(&mut t, &[id("b")]).0, 1);
    assert_eq!(step_of(&mut t, &[(RESET_KEY, Value::Bool(true))]).0, 0);
    let mut r = request(TaskKind::PickPlaceTwice);
    r.insert(EPISODE_KEY, Value::Float(1.5));
    assert!(error(&mut t, r).contains("must be a str or an int"));
    let mut r = request(TaskKind::PickPlaceTwice);
    r.insert(RESET_KEY, Value::Str("yes".into()));
    assert!(error(&mut t, r).contains("must be a bool"));
}

#[test]
fn after_done_the_next_request_is_a_new_task() {
    let serve = CodeGraphServe::new(ServeConfig::new(
        PlannerSource::File(
            "done.py".into(),
            "def policy(graph):\n    return ('done', [])\n".into(),
        ),
        None,
    ));
    let mut t = serve.transform();
    for _ in 0..2 {
        let mut r = request(TaskKind::PickPlaceTwice);
        let entry = t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
        assert!(entry.done);
        assert_eq!(entry.step, 0);
    }
}

#[test]
fn a_reconnecting_robot_with_its_episode_id_resumes_the_task() {
    let (name, source) = reference_planner(TaskKind::PickPlaceTwice);
    let serve = CodeGraphServe::new(ServeConfig::new(
        PlannerSource::File(name.into(), source.into()),
        None,
    ));
    let id = (EPISODE_KEY, Value::Int(7));
    let mut first = serve.transform();
    step_of(&mut first, std::slice::from_ref(&id));
    step_of(&mut first, std::slice::from_ref(&id));
    drop(first); // the connection drops mid-task
    let mut other = serve.transform();
    assert_eq!(
        step_of(&mut other, &[(EPISODE_KEY, Value::Int(8))]),
        (0, false),
        "another episode id does not take it"
    );
    let mut anonymous = serve.transform();
    assert_eq!(
        step_of(&mut anonymous, &[]),
        (0, false),
        "no episode id, no resume"
    );
    let mut again = serve.transform();
    assert_eq!(
        step_of(&mut again, std::slice::from_ref(&id)),
        (2, true),
        "graph and task memory carried over"
    );
    assert_eq!(step_of(&mut again, &[id]), (3, false));
}

/// What one closed-loop run through serve transforms and the scripted VLA showed.
#[derive(Debug, PartialEq)]
struct LoopRun {
    /// `(step, subtask, resumed)` per request.
    steps: Vec<(u64, String, bool)>,
    success: bool,
    final_graph: serde_json::Value,
}

/// Pick-and-Place Twice (seed 3) through serve. With `crash_after` = k, the serve instance is
/// thrown away after k requests (its in-memory parking with it, as `kill -9` would) and a new
/// one on the same state directory takes the robot's next request.
fn closed_loop(state_dir: Option<&std::path::Path>, crash_after: Option<usize>) -> LoopRun {
    use codegraph_eval::{actions_from_rows, ScriptedVla};
    use codegraph_policy::Handler as _;
    let task = TaskKind::PickPlaceTwice;
    let (name, source) = reference_planner(task);
    let new_serve = || {
        let serve = CodeGraphServe::new(ServeConfig::new(
            PlannerSource::File(name.into(), source.into()),
            None,
        ));
        match state_dir {
            Some(dir) => serve
                .with_state_dir(StateDirConfig::new(dir))
                .unwrap_or_else(|e| panic!("{e}")),
            None => serve,
        }
    };
    let mut sim = Sim::new(task, 3, SimConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut serve = new_serve();
    let mut transform = serve.transform();
    let mut vla = ScriptedVla;
    let mut steps = Vec::new();
    for i in 0..200 {
        if Some(i) == crash_after {
            std::mem::forget(transform); // no Drop: nothing is parked, as after kill -9
            serve = new_serve();
            transform = serve.transform();
        }
        let mut request = ground_truth_request(&sim, task.instruction());
        request.insert(EPISODE_KEY, Value::Str("robot-1".into()));
        let entry = transform
            .rewrite(&mut request)
            .unwrap_or_else(|e| panic!("step {i}: {e}"));
        steps.push((entry.step, entry.subtask.clone(), entry.resumed));
        if entry.done {
            break;
        }
        let response = vla.infer(request).unwrap_or_else(|e| panic!("{e}"));
        let rows = codegraph_policy::actions(&response).unwrap_or_else(|e| panic!("{e}"));
        for action in actions_from_rows(&rows).unwrap_or_else(|e| panic!("{e}")) {
            sim.step(&action);
        }
    }
    LoopRun {
        steps,
        success: codegraph_sim::progress(&sim).success,
        final_graph: transform
            .graph()
            .map(|g| g.to_json_value().unwrap_or_else(|e| panic!("{e}")))
            .unwrap_or_default(),
    }
}

#[test]
fn with_a_state_dir_a_task_survives_a_crash_exactly() {
    let straight = closed_loop(None, None);
    assert!(straight.success, "the uninterrupted run must succeed");
    let subtasks: Vec<&str> = straight.steps.iter().map(|s| s.1.as_str()).collect();
    // Crash after the first subtask is finished and the second has started.
    let second = subtasks
        .iter()
        .position(|s| *s != subtasks[0])
        .unwrap_or_else(|| panic!("one subtask only: {subtasks:?}"));
    let crash_after = second + 2;
    eprintln!(
        "{} steps, subtasks {:?}; crash after {crash_after}",
        subtasks.len(),
        {
            let mut u = subtasks.clone();
            u.dedup();
            u
        }
    );
    let dir = TempDir::new("state-dir");
    let resumed = closed_loop(Some(dir.path()), Some(crash_after));
    let mut expected = straight.steps.clone();
    expected[crash_after].2 = true;
    assert_eq!(
        resumed.steps, expected,
        "same steps, subtasks and graph after the crash"
    );
    assert_eq!(resumed.final_graph, straight.final_graph);
    assert!(resumed.success);
    assert!(
        std::fs::read_dir(dir.path())
            .unwrap_or_else(|e| panic!("{e}"))
            .next()
            .is_none(),
        "a finished task's state is deleted"
    );

    // Without a state dir the same crash starts the task over: the finished first subtask is
    // issued again at step 0 (the effect the state dir removes).
    let lost = closed_loop(None, Some(crash_after));
    assert_eq!(lost.steps[crash_after], (0, subtasks[0].to_owned(), false));
}

#[test]
fn a_damaged_or_foreign_task_state_starts_the_task_over() {
    let dir = TempDir::new("state-dir-bad");
    let (name, source) = reference_planner(TaskKind::PickPlaceTwice);
    let serve = |source: &str| {
        CodeGraphServe::new(ServeConfig::new(
            PlannerSource::File(name.into(), source.into()),
            None,
        ))
        .with_state_dir(StateDirConfig::new(dir.path()))
        .unwrap_or_else(|e| panic!("{e}"))
    };
    let id = (EPISODE_KEY, Value::Int(9));
    let first = serve(source);
    let mut t = first.transform();
    step_of(&mut t, std::slice::from_ref(&id));
    step_of(&mut t, std::slice::from_ref(&id));
    std::mem::forget(t);
    // Another planner now: its memory would not fit, so the task starts over.
    let other = format!("{source}\n# edited\n");
    let mut t = serve(&other).transform();
    assert_eq!(step_of(&mut t, std::slice::from_ref(&id)), (0, false));
    std::mem::forget(t);
    // A torn or edited file is refused the same way, never a panic.
    let file = state_file(dir.path());
    std::fs::write(&file, b"{\"schema\": \"codegraph.serve-task/v1\", \"step\"")
        .unwrap_or_else(|e| panic!("{e}"));
    let mut t = serve(source).transform();
    assert_eq!(step_of(&mut t, &[id]), (0, false));
}

#[test]
fn an_expired_task_state_is_not_resumed() {
    let dir = TempDir::new("state-dir-ttl");
    let (name, source) = reference_planner(TaskKind::PickPlaceTwice);
    let serve = || {
        CodeGraphServe::new(ServeConfig::new(
            PlannerSource::File(name.into(), source.into()),
            None,
        ))
        .with_state_dir(StateDirConfig::new(dir.path()))
        .unwrap_or_else(|e| panic!("{e}"))
    };
    let id = (EPISODE_KEY, Value::Str("old".into()));
    let mut t = serve().transform();
    step_of(&mut t, std::slice::from_ref(&id));
    step_of(&mut t, std::slice::from_ref(&id));
    std::mem::forget(t);
    let file = state_file(dir.path());
    let mut state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&file).unwrap_or_else(|e| panic!("{e}")))
            .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(state["schema"], "codegraph.serve-task/v1");
    // Written two days ago: past the default TTL of 24 h.
    let two_days_ms = 2 * 24 * 3600 * 1000;
    let saved = state["saved_unix_ms"].as_u64().unwrap_or_default();
    state["saved_unix_ms"] = (saved - two_days_ms).into();
    std::fs::write(&file, state.to_string()).unwrap_or_else(|e| panic!("{e}"));
    let mut t = serve().transform();
    assert_eq!(step_of(&mut t, &[id]), (0, false), "expired: a new task");
}

/// The one task state file in `dir`.
fn state_file(dir: &std::path::Path) -> std::path::PathBuf {
    std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "json"))
        .unwrap_or_else(|| panic!("no state file"))
}

/// The request with a phantom purple plate (id 9999, a 12x12 block in the top-left corner) in
/// the shoulder view only.
fn with_phantom(mut r: Value) -> Value {
    let seg = common::shoulder_segmentation(&mut r).unwrap_or_else(|| panic!("no segmentation"));
    if let Some(Value::NdArray(ids)) = seg.get_mut("ids") {
        let width = ids.shape[1];
        ids.modify(|data| {
            for y in 0..12 {
                for x in 0..12 {
                    let i = 4 * (y * width + x);
                    data[i..i + 4].copy_from_slice(&9999i32.to_le_bytes());
                }
            }
        });
    }
    if let Some(Value::Array(objects)) = seg.get_mut("objects") {
        objects.push(Value::Map(vec![
            ("id".into(), Value::Int(9999)),
            ("label".into(), Value::Str("plate".into())),
            ("color".into(), Value::Str("purple".into())),
        ]));
    }
    r
}

#[test]
fn a_g0_object_seen_once_in_one_view_is_dropped_and_the_planner_binds_again() {
    let mut t = transform();
    let mut first = with_phantom(request(TaskKind::PickPlaceTwice));
    t.rewrite(&mut first).unwrap_or_else(|e| panic!("{e}"));
    let graph = t.graph().unwrap_or_else(|| panic!("no graph"));
    let phantom = graph
        .nodes()
        .iter()
        .find(|n| n.attributes.get("color").map(String::as_str) == Some("purple"))
        .map_or_else(
            || panic!("the phantom is in G_0: {:?}", graph.nodes()),
            |n| n.id.clone(),
        );
    let real = graph.nodes().len() - 1;
    // The reference planner bound the phantom as one of its plates at step 0.
    let memory = serde_json::to_string(&graph.task_memory).unwrap_or_default();
    assert!(memory.contains(phantom.as_str()), "{memory}");
    // The next frame does not show it: it is gone, and nothing points at it.
    let mut second = request(TaskKind::PickPlaceTwice);
    let entry = t.rewrite(&mut second).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(entry.step, 1);
    let graph = t.graph().unwrap_or_else(|| panic!("no graph"));
    assert!(graph.node(phantom.as_str()).is_none());
    assert_eq!(graph.nodes().len(), real, "the real objects stay");
    assert!(graph
        .edges()
        .iter()
        .all(|e| e.src != phantom && e.dst != phantom));
    let memory = serde_json::to_string(&graph.task_memory).unwrap_or_default();
    assert!(!memory.contains(phantom.as_str()), "{memory}");
    assert!(!entry.relevant.contains(&phantom));
    // The confirmed objects stay when a frame does not show them (occlusion, not deletion).
    let mut third = request(TaskKind::PickPlaceTwice);
    if let Some(Value::Map(entries)) = third.get_mut(codegraph_serve::SEGMENTATION_KEY) {
        for (_, view) in entries.iter_mut() {
            if let Some(Value::Array(objects)) = view.get_mut("objects") {
                objects.clear();
            }
        }
    }
    t.rewrite(&mut third).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.graph().map(|g| g.nodes().len()), Some(real));
}

fn serving(name: &str, source: &str) -> CodeGraphTransform {
    CodeGraphServe::new(ServeConfig::new(
        PlannerSource::File(name.into(), source.into()),
        None,
    ))
    .transform()
}

#[test]
fn a_planner_that_raises_keeps_the_robot_on_its_last_subtask_for_a_few_frames() {
    let planner = "def policy(graph):\n    if graph.step == 0:\n        cube = graph.find('cube')[0]\n        return ('pick up the ' + cube.name, [cube.id])\n    raise RuntimeError('lost the cube')\n";
    let mut t = serving("flaky.py", planner);
    let mut r = request(TaskKind::PickPlaceTwice);
    let first = t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        first.subtask.starts_with("pick up the"),
        "{}",
        first.subtask
    );
    for step in 1..=u64::from(codegraph_planner::PLANNER_RETRY_STEPS) {
        let mut r = request(TaskKind::PickPlaceTwice);
        let held = t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((held.step, &held.subtask), (step, &first.subtask));
        assert_eq!(held.relevant, first.relevant);
    }
    // One raise more than the budget: the error reaches the robot.
    let said = error(&mut t, request(TaskKind::PickPlaceTwice));
    assert!(said.contains("lost the cube"), "{said}");
}

#[test]
fn a_planner_that_raises_before_its_first_subtask_is_asked_again_at_the_next_frame() {
    let planner = "def policy(graph):\n    if graph.step == 0:\n        raise RuntimeError('no cube yet')\n    cube = graph.find('cube')[0]\n    return ('pick up the ' + cube.name, [cube.id])\n";
    let mut t = serving("late.py", planner);
    // Nothing to keep doing yet: the robot is told why.
    let said = error(&mut t, request(TaskKind::PickPlaceTwice));
    assert!(said.contains("no cube yet"), "{said}");
    let mut r = request(TaskKind::PickPlaceTwice);
    let entry = t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        entry.subtask.starts_with("pick up the"),
        "{}",
        entry.subtask
    );
    assert_eq!(entry.step, 1, "the same task, one frame later");
}

#[test]
fn a_reset_discards_the_task_parked_for_that_episode() {
    let (name, source) = reference_planner(TaskKind::PickPlaceTwice);
    let serve = CodeGraphServe::new(ServeConfig::new(
        PlannerSource::File(name.into(), source.into()),
        None,
    ));
    let id = (EPISODE_KEY, Value::Str("e".into()));
    let reset = (RESET_KEY, Value::Bool(true));
    // A first connection gets three steps into the task, then drops: the task is parked.
    let mut first = serve.transform();
    for _ in 0..3 {
        step_of(&mut first, std::slice::from_ref(&id));
    }
    drop(first);
    // The robot reconnects and resets: a new task, one step in, then that connection drops.
    let mut second = serve.transform();
    assert_eq!(step_of(&mut second, &[id.clone(), reset]), (0, false));
    assert_eq!(step_of(&mut second, std::slice::from_ref(&id)), (1, false));
    drop(second);
    // The next connection resumes the task after the reset, not the one it abandoned.
    let mut third = serve.transform();
    assert_eq!(step_of(&mut third, std::slice::from_ref(&id)), (2, true));
}

#[test]
fn of_two_serves_sharing_a_state_dir_the_newest_task_state_wins() {
    let (name, source) = reference_planner(TaskKind::PickPlaceTwice);
    let dir = TempDir::new("state-dir-shared");
    let serve = || {
        CodeGraphServe::new(ServeConfig::new(
            PlannerSource::File(name.into(), source.into()),
            None,
        ))
        .with_state_dir(StateDirConfig::new(dir.path()))
        .unwrap()
    };
    let (a, b) = (serve(), serve());
    let id = (EPISODE_KEY, Value::Str("shared".into()));
    let mut on_a = a.transform();
    step_of(&mut on_a, std::slice::from_ref(&id));
    step_of(&mut on_a, std::slice::from_ref(&id));
    drop(on_a); // parked in a at step 1
    let mut on_b = b.transform();
    assert_eq!(step_of(&mut on_b, std::slice::from_ref(&id)), (2, true));
    assert_eq!(step_of(&mut on_b, std::slice::from_ref(&id)), (3, false));
    drop(on_b);
    // Back to a: its parked copy is two steps behind the saved state b wrote.
    let mut again = a.transform();
    assert_eq!(step_of(&mut again, std::slice::from_ref(&id)), (4, true));
    drop(again); // parked in a at step 4
                 // The robot resets its episode on b: a's parked copy is further on, but abandoned.
    let reset = [id.clone(), (RESET_KEY, Value::Bool(true))];
    let mut on_b = b.transform();
    assert_eq!(step_of(&mut on_b, &reset), (0, false));
    drop(on_b);
    let mut after_reset = a.transform();
    assert_eq!(
        step_of(&mut after_reset, std::slice::from_ref(&id)),
        (1, true),
        "a resumed the task the robot abandoned on b"
    );
}

#[test]
fn a_saved_planner_runs_after_a_restart_only_if_synthesis_verified_it() {
    let chat = codegraph_test_support::FakeChat::answering(common::MOVE_ONCE);
    let tmp = TempDir::new("state-dir-synth");
    let (states, cache) = (tmp.join("states"), tmp.join("cache"));
    let serve = || {
        let endpoint = common::fake_endpoint(&chat.url);
        CodeGraphServe::new(ServeConfig::new(
            PlannerSource::Synthesize {
                endpoint,
                cache_dir: Some(cache.clone()),
            },
            None,
        ))
        .with_state_dir(StateDirConfig::new(&states))
        .unwrap()
    };
    let id = [
        (EPISODE_KEY, Value::Str("s".into())),
        (
            "prompt",
            Value::Str("put the red cube on the other plate".into()),
        ),
    ];
    let mut first = serve().transform();
    step_of(&mut first, &id);
    step_of(&mut first, &id);
    std::mem::forget(first); // killed
                             // Restarted: the saved planner is the one synthesis verified (it is in the cache).
    let mut resumed = serve().transform();
    assert_eq!(step_of(&mut resumed, &id), (2, true));
    std::mem::forget(resumed);
    // Someone rewrites the saved planner: after the next restart it is not run.
    let file = state_file(&states);
    let mut state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    // The source and the fingerprint its planner snapshot carries, consistently.
    let forged = "def policy(graph):\n    return ('done', [])\n";
    state["planner_source"] = forged.into();
    state["planner"]["planner_fingerprint"] = codegraph_planner::fingerprint(forged).into();
    std::fs::write(&file, state.to_string()).unwrap();
    let mut restarted = serve().transform();
    assert_eq!(
        step_of(&mut restarted, &id),
        (0, false),
        "the task starts over with the verified planner"
    );
    assert!(
        std::fs::read_dir(&states)
            .unwrap()
            .flatten()
            .any(|e| e.file_name().to_string_lossy().ends_with(".json.rejected")),
        "the tampered state is set aside"
    );
    assert_eq!(
        chat.calls(),
        1,
        "the verified planner came from the cache after that"
    );
}

/// `a` cut to its top-left quarter (an image `[h, w, c]` or an id image `[h, w]`).
fn quarter(a: &codegraph_policy::NdArray) -> codegraph_policy::NdArray {
    let (h, w) = (a.shape[0], a.shape[1]);
    let cell = a.data.len() / (h * w); // bytes per pixel
    let (h2, w2) = (h / 2, w / 2);
    let mut data = Vec::with_capacity(h2 * w2 * cell);
    for row in 0..h2 {
        data.extend_from_slice(&a.data[row * w * cell..(row * w + w2) * cell]);
    }
    let mut shape = a.shape.clone();
    shape[0] = h2;
    shape[1] = w2;
    codegraph_policy::NdArray {
        dtype: a.dtype,
        shape,
        data: data.into(),
    }
}

#[test]
fn a_request_that_fails_changes_no_task() {
    let (name, source) = reference_planner(TaskKind::PickPlaceTwice);
    let dir = TempDir::new("state-dir-fail");
    let mut t = CodeGraphServe::new(ServeConfig::new(
        PlannerSource::File(name.into(), source.into()),
        None,
    ))
    .with_state_dir(StateDirConfig::new(dir.path()))
    .unwrap()
    .transform();
    let id = (EPISODE_KEY, Value::Str("f".into()));
    assert_eq!(step_of(&mut t, std::slice::from_ref(&id)), (0, false));
    assert_eq!(step_of(&mut t, std::slice::from_ref(&id)), (1, false));
    let saved = std::fs::read(state_file(dir.path())).unwrap();
    // The state cannot be written (a directory stands at its path): the request fails, says
    // why, and the task stays at step 1, in memory as on disk.
    let path = state_file(dir.path());
    std::fs::remove_file(&path).unwrap();
    std::fs::create_dir(&path).unwrap();
    std::fs::write(path.join("occupied"), "").unwrap();
    let mut r = request(TaskKind::PickPlaceTwice);
    r.insert(id.0, id.1.clone());
    let said = error(&mut t, r);
    assert!(said.contains("task state"), "{said}");
    std::fs::remove_dir_all(&path).unwrap();
    std::fs::write(&path, &saved).unwrap();
    assert_eq!(step_of(&mut t, std::slice::from_ref(&id)), (2, false));
    // The cameras change resolution mid-task: refused, and the task stays where it was.
    let mut r = request(TaskKind::PickPlaceTwice);
    r.insert(id.0, id.1.clone());
    for key in ["observation/image", "observation/wrist_image"] {
        if let Some(Value::NdArray(image)) = r.get_mut(key) {
            *image = quarter(image);
        }
        if let Some(Value::NdArray(ids)) = r
            .get_mut(codegraph_serve::SEGMENTATION_KEY)
            .and_then(|s| s.get_mut(key))
            .and_then(|s| s.get_mut("ids"))
        {
            *ids = quarter(ids);
        }
    }
    let said = error(&mut t, r);
    assert!(!said.is_empty());
    assert_eq!(step_of(&mut t, std::slice::from_ref(&id)), (3, false));
}
