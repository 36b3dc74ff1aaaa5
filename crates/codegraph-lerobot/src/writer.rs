//! Writing a LeRobot dataset episode by episode, resumably: each episode's files are renamed
//! into place when complete, then a small record under `.codegraph/episodes/` marks it done; a
//! rerun skips recorded episodes; [`DatasetWriter::finish`] writes the metadata from the records.
//!
//! Layout: one data file and one video file per episode per camera in both versions (v3.0's
//! `file_index` counts episodes within a chunk); lerobot reads it like its own packed files.

use crate::error::{io_err, LeRobotError, Result};
use crate::info::{CodebaseVersion, DatasetInfo, INDEX_COLUMNS};
use crate::json::{pretty_ordered, python_line, OrderedFields};
use crate::meta::fill_template;
use crate::stats::{DatasetStats, FeatureStats};
use crate::table::{Column, FrameTable};
use crate::video::{Ffmpeg, VideoEncoder};
use serde_json::{json, Value};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// The writer's bookkeeping directory inside the dataset.
pub const PROGRESS_DIR: &str = ".codegraph";

/// What the writer keeps of a finished episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRecord {
    /// Episode index.
    pub index: u64,
    /// Frames.
    pub length: u64,
    /// Each frame's task, run-length encoded (task, frames).
    pub task_runs: Vec<(String, u64)>,
    /// Stats of every feature (v2.1 datasets drop the quantiles when writing metadata).
    pub stats: DatasetStats,
}

impl EpisodeRecord {
    fn to_json(&self) -> String {
        let runs: Vec<Value> = self.task_runs.iter().map(|(t, n)| json!([t, n])).collect();
        python_line(&OrderedFields(&[
            ("episode_index", json!(self.index)),
            ("length", json!(self.length)),
            ("task_runs", Value::Array(runs)),
            (
                "stats",
                serde_json::to_value(&self.stats).unwrap_or(Value::Null),
            ),
        ]))
    }

    fn from_json(text: &str) -> Option<Self> {
        let v: Value = serde_json::from_str(text).ok()?;
        Some(Self {
            index: v.get("episode_index")?.as_u64()?,
            length: v.get("length")?.as_u64()?,
            task_runs: v
                .get("task_runs")?
                .as_array()?
                .iter()
                .filter_map(|r| Some((r.get(0)?.as_str()?.to_owned(), r.get(1)?.as_u64()?)))
                .collect(),
            stats: DatasetStats::from_json(v.get("stats")?)?,
        })
    }

    /// The episode's distinct tasks in order of first appearance.
    pub fn tasks(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for (t, _) in &self.task_runs {
            if !out.contains(t) {
                out.push(t.clone());
            }
        }
        out
    }
}

/// One video of an episode being written.
#[derive(Debug)]
struct VideoTrack {
    key: String,
    encoder: VideoEncoder,
    height_width: (usize, usize),
    /// Each frame's stats thumbnail: all lerobot's stats read of a frame (a full-size copy
    /// would grow with the episode many times faster).
    thumbnails: Vec<Vec<u8>>,
}

/// One episode being written: its feature columns (not the index columns), each frame's task
/// and its video encoders.
#[derive(Debug)]
pub struct EpisodeWriter {
    index: u64,
    /// Feature columns (any order; written in feature order).
    pub table: FrameTable,
    /// Each frame's task string.
    pub frame_tasks: Vec<String>,
    encoders: Vec<VideoTrack>,
    copied_videos: Vec<(String, PathBuf)>,
    given_stats: Option<DatasetStats>,
}

impl EpisodeWriter {
    /// The episode index it will be written as.
    pub fn index(&self) -> u64 {
        self.index
    }

    /// Feeds one RGB frame of video feature `key`.
    pub fn push_video_frame(&mut self, key: &str, rgb: &[u8]) -> Result<()> {
        let track = self
            .encoders
            .iter_mut()
            .find(|t| t.key == key)
            .ok_or_else(|| {
                LeRobotError::Invalid(format!("no video feature {key:?} being written"))
            })?;
        track.encoder.push(rgb)?;
        let (h, w) = track.height_width;
        track
            .thumbnails
            .push(crate::stats::stats_thumbnail(rgb, h, w).0);
        Ok(())
    }

