//! Pinhole cameras: projection and back-projection onto horizontal planes.

use glam::{Mat3, Mat4, Vec3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics in pixels (OpenCV convention: x right, y down, z forward).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Focal length x.
    pub fx: f32,
    /// Focal length y.
    pub fy: f32,
    /// Principal point x.
    pub cx: f32,
    /// Principal point y.
    pub cy: f32,
}

impl Intrinsics {
    /// Square pixels with a horizontal field of view, principal point at the centre.
    pub fn with_fov(width: u32, height: u32, horizontal_fov_deg: f32) -> Self {
        let f = 0.5 * width as f32 / (0.5 * horizontal_fov_deg.to_radians()).tan();
        Self {
            width,
            height,
            fx: f,
            fy: f,
            cx: 0.5 * width as f32,
            cy: 0.5 * height as f32,
        }
    }
}

/// A camera: intrinsics plus its pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Pose of the camera frame in the world.
    pub world_from_camera: Mat4,
}

impl Camera {
    /// A camera at `eye` looking at `target`, image "up" towards `up`.
    pub fn look_at(intrinsics: Intrinsics, eye: Vec3, target: Vec3, up: Vec3) -> Self {
        let z = (target - eye).normalize_or(Vec3::X);
        let x = z.cross(up).normalize_or(Vec3::Y); // image right
        let y = z.cross(x); // image down
        let rotation = Mat3::from_cols(x, y, z);
        Self {
            intrinsics,
            world_from_camera: Mat4::from_mat3_translation(rotation, eye),
        }
    }

    /// The same camera as the core's calibration type (what a robot would report).
    pub fn model(&self) -> codegraph_core::CameraModel {
        let k = &self.intrinsics;
        let m = self.world_from_camera;
        codegraph_core::CameraModel {
            intrinsics: codegraph_core::CameraIntrinsics {
                width: k.width,
                height: k.height,
                fx: f64::from(k.fx),
                fy: f64::from(k.fy),
                cx: f64::from(k.cx),
                cy: f64::from(k.cy),
            },
            world_from_camera: std::array::from_fn(|r| {
                std::array::from_fn(|c| f64::from(m.col(c)[r]))
            }),
        }
    }

    /// Camera position in the world.
    pub fn eye(&self) -> Vec3 {
        self.world_from_camera.w_axis.truncate()
    }

    /// The inverse pose.
    pub fn camera_from_world(&self) -> Mat4 {
        self.world_from_camera.inverse()
    }

    /// Projects a camera-frame point to pixels (no check that it is in front).
    pub fn project_camera_point(&self, p: Vec3) -> (f32, f32) {
        let k = &self.intrinsics;
        (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy)
    }

    /// Projects a world point; `None` behind the camera.
    pub fn project(&self, world: Vec3) -> Option<(f32, f32)> {
        let p = self.camera_from_world().transform_point3(world);
        (p.z > 1e-4).then(|| self.project_camera_point(p))
    }

    /// Back-projects pixel `(u, v)` onto the horizontal plane `z = plane_z`.
    pub fn back_project_to_plane(&self, u: f32, v: f32, plane_z: f32) -> Option<Vec3> {
        let k = &self.intrinsics;
        let ray_camera = Vec3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        let ray = self.world_from_camera.transform_vector3(ray_camera);
        let eye = self.eye();
        if ray.z.abs() < 1e-6 {
            return None;
        }
        let t = (plane_z - eye.z) / ray.z;
        (t > 0.0).then(|| eye + ray * t)
    }
}
