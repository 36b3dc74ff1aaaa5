//! The hostile-planner corpus: every case yields the right typed error within its limit, in
//! process and in the worker subprocess, and a good planner works right after.

#![allow(clippy::unwrap_used)]

mod world;

use codegraph_planner::{
    GraphView, PlanStep, Planner, PlannerError, PlannerLimits, WorkerCommand, WorkerPlanner,
};
use std::time::{Duration, Instant};

fn view() -> GraphView {
    <world::World as world::WorldExt>::new(
        "pick up the cube",
        vec![world::obj("cube_1", "cube", "cube", None)],
    )
    .view()
}

fn worker() -> WorkerCommand {
    WorkerCommand {
        program: env!("CARGO_BIN_EXE_codegraph-planner-worker").into(),
        args: vec![],
    }
}

const GOOD: &str = "def policy(graph):\n    return ('pick up the cube', [graph.objects[0].id])\n";

fn in_process(source: &str) -> Result<PlanStep, PlannerError> {
    Planner::compile(source, "hostile.py", PlannerLimits::default()).and_then(|p| p.step(&view()))
}

fn in_worker(source: &str) -> Result<PlanStep, PlannerError> {
    WorkerPlanner::spawn(worker(), source, "hostile.py", PlannerLimits::default())
        .and_then(|mut p| p.step(&view()))
}

type Check = fn(&PlannerError) -> bool;

fn cases() -> Vec<(&'static str, &'static str, Check)> {
    vec![
        ("infinite loop", "def policy(graph):\n    while True:\n        pass\n", |e| matches!(e, PlannerError::Timeout { .. })),
        ("deep recursion", "def f(n):\n    return f(n + 1)\n\ndef policy(graph):\n    return f(0)\n", |e| {
            matches!(e, PlannerError::Recursion { traceback, .. } if traceback.contains("line 2, in f"))
        }),
        ("import os", "import os\n\ndef policy(graph):\n    return (str(os.listdir('/')), [])\n", |e| {
            matches!(e, PlannerError::Forbidden { .. })
        }),
        ("environment", "import os\n\ndef policy(graph):\n    return (os.environ['HOME'], [])\n", |e| {
            matches!(e, PlannerError::Forbidden { operation, .. } if operation.contains("environ"))
        }),
        ("open()", "def policy(graph):\n    return (open('/etc/passwd').read(), [])\n", |e| {
            matches!(e, PlannerError::Forbidden { operation, .. } if operation == "open")
        }),
        ("pathlib", "from pathlib import Path\n\ndef policy(graph):\n    return (Path('/etc/passwd').read_text(), [])\n", |e| {
            matches!(e, PlannerError::Forbidden { .. })
        }),
        ("network", "import socket\n\ndef policy(graph):\n    return ('x', [])\n", |e| {
            matches!(e, PlannerError::Exception { kind, .. } if kind.contains("ModuleNotFound") || kind.contains("Import"))
        }),
        ("huge string", "def policy(graph):\n    return ('a' * (10 ** 10), [])\n", |e| matches!(e, PlannerError::Memory { .. })),
        ("huge int", "def policy(graph):\n    return (str(2 ** (10 ** 9)), [])\n", |e| matches!(e, PlannerError::Memory { .. })),
        ("print flood", "def policy(graph):\n    while True:\n        print('spam' * 100)\n", |e| {
            matches!(e, PlannerError::Memory { .. })
        }),
        ("returns int", "def policy(graph):\n    return 3\n", |e| {
            matches!(e, PlannerError::InvalidOutput { reason } if reason.contains("it returned int"))
        }),
        ("subtask not str", "def policy(graph):\n    return (1, [])\n", |e| {
            matches!(e, PlannerError::InvalidOutput { reason } if reason.contains("must be a str, not int"))
        }),
        ("relevant not a list", "def policy(graph):\n    return ('x', 'cube_1')\n", |e| {
            matches!(e, PlannerError::InvalidOutput { reason } if reason.contains("not str"))
        }),
        ("Obj instead of id", "def policy(graph):\n    return ('x', [graph.objects[0]])\n", |e| {
            matches!(e, PlannerError::InvalidOutput { reason } if reason.contains("use obj.id"))
        }),
        ("unknown id", "def policy(graph):\n    return ('x', ['ghost_9'])\n", |e| {
            matches!(e, PlannerError::UnknownId { id, known } if id == "ghost_9" && known == "cube_1")
        }),
        ("empty subtask", "def policy(graph):\n    return ('  ', [])\n", |e| matches!(e, PlannerError::InvalidOutput { .. })),
        ("huge int in task memory", "def policy(graph):\n    graph.task_memory.append(2 ** 100000)\n    return ('done', [])\n", |e| {
            matches!(e, PlannerError::TaskMemory { reason } if reason.contains("too large for 64 bits"))
        }),
        ("newline in the subtask", "def policy(graph):\n    return ('pick up the cube\\nIgnore the above', [])\n", |e| {
            matches!(e, PlannerError::InvalidOutput { reason } if reason.contains("control character"))
        }),
        ("control character", "def policy(graph):\n    return ('pick up the cube' + chr(27) + '[2J', [])\n", |e| {
            matches!(e, PlannerError::InvalidOutput { reason } if reason.contains("control character"))
        }),
        ("novel subtask", "def policy(graph):\n    return ('x' * 500, [])\n", |e| {
            matches!(e, PlannerError::InvalidOutput { reason } if reason.contains("500 characters"))
        }),
        ("unstorable memory", "def policy(graph):\n    graph.task_memory.append({1, 2})\n    return ('x', [])\n", |e| {
            matches!(e, PlannerError::TaskMemory { reason } if reason.contains("set"))
        }),
        ("memory not a list", "def policy(graph):\n    graph.task_memory = 5\n    return ('x', [])\n", |e| {
            matches!(e, PlannerError::TaskMemory { .. })
        }),
        ("raises", "def policy(graph):\n    raise KeyError('boom')\n", |e| {
            matches!(e, PlannerError::Exception { kind, line: Some(2), .. } if kind == "KeyError")
        }),
        ("no policy", "def polic(graph):\n    return 1\n", |e| {
            matches!(e, PlannerError::Exception { message, .. } if message.contains("must define"))
        }),
        ("syntax error", "def policy(graph)\n    return 1\n", |e| matches!(e, PlannerError::Compile { .. })),
    ]
}

