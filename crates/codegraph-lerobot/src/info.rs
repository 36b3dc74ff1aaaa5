//! `meta/info.json`: the codebase version, features and path templates, written in the key order
//! the real lerobot writes for each version (json.dump, indent 4).

use crate::error::{LeRobotError, Result};
use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::Value;

/// The dataset layouts this crate reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CodebaseVersion {
    /// lerobot <= 0.3: one parquet and one mp4 per episode, JSON-lines metadata (what openpi
    /// fine-tunes from).
    #[serde(rename = "v2.1")]
    V2_1,
    /// lerobot >= 0.4: chunked files, parquet metadata.
    #[serde(rename = "v3.0")]
    V3_0,
}

impl CodebaseVersion {
    /// `"v2.1"` or `"v3.0"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::V2_1 => "v2.1",
            Self::V3_0 => "v3.0",
        }
    }

    /// Parses `v2.1`/`lerobot-v2.1` and `v3.0`/`lerobot-v3.0`.
    pub fn parse(s: &str) -> Result<Self> {
        match s.strip_prefix("lerobot-").unwrap_or(s) {
            "v2.1" => Ok(Self::V2_1),
            "v3.0" => Ok(Self::V3_0),
            other => Err(LeRobotError::UnsupportedVersion(other.to_owned())),
        }
    }

    /// lerobot's default data path template.
    pub fn data_path(self) -> &'static str {
        match self {
            Self::V2_1 => "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
            Self::V3_0 => "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        }
    }

    /// lerobot's default video path template.
    pub fn video_path(self) -> &'static str {
        match self {
            Self::V2_1 => {
                "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
            }
            Self::V3_0 => "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        }
    }
}

impl std::fmt::Display for CodebaseVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The columns every lerobot frame has besides the user's features, in lerobot's order.
pub const INDEX_COLUMNS: [&str; 5] = [
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
];

/// One feature of `info.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Feature {
    /// `float32`, `int64`, `bool`, `string`, `image`, `video`, ...
    pub dtype: String,
    /// Per-frame shape (`[h, w, c]` for images and videos).
    pub shape: Vec<usize>,
    /// Names of the dimensions or entries (`null` allowed).
    pub names: Value,
    /// Video details (`video.codec`, `video.fps`, ...), videos only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<Value>,
}

impl Feature {
    /// A vector or scalar feature.
    pub fn vector(dtype: &str, len: usize, names: Value) -> Self {
        Self {
            dtype: dtype.to_owned(),
            shape: vec![len],
            names,
            info: None,
        }
    }

    /// A video feature encoded as lerobot encodes it (AV1, yuv420p, g 2, crf 30, preset 12).
    pub fn video(version: CodebaseVersion, height: usize, width: usize, fps: u32) -> Self {
        let info = match version {
            CodebaseVersion::V2_1 => serde_json::json!({
                "video.height": height, "video.width": width, "video.codec": "av1",
                "video.pix_fmt": "yuv420p", "video.is_depth_map": false, "video.fps": fps,
                "video.channels": 3, "has_audio": false
            }),
            CodebaseVersion::V3_0 => serde_json::json!({
                "video.height": height, "video.width": width, "video.codec": "av1",
                "video.pix_fmt": "yuv420p", "video.fps": fps, "video.channels": 3,
                "has_audio": false, "video.g": crate::video::GOP, "video.crf": crate::video::CRF,
                "video.preset": crate::video::PRESET, "video.fast_decode": 0,
                "video.video_backend": "pyav", "video.extra_options": {}, "is_depth_map": false
            }),
        };
        Self {
            dtype: "video".into(),
            shape: vec![height, width, 3],
            names: serde_json::json!(["height", "width", "channels"]),
            info: Some(info),
        }
    }

    /// An image feature (PNG bytes embedded in the parquet).
    pub fn image(height: usize, width: usize) -> Self {
        Self {
            dtype: "image".into(),
            shape: vec![height, width, 3],
            names: serde_json::json!(["height", "width", "channels"]),
            info: None,
        }
    }

    /// Image or video.
    pub fn is_visual(&self) -> bool {
        matches!(self.dtype.as_str(), "image" | "video")
    }

    /// `(height, width)` of an image or video feature.
    pub fn height_width(&self) -> Option<(usize, usize)> {
        match (self.is_visual(), self.shape.as_slice()) {
            (true, [h, w, 3]) => Some((*h, *w)),
            _ => None,
        }
    }

