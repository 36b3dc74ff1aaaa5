//! A UR10e-like arm: standard DH forward kinematics, damped-least-squares IK, a two-finger
//! gripper, and the link geometry for rendering.

// Dense 6x6 matrix code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use crate::mesh::{MeshBuilder, Triangle};
use crate::scene::{FINGER_IDS, ROBOT_ID_BASE};
use glam::{DMat3, DMat4, DVec3, Mat4, Vec3};

/// The arm's links (a saturated teal, unlike any object colour).
pub(crate) const ROBOT_LINK_RGB: [u8; 3] = [45, 115, 115];
/// The flange.
pub(crate) const ROBOT_FLANGE_RGB: [u8; 3] = [30, 85, 90];
/// The fingers.
pub(crate) const ROBOT_FINGER_RGB: [u8; 3] = [70, 160, 150];

/// UR10e DH parameters (Universal Robots): `a`, `d`, `alpha` per joint.
pub const DH_A: [f64; 6] = [0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0];
/// DH `d`.
pub const DH_D: [f64; 6] = [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655];
/// DH `alpha`.
pub const DH_ALPHA: [f64; 6] = [
    std::f64::consts::FRAC_PI_2,
    0.0,
    0.0,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    0.0,
];
/// Flange to the tool centre point (between the fingertips), along the flange z axis.
pub const TCP_OFFSET: f64 = 0.17;
/// Gripper opening when open, metres.
pub const GRIPPER_OPEN_WIDTH: f32 = 0.10;
/// A joint configuration with the tool pointing down above the workspace.
pub const HOME: [f64; 6] = [2.86, -1.7, 2.0, -1.9, -1.571, 0.0];

/// The arm's joint state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Arm {
    /// Joint angles, radians.
    pub q: [f64; 6],
}

fn dh(a: f64, d: f64, alpha: f64, theta: f64) -> DMat4 {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    DMat4::from_cols_array(&[
        ct,
        st,
        0.0,
        0.0,
        -st * ca,
        ct * ca,
        sa,
        0.0,
        st * sa,
        -ct * sa,
        ca,
        0.0,
        a * ct,
        a * st,
        d,
        1.0,
    ])
}

/// Frames of every joint (base first, flange last): 7 poses.
pub fn joint_frames(q: &[f64; 6]) -> [DMat4; 7] {
    let mut frames = [DMat4::IDENTITY; 7];
    for i in 0..6 {
        frames[i + 1] = frames[i] * dh(DH_A[i], DH_D[i], DH_ALPHA[i], q[i]);
    }
    frames
}

/// Pose of the tool centre point.
pub fn tcp_pose(q: &[f64; 6]) -> DMat4 {
    joint_frames(q)[6] * DMat4::from_translation(DVec3::Z * TCP_OFFSET)
}

/// The orientation with the tool z axis pointing down and the finger axis at `yaw`.
pub fn down_rotation(yaw: f64) -> DMat3 {
    let z = DVec3::NEG_Z;
    let x = DVec3::new(yaw.cos(), yaw.sin(), 0.0);
    DMat3::from_cols(x, z.cross(x), z)
}

/// Rotation vector (axis * angle) of `r`.
fn log_rotation(r: DMat3) -> DVec3 {
    let cos = ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) * 0.5).clamp(-1.0, 1.0);
    let angle = cos.acos();
    let v = DVec3::new(
        r.y_axis.z - r.z_axis.y,
        r.z_axis.x - r.x_axis.z,
        r.x_axis.y - r.y_axis.x,
    );
    if angle < 1e-9 {
        return 0.5 * v;
    }
    if std::f64::consts::PI - angle < 1e-6 {
        // Near pi: the axis is the column of r + I with the largest norm.
        let m = r + DMat3::IDENTITY;
        let axis = [m.x_axis, m.y_axis, m.z_axis]
            .into_iter()
            .max_by(|a, b| a.length().total_cmp(&b.length()))
            .unwrap_or(DVec3::X);
        return axis.normalize_or_zero() * angle;
    }
    v * (angle / (2.0 * angle.sin()))
}

/// Pose error `[position; rotation vector]` from `current` to `target`.
fn pose_error(current: &DMat4, target_pos: DVec3, target_rot: DMat3) -> [f64; 6] {
    let p = current.w_axis.truncate();
    let r = DMat3::from_mat4(*current);
    let dp = target_pos - p;
    let dr = log_rotation(target_rot * r.transpose());
    [dp.x, dp.y, dp.z, dr.x, dr.y, dr.z]
}

