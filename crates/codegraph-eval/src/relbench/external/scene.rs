//! One scene rendered by another simulator, as `tools/libero/render_scenes.py` writes it: a
//! directory with `scene.json` (`schemas/relation-scene.v1.schema.json`) and per view an RGB
//! PNG, an id PNG (RGB, id = R + 256 G + 65536 B, 0 = background) and a 16-bit depth PNG in
//! millimetres. Types here, reading in [`load_scene`] and [`load_scenes`].

use crate::error::{EvalError, Result};
use codegraph_core::{decode_png_rgb, decode_png_u16, CameraModel, Mask, Relation};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The scene file's version this reader understands.
pub const SCENE_FILE_VERSION: u32 = 1;

/// Largest image side accepted (a scene's views are camera images, not posters).
const MAX_SIDE_PX: u32 = 4096;

/// Most scenes one benchmark reads (every one is held in memory).
pub const MAX_SCENES: usize = 10_000;

/// `scene.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// [`SCENE_FILE_VERSION`].
    pub version: u32,
    /// The benchmark suite (e.g. `libero_90`).
    pub suite: String,
    /// The task's index in the suite.
    pub task_index: u32,
    /// The task's name.
    pub task: String,
    /// Which official initial state.
    pub init_state: u32,
    /// `initial`, `goal` (the task's goals applied) or `moved` (an object moved onto another).
    pub variant: String,
    /// What the variant applied (`[predicate, subject, target]`).
    #[serde(default)]
    pub applied: Vec<Vec<String>>,
    /// The task's instruction.
    pub language: String,
    /// The gripper's instance id, if it has one.
    pub gripper_instance: Option<u32>,
    /// Every object and fixture with an instance id (the robot's own are left out).
    pub objects: Vec<ObjectEntry>,
    /// The views.
    pub views: Vec<ViewEntry>,
    /// Ground truth: every `on` and `in` that the simulator's own predicates say hold.
    pub relations: Vec<TruthEdge>,
    /// Pairs in contact, subject above, that the predicates do not call `on`: scored neither way.
    #[serde(default)]
    pub ambiguous: Vec<Pair>,
    /// Predicates the simulator could not evaluate (reported, never guessed).
    #[serde(default)]
    pub unevaluated: Vec<serde_json::Value>,
}

/// One object or fixture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectEntry {
    /// Its value in the id images.
    pub instance: u32,
    /// The simulator's name (`akita_black_bowl_1`): the graph id.
    pub name: String,
    /// What a segmenter would call it (`akita black bowl`): the class the rules read.
    pub label: String,
    /// A fixture (cabinet, stove, table-mounted rack) rather than a movable object.
    pub fixture: bool,
    /// Axis-aligned box in the robot base frame, metres: `[min, max]`.
    pub aabb_m: Option<[[f64; 3]; 2]>,
    /// Whether any view shows it.
    pub seen: bool,
}

/// One view's files and calibration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewEntry {
    /// View name (`agentview`, `wrist`).
    pub name: String,
    /// The camera rides on the gripper.
    pub wrist: bool,
    /// RGB PNG, relative to the scene directory.
    pub rgb: String,
    /// Instance id PNG.
    pub ids: String,
    /// Depth PNG (16-bit millimetres).
    pub depth_mm: String,
    /// Intrinsics and `world_from_camera` (OpenCV axes; world = the robot base frame).
    pub camera: CameraModel,
}

/// A true edge.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthEdge {
    /// Subject.
    pub src: String,
    /// `on` or `in`.
    pub rel: Relation,
    /// Support or container.
    pub dst: String,
}

/// An ordered pair of object names.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pair {
    /// Subject.
    pub src: String,
    /// The other.
    pub dst: String,
}

/// One view, decoded.
#[derive(Clone, Debug)]
pub struct LoadedView {
    /// Its entry.
    pub entry: ViewEntry,
    /// Width and height.
    pub size: (u32, u32),
    /// RGB, row-major.
    pub rgb: Vec<u8>,
    /// Every instance's mask (the robot's included).
    pub masks: BTreeMap<u32, Mask>,
    /// Metric depth, row-major (0 = no reading).
    pub depth_m: Vec<f32>,
}

