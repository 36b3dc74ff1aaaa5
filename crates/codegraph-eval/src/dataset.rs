//! `codegraph sim record`: the simulator's closed-loop demonstrations as a LeRobot dataset.
//! Every control tick is a frame (state before the action, the action, both views); only
//! successful episodes are kept, failures counted. With ids, each view's instance-id image is an
//! extra image feature and the objects' labels and colours a string column, so `relabel` can
//! run on ground truth.

use crate::config::EpisodeConfig;
use crate::episode::{run_loop_observed, TickSink};
use crate::error::{EvalError, Result};
use crate::executor::Scripted;
use crate::record::EpisodeResult;
use codegraph_lerobot::{
    CodebaseVersion, Column, DatasetInfo, DatasetWriter, EpisodeWriter, Feature, Features,
    FrameTable, ImageCell,
};
use codegraph_relabel::{ids_key, ids_png, objects_key};
use codegraph_sim::{Action, GripperCommand, Sim, FINGER_IDS, ROBOT_ID_BASE};
use serde_json::json;

/// `robot_type` of recorded simulator datasets.
pub const SIM_ROBOT_TYPE: &str = "codegraph-sim";
/// Frames per second of recorded datasets (one frame per control tick).
pub const SIM_FPS: u32 = 10;
/// The over-shoulder camera's video feature.
pub const SHOULDER_KEY: &str = "observation.images.shoulder";
/// The wrist camera's video feature.
pub const WRIST_KEY: &str = "observation.images.wrist";
/// Prefix of the id features: image features `observation.ids.<camera>` (PNG, id =
/// R + 256 G + 65536 B) and the string column `observation.ids.objects` (JSON: `objects`, as
/// `codegraph/segmentation` has them, `robot` and `gripper` ids).
pub const IDS_PREFIX: &str = "observation.ids";

/// The features of a recorded simulator dataset.
pub fn sim_features(
    version: CodebaseVersion,
    width: usize,
    height: usize,
    with_ids: bool,
) -> Features {
    let names = |n: &[&str]| json!(n);
    let mut f = vec![
        (
            "observation.state".to_owned(),
            Feature::vector(
                "float32",
                8,
                names(&[
                    "j0",
                    "j1",
                    "j2",
                    "j3",
                    "j4",
                    "j5",
                    "gripper_width_m",
                    "gripper_closed",
                ]),
            ),
        ),
        (
            "action".to_owned(),
            Feature::vector(
                "float32",
                5,
                names(&["tcp_x_m", "tcp_y_m", "tcp_z_m", "yaw_rad", "gripper_close"]),
            ),
        ),
        (
            SHOULDER_KEY.to_owned(),
            Feature::video(version, height, width, SIM_FPS),
        ),
        (
            WRIST_KEY.to_owned(),
            Feature::video(version, height, width, SIM_FPS),
        ),
    ];
    if with_ids {
        for key in [SHOULDER_KEY, WRIST_KEY] {
            f.push((ids_key(IDS_PREFIX, key), Feature::image(height, width)));
        }
        f.push((
            objects_key(IDS_PREFIX),
            Feature::vector("string", 1, serde_json::Value::Null),
        ));
    }
    Features(f)
}

/// A new dataset's info for recordings of `width x height` views.
pub fn sim_dataset_info(
    version: CodebaseVersion,
    width: usize,
    height: usize,
    with_ids: bool,
) -> DatasetInfo {
    DatasetInfo::new(
        version,
        SIM_FPS,
        Some(SIM_ROBOT_TYPE.into()),
        sim_features(version, width, height, with_ids),
    )
}

struct Recorder<'a> {
    episode: &'a mut EpisodeWriter,
    with_ids: bool,
    state: Vec<f32>,
    action: Vec<f32>,
    ids: [Vec<ImageCell>; 2],
    robot: std::collections::BTreeSet<u32>,
    /// The objects' segmentation entries (labels and colours do not change during an episode).
    objects: Vec<codegraph_serve::SegmentationObject>,
    frames: usize,
}

impl TickSink for Recorder<'_> {
    fn tick(&mut self, sim: &Sim, action: &Action) -> Result<()> {
        if self.frames == 0 && self.with_ids {
            self.objects = crate::openpi::segmentation_objects(sim);
        }
        let obs = sim.observe();
        let p = obs.proprio;
        let j = p.joints;
        self.state
            .extend([j[0], j[1], j[2], j[3], j[4], j[5]].map(|x| x as f32));
        self.state
            .extend([p.gripper_width, f32::from(u8::from(p.gripper_closed))]);
        let t = action.tcp_target;
        self.action.extend([
            t.x,
            t.y,
            t.z,
            action.yaw,
            f32::from(u8::from(action.gripper == GripperCommand::Close)),
        ]);
        for (i, (key, frame)) in [(SHOULDER_KEY, &obs.shoulder), (WRIST_KEY, &obs.wrist)]
            .into_iter()
            .enumerate()
        {
            self.episode
                .push_video_frame(key, &frame.rgb)
                .map_err(|e| EvalError::Invalid(e.to_string()))?;
            if self.with_ids {
                self.ids[i].push(ImageCell {
                    bytes: ids_png(frame.width, frame.height, &frame.ids)
                        .map_err(|e| EvalError::Invalid(e.to_string()))?,
                    path: None,
                });
                self.robot.extend(
                    frame
                        .ids
                        .iter()
                        .copied()
                        .filter(|&id| (ROBOT_ID_BASE..FINGER_IDS[0]).contains(&id)),
                );
            }
        }
        self.frames += 1;
        Ok(())
    }
}

/// Runs `config` (scripted executor, planner in process) and writes it as episode `index` when
/// it succeeds; a failed episode leaves nothing behind.
pub fn record_episode(
    config: &EpisodeConfig,
    writer: &mut DatasetWriter,
    index: u64,
    with_ids: bool,
) -> Result<EpisodeResult> {
    let lerr = |e: codegraph_lerobot::LeRobotError| EvalError::Invalid(e.to_string());
    let mut episode = writer.begin(index).map_err(lerr)?;
    let mut rec = Recorder {
        episode: &mut episode,
        with_ids,
        state: Vec::new(),
        action: Vec::new(),
        ids: [Vec::new(), Vec::new()],
        robot: std::collections::BTreeSet::new(),
        objects: Vec::new(),
        frames: 0,
    };
    let result = run_loop_observed(config, None, &mut Scripted, None, None, Some(&mut rec))?;
    let Recorder {
        state,
        action,
        ids,
        robot,
        objects,
        frames,
        ..
    } = rec;
    if !result.success || frames == 0 {
        return Ok(result);
    }
    let mut table = FrameTable::default();
    table.set(
        "observation.state",
        Column::F32List {
            len: 8,
            values: state,
        },
    );
    table.set(
        "action",
        Column::F32List {
            len: 5,
            values: action,
        },
    );
    if with_ids {
        let [shoulder, wrist] = ids;
        table.set(&ids_key(IDS_PREFIX, SHOULDER_KEY), Column::Image(shoulder));
        table.set(&ids_key(IDS_PREFIX, WRIST_KEY), Column::Image(wrist));
        let objects =
            json!({"objects": objects, "robot": robot, "gripper": FINGER_IDS}).to_string();
        table.set(&objects_key(IDS_PREFIX), Column::Str(vec![objects; frames]));
    }
    episode.table = table;
    episode.frame_tasks = vec![config.task.instruction().to_owned(); frames];
    writer.commit(episode).map_err(lerr)?;
    Ok(result)
}