    /// The number of values per frame.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the feature holds no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The features in file order (lerobot's column order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Features(pub Vec<(String, Feature)>);

impl Features {
    /// The feature called `key`.
    pub fn get(&self, key: &str) -> Option<&Feature> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, f)| f)
    }

    /// Keys of the video features, in order.
    pub fn video_keys(&self) -> Vec<String> {
        self.0
            .iter()
            .filter(|(_, f)| f.dtype == "video")
            .map(|(k, _)| k.clone())
            .collect()
    }

    /// All keys, comma-separated (for error messages).
    pub fn key_list(&self) -> String {
        self.0
            .iter()
            .map(|(k, _)| k.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The feature, or a [`LeRobotError::MissingKey`] listing the others.
    pub fn require(&self, key: &str) -> Result<&Feature> {
        self.get(key).ok_or_else(|| LeRobotError::MissingKey {
            key: key.to_owned(),
            available: self.key_list(),
        })
    }

    /// Appends the five index columns lerobot adds to every dataset, if absent.
    #[must_use]
    pub fn with_index_columns(mut self) -> Self {
        for key in INDEX_COLUMNS {
            if self.get(key).is_none() {
                let dtype = if key == "timestamp" {
                    "float32"
                } else {
                    "int64"
                };
                self.0
                    .push((key.to_owned(), Feature::vector(dtype, 1, Value::Null)));
            }
        }
        self
    }
}

impl Serialize for Features {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            map.serialize_entry(k, v)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for Features {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Ordered;
        impl<'de> Visitor<'de> for Ordered {
            type Value = Features;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a map of features")
            }
            fn visit_map<A: MapAccess<'de>>(
                self,
                mut m: A,
            ) -> std::result::Result<Features, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = m.next_entry::<String, Feature>()? {
                    out.push((k, v));
                }
                Ok(Features(out))
            }
        }
        d.deserialize_map(Ordered)
    }
}

/// `meta/info.json`.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetInfo {
    /// Layout version.
    pub version: CodebaseVersion,
    /// Robot type (free text).
    pub robot_type: Option<String>,
    /// Episodes.
    pub total_episodes: u64,
    /// Frames.
    pub total_frames: u64,
    /// Distinct tasks.
    pub total_tasks: u64,
    /// Episodes (or files) per chunk directory.
    pub chunks_size: u64,
    /// Frames per second.
    pub fps: u32,
    /// Path templates.
    pub data_path: String,
    /// Path template of videos (`None` without video features).
    pub video_path: Option<String>,
    /// Features, in column order.
    pub features: Features,
    /// v3.0 file size targets (MB).
    pub data_files_size_in_mb: u64,
    /// v3.0 video file size target (MB).
    pub video_files_size_in_mb: u64,
}

#[derive(Deserialize)]
struct RawInfo {
    codebase_version: String,
    #[serde(default)]
    robot_type: Option<String>,
    total_episodes: u64,
    total_frames: u64,
    total_tasks: u64,
    #[serde(default = "default_chunks")]
    chunks_size: u64,
    fps: f64,
    data_path: String,
    #[serde(default)]
    video_path: Option<String>,
    features: Features,
    #[serde(default = "default_data_mb")]
    data_files_size_in_mb: u64,
    #[serde(default = "default_video_mb")]
    video_files_size_in_mb: u64,
}

fn default_chunks() -> u64 {
    1000
}
fn default_data_mb() -> u64 {
    100
}
fn default_video_mb() -> u64 {
    200
}

impl DatasetInfo {
    /// A new, empty dataset's info with lerobot's defaults.
    pub fn new(
        version: CodebaseVersion,
        fps: u32,
        robot_type: Option<String>,
        features: Features,
    ) -> Self {
        let has_video = !features.video_keys().is_empty();
        Self {
            version,
            robot_type,
            total_episodes: 0,
            total_frames: 0,
            total_tasks: 0,
            chunks_size: default_chunks(),
            fps,
            data_path: version.data_path().into(),
            video_path: has_video.then(|| version.video_path().into()),
            features: features.with_index_columns(),
            data_files_size_in_mb: default_data_mb(),
            video_files_size_in_mb: default_video_mb(),
        }
    }

