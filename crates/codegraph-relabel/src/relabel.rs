//! Relabelling one dataset (or one shard of it).

use crate::error::{RelabelError, Result};
use crate::ids::{ids_key, ids_of_rgb, objects_key};
use codegraph_core::ViewId;
use codegraph_lerobot::{
    decode_png, Column, Dataset, DatasetInfo, DatasetWriter, Feature, Features, Ffmpeg,
};
use codegraph_planner::PlannerLimits;
use codegraph_policy::{DType, NdArray, Value};
use codegraph_serve::{
    CodeGraphServe, PlannerSource, ServeConfig, ViewKeys, GRIPPER_KEY, SEGMENTATION_KEY,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The replanning cadence in frames (the paper's H = 10 action chunk).
pub const DEFAULT_HORIZON: usize = 10;
/// The column keeping each frame's original instruction.
pub const INSTRUCTION_KEY: &str = "instruction";

/// One shard of a run: `index` of `count` contiguous episode ranges.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 0-based.
    pub index: usize,
    /// At least 1.
    pub count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Self { index: 0, count: 1 }
    }
}

/// The positions of the episodes shard `shard` takes of `episodes`.
pub fn shard_range(episodes: usize, shard: Shard) -> std::ops::Range<usize> {
    let n = shard.count.max(1);
    (episodes * shard.index / n)..(episodes * (shard.index + 1) / n)
}

/// How the gripper's closed state (for holding without robot masks) is read from
/// `observation.state`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GripperRule {
    /// Not known (the transform's own fallbacks apply).
    Unknown,
    /// Closed on something: `state[closed] >= 0.5` and `state[width] > min_width`.
    Grasping {
        /// Index of the closed flag.
        closed: usize,
        /// Index of the finger gap.
        width: usize,
        /// Smallest gap of a grasp.
        min_width: f32,
    },
    /// `state[index] >= threshold`.
    AtLeast {
        /// Index in the state vector.
        index: usize,
        /// Threshold.
        threshold: f32,
    },
}

/// What to relabel and how.
#[derive(Clone, Debug)]
pub struct RelabelConfig {
    /// The input dataset (never written).
    pub input: PathBuf,
    /// The output dataset (resumed when it holds an unfinished run with the same settings).
    pub output: PathBuf,
    /// The transform's settings (planner source, perception, tracker, planner limits, whose
    /// time budget relabel always counts in CPU time); its view keys are set from the cameras.
    /// One connection per episode.
    pub serve: ServeConfig,
    /// Camera features, the fixed over-shoulder one first; default every video feature.
    pub cameras: Option<Vec<String>>,
    /// Ground-truth segmentation: image features `KEY.<camera>` (ids as R + 256 G + 65536 B)
    /// and the string column `KEY.objects`; `None` leaves segmentation to the transform's
    /// segmenter (`--seg-model`).
    pub segmentation_key: Option<String>,
    /// Replanning cadence in frames.
    pub horizon: usize,
    /// Which episodes.
    pub shard: Shard,
    /// The gripper state.
    pub gripper: GripperRule,
    /// Set (e.g. by a signal handler) to stop between frames: the episode being written is
    /// abandoned (its encoders killed, nothing committed) and `relabel` returns an error.
    pub interrupted: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

/// Progress after each episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Episodes of this shard finished (including ones a previous run finished).
    pub episodes_done: usize,
    /// Episodes of this shard.
    pub episodes: usize,
    /// Frames relabelled in this run.
    pub frames: u64,
    /// Seconds spent in this run.
    pub elapsed_s: f64,
}

/// What a run did.
#[derive(Clone, Debug, PartialEq)]
pub struct RelabelReport {
    /// Episodes written by this run.
    pub written: usize,
    /// Episodes a previous run had finished.
    pub skipped: usize,
    /// Frames relabelled by this run.
    pub frames: u64,
    /// Seconds.
    pub elapsed_s: f64,
    /// Distinct subtasks in the output.
    pub tasks: u64,
}

fn view_keys(cameras: &[String]) -> ViewKeys {
    let views = cameras
        .iter()
        .map(|key| {
            let name = key.rsplit('.').next().unwrap_or(key);
            let view = if name.contains("wrist") {
                "wrist"
            } else {
                name
            };
            (ViewId::new(view), key.clone())
        })
        .collect();
    ViewKeys {
        views,
        prompt: "prompt".into(),
    }
}

