//! A pure-Rust kinematic tabletop simulator of the CodeGraphVLP tasks (BRIEF section 4): a
//! UR10e-like arm with a parallel gripper, plates, hollow cups, cubes and clutter, two cameras
//! rendered by a software z-buffer rasterizer (RGB + instance ids), the three tasks with the
//! paper's milestones, and a scripted executor that stands in for the VLA and works only from
//! the pixels it is given.

mod camera;
mod clutter;
mod error;
mod executor;
mod image;
mod layout;
mod mesh;
mod raster;
mod rng;
mod robot;
mod scene;
mod segmenter;
mod sight;
mod sim;
mod tasks;

pub use camera::{Camera, Intrinsics};
pub use clutter::{both_applies, DistractorKind, MAX_IDENTICAL};
pub use codegraph_tasks::{TaskFamily, TaskSelection};
pub use error::{Result, SimError};
pub use executor::{
    targets, ScriptedExecutor, Targets, CHUNK, LOOK_PIXEL, LOOK_REACH_M, LOOK_STEP_M,
    WRIST_AGREE_M, WRIST_SERVO_RADIUS_M,
};
pub use image::{id_colour, rgb_png};
pub use layout::{layout, layout_with};
pub use mesh::{MeshBuilder, Triangle};
pub use raster::{render, Frame};
pub use rng::Rng;
pub use robot::{
    down_rotation, joint_frames, tcp_pose, Arm, DH_A, DH_ALPHA, DH_D, GRIPPER_OPEN_WIDTH, HOME,
    TCP_OFFSET,
};
pub use scene::{
    Colour, Shape, SimObject, Support, TaskKind, FINGER_IDS, OBJECT_ID_BASE, ROBOT_ID_BASE,
    SIM_CLASSES, TABLE_ID, WORKSPACE,
};
pub use segmenter::{noisy_depth_m, GroundTruthSegmenter, SegmentationNoise};
pub use sight::{ExecutorView, ObjectRef};
pub use sim::{
    shoulder_camera, wrist_camera, Action, GripperCommand, Observation, Placement, Proprio, Sim,
    SimConfig, CONTROL_HZ, REALISTIC_GRASP_FAILURE, REALISTIC_GRASP_TOLERANCE_M,
    REALISTIC_PLACEMENT_NOISE_M, REALISTIC_RELEASE_TOLERANCE_M, START_TCP,
};
pub use tasks::{progress, Progress};