/// Solves the 6x6 system `m x = b` by Gaussian elimination with partial pivoting (hand-written:
/// one fixed tiny size does not justify a linear-algebra dependency).
fn solve6(mut m: [[f64; 6]; 6], mut b: [f64; 6]) -> Option<[f64; 6]> {
    for col in 0..6 {
        let pivot = (col..6).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[pivot][col].abs() < 1e-12 {
            return None;
        }
        m.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..6 {
            let f = m[row][col] / m[col][col];
            for k in col..6 {
                m[row][k] -= f * m[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; 6];
    for row in (0..6).rev() {
        let s: f64 = (row + 1..6).map(|k| m[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / m[row][row];
    }
    Some(x)
}

impl Arm {
    /// The arm at [`HOME`].
    pub fn home() -> Self {
        Self { q: HOME }
    }

    /// TCP position (world frame; the base is at the origin).
    pub fn tcp_position(&self) -> Vec3 {
        tcp_pose(&self.q).w_axis.truncate().as_vec3()
    }

    /// Damped-least-squares IK towards a TCP pose pointing down at `yaw`; returns the remaining
    /// position error in metres. Joint steps are limited so motion stays smooth.
    pub fn solve_ik(&mut self, target: Vec3, yaw: f32, iterations: usize) -> f64 {
        const LAMBDA: f64 = 0.03;
        const MAX_STEP: f64 = 0.2;
        let target_pos = target.as_dvec3();
        let target_rot = down_rotation(f64::from(yaw));
        for _ in 0..iterations {
            let pose = tcp_pose(&self.q);
            let e = pose_error(&pose, target_pos, target_rot);
            if e[..3].iter().map(|x| x * x).sum::<f64>().sqrt() < 1e-4
                && e[3..].iter().map(|x| x * x).sum::<f64>().sqrt() < 1e-3
            {
                break;
            }
            // Numerical Jacobian.
            let mut jac = [[0.0f64; 6]; 6]; // jac[row][joint]
            for j in 0..6 {
                let mut q = self.q;
                q[j] += 1e-6;
                let ej = pose_error(&tcp_pose(&q), target_pos, target_rot);
                for row in 0..6 {
                    jac[row][j] = (e[row] - ej[row]) / 1e-6;
                }
            }
            // dq = J^T (J J^T + lambda^2 I)^-1 e
            let mut jjt = [[0.0f64; 6]; 6];
            for r in 0..6 {
                for c in 0..6 {
                    jjt[r][c] = (0..6).map(|k| jac[r][k] * jac[c][k]).sum::<f64>()
                        + if r == c { LAMBDA * LAMBDA } else { 0.0 };
                }
            }
            let Some(y) = solve6(jjt, e) else { break };
            for j in 0..6 {
                let dq: f64 = (0..6).map(|r| jac[r][j] * y[r]).sum();
                self.q[j] += dq.clamp(-MAX_STEP, MAX_STEP);
            }
        }
        tcp_pose(&self.q).w_axis.truncate().distance(target_pos)
    }

    /// Link and finger triangles; `gripper_width` is the finger gap.
    pub fn triangles(&self, gripper_width: f32, out: &mut Vec<Triangle>) {
        let frames = joint_frames(&self.q);
        // Teal: no object colour's test accepts it at any shading (grey links read as white).
        let grey = ROBOT_LINK_RGB;
        let points: Vec<Vec3> = frames
            .iter()
            .map(|f| f.w_axis.truncate().as_vec3())
            .collect();
        // UR links have offsets along the joint axes; connect consecutive joint origins via the
        // corner where the DH offset `d` lands, so the silhouette follows the real arm.
        for (i, k) in (0..6).zip(0u32..) {
            let corner = (frames[i] * DMat4::from_translation(DVec3::Z * DH_D[i]))
                .w_axis
                .truncate()
                .as_vec3();
            for (a, b) in [(points[i], corner), (corner, points[i + 1])] {
                if a.distance(b) > 1e-3 {
                    segment(out, a, b, 0.075 - 0.006 * i as f32, ROBOT_ID_BASE + k, grey);
                }
            }
        }
        // Gripper body and fingers in the flange frame.
        let flange = frames[6].as_mat4();
        MeshBuilder::new(out, flange, ROBOT_ID_BASE + 6, ROBOT_FLANGE_RGB)
            .cylinder(0.04, 0.0, 0.09);
        let half = 0.5 * gripper_width.clamp(0.0, GRIPPER_OPEN_WIDTH);
        for (side, id) in [(-1.0f32, FINGER_IDS[0]), (1.0, FINGER_IDS[1])] {
            let finger =
                flange * Mat4::from_translation(Vec3::new(side * (half + 0.008), 0.0, 0.0));
            MeshBuilder::new(out, finger, id, ROBOT_FINGER_RGB).cuboid(
                0.016,
                0.022,
                0.09,
                TCP_OFFSET as f32 + 0.012,
            );
        }
    }
}

/// A square-section bar from `a` to `b`.
fn segment(out: &mut Vec<Triangle>, a: Vec3, b: Vec3, thickness: f32, id: u32, rgb: [u8; 3]) {
    let axis = (b - a).normalize_or(Vec3::Z);
    let rotation = glam::Quat::from_rotation_arc(Vec3::Z, axis);
    let m = Mat4::from_rotation_translation(rotation, a);
    MeshBuilder::new(out, m, id, rgb).cuboid(thickness, thickness, 0.0, a.distance(b));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ik_reaches_the_workspace_pointing_down() {
        for target in [
            Vec3::new(0.6, 0.0, 0.3),
            Vec3::new(0.45, -0.38, 0.05),
            Vec3::new(0.85, 0.38, 0.05),
            Vec3::new(0.7, 0.3, 0.2),
        ] {
            let mut arm = Arm::home();
            let mut err = 1.0;
            for _ in 0..20 {
                err = arm.solve_ik(target, 0.3, 30);
            }
            assert!(err < 1e-3, "{target}: error {err}");
            let z = DMat3::from_mat4(tcp_pose(&arm.q)).z_axis;
            assert!(z.dot(DVec3::NEG_Z) > 0.999, "tool points {z}");
        }
    }

    #[test]
    fn forward_kinematics_matches_ur10e_reach() {
        // Stretched out horizontally, the flange is a2 + a3 away in x plus the wrist offsets.
        let frames = joint_frames(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let p = frames[6].w_axis.truncate();
        assert!((p.x - (-0.6127 - 0.57155)).abs() < 1e-9, "{p}");
        assert!((p.y - (-(0.17415 + 0.11655))).abs() < 1e-9, "{p}");
        assert!((p.z - (0.1807 - 0.11985)).abs() < 1e-9, "{p}");
    }
}
