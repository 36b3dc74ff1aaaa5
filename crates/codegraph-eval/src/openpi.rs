//! The simulator over the openpi protocol: simulator observations as openpi requests (LIBERO
//! keys), action rows as simulator actions, the executor of `eval --executor openpi` (a remote
//! VLA drives the simulated arm), and [`ScriptedVla`], the scripted executor served as an openpi
//! policy (a stand-in VLA for trying `serve` and `eval --executor openpi` without a GPU).
//!
//! The simulator's spaces, which a remote VLA must speak:
//! - `observation/state`: [`SIM_STATE_DIM`] float64s: 6 joint angles (rad), finger gap (m),
//!   gripper closed (0 or 1);
//! - action rows: [`SIM_ACTION_DIM`] floats: TCP target x, y, z (world frame, metres), finger
//!   yaw (rad), gripper (>= 0.5 closes). Extra columns are ignored.

use crate::config::GeometryInput;
use crate::error::{Result, SpaceError};
use crate::executor::{Executor, ExecutorInput};
use codegraph_policy::{
    actions, ClientConfig, Handler, HandlerError, NdArray, PolicyClient, Service, Value,
};
use codegraph_serve::{
    image_of, SegmentationObject, ViewKeys, CAMERAS_KEY, DEPTH_KEY, GRIPPER_KEY, SEGMENTATION_KEY,
};
use codegraph_sim::{
    shoulder_camera, tcp_pose, wrist_camera, Action, ExecutorView, Frame, GripperCommand,
    Observation, Proprio, ScriptedExecutor, Sim, FINGER_IDS, OBJECT_ID_BASE, ROBOT_ID_BASE,
};
use glam::Vec3;
use std::time::{Duration, Instant};

/// Length of the simulator's `observation/state`.
pub const SIM_STATE_DIM: usize = 8;
/// Columns of the simulator's action rows.
pub const SIM_ACTION_DIM: usize = 5;

/// An openpi request (LIBERO keys) for row-major RGB images of both views.
pub fn sim_request(
    images: [&[u8]; 2],
    width: u32,
    height: u32,
    proprio: &Proprio,
    prompt: &str,
) -> Value {
    let keys = ViewKeys::libero();
    let mut entries: Vec<(String, Value)> = keys
        .views
        .iter()
        .zip(images)
        .map(|((_, key), rgb)| {
            (
                key.clone(),
                Value::NdArray(NdArray::from_u8(
                    vec![height as usize, width as usize, 3],
                    rgb.to_vec(),
                )),
            )
        })
        .collect();
    let j = proprio.joints;
    // float64: the joints round-trip exactly, so a remote executor sees the same arm.
    let state = [
        j[0],
        j[1],
        j[2],
        j[3],
        j[4],
        j[5],
        f64::from(proprio.gripper_width),
        f64::from(u8::from(proprio.gripper_closed)),
    ];
    entries.push((
        "observation/state".into(),
        Value::NdArray(NdArray::from_f64(vec![SIM_STATE_DIM], &state)),
    ));
    entries.push((keys.prompt, Value::Str(prompt.to_owned())));
    Value::Map(entries)
}

/// The simulator's objects as `codegraph/segmentation` lists them (id, class, colour).
pub fn segmentation_objects(sim: &Sim) -> Vec<SegmentationObject> {
    sim.objects()
        .iter()
        .enumerate()
        .map(|(i, o)| SegmentationObject {
            id: OBJECT_ID_BASE + i as u32,
            label: o.shape.class().to_owned(),
            color: Some(o.colour.word().to_owned()),
            score: None,
            embedding: None,
        })
        .collect()
}

/// Adds the simulator's ground-truth segmentation to a [`sim_request`] (what a robot with its
/// own segmenter would send to `codegraph serve`).
pub fn add_ground_truth_segmentation(request: &mut Value, sim: &Sim, frames: [&Frame; 2]) {
    let objects: Vec<Value> = segmentation_objects(sim)
        .iter()
        .map(codegraph_serve::encode)
        .collect();
    let entries = ViewKeys::libero()
        .views
        .iter()
        .zip(frames)
        .map(|((_, key), frame)| {
            let ids: Vec<u8> = frame
                .ids
                .iter()
                .flat_map(|id| (*id as i32).to_le_bytes())
                .collect();
            let robot: Vec<u32> = frame
                .ids
                .iter()
                .copied()
                .filter(|id| *id >= ROBOT_ID_BASE)
                .collect::<std::collections::BTreeSet<u32>>()
                .into_iter()
                .collect();
            let int_list =
                |xs: &[u32]| Value::Array(xs.iter().map(|x| Value::Int(i64::from(*x))).collect());
            (
                key.clone(),
                Value::Map(vec![
                    (
                        "ids".into(),
                        Value::NdArray(NdArray {
                            dtype: codegraph_policy::DType::I32,
                            shape: vec![frame.height as usize, frame.width as usize],
                            data: ids.into(),
                        }),
                    ),
                    ("objects".into(), Value::Array(objects.clone())),
                    ("robot".into(), int_list(&robot)),
                    ("gripper".into(), int_list(&FINGER_IDS)),
                ]),
            )
        })
        .collect();
    request.insert(SEGMENTATION_KEY, Value::Map(entries));
    request.insert(GRIPPER_KEY, Value::Bool(sim.proprio().grasping()));
}

