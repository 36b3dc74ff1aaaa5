//! Running an episode as its config says: in process with the scripted executor or a remote
//! VLA over openpi, or with the simulator as the robot client of a `codegraph serve`.

use crate::config::{EpisodeConfig, ExecutorSpec};
use crate::episode::run_loop;
use crate::error::Result;
use crate::executor::{Executor, Scripted};
use crate::openpi::RemoteExecutor;
use crate::record::{EpisodeResult, KeyFrame};
use crate::served::run_served_episode;
use codegraph_planner::WorkerCommand;
use std::io::Write;

/// Runs one episode with its planner in process (trusted planners: the references, eval's own);
/// writes its JSON-lines log when `log` is given, and collects key frames (in-process executors
/// only) when `key_frames` is.
pub fn run_episode(
    config: &EpisodeConfig,
    log: Option<&mut dyn Write>,
    key_frames: Option<&mut Vec<KeyFrame>>,
) -> Result<EpisodeResult> {
    run_episode_with(config, None, log, key_frames)
}

/// [`run_episode`] with the planner in the sandbox `worker` when given.
pub fn run_episode_with(
    config: &EpisodeConfig,
    worker: Option<WorkerCommand>,
    log: Option<&mut dyn Write>,
    key_frames: Option<&mut Vec<KeyFrame>>,
) -> Result<EpisodeResult> {
    let mut executor: Box<dyn Executor> = match &config.executor {
        ExecutorSpec::Serve { upstream, horizon } => {
            return run_served_episode(config, upstream, *horizon, log);
        }
        ExecutorSpec::Scripted => Box::new(Scripted),
        ExecutorSpec::Openpi { upstream, horizon } => {
            Box::new(RemoteExecutor::connect(upstream, *horizon)?)
        }
    };
    run_loop(config, worker, executor.as_mut(), log, key_frames)
}
