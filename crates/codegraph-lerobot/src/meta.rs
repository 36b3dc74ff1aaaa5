//! An episode's metadata and the path templates: what both versions' metadata readers give.

use crate::stats::DatasetStats;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Where one episode's frames of one video feature are.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoSpan {
    /// The mp4 file.
    pub path: PathBuf,
    /// First frame's time in the file (seconds).
    pub from_s: f64,
    /// End time (seconds).
    pub to_s: f64,
}

/// One episode's metadata.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeMeta {
    /// `episode_index`.
    pub index: u64,
    /// The episode's task strings.
    pub tasks: Vec<String>,
    /// Frames.
    pub length: usize,
    /// The data parquet holding its rows.
    pub data_path: PathBuf,
    /// Its video spans by feature key.
    pub videos: BTreeMap<String, VideoSpan>,
    /// Its stats as recorded (`episodes_stats.jsonl` or the v3.0 episodes table).
    pub stats: Option<DatasetStats>,
}

/// Fills lerobot's path templates (`{episode_chunk:03d}`, `{video_key}`, ...).
pub fn fill_template(template: &str, values: &[(&str, &str)], numbers: &[(&str, u64)]) -> String {
    let mut out = template.to_owned();
    for (k, v) in values {
        out = out.replace(&format!("{{{k}}}"), v);
    }
    for (k, n) in numbers {
        for width in [3usize, 6] {
            out = out.replace(&format!("{{{k}:0{width}d}}"), &format!("{n:0width$}"));
        }
        out = out.replace(&format!("{{{k}}}"), &n.to_string());
    }
    out
}
