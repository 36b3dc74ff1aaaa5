//! LeRobot datasets, codebase v2.1 (what openpi fine-tunes from) and v3.0 (what current lerobot
//! writes): [`Dataset`] reads metadata, frames and videos; [`DatasetWriter`] writes episodes
//! resumably with the parquet schema metadata, task tables and stats lerobot writes; video goes
//! through the system ffmpeg ([`Ffmpeg`]: AV1 by libsvtav1, decoded by libdav1d).
//!
//! Depends on nothing of ours.

mod dataset;
mod error;
mod fsx;
mod info;
mod json;
mod meta;
mod stats;
mod table;
mod v3;
mod video;
mod writer;

pub use dataset::{decode_png, image_frames, Dataset, MAX_IMAGE_SIDE_PX};
pub use error::{LeRobotError, Result};
pub use info::{CodebaseVersion, DatasetInfo, Feature, Features, INDEX_COLUMNS};
pub use meta::{fill_template, EpisodeMeta, VideoSpan};
pub use stats::{sample_indices, DatasetStats, FeatureStats, QUANTILES};
pub use table::{Column, FrameTable, ImageCell};
pub use video::{Ffmpeg, VideoEncoder, CRF, FFMPEG_ENV, GOP, PRESET};
pub use writer::{first_difference, DatasetWriter, EpisodeRecord, EpisodeWriter, PROGRESS_DIR};
