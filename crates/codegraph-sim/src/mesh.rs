//! Triangle meshes of the scene primitives, in world coordinates.

use glam::{Mat4, Vec3};

/// One triangle with its instance id and base colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// Corners, world frame.
    pub v: [Vec3; 3],
    /// Instance id written to the id buffer.
    pub id: u32,
    /// Base colour before shading.
    pub rgb: [u8; 3],
}

/// Segments around a cylinder.
const SEGMENTS: usize = 24;

/// Appends triangles, transformed by `world_from_local`.
pub struct MeshBuilder<'a> {
    out: &'a mut Vec<Triangle>,
    world_from_local: Mat4,
    id: u32,
    rgb: [u8; 3],
}

impl<'a> MeshBuilder<'a> {
    /// A builder writing into `out`.
    pub fn new(out: &'a mut Vec<Triangle>, world_from_local: Mat4, id: u32, rgb: [u8; 3]) -> Self {
        Self {
            out,
            world_from_local,
            id,
            rgb,
        }
    }

    fn tri(&mut self, a: Vec3, b: Vec3, c: Vec3) {
        let m = self.world_from_local;
        self.out.push(Triangle {
            v: [
                m.transform_point3(a),
                m.transform_point3(b),
                m.transform_point3(c),
            ],
            id: self.id,
            rgb: self.rgb,
        });
    }

    fn quad(&mut self, a: Vec3, b: Vec3, c: Vec3, d: Vec3) {
        self.tri(a, b, c);
        self.tri(a, c, d);
    }

    /// An axis-aligned box `[-sx/2, sx/2] x [-sy/2, sy/2] x [z0, z1]`.
    pub fn cuboid(&mut self, sx: f32, sy: f32, z0: f32, z1: f32) {
        self.box_faces(sx, sy, z0, z1, true);
    }

    /// A box seen only from above (the table: every camera is over it), without its bottom
    /// face, which its top hides in every view (a full screen of fill saved per view).
    pub fn slab(&mut self, sx: f32, sy: f32, z0: f32, z1: f32) {
        self.box_faces(sx, sy, z0, z1, false);
    }

    fn box_faces(&mut self, sx: f32, sy: f32, z0: f32, z1: f32, bottom: bool) {
        let (hx, hy) = (0.5 * sx, 0.5 * sy);
        let p = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let c = [
            p(-hx, -hy, z0),
            p(hx, -hy, z0),
            p(hx, hy, z0),
            p(-hx, hy, z0),
            p(-hx, -hy, z1),
            p(hx, -hy, z1),
            p(hx, hy, z1),
            p(-hx, hy, z1),
        ];
        if bottom {
            self.quad(c[0], c[1], c[2], c[3]);
        }
        for [a, b, cc, d] in [
            [4, 5, 6, 7],
            [0, 1, 5, 4],
            [1, 2, 6, 5],
            [2, 3, 7, 6],
            [3, 0, 4, 7],
        ] {
            self.quad(c[a], c[b], c[cc], c[d]);
        }
    }

    /// A vertical tube wall of radius `r` from `z0` to `z1`.
    pub fn wall(&mut self, r: f32, z0: f32, z1: f32) {
        for k in 0..SEGMENTS {
            let (a, b) = (angle(k), angle(k + 1));
            let (pa, pb) = (
                Vec3::new(r * a.cos(), r * a.sin(), 0.0),
                Vec3::new(r * b.cos(), r * b.sin(), 0.0),
            );
            self.quad(
                pa + Vec3::Z * z0,
                pb + Vec3::Z * z0,
                pb + Vec3::Z * z1,
                pa + Vec3::Z * z1,
            );
        }
    }

    /// A horizontal disk of radius `r` at height `z`.
    pub fn disk(&mut self, r: f32, z: f32) {
        self.annulus(0.0, r, z);
    }

    /// A horizontal ring between radii `r0 < r1` at height `z`.
    pub fn annulus(&mut self, r0: f32, r1: f32, z: f32) {
        for k in 0..SEGMENTS {
            let (a, b) = (angle(k), angle(k + 1));
            let at = |r: f32, t: f32| Vec3::new(r * t.cos(), r * t.sin(), z);
            if r0 <= 0.0 {
                self.tri(Vec3::Z * z, at(r1, a), at(r1, b));
            } else {
                self.quad(at(r0, a), at(r1, a), at(r1, b), at(r0, b));
            }
        }
    }

    /// A closed cylinder.
    pub fn cylinder(&mut self, r: f32, z0: f32, z1: f32) {
        self.wall(r, z0, z1);
        self.disk(r, z0);
        self.disk(r, z1);
    }

    /// An open-top hollow cylinder: outer and inner walls, rim, floor and bottom.
    pub fn hollow(&mut self, r: f32, height: f32, wall: f32) {
        self.wall(r, 0.0, height);
        self.wall(r - wall, wall, height);
        self.annulus(r - wall, r, height);
        self.disk(r - wall, wall);
        self.disk(r, 0.0);
    }
}

fn angle(k: usize) -> f32 {
    std::f32::consts::TAU * (k % SEGMENTS) as f32 / SEGMENTS as f32
}
