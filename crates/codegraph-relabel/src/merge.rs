//! `codegraph relabel merge OUT SHARD...`: shards joined into one dataset, episodes, frame
//! indices and task indices renumbered, video files copied byte for byte, so the result is
//! the dataset a single process writes.

use crate::error::{RelabelError, Result};
use codegraph_lerobot::{Dataset, DatasetInfo, DatasetWriter, Features, INDEX_COLUMNS};
use std::path::{Path, PathBuf};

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
    let mut writer = DatasetWriter::create(out, info)?;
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
