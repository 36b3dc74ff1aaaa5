//! What a robot may know about a view beyond its pixels: the camera (intrinsics and pose in the
//! robot frame), a depth image, and whether the view looks down. With a camera and depth, masks
//! become 3D points in the robot frame ([`world_points`]) and relations are decided in 3D (see
//! `relations`); with a camera alone, whether the view is top-down follows from its pose.
//!
//! Conventions: pixels as in OpenCV (x right, y down, pixel centres at `+0.5`); the camera frame
//! x right, y down, z forward; `world_from_camera` is a row-major 4x4 rigid transform (metres)
//! whose world frame has z up (the robot base frame).

mod cloud;

pub use cloud::{world_points, MAX_DEPTH_SPREAD_M, MAX_POINTS_PER_MASK};

use crate::error::{CoreError, Result};
use crate::mask::Mask;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Pinhole intrinsics in pixels (no distortion: rectify first).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraIntrinsics {
    /// Image width the intrinsics are for.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

/// A calibrated camera: intrinsics and its pose in the robot (world) frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraModel {
    /// Intrinsics.
    pub intrinsics: CameraIntrinsics,
    /// Row-major rigid transform taking camera-frame points (metres) to the world frame.
    pub world_from_camera: [[f64; 4]; 4],
}

/// Largest deviation from orthonormality accepted in a camera rotation.
const ROTATION_TOLERANCE: f64 = 1e-3;

impl CameraModel {
    /// Checks the intrinsics are positive and finite and the pose is a rigid transform.
    pub fn validate(&self) -> Result<()> {
        let k = &self.intrinsics;
        let bad = |reason: String| Err(CoreError::InvalidGeometry(reason));
        if k.width == 0 || k.height == 0 {
            return bad(format!("camera of {}x{} pixels", k.width, k.height));
        }
        for (name, v) in [("fx", k.fx), ("fy", k.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("intrinsics {name} = {v} must be a positive number"));
            }
        }
        for (name, v) in [("cx", k.cx), ("cy", k.cy)] {
            if !v.is_finite() {
                return bad(format!("intrinsics {name} = {v} must be finite"));
            }
        }
        let m = &self.world_from_camera;
        if m.iter().flatten().any(|v| !v.is_finite()) {
            return bad("world_from_camera has a non-finite entry".into());
        }
        let last_row_ok = m[3]
            .iter()
            .zip([0.0, 0.0, 0.0, 1.0])
            .all(|(v, want)| (v - want).abs() <= f64::EPSILON);
        if !last_row_ok {
            return bad(format!(
                "world_from_camera's last row is {:?}, not [0, 0, 0, 1]",
                m[3]
            ));
        }
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|r| m[r][i] * m[r][j]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                if (dot - want).abs() > ROTATION_TOLERANCE {
                    return bad("world_from_camera's rotation is not orthonormal \
                                (expected a rigid transform in metres)"
                        .into());
                }
            }
        }
        Ok(())
    }

    /// The optical axis (camera +z) in the world frame.
    pub fn optical_axis_world(&self) -> [f64; 3] {
        let m = &self.world_from_camera;
        [m[0][2], m[1][2], m[2][2]]
    }

    /// Camera position in the world frame.
    pub fn eye_world(&self) -> [f64; 3] {
        let m = &self.world_from_camera;
        [m[0][3], m[1][3], m[2][3]]
    }

    /// The world point seen at pixel `(u, v)` (pixel coordinates, centres at `+0.5`) at
    /// `depth_m` metres along the optical axis.
    pub fn unproject(&self, u: f64, v: f64, depth_m: f64) -> [f64; 3] {
        let k = &self.intrinsics;
        let p = [
            (u - k.cx) / k.fx * depth_m,
            (v - k.cy) / k.fy * depth_m,
            depth_m,
        ];
        let m = &self.world_from_camera;
        std::array::from_fn(|r| m[r][0] * p[0] + m[r][1] * p[1] + m[r][2] * p[2] + m[r][3])
    }

    /// Where the ray through pixel `(u, v)` meets the horizontal plane `z = z_m` (world frame),
    /// `None` when it runs parallel to it or meets it behind the camera.
    pub fn on_plane(&self, u: f64, v: f64, z_m: f64) -> Option<[f64; 3]> {
        let eye = self.eye_world();
        let far = self.unproject(u, v, 1.0);
        let dir = [far[0] - eye[0], far[1] - eye[1], far[2] - eye[2]];
        if dir[2].abs() < 1e-9 {
            return None;
        }
        let t = (z_m - eye[2]) / dir[2];
        (t > 0.0).then(|| [eye[0] + t * dir[0], eye[1] + t * dir[1], z_m])
    }

    /// Pixel coordinates of a world point, `None` behind the camera.
    pub fn project(&self, world: [f64; 3]) -> Option<(f64, f64)> {
        let m = &self.world_from_camera;
        let d = [world[0] - m[0][3], world[1] - m[1][3], world[2] - m[2][3]];
        // camera_from_world rotation = transpose.
        let p: [f64; 3] = std::array::from_fn(|c| (0..3).map(|r| m[r][c] * d[r]).sum());
        let k = &self.intrinsics;
        (p[2] > 1e-6).then(|| (k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy))
    }
}

