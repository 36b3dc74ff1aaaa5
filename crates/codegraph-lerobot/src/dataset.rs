//! Reading a LeRobot dataset (v2.1 or v3.0): its metadata, each episode's frames and videos.

use crate::error::{io_err, LeRobotError, Result};
use crate::info::{CodebaseVersion, DatasetInfo};
use crate::meta::{fill_template, EpisodeMeta, VideoSpan};
use crate::stats::DatasetStats;
use crate::table::{Column, FrameTable};
use crate::video::Ffmpeg;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// An opened dataset.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The root directory.
    pub root: PathBuf,
    /// `meta/info.json`.
    pub info: DatasetInfo,
    /// Tasks by task index.
    pub tasks: Vec<String>,
    /// Episodes in index order.
    pub episodes: Vec<EpisodeMeta>,
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(io_err(path))
}

fn json_err(path: &Path, message: impl std::fmt::Display) -> LeRobotError {
    LeRobotError::Json {
        path: path.to_owned(),
        message: message.to_string(),
    }
}

fn jsonl(path: &Path) -> Result<Vec<serde_json::Value>> {
    read_text(path)?
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| json_err(path, format!("line {}: {e}", i + 1)))
        })
        .collect()
}

impl Dataset {
    /// Opens the dataset at `root`; an unsupported version or a codec this crate cannot decode
    /// is a one-line error naming it.
    pub fn open(root: &Path) -> Result<Self> {
        let info_path = root.join("meta/info.json");
        if !info_path.is_file() {
            return Err(LeRobotError::Invalid(format!(
                "{} is not a LeRobot dataset (no meta/info.json)",
                root.display()
            )));
        }
        let info =
            DatasetInfo::from_json(&read_text(&info_path)?).map_err(|m| json_err(&info_path, m))?;
        for (key, feature) in &info.features.0 {
            if feature.dtype == "video" {
                let codec = feature
                    .info
                    .as_ref()
                    .and_then(|i| i.get("video.codec"))
                    .and_then(|c| c.as_str())
                    .unwrap_or("unknown");
                if codec != "av1" {
                    return Err(LeRobotError::UnsupportedCodec {
                        key: key.clone(),
                        codec: codec.into(),
                    });
                }
            }
        }
        let (tasks, episodes) = match info.version {
            CodebaseVersion::V2_1 => Self::meta_v21(root, &info)?,
            CodebaseVersion::V3_0 => crate::v3::read_meta(root, &info)?,
        };
        // Each episode once: a listing that names one twice would write it twice and skip
        // another under its index.
        let mut seen = std::collections::BTreeSet::new();
        for e in &episodes {
            if !seen.insert(e.index) {
                return Err(LeRobotError::Invalid(format!(
                    "{}: episode {} is listed twice in its episode metadata",
                    root.display(),
                    e.index
                )));
            }
        }
        Ok(Self {
            root: root.to_owned(),
            info,
            tasks,
            episodes,
        })
    }

    fn meta_v21(root: &Path, info: &DatasetInfo) -> Result<(Vec<String>, Vec<EpisodeMeta>)> {
        let tasks_path = root.join("meta/tasks.jsonl");
        let mut tasks: Vec<(i64, String)> = Vec::new();
        for v in jsonl(&tasks_path)? {
            let (Some(i), Some(t)) = (
                v.get("task_index").and_then(serde_json::Value::as_i64),
                v.get("task").and_then(|x| x.as_str()),
            ) else {
                return Err(json_err(&tasks_path, "a line without task_index and task"));
            };
            tasks.push((i, t.to_owned()));
        }
        tasks.sort();
        let tasks = tasks.into_iter().map(|(_, t)| t).collect();
        let stats_path = root.join("meta/episodes_stats.jsonl");
        let mut stats = BTreeMap::new();
        if stats_path.is_file() {
            for v in jsonl(&stats_path)? {
                if let (Some(i), Some(s)) = (
                    v.get("episode_index").and_then(serde_json::Value::as_u64),
                    v.get("stats"),
                ) {
                    stats.insert(i, DatasetStats::from_json(s));
                }
            }
        }
        let episodes_path = root.join("meta/episodes.jsonl");
        let mut episodes = Vec::new();
        for v in jsonl(&episodes_path)? {
            let index = v
                .get("episode_index")
                .and_then(serde_json::Value::as_u64)
                .ok_or_else(|| json_err(&episodes_path, "no episode_index"))?;
            let length =
                v.get("length")
                    .and_then(serde_json::Value::as_u64)
                    .ok_or_else(|| json_err(&episodes_path, "no length"))? as usize;
            let ep_tasks = v
                .get("tasks")
                .and_then(|t| t.as_array())
                .map(|t| {
                    t.iter()
                        .filter_map(|s| s.as_str().map(str::to_owned))
                        .collect()
                })
                .unwrap_or_default();
            let chunk = index / info.chunks_size;
            let nums = [("episode_chunk", chunk), ("episode_index", index)];
            let data_path = root.join(fill_template(&info.data_path, &[], &nums));
            let mut videos = BTreeMap::new();
            if let Some(template) = &info.video_path {
                for key in info.features.video_keys() {
                    let path = root.join(fill_template(template, &[("video_key", &key)], &nums));
                    let to_s = length as f64 / info.fps as f64;
                    videos.insert(
                        key,
                        VideoSpan {
                            path,
                            from_s: 0.0,
                            to_s,
                        },
                    );
                }
            }
            episodes.push(EpisodeMeta {
                index,
                tasks: ep_tasks,
                length,
                data_path,
                videos,
                stats: stats.remove(&index).flatten(),
            });
        }
        episodes.sort_by_key(|e| e.index);
        Ok((tasks, episodes))
    }