/// Adds `codegraph/cameras` (at [`GeometryInput::Cameras`]) and `codegraph/depth` as `uint16`
/// millimetres (at [`GeometryInput::Depth`]) to a [`sim_request`]: what a calibrated RGB-D
/// robot would send.
pub fn add_geometry(request: &mut Value, obs: &Observation, geometry: GeometryInput) {
    if geometry == GeometryInput::None {
        return;
    }
    let views = ViewKeys::libero().views;
    let frames = [
        (&obs.shoulder, &obs.shoulder_camera),
        (&obs.wrist, &obs.wrist_camera),
    ];
    let float = |v: f64| Value::Float(v);
    let cameras = views
        .iter()
        .zip(frames)
        .map(|((_, key), (_, camera))| {
            let m = camera.model();
            let k = m.intrinsics;
            let rows = m
                .world_from_camera
                .iter()
                .map(|r| Value::Array(r.iter().map(|v| float(*v)).collect()))
                .collect();
            let intrinsics = Value::Map(vec![
                ("fx".into(), float(k.fx)),
                ("fy".into(), float(k.fy)),
                ("cx".into(), float(k.cx)),
                ("cy".into(), float(k.cy)),
            ]);
            let entry = vec![
                ("intrinsics".into(), intrinsics),
                ("world_from_camera".into(), Value::Array(rows)),
            ];
            (key.clone(), Value::Map(entry))
        })
        .collect();
    request.insert(CAMERAS_KEY, Value::Map(cameras));
    if geometry == GeometryInput::Depth {
        let depth = views
            .iter()
            .zip(frames)
            .map(|((_, key), (frame, _))| {
                let mm: Vec<u8> = frame
                    .depth_m
                    .iter()
                    .flat_map(|d| ((d * 1000.0).round().clamp(0.0, 65535.0) as u16).to_le_bytes())
                    .collect();
                let array = NdArray {
                    dtype: codegraph_policy::DType::U16,
                    shape: vec![frame.height as usize, frame.width as usize],
                    data: mm.into(),
                };
                (key.clone(), Value::NdArray(array))
            })
            .collect();
        request.insert(DEPTH_KEY, Value::Map(depth));
    }
}

/// The request a robot with its own segmenter would send `codegraph serve` for the
/// simulator's current frame: [`sim_request`] plus the ground-truth segmentation.
pub fn ground_truth_request(sim: &Sim, prompt: &str) -> Value {
    ground_truth_request_with(sim, prompt, GeometryInput::None)
}

/// [`ground_truth_request`] with the cameras and depth `geometry` asks for.
pub fn ground_truth_request_with(sim: &Sim, prompt: &str, geometry: GeometryInput) -> Value {
    let obs = sim.observe();
    let mut request = sim_request(
        [&obs.shoulder.rgb, &obs.wrist.rgb],
        obs.shoulder.width,
        obs.shoulder.height,
        &obs.proprio,
        prompt,
    );
    add_ground_truth_segmentation(&mut request, sim, [&obs.shoulder, &obs.wrist]);
    add_geometry(&mut request, &obs, geometry);
    request
}

/// Action rows, `(N, SIM_ACTION_DIM)` float64.
pub fn action_rows(actions: &[Action]) -> NdArray {
    let values: Vec<f64> = actions
        .iter()
        .flat_map(|a| {
            [
                f64::from(a.tcp_target.x),
                f64::from(a.tcp_target.y),
                f64::from(a.tcp_target.z),
                f64::from(a.yaw),
                f64::from(u8::from(a.gripper == GripperCommand::Close)),
            ]
        })
        .collect();
    NdArray::from_f64(vec![actions.len(), SIM_ACTION_DIM], &values)
}

