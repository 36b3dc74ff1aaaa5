//! Reading `codegraph serve` requests: images, the per-image segmentation (into perception's
//! [`GivenSegmentation`]), the gripper state and the optional task-boundary keys.

use crate::contract::{decode, SegmentationObject};
use crate::error::{RequestError, Result};
use crate::keys::SEGMENTATION_KEY;
use codegraph_core::{IdBuffer, ImageRef, ViewId};
use codegraph_perception::{
    GivenInstances, GivenSegmentation, InstanceInfo, SegmentInput, Segmented, Segmenter,
};
use codegraph_policy::{DType, Value};

/// A key of the wrong type (shared by the request readers).
pub(crate) fn wrong(key: &str, expected: &'static str, got: impl Into<String>) -> RequestError {
    RequestError::WrongType {
        key: key.to_owned(),
        expected,
        got: got.into(),
    }
}

/// A key that breaks its contract (shared by the request readers).
pub(crate) fn invalid(key: impl Into<String>, reason: impl Into<String>) -> RequestError {
    RequestError::Invalid {
        key: key.into(),
        reason: reason.into(),
    }
}

/// DROID's gripper state: `observation/gripper_position` > 0.5 is closed.
pub(crate) fn droid_gripper_closed(request: &Value) -> bool {
    match request.get("observation/gripper_position") {
        Some(Value::NdArray(a)) => a.to_f64().first().is_some_and(|g| *g > 0.5),
        Some(v) => v.as_f64().is_some_and(|g| g > 0.5),
        None => false,
    }
}

/// Removes the optional bool `key` from the request.
pub(crate) fn take_bool(request: &mut Value, key: &str) -> Result<Option<bool>, RequestError> {
    match request.remove(key) {
        None => Ok(None),
        Some(Value::Bool(b)) => Ok(Some(b)),
        Some(other) => Err(wrong(key, "a bool", format!("a {}", other.kind()))),
    }
}

/// The `(H, W, 3)` uint8 image under `key`.
pub fn image_of<'a>(request: &'a Value, key: &str) -> Result<ImageRef<'a>, RequestError> {
    match request.get(key) {
        Some(Value::NdArray(a))
            if a.dtype == DType::U8
                && a.shape.len() == 3
                && a.shape[2] == 3
                && a.shape[0] > 0
                && a.shape[1] > 0 =>
        {
            let (h, w) = (
                u32::try_from(a.shape[0]).map_err(|_| invalid(key, "image too tall"))?,
                u32::try_from(a.shape[1]).map_err(|_| invalid(key, "image too wide"))?,
            );
            ImageRef::new(w, h, &a.data).map_err(|e| invalid(key, e.to_string()))
        }
        Some(Value::NdArray(a)) => Err(wrong(
            key,
            "a uint8 (H, W, 3) image",
            format!("dtype {} shape {:?}", a.dtype.numpy_str(), a.shape),
        )),
        Some(other) => Err(wrong(
            key,
            "a uint8 (H, W, 3) image",
            format!("a {}", other.kind()),
        )),
        None => Err(RequestError::Missing {
            key: key.to_owned(),
            hint: "a uint8 (H, W, 3) image".into(),
        }),
    }
}

fn id_list(seg: &Value, key: &str, field: &str) -> Result<Vec<u32>, RequestError> {
    let path = format!("{key}.{field}");
    let id = |v: f64| {
        if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= f64::from(u32::MAX) {
            Ok(v as u32)
        } else {
            Err(invalid(
                &path,
                format!("bad id {v} (ids are non-negative ints)"),
            ))
        }
    };
    match seg.get(field) {
        None => Ok(Vec::new()),
        Some(Value::Array(items)) => items
            .iter()
            .map(|v| match v {
                Value::Int(i) => {
                    u32::try_from(*i).map_err(|_| invalid(&path, format!("bad id {i}")))
                }
                other => Err(wrong(
                    &path,
                    "a list of int ids",
                    format!("a {} in it", other.kind()),
                )),
            })
            .collect(),
        Some(Value::NdArray(a)) if matches!(a.dtype, DType::U8 | DType::I32 | DType::I64) => {
            a.to_f64().into_iter().map(id).collect()
        }
        Some(Value::NdArray(a)) => Err(wrong(
            &path,
            "a list or integer array of ids",
            format!("a {} array", a.dtype.numpy_str()),
        )),
        Some(other) => Err(wrong(&path, "a list of ids", format!("a {}", other.kind()))),
    }
}

/// One view's detections and robot mask from its `codegraph/segmentation` entry.
pub fn segment_view(
    view: &ViewId,
    key: &str,
    image: ImageRef<'_>,
    seg: &Value,
) -> Result<Segmented> {
    let path = format!("{SEGMENTATION_KEY}.{key}");
    if !matches!(seg, Value::Map(_)) {
        return Err(wrong(&path, "a dict", format!("a {}", seg.kind())).into());
    }
    let objects: Vec<SegmentationObject> = match seg.get("objects") {
        None => Vec::new(),
        Some(v @ Value::Array(_)) => decode(&format!("{path}.objects"), v)?,
        Some(other) => {
            return Err(wrong(
                &format!("{path}.objects"),
                "a list",
                format!("a {}", other.kind()),
            )
            .into())
        }
    };
    let (robot, gripper) = (
        id_list(seg, &path, "robot")?,
        id_list(seg, &path, "gripper")?,
    );
    let (width, height) = (image.width(), image.height());
    let ids = match seg.get("ids") {
        Some(Value::NdArray(a)) if a.shape == [height as usize, width as usize] => {
            let ids = match a.dtype {
                DType::U8 => IdBuffer::U8(&a.data),
                DType::I32 => IdBuffer::I32Le(&a.data),
                DType::I64 => IdBuffer::I64Le(&a.data),
                other => {
                    return Err(wrong(
                        &format!("{path}.ids"),
                        "an integer array",
                        other.numpy_str(),
                    )
                    .into())
                }
            };
            if let Some((i, id)) = ids.first_invalid() {
                return Err(invalid(
                    format!("{path}.ids"),
                    format!("instance id {id} at pixel {i} (ids are 0..=4294967295)"),
                )
                .into());
            }
            ids
        }
        Some(Value::NdArray(a)) => {
            return Err(invalid(
                format!("{path}.ids"),
                format!("shape {:?} but the image is ({height}, {width})", a.shape),
            )
            .into())
        }
        _ => {
            return Err(RequestError::Missing {
                key: format!("{path}.ids"),
                hint: "an (H, W) int array of instance ids, 0 = nothing".into(),
            }
            .into())
        }
    };
    // Label, score and embedding are checked once, by perception's `GivenSegmentation`.
    let infos: Vec<InstanceInfo> = objects
        .into_iter()
        .map(|o| InstanceInfo {
            id: o.id,
            label: o.label,
            color: o.color,
            score: o.score,
            embedding: o.embedding,
        })
        .collect();
    let input = SegmentInput {
        view,
        image,
        step: 0,
        given: Some(GivenInstances {
            ids,
            objects: &infos,
            robot: &robot,
            gripper: &gripper,
        }),
    };
    Ok(GivenSegmentation.segment(&input)?)
}