    /// The episode with index `index`.
    pub fn episode(&self, index: u64) -> Result<&EpisodeMeta> {
        self.episodes
            .iter()
            .find(|e| e.index == index)
            .ok_or_else(|| {
                LeRobotError::Invalid(format!("no episode {index} in {}", self.root.display()))
            })
    }

    /// The episode's rows of its data file, in frame order.
    pub fn read_frames(&self, episode: &EpisodeMeta) -> Result<FrameTable> {
        let table = FrameTable::read(&episode.data_path)?;
        let eps = table.i64s("episode_index")?;
        let start = eps.iter().position(|&e| e == episode.index as i64);
        let end = eps
            .iter()
            .rposition(|&e| e == episode.index as i64)
            .map(|e| e + 1);
        let (Some(start), Some(end)) = (start, end) else {
            return Err(LeRobotError::Invalid(format!(
                "{}: no rows of episode {}",
                episode.data_path.display(),
                episode.index
            )));
        };
        if end - start != episode.length {
            return Err(LeRobotError::Invalid(format!(
                "{}: episode {} has {} rows, its metadata says {}",
                episode.data_path.display(),
                episode.index,
                end - start,
                episode.length
            )));
        }
        let table = table.slice(start, end);
        // Vector features hold what info.json says they hold (a state of 8 values read as 7
        // would shift every index a gripper rule reads).
        for (key, feature) in &self.info.features.0 {
            if let Some(Column::F32List { len, .. }) = table.get(key) {
                let declared: usize = feature.shape.iter().product();
                if *len != declared {
                    return Err(LeRobotError::Invalid(format!(
                        "{}: {key} has {len} values per frame, meta/info.json says shape {:?}",
                        episode.data_path.display(),
                        feature.shape
                    )));
                }
            }
        }
        Ok(table)
    }

    /// Decodes the episode's frames of video feature `key` (RGB, `h * w * 3` bytes each).
    pub fn read_video(
        &self,
        ffmpeg: &Ffmpeg,
        episode: &EpisodeMeta,
        key: &str,
    ) -> Result<Vec<Vec<u8>>> {
        let feature = self.info.features.require(key)?;
        let (h, w) = feature.height_width().ok_or_else(|| {
            LeRobotError::Invalid(format!(
                "feature {key:?} has shape {:?}, not [h, w, 3]",
                feature.shape
            ))
        })?;
        let span = episode
            .videos
            .get(key)
            .ok_or_else(|| LeRobotError::MissingKey {
                key: key.to_owned(),
                available: episode
                    .videos
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", "),
            })?;
        if let Some(rate) = ffmpeg.frame_rate(&span.path)? {
            let fps = f64::from(self.info.fps);
            if (rate - fps).abs() > 0.01 * fps {
                return Err(LeRobotError::Invalid(format!(
                    "{}: the video runs at {rate} fps, meta/info.json says {fps}",
                    span.path.display()
                )));
            }
        }
        ffmpeg.decode(&span.path, span.from_s, episode.length, w, h)
    }

    /// Each frame's task string (through `task_index` and the task table).
    pub fn frame_tasks(&self, frames: &FrameTable) -> Result<Vec<String>> {
        frames
            .i64s("task_index")?
            .iter()
            .map(|&i| {
                usize::try_from(i)
                    .ok()
                    .and_then(|i| self.tasks.get(i))
                    .cloned()
                    .ok_or_else(|| {
                        LeRobotError::Invalid(format!("task_index {i} is not in the task table"))
                    })
            })
            .collect()
    }
}

/// The largest side of an image cell this crate decodes (lerobot's images are camera frames).
pub const MAX_IMAGE_SIDE_PX: u32 = 8192;

/// Decodes an image cell (PNG, or JPEG: a datasets `Image` feature keeps the bytes it was given)
/// to RGB `(width, height, rgb)` with the workspace's one bounded decoder
/// (`codegraph_core::decode_image_rgb`).
pub fn decode_png(bytes: &[u8]) -> Result<(usize, usize, Vec<u8>)> {
    let (w, h, rgb) = codegraph_core::decode_image_rgb(bytes, MAX_IMAGE_SIDE_PX).map_err(|e| {
        LeRobotError::Invalid(format!("an image cell is not a readable PNG or JPEG: {e}"))
    })?;
    Ok((w as usize, h as usize, rgb))
}

/// Image cells of a column decoded to RGB frames.
pub fn image_frames(column: &Column) -> Result<Vec<(usize, usize, Vec<u8>)>> {
    match column {
        Column::Image(cells) => cells.iter().map(|c| decode_png(&c.bytes)).collect(),
        _ => Err(LeRobotError::Invalid("not an image column".into())),
    }
}