/// A scene, decoded.
#[derive(Clone, Debug)]
pub struct ExternalScene {
    /// Its directory.
    pub dir: PathBuf,
    /// `scene.json`.
    pub file: SceneFile,
    /// Its views, in the file's order.
    pub views: Vec<LoadedView>,
}

impl ExternalScene {
    /// The directory's name: the scene's id in reports.
    pub fn name(&self) -> String {
        self.dir
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    }

    /// The object with this name.
    pub fn object(&self, name: &str) -> Option<&ObjectEntry> {
        self.file.objects.iter().find(|o| o.name == name)
    }
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| EvalError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn invalid(path: &Path, why: impl std::fmt::Display) -> EvalError {
    EvalError::Invalid(format!("{}: {why}", path.display()))
}

/// Reads one scene directory, checking every file against the others (sizes, camera, ids).
pub fn load_scene(dir: &Path) -> Result<ExternalScene> {
    let json_path = dir.join("scene.json");
    let file: SceneFile = serde_json::from_slice(&read(&json_path)?)
        .map_err(|e| invalid(&json_path, format!("not a scene file: {e}")))?;
    if file.version != SCENE_FILE_VERSION {
        return Err(invalid(
            &json_path,
            format!(
                "scene file version {}, this reader knows {SCENE_FILE_VERSION}",
                file.version
            ),
        ));
    }
    for edge in &file.relations {
        if edge.rel == Relation::Near {
            return Err(invalid(&json_path, "ground truth holds only `on` and `in`"));
        }
        for name in [&edge.src, &edge.dst] {
            if !file.objects.iter().any(|o| &o.name == name) {
                return Err(invalid(
                    &json_path,
                    format!("relation names `{name}`, no object"),
                ));
            }
        }
    }
    if file.views.is_empty() {
        return Err(invalid(&json_path, "a scene needs at least one view"));
    }
    let mut views = Vec::new();
    for entry in &file.views {
        entry
            .camera
            .validate()
            .map_err(|e| invalid(&json_path, format!("view {}: {e}", entry.name)))?;
        let rgb_path = dir.join(&entry.rgb);
        let (w, h, rgb) =
            decode_png_rgb(&read(&rgb_path)?, MAX_SIDE_PX).map_err(|e| invalid(&rgb_path, e))?;
        let ids_path = dir.join(&entry.ids);
        let (iw, ih, id_rgb) =
            decode_png_rgb(&read(&ids_path)?, MAX_SIDE_PX).map_err(|e| invalid(&ids_path, e))?;
        let depth_path = dir.join(&entry.depth_mm);
        let (dw, dh, mm) = decode_png_u16(&read(&depth_path)?, MAX_SIDE_PX)
            .map_err(|e| invalid(&depth_path, e))?;
        let k = &entry.camera.intrinsics;
        if (iw, ih) != (w, h) || (dw, dh) != (w, h) || (k.width, k.height) != (w, h) {
            return Err(invalid(
                dir,
                format!(
                    "view {}: rgb {w}x{h}, ids {iw}x{ih}, depth {dw}x{dh}, camera {}x{}: all must agree",
                    entry.name, k.width, k.height
                ),
            ));
        }
        let ids = codegraph_relabel::ids_of_rgb(&id_rgb);
        let masks = Mask::split_instance_ids(&ids, w, h)?;
        views.push(LoadedView {
            entry: entry.clone(),
            size: (w, h),
            rgb,
            masks,
            depth_m: mm.iter().map(|&d| f32::from(d) * 1e-3).collect(),
        });
    }
    Ok(ExternalScene {
        dir: dir.to_path_buf(),
        file,
        views,
    })
}

/// Every scene under `dir` (each subdirectory with a `scene.json`), in name order.
pub fn load_scenes(dir: &Path) -> Result<Vec<ExternalScene>> {
    let entries = std::fs::read_dir(dir).map_err(|source| EvalError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(std::result::Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join("scene.json").is_file())
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        return Err(invalid(
            dir,
            "no scene directories (with a scene.json) here; render some with tools/libero/render_scenes.py",
        ));
    }
    if dirs.len() > MAX_SCENES {
        return Err(invalid(
            dir,
            format!("{} scenes, at most {MAX_SCENES} are read", dirs.len()),
        ));
    }
    dirs.iter().map(|d| load_scene(d)).collect()
}