/// The output's features: the input's, its videos described as relabel encodes them, plus the
/// instruction column.
fn output_info(input: &DatasetInfo) -> DatasetInfo {
    let mut features = input.features.clone();
    for (_, f) in &mut features.0 {
        if let (true, Some((h, w))) = (f.dtype == "video", f.height_width()) {
            *f = Feature::video(input.version, h, w, input.fps);
        }
    }
    if features.get(INSTRUCTION_KEY).is_none() {
        features.0.push((
            INSTRUCTION_KEY.to_owned(),
            Feature::vector("string", 1, serde_json::Value::Null),
        ));
    }
    let user = Features(
        features
            .0
            .into_iter()
            .filter(|(k, _)| !codegraph_lerobot::INDEX_COLUMNS.contains(&k.as_str()))
            .collect(),
    );
    DatasetInfo::new(input.version, input.fps, input.robot_type.clone(), user)
}

/// `path` made absolute through its nearest existing ancestor (an output need not exist yet).
fn resolved(path: &Path) -> PathBuf {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_owned());
    let mut existing = absolute.as_path();
    let mut rest = Vec::new();
    while !existing.exists() {
        match (existing.parent(), existing.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_owned());
                existing = parent;
            }
            _ => break,
        }
    }
    let mut out = existing
        .canonicalize()
        .unwrap_or_else(|_| existing.to_owned());
    out.extend(rest.iter().rev());
    out
}

/// Refuses an output that is, holds or lies inside `input` (which is never written).
pub(crate) fn check_output(input: &Path, output: &Path) -> Result<()> {
    let (i, o) = (resolved(input), resolved(output));
    if o.starts_with(&i) || i.starts_with(&o) {
        return Err(RelabelError::Invalid(format!(
            "--out {} overlaps the input {}: the input is never modified, write elsewhere",
            output.display(),
            input.display()
        )));
    }
    Ok(())
}

/// Relabels `config.input`'s episodes of `config.shard` into `config.output`; calls
/// `progress` after each episode.
pub fn relabel(
    config: &RelabelConfig,
    progress: &mut dyn FnMut(Progress),
) -> Result<RelabelReport> {
    check_output(&config.input, &config.output)?;
    if config.horizon == 0 {
        return Err(RelabelError::Invalid(
            "the replanning horizon must be at least 1 frame".into(),
        ));
    }
    if config.shard.count == 0 || config.shard.index >= config.shard.count {
        return Err(RelabelError::Invalid(format!(
            "--shard-index {} is not below --num-shards {}",
            config.shard.index, config.shard.count
        )));
    }
    let input = Dataset::open(&config.input)?;
    let cameras = config
        .cameras
        .clone()
        .unwrap_or_else(|| input.info.features.video_keys());
    if cameras.is_empty() {
        return Err(RelabelError::Invalid(format!(
            "{} has no video features to mask",
            config.input.display()
        )));
    }
    for key in &cameras {
        let f = input.info.features.require(key)?;
        if f.dtype != "video" {
            return Err(RelabelError::Invalid(format!(
                "camera {key:?} is a {} feature, not a video",
                f.dtype
            )));
        }
    }
    if let Some(prefix) = &config.segmentation_key {
        for key in &cameras {
            input.info.features.require(&ids_key(prefix, key))?;
        }
        input.info.features.require(&objects_key(prefix))?;
    }
    let ffmpeg = Ffmpeg::detect()?;
    let mut writer = DatasetWriter::create(&config.output, output_info(&input.info))?;
    writer.bind_run(&run_identity(config, &input, &cameras))?;
    let range = shard_range(input.episodes.len(), config.shard);
    let episodes = &input.episodes[range];
    let keys = view_keys(&cameras);
    let mut serve_config = config.serve.clone();
    serve_config.keys = Some(keys.clone());
    // Offline work: the planner's time budget is CPU time (`PlannerLimits::OFFLINE`), so a
    // loaded machine (Ray workers, other shards) can neither fail an episode nor change a
    // label; the caller's other limits stand.
    serve_config.limits = PlannerLimits {
        time_ms: PlannerLimits::OFFLINE.time_ms,
        cpu_ms: PlannerLimits::OFFLINE.cpu_ms,
        ..serve_config.limits
    };
    let serve = CodeGraphServe::new(serve_config);
    let started = Instant::now();
    let mut report = RelabelReport {
        written: 0,
        skipped: 0,
        frames: 0,
        elapsed_s: 0.0,
        tasks: 0,
    };
    for (position, episode) in episodes.iter().enumerate() {
        let out_index = position as u64;
        if writer.is_done(out_index) {
            report.skipped += 1;
        } else {
            report.frames += relabel_episode(
                config,
                &serve,
                &input,
                &ffmpeg,
                &keys,
                episode,
                &mut writer,
                out_index,
            )?;
            report.written += 1;
        }
        progress(Progress {
            episodes_done: position + 1,
            episodes: episodes.len(),
            frames: report.frames,
            elapsed_s: started.elapsed().as_secs_f64(),
        });
    }
    let info = writer.finish()?;
    report.tasks = info.total_tasks;
    report.elapsed_s = started.elapsed().as_secs_f64();
    Ok(report)
}