    /// Uses already-encoded video files (copied byte for byte) and the given feature stats
    /// instead of encoding frames (merging shards).
    pub fn copy_from(&mut self, videos: Vec<(String, PathBuf)>, stats: DatasetStats) {
        self.encoders.clear();
        self.copied_videos = videos;
        self.given_stats = Some(stats);
    }
}

/// Writes a dataset (see the module docs).
#[derive(Debug)]
pub struct DatasetWriter {
    root: PathBuf,
    info: DatasetInfo,
    ffmpeg: Option<Ffmpeg>,
    records: BTreeMap<u64, EpisodeRecord>,
}

/// The first top-level field in which two run identities differ, as "`field` was A, now B"
/// ([`DatasetWriter::bind_run`]); `None` when they are equal or not objects.
pub fn first_difference(old: &serde_json::Value, new: &serde_json::Value) -> Option<String> {
    let (a, b) = (old.as_object()?, new.as_object()?);
    let show =
        |v: Option<&serde_json::Value>| v.map_or_else(|| "absent".to_owned(), ToString::to_string);
    a.keys()
        .chain(b.keys())
        .find(|k| a.get(*k) != b.get(*k))
        .map(|k| format!("{k} was {}, now {}", show(a.get(k)), show(b.get(k))))
}

impl DatasetWriter {
    /// Creates the dataset at `root` or resumes one written with the same `info`; a directory
    /// holding something else is an error.
    pub fn create(root: &Path, info: DatasetInfo) -> Result<Self> {
        let progress = root.join(PROGRESS_DIR);
        let spec_path = progress.join("spec.json");
        let mut spec_info = info.clone();
        (
            spec_info.total_episodes,
            spec_info.total_frames,
            spec_info.total_tasks,
        ) = (0, 0, 0);
        let spec = spec_info.to_json();
        if spec_path.is_file() {
            let old = std::fs::read_to_string(&spec_path).map_err(io_err(&spec_path))?;
            if old != spec {
                return Err(LeRobotError::Invalid(format!(
                    "{} holds a dataset written with other settings (features, fps or version); use another --out",
                    root.display()
                )));
            }
        } else if root.is_dir()
            && std::fs::read_dir(root)
                .map_err(io_err(root))?
                .next()
                .is_some()
        {
            return Err(LeRobotError::Invalid(format!(
                "{} exists and is not a dataset this writer started; use an empty or new directory",
                root.display()
            )));
        }
        std::fs::create_dir_all(progress.join("episodes")).map_err(io_err(&progress))?;
        crate::fsx::write_bytes(&spec_path, spec.as_bytes())?;
        let mut records = BTreeMap::new();
        let dir = progress.join("episodes");
        for entry in std::fs::read_dir(&dir).map_err(io_err(&dir))? {
            let path = entry.map_err(io_err(&dir))?.path();
            if path.extension().is_some_and(|e| e == "json") {
                let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
                let mut record =
                    EpisodeRecord::from_json(&text).ok_or_else(|| LeRobotError::Json {
                        path: path.clone(),
                        message: "not an episode record".into(),
                    })?;
                // JSON objects come back sorted: restore the feature order.
                let stats = std::mem::take(&mut record.stats);
                record.stats = DatasetStats(
                    info.features
                        .0
                        .iter()
                        .filter_map(|(k, _)| Some((k.clone(), stats.get(k)?.clone())))
                        .collect(),
                );
                records.insert(record.index, record);
            }
        }
        let ffmpeg = if info.features.video_keys().is_empty() {
            None
        } else {
            Some(Ffmpeg::detect()?)
        };
        Ok(Self {
            root: root.to_owned(),
            info,
            ffmpeg,
            records,
        })
    }

    /// The dataset's info (totals as of the last [`finish`](Self::finish)).
    pub fn info(&self) -> &DatasetInfo {
        &self.info
    }

