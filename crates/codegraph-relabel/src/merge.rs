//! `codegraph relabel merge OUT SHARD...`: shards joined into one dataset, episodes, frame
//! indices and task indices renumbered, video files copied byte for byte, so the result is
//! the dataset a single process writes.

use crate::error::{RelabelError, Result};
use codegraph_lerobot::{
    first_difference, Dataset, DatasetInfo, DatasetWriter, Features, INDEX_COLUMNS, PROGRESS_DIR,
};
use std::path::{Path, PathBuf};

/// The run the shards are of, as a single process would have recorded it (shard 0 of 1):
/// every shard carries its run identity (`relabel`'s `.codegraph/run.json`), and they must be
/// shards 0..n of n, in order, of one input and one set of settings, each complete.
fn one_run(shards: &[PathBuf]) -> Result<serde_json::Value> {
    let n = shards.len();
    let mut common: Option<serde_json::Value> = None;
    for (i, path) in shards.iter().enumerate() {
        let file = path.join(PROGRESS_DIR).join("run.json");
        let mut run: serde_json::Value = std::fs::read_to_string(&file)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .ok_or_else(|| {
                RelabelError::Invalid(format!(
                    "{} is not the output of a relabel run (no {})",
                    path.display(),
                    file.display()
                ))
            })?;
        let shard = run["shard"].clone();
        if shard != serde_json::json!([i, n]) {
            return Err(RelabelError::Invalid(format!(
                "{} is shard {shard} (index, count); merge takes shards 0..{n} of one run, in order, each once",
                path.display()
            )));
        }
        let input_episodes = run["input_episodes"].as_u64().unwrap_or(0) as usize;
        let expected =
            crate::relabel::shard_range(input_episodes, crate::Shard { index: i, count: n }).len();
        let written = Dataset::open(path)?.episodes.len();
        if written != expected {
            return Err(RelabelError::Invalid(format!(
                "{} holds {written} of its shard's {expected} episodes: finish it first (rerun its relabel)",
                path.display()
            )));
        }
        run["shard"] = serde_json::json!([0, 1]);
        match &common {
            None => common = Some(run),
            Some(first) if *first != run => {
                return Err(RelabelError::Invalid(format!(
                    "{} was relabelled from another input or with other settings than {}: {}",
                    path.display(),
                    shards[0].display(),
                    first_difference(first, &run).unwrap_or_default()
                )))
            }
            Some(_) => {}
        }
    }
    common.ok_or_else(|| RelabelError::Invalid("merge needs at least one shard".into()))
}

/// Merges `shards` (in order) into `out`; returns the merged info.
pub fn merge(out: &Path, shards: &[PathBuf]) -> Result<DatasetInfo> {
    let Some(first) = shards.first() else {
        return Err(RelabelError::Invalid(
            "merge needs at least one shard".into(),
        ));
    };
    for shard in shards {
        crate::relabel::check_output(shard, out)?;
    }
    let first = Dataset::open(first)?;
    let user = Features(
        first
            .info
            .features
            .0
            .iter()
            .filter(|(k, _)| !INDEX_COLUMNS.contains(&k.as_str()))
            .cloned()
            .collect(),
    );
    let info = DatasetInfo::new(
        first.info.version,
        first.info.fps,
        first.info.robot_type.clone(),
        user,
    );
    let run = one_run(shards)?;
    let mut writer = DatasetWriter::create(out, info)?;
    writer.bind_run(&run)?;
    let mut index = 0u64;
    for path in shards {
        let shard = Dataset::open(path)?;
        if shard.info.features != first.info.features
            || shard.info.fps != first.info.fps
            || shard.info.version != first.info.version
        {
            return Err(RelabelError::Invalid(format!(
                "{} has other features, fps or version than {}",
                path.display(),
                shards[0].display()
            )));
        }
        for ep in &shard.episodes {
            if writer.is_done(index) {
                index += 1;
                continue;
            }
            let table = shard.read_frames(ep)?;
            let tasks = shard.frame_tasks(&table)?;
            let stats = ep.stats.clone().ok_or_else(|| {
                RelabelError::Invalid(format!(
                    "{}: episode {} has no stats",
                    path.display(),
                    ep.index
                ))
            })?;
            let mut videos = Vec::new();
            for (key, span) in &ep.videos {
                if span.from_s != 0.0 {
                    return Err(RelabelError::Invalid(format!(
                        "{}: episode {}'s {key} video starts at {} s in its file; merge takes shards written by codegraph (one file per episode)",
                        path.display(),
                        ep.index,
                        span.from_s
                    )));
                }
                videos.push((key.clone(), span.path.clone()));
            }
            let mut e = writer.begin(index)?;
            e.table = table;
            e.frame_tasks = tasks;
            e.copy_from(videos, stats);
            writer.commit(e)?;
            index += 1;
        }
    }
    Ok(writer.finish()?)
}
