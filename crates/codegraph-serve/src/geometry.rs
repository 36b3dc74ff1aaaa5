//! Reading a request's optional per-image depth (`codegraph/depth`) and cameras
//! (`codegraph/cameras`) into the core's [`ViewGeometry`].
//!
//! - `codegraph/depth`: `{image key: (H, W) array}`, `uint16` millimetres (0 = no reading) or
//!   `float32`/`float64` metres (0 or NaN = no reading), registered to that image.
//! - `codegraph/cameras`: `{image key: {"intrinsics": {"fx", "fy", "cx", "cy"},
//!   "world_from_camera": 4x4 (nested lists or a (4, 4) float array, row-major, metres, robot
//!   base frame with z up), "top_down": bool}}`; every field optional, but intrinsics and pose
//!   come together, and depth needs both.

use crate::error::RequestError;
use crate::request::{invalid, wrong};
use codegraph_core::{CameraIntrinsics, CameraModel, DepthMap, ViewGeometry};
use codegraph_policy::{DType, Value};
use std::sync::Arc;

/// One image's geometry from its entries in the two maps (either may be absent); `size` is the
/// image's `(width, height)`.
pub fn view_geometry(
    path_depth: &str,
    path_camera: &str,
    size: (u32, u32),
    depth: Option<&Value>,
    camera: Option<&Value>,
) -> Result<ViewGeometry, RequestError> {
    let mut geometry = ViewGeometry::default();
    if let Some(camera) = camera {
        read_camera(path_camera, size, camera, &mut geometry)?;
    }
    if let Some(depth) = depth {
        geometry.depth = Some(Arc::new(read_depth(path_depth, size, depth)?));
        if geometry.camera.is_none() {
            return Err(invalid(
                path_depth,
                format!(
                    "depth needs the image's camera: send `{path_camera}` with \"intrinsics\" and \
                     \"world_from_camera\""
                ),
            ));
        }
    }
    geometry
        .validate(Some(size))
        .map_err(|e| invalid(path_camera, e.to_string()))?;
    Ok(geometry)
}

fn read_depth(
    path: &str,
    (width, height): (u32, u32),
    v: &Value,
) -> Result<DepthMap, RequestError> {
    let Value::NdArray(a) = v else {
        return Err(wrong(
            path,
            "an (H, W) depth array",
            format!("a {}", v.kind()),
        ));
    };
    let shape_ok = a.shape == [height as usize, width as usize]
        || a.shape == [height as usize, width as usize, 1];
    if !shape_ok {
        return Err(invalid(
            path,
            format!("shape {:?} but the image is ({height}, {width})", a.shape),
        ));
    }
    let map = match a.dtype {
        DType::U16 => DepthMap::from_metres(
            width,
            height,
            a.data
                .chunks_exact(2)
                .map(|c| f32::from(u16::from_le_bytes([c[0], c[1]])) * 1e-3)
                .collect(),
        ),
        DType::F32 | DType::F64 => DepthMap::from_metres(
            width,
            height,
            a.to_f64().into_iter().map(|m| m as f32).collect(),
        ),
        other => {
            return Err(wrong(
                path,
                "uint16 millimetres or float32 metres",
                format!("a {} array", other.numpy_str()),
            ))
        }
    };
    map.map_err(|e| invalid(path, e.to_string()))
}

fn number(path: &str, v: Option<&Value>) -> Result<f64, RequestError> {
    match v.and_then(Value::as_f64) {
        Some(x) => Ok(x),
        None => Err(wrong(
            path,
            "a number",
            v.map_or("nothing".into(), |v| format!("a {}", v.kind())),
        )),
    }
}

fn read_camera(
    path: &str,
    (width, height): (u32, u32),
    v: &Value,
    geometry: &mut ViewGeometry,
) -> Result<(), RequestError> {
    if !matches!(v, Value::Map(_)) {
        return Err(wrong(path, "a dict", format!("a {}", v.kind())));
    }
    geometry.top_down = match v.get("top_down") {
        None => None,
        Some(Value::Bool(b)) => Some(*b),
        Some(other) => {
            return Err(wrong(
                &format!("{path}.top_down"),
                "a bool",
                format!("a {}", other.kind()),
            ))
        }
    };
    let (k, pose) = (v.get("intrinsics"), v.get("world_from_camera"));
    let (k, pose) = match (k, pose) {
        (None, None) => return Ok(()),
        (Some(k), Some(pose)) => (k, pose),
        _ => {
            return Err(invalid(
                path,
                "\"intrinsics\" and \"world_from_camera\" come together (or neither)",
            ))
        }
    };
    let kp = format!("{path}.intrinsics");
    if !matches!(k, Value::Map(_)) {
        return Err(wrong(
            &kp,
            "a dict with fx, fy, cx, cy",
            format!("a {}", k.kind()),
        ));
    }
    let intrinsics = CameraIntrinsics {
        width,
        height,
        fx: number(&format!("{kp}.fx"), k.get("fx"))?,
        fy: number(&format!("{kp}.fy"), k.get("fy"))?,
        cx: number(&format!("{kp}.cx"), k.get("cx"))?,
        cy: number(&format!("{kp}.cy"), k.get("cy"))?,
    };
    let pp = format!("{path}.world_from_camera");
    let values: Vec<f64> = match pose {
        Value::NdArray(a) if a.shape == [4, 4] => a.to_f64(),
        Value::Array(rows) if rows.len() == 4 => {
            let mut out = Vec::with_capacity(16);
            for (r, row) in rows.iter().enumerate() {
                match row {
                    Value::Array(cells) if cells.len() == 4 => {
                        for (c, cell) in cells.iter().enumerate() {
                            out.push(number(&format!("{pp}[{r}][{c}]"), Some(cell))?);
                        }
                    }
                    _ => {
                        return Err(wrong(
                            &pp,
                            "4 rows of 4 numbers",
                            format!("row {r}: a {}", row.kind()),
                        ))
                    }
                }
            }
            out
        }
        other => {
            return Err(wrong(
                &pp,
                "a 4x4 matrix (nested lists or a (4, 4) array)",
                format!("a {}", other.kind()),
            ))
        }
    };
    if values.len() != 16 {
        return Err(invalid(
            &pp,
            format!("{} numbers, expected 16", values.len()),
        ));
    }
    let world_from_camera: [[f64; 4]; 4] =
        std::array::from_fn(|r| std::array::from_fn(|c| values[4 * r + c]));
    geometry.camera = Some(CameraModel {
        intrinsics,
        world_from_camera,
    });
    Ok(())
}

