//! Episodes with the simulator as the robot client of a `codegraph serve`: each replanning
//! step sends the raw views, the state, the instruction and the ground-truth segmentation,
//! exactly as a deployed robot would, and executes the first H rows of the returned chunk. The
//! graph, the planner and the masking run in the server, so this measures the deployed
//! topology (robot -> serve -> VLA) end to end.

use crate::config::EpisodeConfig;
use crate::error::Result;
use crate::openpi::{actions_from_rows, ground_truth_request_with};
use crate::record::{
    elapsed_us, finish, write_header, write_record, EpisodeResult, StageTimings, StepRecord,
};
use codegraph_policy::{actions, ClientConfig, PolicyClient, Value};
use codegraph_serve::{ServeEntry, EPISODE_KEY, RESET_KEY};
use codegraph_sim::Sim;
use std::io::Write;
use std::time::{Duration, Instant};

/// Runs one episode against the `codegraph serve` at `url`, executing the first `horizon` rows
/// of each returned chunk.
pub fn run_served_episode(
    config: &EpisodeConfig,
    url: &str,
    horizon: usize,
    mut log: Option<&mut dyn Write>,
) -> Result<EpisodeResult> {
    write_header(&mut log, config)?;
    let mut sim = Sim::new(config.task, config.seed, config.sim.clone())?;
    let client_config = ClientConfig {
        connect_attempts: 3,
        backoff_ms: 250,
        infer_timeout: Duration::from_mins(2),
        ..ClientConfig::default()
    };
    let mut client = PolicyClient::connect(url, client_config)?;
    let episode_id = Value::Str(format!("{}-seed-{}", config.task.name(), config.seed));
    let (mut records, mut failure, mut done) = (Vec::new(), None, false);
    for step in 0..config.max_steps as u64 {
        let started = Instant::now();
        let mut request =
            ground_truth_request_with(&sim, config.task.instruction(), config.geometry);
        request.insert(EPISODE_KEY, episode_id.clone());
        request.insert(RESET_KEY, Value::Bool(step == 0));
        let sim_us = elapsed_us(started);
        let started = Instant::now();
        let response = match client.infer(&request) {
            Ok(r) => r,
            Err(e) => {
                let first = e.to_string().lines().take(3).collect::<Vec<_>>().join(" ");
                failure = Some(format!("server_error: {first}"));
                break;
            }
        };
        let round_trip_us = elapsed_us(started);
        let entry = ServeEntry::from_response(&response)?;
        let t = entry.timing_ms;
        let us = |ms: f64| (ms * 1e3) as u64;
        let served_us = us(t.perception) + us(t.graph) + us(t.planner) + us(t.prompt);
        let mut record = StepRecord {
            step,
            subtask: entry.subtask,
            relevant: entry.relevant,
            done: entry.done,
            // The task memory and the graph live in the server (see its --log-dir).
            task_memory: Vec::new(),
            graph: serde_json::Value::Null,
            // `eval --truth` audits the graph, which lives in the server here.
            planner_error: None,
            truth: None,
            decisions: Vec::new(),
            timings: StageTimings {
                perception_us: us(t.perception),
                graph_us: us(t.graph),
                planner_us: us(t.planner),
                prompt_us: us(t.prompt),
                // The VLA's share plus both network hops.
                executor_us: round_trip_us.saturating_sub(served_us),
                sim_us,
            },
        };
        if !record.done {
            let rows = actions(&response)?;
            let started = Instant::now();
            for action in actions_from_rows(&rows[..rows.len().min(horizon.max(1))])? {
                sim.step(&action);
            }
            record.timings.sim_us += elapsed_us(started);
        }
        write_record(&mut log, &record)?;
        done = record.done;
        records.push(record);
        if done {
            break;
        }
    }
    finish(config, &sim, records, failure, done, log)
}

/// `codegraph serve`'s planners for the simulator's tasks: each instruction with its reference
/// planner (`serve --reference-planners`, `relabel` on recorded simulator data).
pub fn reference_planners() -> codegraph_serve::PlannerSource {
    codegraph_serve::PlannerSource::ByInstruction(
        codegraph_sim::TaskKind::ALL
            .into_iter()
            .map(|t| codegraph_serve::InstructionPlanner {
                instruction: t.instruction().to_owned(),
                file: t.reference_planner().file.to_owned(),
                source: t.reference_planner().source.to_owned(),
            })
            .collect(),
    )
}
