//! The benchmark scene: two 640x480 views (an oblique shoulder view and a top-down wrist view)
//! of ten objects (three plates, two cups, two cubes, a bowl and two blocks) plus the gripper
//! closed on a block. Shared by the benchmark and the numpy parity test, and written to disk
//! for `bench/relations_numpy.py`.

#![allow(dead_code, unreachable_pub, missing_docs)]

use codegraph_core::{Mask, ObjectId, PixelBox, PixelPoint, SceneObject, ViewId, ViewScene};
use std::path::Path;

pub const WIDTH: u32 = 640;
pub const HEIGHT: u32 = 480;

/// `(name, class)` of every object; instance id = index + 1; the gripper has id 255.
pub const OBJECTS: [(&str, &str); 10] = [
    ("plate_1", "plate"),
    ("plate_2", "plate"),
    ("plate_3", "plate"),
    ("cup_1", "cup"),
    ("cup_2", "cup"),
    ("cube_1", "cube"),
    ("cube_2", "cube"),
    ("bowl_1", "bowl"),
    ("block_1", "block"),
    ("block_2", "block"),
];
pub const GRIPPER_ID: u32 = 255;

enum Shape {
    Rect(u32, u32, u32, u32),
    Ellipse(f32, f32, f32, f32),
}

fn paint(ids: &mut [u32], id: u32, shapes: &[Shape]) {
    let mut m = Mask::new(WIDTH, HEIGHT).unwrap_or_else(|e| panic!("{e}"));
    for s in shapes {
        match *s {
            Shape::Rect(x0, y0, x1, y1) => m.fill_box(PixelBox::new(x0, y0, x1, y1)),
            Shape::Ellipse(cx, cy, rx, ry) => m.fill_ellipse(PixelPoint::new(cx, cy), rx, ry),
        }
    }
    m.paint_instance_id(ids, id)
        .unwrap_or_else(|e| panic!("{e}"));
}

/// Instance-id buffers of the two views, painted back to front.
pub fn id_buffers() -> [Vec<u32>; 2] {
    use Shape::{Ellipse, Rect};
    let mut shoulder = vec![0u32; (WIDTH * HEIGHT) as usize];
    let s = &mut shoulder;
    paint(s, 1, &[Ellipse(150.0, 300.0, 80.0, 20.0)]);
    paint(s, 2, &[Ellipse(330.0, 300.0, 80.0, 20.0)]);
    paint(s, 3, &[Ellipse(510.0, 300.0, 80.0, 20.0)]);
    paint(
        s,
        4,
        &[Rect(115, 220, 185, 305), Ellipse(150.0, 220.0, 35.0, 10.0)],
    );
    paint(s, 6, &[Rect(140, 214, 160, 224)]); // cube_1 through cup_1's opening
    paint(
        s,
        5,
        &[Rect(295, 220, 365, 305), Ellipse(330.0, 220.0, 35.0, 10.0)],
    );
    paint(s, 7, &[Rect(495, 275, 525, 305)]);
    paint(s, 8, &[Ellipse(420.0, 380.0, 40.0, 18.0)]);
    paint(s, 9, &[Rect(60, 400, 90, 430)]);
    paint(s, 10, &[Rect(100, 405, 125, 430)]);
    paint(
        s,
        GRIPPER_ID,
        &[Rect(50, 380, 58, 425), Rect(92, 380, 100, 425)],
    );

    let mut wrist = vec![0u32; (WIDTH * HEIGHT) as usize];
    let w = &mut wrist;
    paint(w, 1, &[Ellipse(140.0, 240.0, 90.0, 90.0)]);
    paint(w, 2, &[Ellipse(330.0, 240.0, 90.0, 90.0)]);
    paint(w, 3, &[Ellipse(520.0, 240.0, 90.0, 90.0)]);
    paint(w, 4, &[Ellipse(140.0, 240.0, 45.0, 45.0)]);
    paint(w, 6, &[Rect(128, 228, 152, 252)]);
    paint(w, 5, &[Ellipse(330.0, 240.0, 45.0, 45.0)]);
    paint(w, 7, &[Rect(505, 225, 535, 255)]);
    paint(w, 8, &[Ellipse(430.0, 400.0, 40.0, 40.0)]);
    paint(w, 9, &[Rect(40, 380, 80, 420)]);
    paint(w, 10, &[Rect(95, 385, 125, 415)]);
    [shoulder, wrist]
}