/// What makes this run's output what it is (`DatasetWriter::bind_run`): the input (its
/// metadata and episodes, by content), the planner (by source, or the synthesis endpoint),
/// the cameras, ids, horizon, shard, gripper rule and the serve settings that change labels.
fn run_identity(config: &RelabelConfig, input: &Dataset, cameras: &[String]) -> serde_json::Value {
    let episodes: Vec<(u64, usize)> = input.episodes.iter().map(|e| (e.index, e.length)).collect();
    let input_key = format!("{}\0{episodes:?}", input.info.to_json());
    let planner = match &config.serve.planner {
        PlannerSource::File(name, source) => {
            serde_json::json!({"file": name, "fingerprint": codegraph_planner::fingerprint(source)})
        }
        PlannerSource::ByInstruction(table) => serde_json::json!(table
            .iter()
            .map(|p| serde_json::json!({"instruction": p.instruction, "fingerprint": codegraph_planner::fingerprint(&p.source)}))
            .collect::<Vec<_>>()),
        PlannerSource::Synthesize { endpoint, .. } => {
            serde_json::json!({"synthesized_by": endpoint.model, "at": endpoint.base_url})
        }
    };
    serde_json::json!({
        "input": format!("fnv1a64:{:016x}", codegraph_core::fnv1a64(input_key.as_bytes())),
        "input_episodes": input.episodes.len(),
        "planner": planner,
        "cameras": cameras,
        "segmentation_key": config.segmentation_key,
        "horizon": config.horizon,
        "shard": [config.shard.index, config.shard.count],
        "gripper": format!("{:?}", config.gripper),
        "tracker": serde_json::to_value(&config.serve.tracker).unwrap_or_default(),
        "keep_robot_visible": config.serve.keep_robot_visible,
    })
}

fn gripper_closed(rule: GripperRule, state: Option<&[f32]>) -> Option<bool> {
    let s = state?;
    match rule {
        GripperRule::Unknown => None,
        GripperRule::Grasping {
            closed,
            width,
            min_width,
        } => Some(*s.get(closed)? >= 0.5 && *s.get(width)? > min_width),
        GripperRule::AtLeast { index, threshold } => Some(*s.get(index)? >= threshold),
    }
}