/// Checks that every entry of the optional per-image maps (`codegraph/depth`,
/// `codegraph/cameras`) names an image key of the request: a misspelt key would silently leave
/// that view without geometry.
pub(crate) fn check_image_keys(
    keys: &crate::keys::ViewKeys,
    maps: [(&str, &Option<Value>); 2],
) -> Result<(), RequestError> {
    for (key, map) in maps {
        match map {
            None => {}
            Some(Value::Map(entries)) => {
                // A misspelt image key would silently leave that view without geometry.
                let unknown = entries
                    .iter()
                    .map(|(k, _)| k)
                    .find(|k| !keys.views.iter().any(|(_, image)| image == *k));
                if let Some(k) = unknown {
                    return Err(RequestError::Invalid {
                        key: format!("{key}.{k}"),
                        reason: format!(
                            "not an image key of this request (expected one of {})",
                            keys.views
                                .iter()
                                .map(|(_, image)| format!("`{image}`"))
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    });
                }
            }
            Some(other) => {
                return Err(RequestError::WrongType {
                    key: key.into(),
                    expected: "a dict keyed by image key",
                    got: format!("a {}", other.kind()),
                })
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use codegraph_policy::NdArray;

    fn camera_value() -> Value {
        let row = |r: [f64; 4]| Value::Array(r.iter().map(|v| Value::Float(*v)).collect());
        Value::Map(vec![
            (
                "intrinsics".into(),
                Value::Map(vec![
                    ("fx".into(), Value::Float(50.0)),
                    ("fy".into(), Value::Float(50.0)),
                    ("cx".into(), Value::Float(4.0)),
                    ("cy".into(), Value::Int(3)),
                ]),
            ),
            (
                "world_from_camera".into(),
                Value::Array(vec![
                    row([1.0, 0.0, 0.0, 0.0]),
                    row([0.0, -1.0, 0.0, 0.0]),
                    row([0.0, 0.0, -1.0, 1.0]),
                    row([0.0, 0.0, 0.0, 1.0]),
                ]),
            ),
        ])
    }

    #[test]
    fn millimetres_and_a_camera_make_a_top_down_view_with_depth() {
        let mm: Vec<u8> = (0..48u16).flat_map(|_| 800u16.to_le_bytes()).collect();
        let depth = Value::NdArray(NdArray {
            dtype: DType::U16,
            shape: vec![6, 8],
            data: mm.into(),
        });
        let g = view_geometry("d", "c", (8, 6), Some(&depth), Some(&camera_value()))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(g.is_top_down(0.866), Some(true));
        let (_, d) = g.camera_and_depth().unwrap_or_else(|| panic!("no depth"));
        assert!(d.metres_at(1, 1).is_some_and(|m| (m - 0.8).abs() < 1e-6));
    }

    #[test]
    fn bad_geometry_is_a_one_line_error_naming_the_key() {
        let depth = Value::NdArray(NdArray::from_f32(vec![6, 8], &[1.0; 48]));
        let e = view_geometry(
            "codegraph/depth.img",
            "codegraph/cameras.img",
            (8, 6),
            Some(&depth),
            None,
        )
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
        assert!(
            e.contains("codegraph/depth.img") && e.contains("camera"),
            "{e}"
        );
        let small = Value::NdArray(NdArray::from_f32(vec![3, 8], &[1.0; 24]));
        let e = view_geometry("d", "c", (8, 6), Some(&small), Some(&camera_value()))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("shape [3, 8]"), "{e}");
        let int = Value::NdArray(NdArray::from_u8(vec![6, 8], vec![0; 48]));
        assert!(view_geometry("d", "c", (8, 6), Some(&int), Some(&camera_value())).is_err());
        let mut skewed = camera_value();
        if let Some(Value::Array(rows)) = skewed.get_mut("world_from_camera") {
            rows[0] = Value::Array(vec![
                Value::Float(2.0),
                Value::Float(0.0),
                Value::Float(0.0),
                Value::Float(0.0),
            ]);
        }
        let e = view_geometry("d", "c", (8, 6), None, Some(&skewed))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("orthonormal"), "{e}");
        let only_pose = Value::Map(vec![("top_down".into(), Value::Str("yes".into()))]);
        assert!(view_geometry("d", "c", (8, 6), None, Some(&only_pose)).is_err());
    }
}
