//! Replaying an episode log: re-run the episode from its header and check every step matches.

use crate::episode::{run_episode, EpisodeConfig, StepRecord};
use crate::error::{Result, RuntimeError};

/// What a replay found.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayReport {
    /// The episode's configuration.
    pub config: EpisodeConfig,
    /// Steps in the log.
    pub logged_steps: usize,
    /// Steps that matched (subtask, relevant ids, task memory and graph).
    pub matching_steps: usize,
    /// The first difference, if any.
    pub divergence: Option<String>,
}

/// Parses a JSON-lines episode log and re-runs it.
pub fn replay(log: &str, path: &str) -> Result<ReplayReport> {
    let bad = |reason: String| RuntimeError::Log {
        path: path.to_owned(),
        reason,
    };
    let mut lines = log.lines().filter(|l| !l.trim().is_empty());
    let header: serde_json::Value =
        serde_json::from_str(lines.next().ok_or_else(|| bad("empty log".into()))?)
            .map_err(|e| bad(format!("header: {e}")))?;
    if header
        .get("codegraph_episode")
        .and_then(serde_json::Value::as_u64)
        != Some(1)
    {
        return Err(bad(
            "not a codegraph episode log (missing `codegraph_episode: 1` header)".into(),
        ));
    }
    let config: EpisodeConfig = serde_json::from_value(header["config"].clone())
        .map_err(|e| bad(format!("config: {e}")))?;
    let mut logged: Vec<StepRecord> = Vec::new();
    for (i, line) in lines.enumerate() {
        let value: serde_json::Value =
            serde_json::from_str(line).map_err(|e| bad(format!("line {}: {e}", i + 2)))?;
        if value.get("end").is_some() {
            break;
        }
        logged
            .push(serde_json::from_value(value).map_err(|e| bad(format!("line {}: {e}", i + 2)))?);
    }
    let rerun = run_episode(&config, None, None)?;
    let mut matching = 0;
    let mut divergence = None;
    for (i, old) in logged.iter().enumerate() {
        let Some(new) = rerun.records.get(i) else {
            divergence = Some(format!(
                "step {i}: the replay ended after {} steps",
                rerun.records.len()
            ));
            break;
        };
        // Compare through text, as logged: floats then round-trip identically.
        let text =
            |v: &serde_json::Value| serde_json::from_str::<serde_json::Value>(&v.to_string()).ok();
        let memory = |m: &[serde_json::Value]| text(&serde_json::Value::Array(m.to_vec()));
        let same = old.subtask == new.subtask
            && old.relevant == new.relevant
            && memory(&old.task_memory) == memory(&new.task_memory)
            && text(&old.graph) == text(&new.graph);
        if !same {
            divergence = Some(format!(
                "step {i}: logged `{}` {:?}, replayed `{}` {:?}",
                old.subtask, old.relevant, new.subtask, new.relevant
            ));
            break;
        }
        matching += 1;
    }
    if divergence.is_none() && rerun.records.len() > logged.len() {
        divergence = Some(format!(
            "the replay ran {} steps, the log has {}",
            rerun.records.len(),
            logged.len()
        ));
    }
    Ok(ReplayReport {
        config,
        logged_steps: logged.len(),
        matching_steps: matching,
        divergence,
    })
}