#[allow(clippy::too_many_arguments)]
fn relabel_episode(
    config: &RelabelConfig,
    serve: &CodeGraphServe,
    input: &Dataset,
    ffmpeg: &Ffmpeg,
    keys: &ViewKeys,
    episode: &codegraph_lerobot::EpisodeMeta,
    writer: &mut DatasetWriter,
    out_index: u64,
) -> Result<u64> {
    let table = input.read_frames(episode)?;
    let instructions = input.frame_tasks(&table)?;
    let videos: Vec<Vec<Vec<u8>>> = keys
        .views
        .iter()
        .map(|(_, key)| input.read_video(ffmpeg, episode, key))
        .collect::<std::result::Result<_, _>>()?;
    // Cameras left out of `--cameras` are written as they were recorded (every video feature
    // of the input is one of the output's).
    let kept: Vec<(String, Vec<Vec<u8>>)> = input
        .info
        .features
        .video_keys()
        .into_iter()
        .filter(|k| !keys.views.iter().any(|(_, v)| v == k))
        .map(|k| {
            let frames = input.read_video(ffmpeg, episode, &k)?;
            Ok((k, frames))
        })
        .collect::<Result<_>>()?;
    let sizes: Vec<(usize, usize)> = keys
        .views
        .iter()
        .map(|(_, key)| {
            input
                .info
                .features
                .require(key)
                .map(|f| f.height_width().unwrap_or((0, 0)))
        })
        .collect::<std::result::Result<_, _>>()?;
    let states = match table.get("observation.state") {
        Some(Column::F32List { len, values }) => Some((*len, values.as_slice())),
        _ => None,
    };
    // Borrowed from the table: the id images are decoded frame by frame, never copied whole.
    let seg = match &config.segmentation_key {
        None => None,
        Some(prefix) => {
            let mut id_cols: Vec<&[codegraph_lerobot::ImageCell]> = Vec::new();
            for (_, k) in &keys.views {
                match table.require(&ids_key(prefix, k))? {
                    Column::Image(cells) => id_cols.push(cells),
                    _ => {
                        return Err(RelabelError::Invalid(format!(
                            "{} is not an image column",
                            ids_key(prefix, k)
                        )))
                    }
                }
            }
            let objects = match table.require(&objects_key(prefix))? {
                Column::Str(v) => v.as_slice(),
                _ => {
                    return Err(RelabelError::Invalid(format!(
                        "{} is not a string column",
                        objects_key(prefix)
                    )))
                }
            };
            Some((id_cols, objects))
        }
    };
    let mut transform = serve.transform();
    let mut out = writer.begin(out_index)?;
    let mut subtasks = Vec::with_capacity(episode.length);
    let mut done = false;
    for frame in 0..episode.length {
        if config
            .interrupted
            .load(std::sync::atomic::Ordering::Relaxed)
        {
            return Err(RelabelError::Invalid(format!(
                "interrupted at episode {}, frame {frame}: that episode is not written; a rerun resumes from it",
                episode.index
            )));
        }
        let mut entries: Vec<(String, Value)> = Vec::new();
        for ((_, key), (video, (h, w))) in keys.views.iter().zip(videos.iter().zip(&sizes)) {
            entries.push((
                key.clone(),
                Value::NdArray(NdArray::from_u8(vec![*h, *w, 3], video[frame].clone())),
            ));
        }
        entries.push((keys.prompt.clone(), Value::Str(instructions[frame].clone())));
        let state = states
            .as_ref()
            .map(|(len, v)| &v[frame * len..(frame + 1) * len]);
        if let Some(closed) = gripper_closed(config.gripper, state) {
            entries.push((GRIPPER_KEY.into(), Value::Bool(closed)));
        }
        if let Some((id_cols, objects)) = &seg {
            let parsed: serde_json::Value = serde_json::from_str(&objects[frame]).map_err(|e| {
                RelabelError::Invalid(format!(
                    "episode {}, frame {frame}: objects JSON: {e}",
                    episode.index
                ))
            })?;
            let mut per_view = Vec::new();
            for ((_, key), cells) in keys.views.iter().zip(id_cols) {
                let (w, h, rgb) = decode_png(&cells[frame].bytes)?;
                let ids: Vec<u8> = ids_of_rgb(&rgb)
                    .into_iter()
                    .flat_map(|id| (id as i32).to_le_bytes())
                    .collect();
                let mut m = vec![(
                    "ids".to_owned(),
                    Value::NdArray(NdArray {
                        dtype: DType::I32,
                        shape: vec![h, w],
                        data: ids.into(),
                    }),
                )];
                for field in ["objects", "robot", "gripper"] {
                    if let Some(v) = parsed.get(field) {
                        m.push((field.to_owned(), codegraph_serve::from_json(v)));
                    }
                }
                per_view.push((key.clone(), Value::Map(m)));
            }
            entries.push((SEGMENTATION_KEY.into(), Value::Map(per_view)));
        }
        let mut request = Value::Map(entries);
        let replan = !done && frame % config.horizon == 0;
        let entry = transform
            .rewrite_at(&mut request, replan)
            .map_err(|source| RelabelError::Transform {
                episode: episode.index,
                frame,
                source,
            })?;
        done |= entry.done;
        for (_, key) in &keys.views {
            match request.get(key) {
                Some(Value::NdArray(image)) => out.push_video_frame(key, &image.data)?,
                _ => {
                    return Err(RelabelError::Invalid(format!(
                        "the transform dropped image {key}"
                    )))
                }
            }
        }
        for (key, frames) in &kept {
            let rgb = frames.get(frame).ok_or_else(|| {
                RelabelError::Invalid(format!(
                    "episode {}: video {key} ends before frame {frame}",
                    episode.index
                ))
            })?;
            out.push_video_frame(key, rgb)?;
        }
        let subtask = request
            .get(&keys.prompt)
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_owned();
        subtasks.push(subtask);
    }
    let mut table = table;
    table.set(INSTRUCTION_KEY, Column::Str(instructions));
    out.table = table;
    out.frame_tasks = subtasks;
    writer.commit(out)?;
    Ok(episode.length as u64)
}
