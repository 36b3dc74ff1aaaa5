//! Replaying an episode log: re-run the episode from its header and check every step matches.

use crate::config::EpisodeConfig;
use crate::error::{EvalError, Result};
use crate::record::{EndRecord, EpisodeLogLine, KeyFrame, StepRecord};
use crate::run::run_episode_with;
use codegraph_planner::WorkerCommand;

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

/// Parses a JSON-lines episode log and re-runs it, its planner in the sandbox `worker` when
/// given (a log's planner source is as untrusted as any file). Reproduced means every step and
/// the end record (outcome, steps, failure) match; a log without an end record diverges.
pub fn replay(log: &str, path: &str, worker: Option<WorkerCommand>) -> Result<ReplayReport> {
    replay_with_key_frames(log, path, worker, None)
}

/// [`replay`], collecting the re-run's key frames (every subtask change and the final state:
/// what `contact_sheet_svg` draws) when `key_frames` is given.
pub fn replay_with_key_frames(
    log: &str,
    path: &str,
    worker: Option<WorkerCommand>,
    key_frames: Option<&mut Vec<KeyFrame>>,
) -> Result<ReplayReport> {
    let bad = |reason: String| EvalError::Log {
        path: path.to_owned(),
        reason,
    };
    let mut lines = log.lines().filter(|l| !l.trim().is_empty());
    let line = |i: usize, text: &str| {
        serde_json::from_str::<EpisodeLogLine>(text)
            .map_err(|e| bad(format!("line {}: {e}", i + 1)))
    };
    let config: EpisodeConfig =
        match line(0, lines.next().ok_or_else(|| bad("empty log".into()))?) {
            Ok(EpisodeLogLine::Header(h)) if h.codegraph_episode == 1 => h.config,
            _ => return Err(bad(
                "not a codegraph episode log (its first line is no `codegraph_episode: 1` header)"
                    .into(),
            )),
        };
    let mut logged: Vec<StepRecord> = Vec::new();
    let mut logged_end: Option<EndRecord> = None;
    for (i, text) in lines.enumerate() {
        match line(i + 1, text)? {
            EpisodeLogLine::Step(record) if logged_end.is_none() => logged.push(*record),
            EpisodeLogLine::End { end } if logged_end.is_none() => logged_end = Some(end),
            _ => {
                return Err(bad(format!(
                    "line {}: nothing may follow the end record or repeat the header",
                    i + 2
                )))
            }
        }
    }
    let rerun = run_episode_with(&config, worker, None, key_frames)?;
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
    if divergence.is_none() {
        divergence = match &logged_end {
            None => Some("the log has no end record (the episode did not finish)".into()),
            Some(end) if *end != rerun.end_record() => Some(format!(
                "the end differs: logged {end:?}, replayed {:?}",
                rerun.end_record()
            )),
            Some(_) => None,
        };
    }
    Ok(ReplayReport {
        config,
        logged_steps: logged.len(),
        matching_steps: matching,
        divergence,
    })
}