/// The per-object masks and the gripper mask of each view.
pub struct SceneMasks {
    pub ids: Vec<ObjectId>,
    pub views: Vec<ViewId>,
    /// `objects[v]`: `(object index, mask)` for the objects visible in view `v`.
    pub objects: Vec<Vec<(usize, Mask)>>,
    pub grippers: Vec<Option<Mask>>,
}

pub fn masks() -> SceneMasks {
    let buffers = id_buffers();
    let mut objects = Vec::new();
    let mut grippers = Vec::new();
    for buffer in &buffers {
        let mut split =
            Mask::split_instance_ids(buffer, WIDTH, HEIGHT).unwrap_or_else(|e| panic!("{e}"));
        grippers.push(split.remove(&GRIPPER_ID));
        objects.push(
            split
                .into_iter()
                .map(|(id, m)| (id as usize - 1, m))
                .collect(),
        );
    }
    SceneMasks {
        ids: OBJECTS.iter().map(|(n, _)| ObjectId::new(*n)).collect(),
        views: vec![ViewId::new("shoulder"), ViewId::new("wrist")],
        objects,
        grippers,
    }
}

impl SceneMasks {
    pub fn scenes(&self) -> Vec<ViewScene<'_>> {
        self.views
            .iter()
            .zip(&self.objects)
            .zip(&self.grippers)
            .map(|((view, objects), gripper)| ViewScene {
                view,
                objects: objects
                    .iter()
                    .map(|(i, mask)| SceneObject {
                        id: &self.ids[*i],
                        class: OBJECTS[*i].1,
                        mask,
                    })
                    .collect(),
                gripper: gripper.as_ref(),
                geometry: None,
                seen: None,
            })
            .collect()
    }
}

/// Writes `view{v}.u32` (row-major little-endian ids) and `scene.json` into `dir`.
pub fn write(dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for (v, buffer) in id_buffers().iter().enumerate() {
        let bytes: Vec<u8> = buffer.iter().flat_map(|id| id.to_le_bytes()).collect();
        std::fs::write(dir.join(format!("view{v}.u32")), bytes)?;
    }
    let manifest = serde_json::json!({
        "width": WIDTH, "height": HEIGHT, "views": ["shoulder", "wrist"],
        "objects": OBJECTS.iter().enumerate()
            .map(|(i, (n, c))| serde_json::json!({"instance": i + 1, "id": n, "class": c}))
            .collect::<Vec<_>>(),
        "gripper_instance": GRIPPER_ID, "gripper_closed": true,
        "config": codegraph_core::RelationConfig::default(),
    });
    std::fs::write(dir.join("scene.json"), manifest.to_string())
}

/// The scene as detector output: the ten objects (with 16-d embeddings) plus two distractor
/// bottles per view, 12 detections a view, and the gripper masks.
pub fn observation() -> codegraph_core::Observation {
    use codegraph_core::{Detection, Observation, ViewDetections};
    let masks = masks();
    let embedding = |i: usize| {
        (0..16)
            .map(|k| ((i * 7 + k * 3) % 11) as f32)
            .collect::<Vec<f32>>()
    };
    let views = masks
        .views
        .iter()
        .zip(&masks.objects)
        .zip(&masks.grippers)
        .map(|((view, objects), gripper)| {
            let mut detections: Vec<Detection> = objects
                .iter()
                .map(|(i, m)| Detection {
                    embedding: Some(embedding(*i)),
                    ..Detection::new(OBJECTS[*i].1, m.clone())
                })
                .collect();
            for (k, x) in [560u32, 600].into_iter().enumerate() {
                let mut m = Mask::new(WIDTH, HEIGHT).unwrap_or_else(|e| panic!("{e}"));
                m.fill_box(PixelBox::new(
                    x,
                    40 + 30 * k as u32,
                    x + 20,
                    90 + 30 * k as u32,
                ));
                detections.push(Detection::new("bottle", m));
            }
            ViewDetections {
                view: view.clone(),
                detections,
                gripper: gripper.clone(),
                geometry: codegraph_core::ViewGeometry::default(),
            }
        })
        .collect();
    Observation {
        views,
        gripper_closed: true,
    }
}