    /// Parses `info.json` text; an unsupported version is an error naming it.
    pub fn from_json(text: &str) -> std::result::Result<Self, String> {
        let raw: RawInfo = serde_json::from_str(text).map_err(|e| e.to_string())?;
        let version = CodebaseVersion::parse(&raw.codebase_version).map_err(|e| e.to_string())?;
        if raw.fps <= 0.0 || raw.fps.fract() != 0.0 || raw.fps > 1000.0 {
            return Err(format!(
                "fps {} is not a whole number of frames per second",
                raw.fps
            ));
        }
        Ok(Self {
            version,
            robot_type: raw.robot_type,
            total_episodes: raw.total_episodes,
            total_frames: raw.total_frames,
            total_tasks: raw.total_tasks,
            chunks_size: raw.chunks_size.max(1),
            fps: raw.fps as u32,
            data_path: raw.data_path,
            video_path: raw.video_path,
            features: raw.features,
            data_files_size_in_mb: raw.data_files_size_in_mb,
            video_files_size_in_mb: raw.video_files_size_in_mb,
        })
    }

    /// `info.json` text, keys in the order lerobot writes them for this version.
    pub fn to_json(&self) -> String {
        let video_keys = self.features.video_keys().len() as u64;
        let splits = serde_json::json!({ "train": format!("0:{}", self.total_episodes) });
        let mut fields: Vec<(&str, Field<'_>)> = Vec::new();
        let v = |x: &dyn erased::ToValue| Field::Json(x.to_value());
        match self.version {
            CodebaseVersion::V2_1 => {
                let chunks = self.total_episodes.div_ceil(self.chunks_size).max(1);
                fields.extend([
                    ("codebase_version", v(&self.version.as_str())),
                    ("robot_type", v(&self.robot_type)),
                    ("total_episodes", v(&self.total_episodes)),
                    ("total_frames", v(&self.total_frames)),
                    ("total_tasks", v(&self.total_tasks)),
                    ("total_videos", v(&(self.total_episodes * video_keys))),
                    ("total_chunks", v(&chunks)),
                    ("chunks_size", v(&self.chunks_size)),
                    ("fps", v(&self.fps)),
                    ("splits", Field::Json(splits.clone())),
                    ("data_path", v(&self.data_path)),
                    ("video_path", v(&self.video_path)),
                    ("features", Field::Features(&self.features)),
                ]);
            }
            CodebaseVersion::V3_0 => fields.extend([
                ("codebase_version", v(&self.version.as_str())),
                ("fps", v(&self.fps)),
                ("features", Field::Features(&self.features)),
                ("total_episodes", v(&self.total_episodes)),
                ("total_frames", v(&self.total_frames)),
                ("total_tasks", v(&self.total_tasks)),
                ("chunks_size", v(&self.chunks_size)),
                ("data_files_size_in_mb", v(&self.data_files_size_in_mb)),
                ("video_files_size_in_mb", v(&self.video_files_size_in_mb)),
                ("data_path", v(&self.data_path)),
                ("video_path", v(&self.video_path)),
                ("robot_type", v(&self.robot_type)),
                ("splits", Field::Json(splits.clone())),
            ]),
        }
        pretty_mixed(&fields)
    }
}

/// A value of an ordered object: JSON, or the features (whose key order a `Value` would lose).
enum Field<'a> {
    /// Plain JSON.
    Json(Value),
    /// The features map, in order.
    Features(&'a Features),
}

struct OrderedMixed<'a>(&'a [(&'a str, Field<'a>)]);

impl Serialize for OrderedMixed<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in self.0 {
            match v {
                Field::Json(v) => map.serialize_entry(k, v)?,
                Field::Features(f) => map.serialize_entry(k, f)?,
            }
        }
        map.end()
    }
}

/// [`pretty_ordered`] with the features kept in order.
fn pretty_mixed(fields: &[(&str, Field<'_>)]) -> String {
    let mut out = Vec::new();
    let fmt = serde_json::ser::PrettyFormatter::with_indent(b"    ");
    let mut ser = serde_json::Serializer::with_formatter(&mut out, fmt);
    let _ = OrderedMixed(fields).serialize(&mut ser);
    String::from_utf8(out).unwrap_or_default()
}

mod erased {
    /// Serialize anything into a `Value` without a trait object of `Serialize`.
    pub(super) trait ToValue {
        fn to_value(&self) -> serde_json::Value;
    }
    impl<T: serde::Serialize> ToValue for T {
        fn to_value(&self) -> serde_json::Value {
            serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
        }
    }
}