/// Simulator actions from action rows; rejects short or non-finite rows.
pub fn actions_from_rows(rows: &[Vec<f64>]) -> Result<Vec<Action>> {
    rows.iter()
        .map(|r| {
            if r.len() < SIM_ACTION_DIM {
                return Err(SpaceError::ShortRow {
                    columns: r.len(),
                    needed: SIM_ACTION_DIM,
                }
                .into());
            }
            if r[..SIM_ACTION_DIM].iter().any(|v| !v.is_finite()) {
                return Err(SpaceError::NonFiniteRow(r.clone()).into());
            }
            Ok(Action {
                tcp_target: Vec3::new(r[0] as f32, r[1] as f32, r[2] as f32),
                yaw: r[3] as f32,
                gripper: if r[4] >= 0.5 {
                    GripperCommand::Close
                } else {
                    GripperCommand::Open
                },
            })
        })
        .collect()
}

/// Proprioception from the simulator's `observation/state`.
pub fn proprio_from_state(state: &[f64]) -> Result<Proprio> {
    if state.len() < SIM_STATE_DIM || state.iter().any(|v| !v.is_finite()) {
        return Err(SpaceError::BadState {
            needed: SIM_STATE_DIM,
            got: state.to_vec(),
        }
        .into());
    }
    let joints = [state[0], state[1], state[2], state[3], state[4], state[5]];
    let tcp = tcp_pose(&joints).w_axis.truncate().as_vec3();
    Ok(Proprio {
        joints,
        tcp_position: tcp,
        gripper_width: state[6] as f32,
        gripper_closed: state[7] >= 0.5,
    })
}

/// A remote VLA as the episode's executor: one inference per planner step, the first
/// `horizon` rows of its chunk executed (openpi's `ActionChunkBroker` with `action_horizon`).
/// Both views must have one size.
#[derive(Debug)]
pub struct RemoteExecutor {
    client: PolicyClient,
    horizon: usize,
}

impl RemoteExecutor {
    /// Connects to an openpi server.
    pub fn connect(url: &str, horizon: usize) -> Result<Self> {
        let config = ClientConfig {
            connect_attempts: 3,
            backoff_ms: 250,
            infer_timeout: Duration::from_mins(1),
            ..ClientConfig::default()
        };
        Ok(Self {
            client: PolicyClient::connect(url, config)?,
            horizon: horizon.max(1),
        })
    }
}

impl Executor for RemoteExecutor {
    fn act(
        &mut self,
        subtask: &str,
        views: &[ExecutorInput<'_>],
        proprio: &Proprio,
    ) -> Result<Vec<Action>> {
        let [shoulder, wrist] = views else {
            return Err(SpaceError::ViewCount(views.len()).into());
        };
        let request = sim_request(
            [shoulder.image.rgb(), wrist.image.rgb()],
            shoulder.image.width(),
            shoulder.image.height(),
            proprio,
            subtask,
        );
        let response = match self.client.infer(&request) {
            Ok(r) => r,
            Err(codegraph_policy::PolicyError::Disconnected(_)) => {
                self.client.reconnect()?;
                self.client.infer(&request)?
            }
            Err(e) => return Err(e.into()),
        };
        let rows = actions(&response)?;
        actions_from_rows(&rows[..rows.len().min(self.horizon)])
    }
}

/// The scripted executor served as an openpi policy: reads the (masked) LIBERO images, the
/// simulator state and the subtask prompt, answers a chunk of action rows. Cameras are the
/// simulator's (the shoulder camera is fixed, the wrist camera follows the joints).
#[derive(Clone, Copy, Debug, Default)]
pub struct ScriptedVla;

impl Service for ScriptedVla {
    fn connect(&self) -> (Value, Box<dyn Handler>) {
        let metadata = Value::Map(vec![
            ("policy".into(), Value::Str("codegraph-scripted-vla".into())),
            (
                "action_space".into(),
                Value::Str("tcp: x, y, z, yaw, gripper".into()),
            ),
            ("action_dim".into(), Value::Int(SIM_ACTION_DIM as i64)),
        ]);
        (metadata, Box::new(ScriptedVla))
    }
}

impl Handler for ScriptedVla {
    fn infer(&mut self, request: Value) -> std::result::Result<Value, HandlerError> {
        let started = Instant::now();
        let chunk = scripted_chunk(&request).map_err(|e| format!("scripted VLA: {e}"))?;
        Ok(Value::Map(vec![
            ("actions".into(), Value::NdArray(action_rows(&chunk))),
            (
                "policy_timing".into(),
                Value::Map(vec![(
                    "infer_ms".into(),
                    Value::Float(started.elapsed().as_secs_f64() * 1e3),
                )]),
            ),
        ]))
    }
}

fn scripted_chunk(request: &Value) -> Result<Vec<Action>> {
    let keys = ViewKeys::libero();
    let prompt = request
        .get(&keys.prompt)
        .and_then(Value::as_str)
        .ok_or(SpaceError::Missing("prompt"))?;
    let state = match request.get("observation/state") {
        Some(Value::NdArray(a)) => a.to_f64(),
        _ => return Err(SpaceError::Missing("observation/state").into()),
    };
    let proprio = proprio_from_state(&state)?;
    let shoulder = image_of(request, &keys.views[0].1)?;
    let wrist = image_of(request, &keys.views[1].1)?;
    let shoulder = ExecutorView {
        rgb: shoulder.rgb(),
        camera: shoulder_camera(shoulder.width(), shoulder.height()),
    };
    let wrist = ExecutorView {
        rgb: wrist.rgb(),
        camera: wrist_camera(wrist.width(), wrist.height(), &proprio.joints),
    };
    let mut chunk = ScriptedExecutor.act(prompt, &shoulder, Some(&wrist), &proprio)?;
    if chunk.is_empty() {
        // Hold still: openpi clients expect at least one row.
        chunk.push(Action {
            tcp_target: proprio.tcp_position,
            yaw: 0.0,
            gripper: if proprio.gripper_closed {
                GripperCommand::Close
            } else {
                GripperCommand::Open
            },
        });
    }
    Ok(chunk)
}

#[cfg(test)]
mod tests {
    use super::*;
    use codegraph_sim::{SimConfig, TaskKind};
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn action_rows_round_trip(
            xs in proptest::collection::vec((-1.0f32..1.0, -1.0f32..1.0, 0.0f32..1.0, -3.0f32..3.0, any::<bool>()), 0..20)
        ) {
            let actions: Vec<Action> = xs
                .iter()
                .map(|&(x, y, z, yaw, close)| Action {
                    tcp_target: Vec3::new(x, y, z),
                    yaw,
                    gripper: if close { GripperCommand::Close } else { GripperCommand::Open },
                })
                .collect();
            let rows = action_rows(&actions);
            prop_assert_eq!(&rows.shape, &vec![actions.len(), SIM_ACTION_DIM]);
            let back = actions_from_rows(
                &rows.to_f64().chunks(SIM_ACTION_DIM).map(<[f64]>::to_vec).collect::<Vec<_>>(),
            )
            .unwrap_or_else(|e| panic!("{e}"));
            prop_assert_eq!(back, actions);
        }
    }

