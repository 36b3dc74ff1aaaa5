//! The full loop on the simulator: codegraph solves every task, markovian fails Pick-and-Place
//! Twice for the paper's reason, no-mask does worse under clutter, and planner errors end the
//! episode with their cause.

#![allow(clippy::unwrap_used)]

use codegraph_eval::{run_episode, EpisodeConfig, Method};
use codegraph_sim::{SimConfig, TaskKind};

#[test]
fn codegraph_solves_every_task() {
    let mut failures = Vec::new();
    for task in TaskKind::ALL {
        for seed in 0..4 {
            let r = run_episode(
                &EpisodeConfig::new(task, seed, Method::CodeGraph),
                None,
                None,
            )
            .unwrap();
            if !r.success {
                let subtasks: Vec<&str> = r.records.iter().map(|s| s.subtask.as_str()).collect();
                failures.push(format!(
                    "{} seed {seed}: {:?} after {} steps: {subtasks:?}",
                    task.name(),
                    r.failure,
                    r.steps
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn markovian_fails_pick_place_twice_because_start_and_end_look_alike() {
    for seed in 0..3 {
        let r = run_episode(
            &EpisodeConfig::new(TaskKind::PickPlaceTwice, seed, Method::Markovian),
            None,
            None,
        )
        .unwrap();
        assert!(!r.success, "seed {seed}");
        // It never knows it is done: it keeps moving the cube between the plates.
        assert_eq!(r.failure.as_deref(), Some("step_cap"), "seed {seed}");
        let puts = r
            .records
            .iter()
            .filter(|s| s.subtask.starts_with("put"))
            .count();
        assert!(puts >= 4, "seed {seed}: only {puts} placements");
    }
}

#[test]
fn without_the_clutter_free_cue_clutter_hurts() {
    let rate = |method| {
        let configs: Vec<EpisodeConfig> = [
            TaskKind::PlaceAndStack,
            TaskKind::SwapCupsBlackFirst,
            TaskKind::SwapCupsBlueFirst,
        ]
        .into_iter()
        .flat_map(|task| (0..4).map(move |seed| (task, seed)))
        .map(|(task, seed)| {
            let mut c = EpisodeConfig::new(task, seed, method);
            // Look-alikes in a task object's colour: what raw images confuse and a
            // graph, knowing the classes, does not.
            c.sim = SimConfig {
                clutter: 6,
                distractors: Some(codegraph_sim::DistractorKind::Colour),
                ..SimConfig::default()
            };
            c
        })
        .collect();
        let results = codegraph_eval::run_many(&configs, 2, None, &|_| {}).unwrap();
        results.iter().filter(|r| r.success).count() as f64 / results.len() as f64
    };
    let (masked, raw) = (rate(Method::CodeGraph), rate(Method::NoMask));
    assert!(
        masked >= raw + 0.25,
        "codegraph {masked:.2} vs no-mask {raw:.2}"
    );
}

#[test]
fn a_planner_error_mid_episode_ends_it_with_the_cause() {
    let planner = "def policy(graph):\n    if graph.step >= 2:\n        raise RuntimeError('planner gave up')\n    cube = graph.find('cube')[0]\n    return ('pick up the ' + cube.name, [cube.id])\n";
    let mut config = EpisodeConfig::new(TaskKind::PickPlaceTwice, 0, Method::CodeGraph);
    config.planner = Some(("flaky.py".into(), planner.into()));
    let r = run_episode(&config, None, None).unwrap();
    assert!(!r.success);
    // It raises at every step from 2 on: the robot holds for PLANNER_RETRY_STEPS steps, each
    // recorded with the error, then the error ends the episode.
    let retries = codegraph_planner::PLANNER_RETRY_STEPS as usize;
    assert_eq!(r.records.len(), 2 + retries);
    for held in &r.records[2..] {
        assert!(held.subtask.is_empty(), "{:?}", held.subtask);
        let error = held.planner_error.as_deref().unwrap_or_default();
        assert!(error.contains("planner gave up"), "{error}");
    }
    let cause = r.failure.unwrap();
    assert!(
        cause.starts_with("planner_error") && cause.contains("RuntimeError"),
        "{cause}"
    );
}

#[test]
fn a_planner_that_raises_on_an_incomplete_graph_is_asked_again_on_the_next_one() {
    // Raises at the first two steps (as a planner does when G_0 lacks an object), then plans.
    let planner = "def policy(graph):\n    if graph.step < 2:\n        raise RuntimeError('no cube yet')\n    cube = graph.find('cube')[0]\n    return ('pick up the ' + cube.name, [cube.id])\n";
    let mut config = EpisodeConfig::new(TaskKind::PickPlaceTwice, 0, Method::CodeGraph);
    config.planner = Some(("late.py".into(), planner.into()));
    config.max_steps = 4;
    let r = run_episode(&config, None, None).unwrap();
    assert_eq!(r.records.len(), 4, "{:?}", r.failure);
    assert!(r.records[..2].iter().all(|s| s.planner_error.is_some()));
    assert!(r.records[2..]
        .iter()
        .all(|s| s.planner_error.is_none() && s.subtask.starts_with("pick up the")));
    // Held steps still observe: the step counter the planner sees goes on.
    assert_eq!(r.records[3].step, 3);
    assert_eq!(r.failure.as_deref(), Some("step_cap"));
}

/// Where the arm's tool point is at each control tick.
struct Tcp(Vec<glam::Vec3>);

impl codegraph_eval::TickSink for Tcp {
    fn tick(
        &mut self,
        sim: &codegraph_sim::Sim,
        _action: &codegraph_sim::Action,
    ) -> codegraph_eval::Result<()> {
        self.0.push(sim.proprio().tcp_position);
        Ok(())
    }
}

#[test]
fn while_the_planner_raises_the_arm_looks_from_elsewhere_unless_told_not_to() {
    // A planner that never binds its roles: PLANNER_RETRY_STEPS raises are absorbed, the next
    // one ends it.
    let planner = "def policy(graph):\n    raise ValueError('no black cup on a plate')\n";
    let ticks = |look: bool| {
        let mut config = EpisodeConfig::new(TaskKind::SwapCupsBlueFirst, 3, Method::CodeGraph);
        config.planner = Some(("never.py".into(), planner.into()));
        config.look = look;
        let mut sink = Tcp(Vec::new());
        let r = codegraph_eval::run_loop_observed(
            &config,
            None,
            &mut codegraph_eval::Scripted,
            None,
            None,
            Some(&mut sink),
        )
        .unwrap();
        assert!(r.failure.as_deref().unwrap().starts_with("planner_error"));
        let held = codegraph_planner::PLANNER_RETRY_STEPS as usize;
        assert_eq!(
            r.records.len(),
            held,
            "held steps, then the raise that ends it"
        );
        sink.0
    };
    assert!(ticks(false).is_empty(), "no look: the arm holds");
    let moved = ticks(true);
    let home = codegraph_sim::START_TCP;
    let far = moved
        .iter()
        .map(|p| (p.truncate() - home.truncate()).length())
        .fold(0.0_f32, f32::max);
    // It shifts (at most one step beyond the reach it turns back at), at the height it had.
    assert!(far > 0.05, "the arm looked from where it was: {far} m");
    assert!(
        far <= codegraph_sim::LOOK_REACH_M + codegraph_sim::LOOK_STEP_M + 0.01,
        "{far} m"
    );
    assert!(moved.iter().all(|p| (p.z - home.z).abs() < 0.02));
}

#[test]
fn episodes_are_deterministic_and_logged() {
    let config = EpisodeConfig::new(TaskKind::SwapCupsBlueFirst, 1, Method::CodeGraph);
    let mut a = Vec::new();
    let mut b = Vec::new();
    let ra = run_episode(&config, Some(&mut a), None).unwrap();
    let rb = run_episode(&config, Some(&mut b), None).unwrap();
    let strip = |r: &codegraph_eval::EpisodeResult| {
        r.records
            .iter()
            .map(|s| {
                (
                    s.subtask.clone(),
                    s.relevant.clone(),
                    s.graph.clone(),
                    s.task_memory.clone(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(&ra), strip(&rb));
    let text = String::from_utf8(a).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines.len(),
        ra.records.len() + 2,
        "header, one line per step, end"
    );
    let header: serde_json::Value = serde_json::from_str(lines[0]).unwrap();
    assert_eq!(header["config"]["task"], "swap-cups-blue");
    let step: serde_json::Value = serde_json::from_str(lines[1]).unwrap();
    assert_eq!(step["graph"]["schema"], "codegraph.graph/v1");
    assert!(step["timings"]["planner_us"].as_u64().is_some());
}

#[test]
fn the_same_seed_gives_the_same_episode_on_a_loaded_machine() {
    // Planner limits in eval are CPU time (EVAL_PLANNER_LIMITS), so busy cores change timings
    // only, never an outcome.
    assert!(codegraph_eval::EVAL_PLANNER_LIMITS.cpu_ms.is_some());
    let config = EpisodeConfig::new(TaskKind::PickPlaceTwice, 2, Method::CodeGraph);
    let outcome = |r: &codegraph_eval::EpisodeResult| {
        (
            r.success,
            r.failure.clone(),
            r.records
                .iter()
                .map(|s| (s.subtask.clone(), s.relevant.clone(), s.graph.clone()))
                .collect::<Vec<_>>(),
        )
    };
    let quiet = run_episode(&config, None, None).unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let hogs: Vec<_> = (0..4)
        .map(|_| {
            let stop = std::sync::Arc::clone(&stop);
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    x = std::hint::black_box(
                        x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1),
                    );
                }
            })
        })
        .collect();
    let loaded = run_episode(&config, None, None).unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for h in hogs {
        h.join().unwrap();
    }
    assert_eq!(outcome(&quiet), outcome(&loaded));
}

#[test]
fn replay_reproduces_a_logged_episode_and_spots_tampering() {
    let config = EpisodeConfig::new(TaskKind::PlaceAndStack, 2, Method::CodeGraph);
    let mut log = Vec::new();
    let r = run_episode(&config, Some(&mut log), None).unwrap();
    let text = String::from_utf8(log).unwrap();
    let report = codegraph_eval::replay(&text, "ep.jsonl", None).unwrap();
    assert_eq!(
        (
            report.logged_steps,
            report.matching_steps,
            report.divergence.clone()
        ),
        (r.steps, r.steps, None)
    );
    let tampered = text.replacen("pick up the red cube", "pick up the blue cup", 1);
    let report = codegraph_eval::replay(&tampered, "ep.jsonl", None).unwrap();
    assert!(report.divergence.unwrap().starts_with("step 0"));
    // The end record is part of what must be reproduced: a log without one, or with another
    // outcome, is not reproduced.
    let unfinished = text
        .lines()
        .filter(|l| !l.starts_with("{\"end\""))
        .collect::<Vec<_>>()
        .join("\n");
    let report = codegraph_eval::replay(&unfinished, "ep.jsonl", None).unwrap();
    assert!(report.divergence.unwrap().contains("no end record"));
    let flipped = text.replace("\"success\":true", "\"success\":false");
    assert_ne!(flipped, text);
    let report = codegraph_eval::replay(&flipped, "ep.jsonl", None).unwrap();
    assert!(report.divergence.unwrap().contains("the end differs"));
    assert!(codegraph_eval::replay("{}", "x.jsonl", None).is_err());
    assert!(codegraph_eval::replay("", "x.jsonl", None).is_err());
}

#[test]
fn every_log_line_validates_against_the_episode_log_schema() {
    let validator = codegraph_test_support::schema("episode-log.v1.schema.json");
    for (task, method) in [
        (TaskKind::SwapCupsBlackFirst, Method::CodeGraph),
        (TaskKind::PickPlaceTwice, Method::Markovian),
    ] {
        let mut log = Vec::new();
        let mut config = EpisodeConfig::new(task, 3, method);
        config.noise = Some(codegraph_sim::SegmentationNoise::default());
        config.max_steps = 6;
        // The audit's fields too.
        config.truth = method == Method::CodeGraph;
        run_episode(&config, Some(&mut log), None).unwrap();
        let text = String::from_utf8(log).unwrap();
        let mut decisions = 0;
        for line in text.lines() {
            let value: serde_json::Value = serde_json::from_str(line).unwrap();
            let errors = codegraph_test_support::schema_errors(&validator, &value);
            assert!(errors.is_empty(), "{errors:?}\n{line:.300}");
            decisions += value["decisions"].as_array().map_or(0, Vec::len);
            // And the typed reader takes it.
            serde_json::from_str::<codegraph_eval::EpisodeLogLine>(line).unwrap();
        }
        // The tracker's rules say what they decided (the method's own; a baseline rebuilds
        // its graph every step, so no rule acts).
        assert_eq!(
            decisions > 0,
            method == Method::CodeGraph,
            "{decisions} decisions"
        );
    }
    // The schema is not vacuous: a step without timings fails it.
    let bad = serde_json::json!({"step": 0, "subtask": "pick up the cube", "relevant": [], "done": false, "task_memory": [], "graph": null});
    assert!(!codegraph_test_support::schema_errors(&validator, &bad).is_empty());
}

#[test]
fn the_history_baseline_sees_the_last_four_graphs_and_no_memory() {
    // A planner that reports, in its own task memory, how much history it was shown and how
    // much memory it was given back.
    let planner = "def policy(graph):\n    steps = [h.step for h in graph.history]\n    graph.task_memory.append([len(graph.task_memory), steps])\n    cube = graph.find('cube')[0]\n    return ('pick up the ' + cube.name, [cube.id])\n";
    let mut config = EpisodeConfig::new(TaskKind::PickPlaceTwice, 0, Method::History);
    config.planner = Some(("history.py".into(), planner.into()));
    config.max_steps = 7;
    let r = run_episode(&config, None, None).unwrap();
    let seen: Vec<serde_json::Value> = r
        .records
        .iter()
        .map(|s| s.task_memory.last().cloned().unwrap_or_default())
        .collect();
    let expected: Vec<serde_json::Value> = (0u64..7)
        .map(|k| serde_json::json!([0, (k.saturating_sub(4)..k).collect::<Vec<u64>>()]))
        .collect();
    assert_eq!(seen, expected);
    // The other methods show none.
    config.method = Method::Markovian;
    let r = run_episode(&config, None, None).unwrap();
    assert!(r
        .records
        .iter()
        .all(|s| s.task_memory.last() == Some(&serde_json::json!([0, []]))));
}

#[test]
fn the_truth_audit_names_who_each_node_is_and_changes_nothing_else() {
    let run = |truth: bool| {
        let mut config = EpisodeConfig::new(TaskKind::SwapCupsBlackFirst, 5, Method::CodeGraph);
        config.truth = truth;
        let mut log = Vec::new();
        let r = run_episode(&config, Some(&mut log), None).unwrap();
        (r, String::from_utf8(log).unwrap())
    };
    let (plain, plain_log) = run(false);
    let (audited, audited_log) = run(true);
    assert!(audited.success, "{:?}", audited.failure);
    assert!(!plain_log.contains("\"truth\""));
    // Every line but the audit's own fields (and the clock) is the same.
    let strip = |text: &str| -> Vec<serde_json::Value> {
        text.lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                if let Some(o) = v.as_object_mut() {
                    o.remove("truth");
                    o.remove("timings");
                    if let Some(c) = o.get_mut("config").and_then(|c| c.as_object_mut()) {
                        c.remove("truth");
                    }
                }
                v
            })
            .collect()
    };
    assert_eq!(strip(&plain_log), strip(&audited_log));
    assert_eq!(plain.records.len(), audited.records.len());
    // In the ideal world every G_0 node is one object of its class, no two nodes are one object,
    // and the graph always holds what the gripper holds.
    let mut held_steps = 0;
    for record in &audited.records {
        let truth = record.truth.as_ref().expect("every step audited");
        let graph = codegraph_core::SemanticGraph::from_json_value(record.graph.clone()).unwrap();
        let mut seen = std::collections::BTreeSet::new();
        for node in graph.nodes() {
            let views = &truth.nodes[&node.id];
            assert_eq!(views.len(), node.views.len(), "{}", node.id);
            // (A grounding is the last one seen: only at step 0 is every one of them current.)
            for (view, who) in views.iter().filter(|_| record.step == 0) {
                let who = who
                    .as_deref()
                    .unwrap_or_else(|| panic!("{} in {view}", node.id));
                assert!(who.contains(&node.class), "{} is {who}", node.id);
                assert!(
                    seen.insert((view.clone(), who.to_owned())),
                    "{who} twice in {view}"
                );
            }
        }
        if let Some(held) = &truth.held {
            assert_eq!(truth.supports[held], "held");
            if let Some(h) = &graph.robot().holding {
                let views = &truth.nodes[h];
                assert!(views.values().any(|w| w.as_deref() == Some(held.as_str())));
                held_steps += 1;
            }
        }
    }
    assert!(
        held_steps >= 2,
        "the episode carried something: {held_steps}"
    );
}

/// A batch of episodes keeps only what the tables read in memory (the graphs of a few hundred
/// episodes made `codegraph demo` peak at 1 GB); each step's log line still has it all.
#[test]
fn run_many_keeps_the_step_detail_in_the_logs_not_in_memory() {
    let dir = codegraph_test_support::TempDir::new("run-many-lean");
    let config = EpisodeConfig::new(TaskKind::PickPlaceTwice, 0, Method::CodeGraph);
    let results =
        codegraph_eval::run_many(std::slice::from_ref(&config), 1, Some(dir.path()), &|_| {})
            .unwrap();
    let r = &results[0];
    assert!(r.success && !r.records.is_empty());
    assert!(r
        .records
        .iter()
        .all(|s| s.graph.is_null() && s.task_memory.is_empty()));
    assert!(r.records.iter().all(|s| !s.subtask.is_empty() || s.done));
    let log = std::fs::read_to_string(dir.join(&codegraph_eval::log_name(&config))).unwrap();
    let steps: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .filter(|l: &serde_json::Value| l.get("graph").is_some())
        .collect();
    assert_eq!(steps.len(), r.records.len());
    assert!(steps.iter().all(|s| s["graph"]["nodes"]
        .as_array()
        .is_some_and(|n| !n.is_empty())));
    // The same episode alone keeps its detail.
    let alone = run_episode(&config, None, None).unwrap();
    assert!(alone.records.iter().all(|s| s.graph.is_object()));
}