    /// Whether episode `index` is already written.
    pub fn is_done(&self, index: u64) -> bool {
        self.records.contains_key(&index)
    }

    /// Episodes written so far.
    pub fn records(&self) -> impl Iterator<Item = &EpisodeRecord> {
        self.records.values()
    }

    fn chunk_file(&self, index: u64) -> [(&'static str, u64); 4] {
        let chunk = index / self.info.chunks_size;
        let file = index % self.info.chunks_size;
        [
            ("episode_chunk", chunk),
            ("episode_index", index),
            ("chunk_index", chunk),
            ("file_index", file),
        ]
    }

    fn data_path(&self, index: u64) -> PathBuf {
        self.root.join(fill_template(
            &self.info.data_path,
            &[],
            &self.chunk_file(index),
        ))
    }

    /// The file of episode `index`'s video `key`.
    pub fn video_path(&self, index: u64, key: &str) -> PathBuf {
        let template = self
            .info
            .video_path
            .clone()
            .unwrap_or_else(|| self.info.version.video_path().into());
        self.root.join(fill_template(
            &template,
            &[("video_key", key)],
            &self.chunk_file(index),
        ))
    }

    /// Binds the dataset to the run writing it (`run`: the settings and input it is made
    /// from, as JSON): the first run records it, a later one resumes only with the same
    /// identity, so a resume never mixes two runs' episodes. The error names what differs.
    pub fn bind_run(&self, run: &serde_json::Value) -> Result<()> {
        let path = self.root.join(PROGRESS_DIR).join("run.json");
        if path.is_file() {
            let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
            let old: serde_json::Value =
                serde_json::from_str(&text).map_err(|e| LeRobotError::Json {
                    path: path.clone(),
                    message: e.to_string(),
                })?;
            if &old != run {
                let differs =
                    first_difference(&old, run).map_or_else(String::new, |d| format!(": {d}"));
                return Err(LeRobotError::Invalid(format!(
                    "{} was written by another run{differs}; use another output, or start over (relabel --force)",
                    self.root.display()
                )));
            }
            return Ok(());
        }
        crate::fsx::write_bytes(&path, run.to_string().as_bytes())
    }

    /// Starts episode `index` (the next one: episodes are written in order).
    pub fn begin(&mut self, index: u64) -> Result<EpisodeWriter> {
        let next = self.records.len() as u64;
        if index != next
            || self
                .records
                .keys()
                .next_back()
                .is_some_and(|&k| k + 1 != next)
        {
            return Err(LeRobotError::Invalid(format!(
                "episode {index} written out of order (next is {next})"
            )));
        }
        let mut encoders = Vec::new();
        for key in self.info.features.video_keys() {
            let feature = self.info.features.require(&key)?;
            let (h, w) = feature.height_width().ok_or_else(|| {
                LeRobotError::Invalid(format!("video {key:?} has no [h, w, 3] shape"))
            })?;
            let ffmpeg = self
                .ffmpeg
                .as_ref()
                .ok_or_else(|| LeRobotError::Ffmpeg("no ffmpeg".into()))?;
            encoders.push(VideoTrack {
                encoder: ffmpeg.encoder(&self.video_path(index, &key), w, h, self.info.fps)?,
                key,
                height_width: (h, w),
                thumbnails: Vec::new(),
            });
        }
        Ok(EpisodeWriter {
            index,
            table: FrameTable::default(),
            frame_tasks: Vec::new(),
            encoders,
            copied_videos: Vec::new(),
            given_stats: None,
        })
    }

    /// Finishes an episode: videos, data file, then its record.
    pub fn commit(&mut self, episode: EpisodeWriter) -> Result<()> {
        let EpisodeWriter {
            index,
            table,
            frame_tasks,
            encoders,
            copied_videos,
            given_stats,
        } = episode;
        let n = frame_tasks.len();
        if n == 0 {
            return Err(LeRobotError::Invalid(format!(
                "episode {index} has no frames"
            )));
        }
        if table.rows() != n && !table.columns.is_empty() {
            return Err(LeRobotError::Invalid(format!(
                "episode {index}: {} rows but {n} frame tasks",
                table.rows()
            )));
        }
        let features = &self.info.features;
        let from_index: u64 = self.records.values().map(|r| r.length).sum();
        // Task indices in order of first appearance over the dataset.
        let mut tasks: Vec<String> = Vec::new();
        for r in self.records.values() {
            for t in r.tasks() {
                if !tasks.contains(&t) {
                    tasks.push(t);
                }
            }
        }
        let mut task_index = Vec::with_capacity(n);
        for t in &frame_tasks {
            let i = if let Some(i) = tasks.iter().position(|x| x == t) {
                i
            } else {
                tasks.push(t.clone());
                tasks.len() - 1
            };
            task_index.push(i as i64);
        }
        let mut full = FrameTable::default();
        for (key, _) in &features.0 {
            if INDEX_COLUMNS.contains(&key.as_str())
                || features.get(key).is_some_and(|f| f.dtype == "video")
            {
                continue;
            }
            let col = table.require(key)?.clone();
            if col.rows() != n {
                return Err(LeRobotError::Invalid(format!(
                    "episode {index}: column {key:?} has {} rows, not {n}",
                    col.rows()
                )));
            }
            full.set(key, col);
        }
        let fps = self.info.fps as f32;
        full.set(
            "timestamp",
            Column::F32((0..n).map(|i| i as f32 / fps).collect()),
        );
        full.set("frame_index", Column::I64((0..n as i64).collect()));
        full.set("episode_index", Column::I64(vec![index as i64; n]));
        full.set(
            "index",
            Column::I64((0..n as i64).map(|i| from_index as i64 + i).collect()),
        );
        full.set("task_index", Column::I64(task_index));

        let quantiles = self.info.version == CodebaseVersion::V3_0;
        let mut stats = Vec::new();
        let mut video_frames: HashMap<String, Vec<Vec<u8>>> = HashMap::new();
        for VideoTrack {
            key,
            encoder: enc,
            thumbnails: frames,
            ..
        } in encoders
        {
            let got = enc.finish()?;
            if got != n {
                return Err(LeRobotError::Invalid(format!(
                    "episode {index}: video {key:?} has {got} frames, not {n}"
                )));
            }
            video_frames.insert(key, frames);
        }
        for (key, src) in &copied_videos {
            let dst = self.video_path(index, key);
            let tmp = crate::fsx::tmp_path(&dst);
            crate::fsx::ensure_parent(&dst)?;
            std::fs::copy(src, &tmp).map_err(io_err(src))?;
            crate::fsx::commit(&tmp, &dst)?;
        }
        for (key, feature) in &features.0 {
            let s = if let (Some(given), false) =
                (&given_stats, INDEX_COLUMNS.contains(&key.as_str()))
            {
                given.get(key).cloned()
            } else if feature.dtype == "video" {
                let (h, w) = feature.height_width().unwrap_or((0, 0));
                let (th, tw) = crate::stats::thumbnail_size(h, w);
                video_frames.get(key).map(|f| {
                    let refs: Vec<&[u8]> = f.iter().map(Vec::as_slice).collect();
                    FeatureStats::of_frames(&refs, th, tw, quantiles)
                })
            } else if feature.dtype == "image" {
                let frames = crate::dataset::image_frames(full.require(key)?)?;
                let (h, w) = frames.first().map_or((0, 0), |f| (f.1, f.0));
                let refs: Vec<&[u8]> = frames.iter().map(|f| f.2.as_slice()).collect();
                Some(FeatureStats::of_frames(&refs, h, w, quantiles))
            } else {
                full.get(key)
                    .and_then(Column::numeric)
                    .map(|(v, dim)| FeatureStats::of_rows(&v, dim, quantiles))
            };
            if let Some(s) = s {
                stats.push((key.clone(), s));
            }
        }
        full.write(&self.data_path(index), self.info.version, features)?;
        let mut task_runs: Vec<(String, u64)> = Vec::new();
        for t in frame_tasks {
            match task_runs.last_mut() {
                Some((last, count)) if *last == t => *count += 1,
                _ => task_runs.push((t, 1)),
            }
        }
        let record = EpisodeRecord {
            index,
            length: n as u64,
            task_runs,
            stats: DatasetStats(stats),
        };
        let path = self
            .root
            .join(PROGRESS_DIR)
            .join("episodes")
            .join(format!("episode_{index:06}.json"));
        crate::fsx::write_bytes(&path, record.to_json().as_bytes())?;
        self.records.insert(index, record);
        Ok(())
    }

    /// Writes the metadata for the episodes written so far; returns the final info.
    pub fn finish(&mut self) -> Result<DatasetInfo> {
        let mut tasks: Vec<String> = Vec::new();
        for r in self.records.values() {
            for t in r.tasks() {
                if !tasks.contains(&t) {
                    tasks.push(t);
                }
            }
        }
        self.info.total_episodes = self.records.len() as u64;
        self.info.total_frames = self.records.values().map(|r| r.length).sum();
        self.info.total_tasks = tasks.len() as u64;
        let meta = self.root.join("meta");
        match self.info.version {
            CodebaseVersion::V2_1 => {
                let lines = |f: &dyn Fn(&EpisodeRecord) -> String| -> String {
                    self.records.values().map(|r| f(r) + "\n").collect()
                };
                let task_lines: String = tasks
                    .iter()
                    .enumerate()
                    .map(|(i, t)| {
                        python_line(&OrderedFields(&[
                            ("task_index", json!(i)),
                            ("task", json!(t)),
                        ])) + "\n"
                    })
                    .collect();
                crate::fsx::write_bytes(&meta.join("tasks.jsonl"), task_lines.as_bytes())?;
                let episodes = lines(&|r| {
                    python_line(&OrderedFields(&[
                        ("episode_index", json!(r.index)),
                        ("tasks", json!(r.tasks())),
                        ("length", json!(r.length)),
                    ]))
                });
                crate::fsx::write_bytes(&meta.join("episodes.jsonl"), episodes.as_bytes())?;
                let stats = lines(&|r| {
                    let s = DatasetStats(
                        r.stats
                            .0
                            .iter()
                            .map(|(k, s)| (k.clone(), s.clone().without_quantiles()))
                            .collect(),
                    );
                    python_line(&OrderedFields(&[
                        ("episode_index", json!(r.index)),
                        ("stats", serde_json::to_value(&s).unwrap_or(Value::Null)),
                    ]))
                });
                crate::fsx::write_bytes(&meta.join("episodes_stats.jsonl"), stats.as_bytes())?;
            }
            CodebaseVersion::V3_0 => {
                crate::v3::write_tasks(&self.root, &tasks)?;
                let mut rows = Vec::new();
                let mut from = 0;
                for r in self.records.values() {
                    let cf = self.chunk_file(r.index);
                    let to_s = r.length as f64 / self.info.fps as f64;
                    rows.push(crate::v3::EpisodeRow {
                        index: r.index,
                        tasks: r.tasks(),
                        length: r.length,
                        data_chunk_file: (cf[2].1, cf[3].1),
                        from_index: from,
                        videos: self
                            .info
                            .features
                            .video_keys()
                            .into_iter()
                            .map(|k| (k, (cf[2].1, cf[3].1), 0.0, to_s))
                            .collect(),
                        stats: r.stats.clone(),
                    });
                    from += r.length;
                }
                crate::v3::write_episodes(&self.root, &rows, &self.info)?;
                let all: Vec<&DatasetStats> = self.records.values().map(|r| &r.stats).collect();
                let agg = DatasetStats::aggregate(&all);
                let fields: Vec<(&str, Value)> = agg
                    .0
                    .iter()
                    .map(|(k, s)| (k.as_str(), serde_json::to_value(s).unwrap_or(Value::Null)))
                    .collect();
                crate::fsx::write_bytes(
                    &meta.join("stats.json"),
                    pretty_ordered(&fields).as_bytes(),
                )?;
            }
        }
        crate::fsx::write_bytes(&meta.join("info.json"), self.info.to_json().as_bytes())?;
        Ok(self.info.clone())
    }
}