    #[test]
    fn bad_rows_and_states_are_rejected() {
        assert!(actions_from_rows(&[vec![0.0; 4]]).is_err());
        assert!(actions_from_rows(&[vec![0.0, f64::NAN, 0.0, 0.0, 0.0]]).is_err());
        assert!(proprio_from_state(&[0.0; 7]).is_err());
        assert!(proprio_from_state(&[f64::INFINITY; 8]).is_err());
    }

    #[test]
    fn the_scripted_vla_over_the_wire_acts_as_in_process() {
        let sim = Sim::new(TaskKind::PickPlaceTwice, 3, SimConfig::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let obs = sim.observe();
        let (w, h) = (obs.shoulder.width, obs.shoulder.height);
        let request = sim_request(
            [&obs.shoulder.rgb, &obs.wrist.rgb],
            w,
            h,
            &obs.proprio,
            "pick up the red cube",
        );
        // The state decodes to the simulator's proprioception.
        let state = match request.get("observation/state") {
            Some(Value::NdArray(a)) => a.to_f64(),
            _ => panic!("no state"),
        };
        let proprio = proprio_from_state(&state).unwrap_or_else(|e| panic!("{e}"));
        assert!((proprio.tcp_position - obs.proprio.tcp_position).length() < 1e-4);
        let remote = ScriptedVla.infer(request).unwrap_or_else(|e| panic!("{e}"));
        let Some(Value::NdArray(rows)) = remote.get("actions") else {
            panic!("no actions")
        };
        let local = ScriptedExecutor
            .act(
                "pick up the red cube",
                &ExecutorView {
                    rgb: &obs.shoulder.rgb,
                    camera: obs.shoulder_camera,
                },
                Some(&ExecutorView {
                    rgb: &obs.wrist.rgb,
                    camera: obs.wrist_camera,
                }),
                &obs.proprio,
            )
            .unwrap_or_else(|e| panic!("{e}"));
        let rows = rows.to_f64();
        let expected = action_rows(&local).to_f64();
        assert_eq!(rows.len(), expected.len());
        for (a, b) in rows.iter().zip(&expected) {
            assert!((a - b).abs() < 1e-3, "{a} vs {b}");
        }
    }
}