/// A depth image in metres along the optical axis (z-depth, as RGB-D cameras and OpenCV give
/// it). A sample that is zero, negative, NaN or infinite is "no reading".
#[derive(Clone, Debug, PartialEq)]
pub struct DepthMap {
    width: u32,
    height: u32,
    metres: Vec<f32>,
}

impl DepthMap {
    /// From `float32` metres, row-major.
    pub fn from_metres(width: u32, height: u32, metres: Vec<f32>) -> Result<Self> {
        crate::mask::check_buffer(metres.len(), width, height)?;
        Ok(Self {
            width,
            height,
            metres,
        })
    }

    /// From `uint16` millimetres, row-major (0 = no reading), as most RGB-D drivers publish.
    pub fn from_millimetres(width: u32, height: u32, millimetres: &[u16]) -> Result<Self> {
        Self::from_metres(
            width,
            height,
            millimetres.iter().map(|&mm| f32::from(mm) * 1e-3).collect(),
        )
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The reading at `(x, y)` in metres, `None` where there is none.
    pub fn metres_at(&self, x: u32, y: u32) -> Option<f32> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let d = self.metres[y as usize * self.width as usize + x as usize];
        (d.is_finite() && d > 0.0).then_some(d)
    }
}

/// What is known about one view beyond its pixels. Everything is optional; the default is a
/// plain image (relations from the 2D rules, the view's orientation unknown).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ViewGeometry {
    /// The calibrated camera, if known.
    pub camera: Option<CameraModel>,
    /// Depth registered to the image (needs `camera`), shared because views are cloned.
    pub depth: Option<Arc<DepthMap>>,
    /// Whether the view looks down (declared); `None` infers it from `camera`, if any.
    pub top_down: Option<bool>,
    /// Whether the camera rides on the gripper (a wrist view): without finger masks, `holding`
    /// is read from its grasp region (`RelationConfig::wrist_grasp_region`).
    pub wrist: bool,
}

impl ViewGeometry {
    /// Checks the camera, and that depth comes with a camera and matches `size` (the view's
    /// mask size) and the camera's.
    pub fn validate(&self, size: Option<(u32, u32)>) -> Result<()> {
        if let Some(camera) = &self.camera {
            camera.validate()?;
            let k = &camera.intrinsics;
            if let Some((w, h)) = size.filter(|&s| s != (k.width, k.height)) {
                return Err(CoreError::InvalidGeometry(format!(
                    "camera intrinsics are for {}x{} but the view's masks are {w}x{h}",
                    k.width, k.height
                )));
            }
        }
        if let Some(depth) = &self.depth {
            let Some(camera) = &self.camera else {
                return Err(CoreError::InvalidGeometry(
                    "depth was given without the view's camera (intrinsics and pose are needed \
                     to place depth in the robot frame)"
                        .into(),
                ));
            };
            let k = &camera.intrinsics;
            if (depth.width, depth.height) != (k.width, k.height) {
                return Err(CoreError::InvalidGeometry(format!(
                    "depth of {}x{} does not match the camera's {}x{}",
                    depth.width, depth.height, k.width, k.height
                )));
            }
        }
        Ok(())
    }

    /// Whether the view looks down: as declared, else from the camera (optical axis within
    /// `acos(min_cos)` of straight down), else `None` (unknown).
    pub fn is_top_down(&self, min_cos: f32) -> Option<bool> {
        self.top_down.or_else(|| {
            let axis = self.camera?.optical_axis_world();
            let norm = axis.iter().map(|v| v * v).sum::<f64>().sqrt();
            Some(norm > 0.0 && -axis[2] / norm >= f64::from(min_cos))
        })
    }

    /// The camera and depth, when both are known (what 3D relations need).
    pub fn camera_and_depth(&self) -> Option<(&CameraModel, &DepthMap)> {
        Some((self.camera.as_ref()?, self.depth.as_deref()?))
    }
}

/// Checks a mask has the size of a depth map (used where both are given for one view).
pub(crate) fn check_depth_size(depth: &DepthMap, mask: &Mask) -> Result<()> {
    if mask.size() != (depth.width, depth.height) {
        return Err(CoreError::InvalidGeometry(format!(
            "depth of {}x{} does not match a {}x{} mask",
            depth.width,
            depth.height,
            mask.width(),
            mask.height()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests;
