//! Episodes with the simulator as the robot client of a `codegraph serve`: each replanning
//! step sends the raw views, the state, the instruction and the ground-truth segmentation,
//! exactly as a deployed robot would, and executes the first H rows of the returned chunk. The
//! graph, the planner and the masking run in the server, so this measures the deployed
//! topology (robot -> serve -> VLA) end to end.

use crate::episode::{
    elapsed_us, finish, write_header, write_record, EpisodeConfig, EpisodeResult,
};
use crate::episode::{StageTimings, StepRecord};
use crate::error::{Result, RuntimeError};
use crate::openpi::{actions_from_rows, ground_truth_request};
use crate::serve::{ENTRY_KEY, EPISODE_KEY, RESET_KEY};
use codegraph_core::ObjectId;
use codegraph_policy::{actions, ClientConfig, PolicyClient, Value};
use codegraph_sim::Sim;
use std::io::Write;
use std::time::{Duration, Instant};

/// Runs one episode against the `codegraph serve` at `url`.
pub(crate) fn run_served_episode(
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
        let mut request = ground_truth_request(&sim, config.task.instruction());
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
        let entry = response.get(ENTRY_KEY).ok_or_else(|| {
            RuntimeError::Request(format!(
                "{url} is not a codegraph serve: no `{ENTRY_KEY}` in its response"
            ))
        })?;
        let ms = |k: &str| {
            entry
                .get("timing_ms")
                .and_then(|t| t.get(k))
                .and_then(Value::as_f64)
                .map_or(0, |v| (v * 1e3) as u64)
        };
        let mut record = StepRecord {
            step,
            subtask: entry
                .get("subtask")
                .and_then(Value::as_str)
                .unwrap_or_default()
                .to_owned(),
            relevant: match entry.get("relevant") {
                Some(Value::Array(ids)) => ids
                    .iter()
                    .filter_map(Value::as_str)
                    .map(ObjectId::new)
                    .collect(),
                _ => Vec::new(),
            },
            done: entry.get("done") == Some(&Value::Bool(true)),
            // The task memory and the graph live in the server (see its --log-dir).
            task_memory: Vec::new(),
            graph: serde_json::Value::Null,
            timings: StageTimings {
                perception_us: ms("perception"),
                graph_us: ms("graph"),
                planner_us: ms("planner"),
                prompt_us: ms("prompt"),
                // The VLA's share plus both network hops.
                executor_us: round_trip_us
                    .saturating_sub(ms("perception") + ms("graph") + ms("planner") + ms("prompt")),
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