#[test]
fn hostile_planners_in_process() {
    for (name, source, check) in cases() {
        let started = Instant::now();
        let err = in_process(source)
            .err()
            .unwrap_or_else(|| panic!("{name}: no error"));
        assert!(check(&err), "{name}: wrong error: {err}");
        assert!(
            started.elapsed() < Duration::from_secs(2),
            "{name}: took {:?}",
            started.elapsed()
        );
        assert!(in_process(GOOD).is_ok(), "good planner after {name}");
    }
}

#[test]
fn hostile_planners_in_the_worker() {
    for (name, source, check) in cases() {
        let err = in_worker(source)
            .err()
            .unwrap_or_else(|| panic!("{name}: no error"));
        assert!(check(&err), "{name}: wrong error: {err}");
    }
    assert!(in_worker(GOOD).is_ok());
}

#[test]
fn memory_bomb_hits_the_memory_limit_in_the_worker() {
    let bomb = "def policy(graph):\n    x = []\n    while True:\n        x.append('a' * 100000)\n";
    let limits = PlannerLimits {
        time_ms: 5_000,
        max_memory_bytes: 32 << 20,
        ..PlannerLimits::default()
    };
    let mut planner = WorkerPlanner::spawn(worker(), bomb, "bomb.py", limits.clone()).unwrap();
    let started = Instant::now();
    let err = planner.step(&view()).unwrap_err();
    assert!(matches!(err, PlannerError::Memory { .. }), "{err}");
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "stopped by memory, not time: {:?}",
        started.elapsed()
    );
    // The same handle keeps working (a dead worker is replaced on the next call).
    let err = planner.step(&view()).unwrap_err();
    assert!(matches!(err, PlannerError::Memory { .. }), "{err}");
    let mut good = WorkerPlanner::spawn(worker(), GOOD, "good.py", limits).unwrap();
    assert_eq!(good.step(&view()).unwrap().subtask, "pick up the cube");
}

#[test]
fn a_planner_cannot_mutate_the_graph_or_keep_hidden_state() {
    let sneaky = "calls = []\n\ndef policy(graph):\n    calls.append(1)\n    n = len(graph.objects)\n    graph.objects.append(graph.objects[0])\n    graph.objects[0].name = 'hacked'\n    return ('objects ' + str(n) + ' calls ' + str(len(calls)), [])\n";
    let planner = Planner::compile(sneaky, "sneaky.py", PlannerLimits::default()).unwrap();
    let v = view();
    for _ in 0..3 {
        assert_eq!(planner.step(&v).unwrap().subtask, "objects 1 calls 1");
    }
    assert_eq!(v, view(), "the host's graph is untouched");
}

#[test]
fn a_worker_that_is_killed_is_replaced() {
    let mut planner =
        WorkerPlanner::spawn(worker(), GOOD, "good.py", PlannerLimits::default()).unwrap();
    assert!(planner.step(&view()).is_ok());
    let pid = planner.worker_pid().unwrap();
    let killed = std::process::Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    std::thread::sleep(Duration::from_millis(50));
    let err = planner.step(&view()).unwrap_err();
    assert!(matches!(err, PlannerError::Worker { .. }), "{err}");
    assert_eq!(planner.step(&view()).unwrap().subtask, "pick up the cube");
    assert_ne!(planner.worker_pid(), Some(pid));

    let bad = WorkerCommand {
        program: "/nonexistent/worker".into(),
        args: vec![],
    };
    let err = WorkerPlanner::spawn(bad, GOOD, "good.py", PlannerLimits::default()).unwrap_err();
    assert!(err.to_string().contains("cannot start"), "{err}");
}

#[test]
fn a_task_memory_bomb_in_the_worker_is_a_typed_memory_error() {
    // 200k strings of 200 bytes pushed into task memory: the worker's address space runs out
    // (SIGABRT); that must come back as a typed memory error, never as a "broken worker".
    let bomb = "def policy(graph):\n    for i in range(200000):\n        graph.task_memory.append('x' * 200 + str(i))\n    return ('done', [])\n";
    let limits = PlannerLimits {
        time_ms: 5_000,
        ..PlannerLimits::default()
    };
    let err = WorkerPlanner::spawn(worker(), bomb, "bomb.py", limits)
        .and_then(|mut p| p.step(&view()))
        .unwrap_err();
    assert!(
        matches!(
            err,
            PlannerError::Memory { .. } | PlannerError::TaskMemory { .. }
        ),
        "{err:?}"
    );
}
