//! Reading `codegraph serve` requests: images, the per-image segmentation, the gripper state.

use super::bad;
use crate::error::Result;
use crate::perception::{instance_detection, MIN_AREA_PX};
use codegraph_core::{Mask, ViewDetections, ViewId};
use codegraph_policy::{DType, Value};

/// Most instance ids one image's segmentation may list (objects, robot and gripper).
const MAX_IDS: usize = 256;

pub(super) fn droid_gripper_closed(request: &Value) -> bool {
    match request.get("observation/gripper_position") {
        Some(Value::NdArray(a)) => a.to_f64().first().is_some_and(|g| *g > 0.5),
        Some(v) => v.as_f64().is_some_and(|g| g > 0.5),
        None => false,
    }
}

/// The `(H, W, 3)` uint8 image under `key`, as `(width, height, rgb)`.
pub(crate) fn image_of<'a>(request: &'a Value, key: &str) -> Result<(u32, u32, &'a [u8])> {
    match request.get(key) {
        Some(Value::NdArray(a))
            if a.dtype == DType::U8
                && a.shape.len() == 3
                && a.shape[2] == 3
                && a.shape[0] > 0
                && a.shape[1] > 0 =>
        {
            let (h, w) = (
                u32::try_from(a.shape[0]).map_err(|_| bad("image too tall"))?,
                u32::try_from(a.shape[1]).map_err(|_| bad("image too wide"))?,
            );
            Ok((w, h, &a.data))
        }
        Some(Value::NdArray(a)) => Err(bad(format!(
            "`{key}` must be a uint8 (H, W, 3) image, got dtype {} shape {:?}",
            a.dtype.numpy_str(),
            a.shape
        ))),
        Some(other) => Err(bad(format!(
            "`{key}` must be a uint8 (H, W, 3) image, got a {}",
            other.kind()
        ))),
        None => Err(bad(format!("the request has no image `{key}`"))),
    }
}

fn id_list(seg: &Value, field: &str) -> Result<Vec<u32>> {
    match seg.get(field) {
        None => Ok(Vec::new()),
        Some(Value::Array(items)) => items
            .iter()
            .map(|v| match v {
                Value::Int(i) => {
                    u32::try_from(*i).map_err(|_| bad(format!("bad id {i} in `{field}`")))
                }
                other => Err(bad(format!(
                    "`{field}` must list int ids, found a {}",
                    other.kind()
                ))),
            })
            .collect(),
        Some(Value::NdArray(a)) => a
            .to_f64()
            .iter()
            .map(|v| u32::try_from(*v as i64).map_err(|_| bad(format!("bad id {v} in `{field}`"))))
            .collect(),
        Some(other) => Err(bad(format!(
            "`{field}` must be a list of ids, got a {}",
            other.kind()
        ))),
    }
}

/// The id image with every id not in `wanted` (sorted) set to 0; `None` on a negative id.
/// Runs of equal ids (most of an image) cost one lookup.
fn listed_ids(a: &codegraph_policy::NdArray, wanted: &[u32]) -> Option<Vec<u32>> {
    let values: Box<dyn Iterator<Item = i64> + '_> = match a.dtype {
        DType::U8 => Box::new(a.data.iter().map(|b| i64::from(*b))),
        DType::I32 => Box::new(
            a.data
                .chunks_exact(4)
                .map(|c| i64::from(i32::from_le_bytes([c[0], c[1], c[2], c[3]]))),
        ),
        _ => Box::new(
            a.data
                .chunks_exact(8)
                .map(|c| i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])),
        ),
    };
    let mut last: Option<(i64, u32)> = None;
    let mut out = Vec::with_capacity(a.data.len() / a.dtype.itemsize());
    for v in values {
        let id = match last {
            Some((prev, id)) if prev == v => id,
            _ => {
                if v < 0 {
                    return None;
                }
                let id = u32::try_from(v)
                    .ok()
                    .filter(|id| wanted.binary_search(id).is_ok())
                    .unwrap_or(0);
                last = Some((v, id));
                id
            }
        };
        out.push(id);
    }
    Some(out)
}

/// One view's detections and robot mask from its segmentation entry.
pub(super) fn segment(
    view: &ViewId,
    key: &str,
    (width, height, rgb): (u32, u32, &[u8]),
    seg: &Value,
) -> Result<(ViewDetections, Mask)> {
    let objects = match seg.get("objects") {
        Some(Value::Array(items)) => items.as_slice(),
        None => &[],
        Some(other) => {
            return Err(bad(format!(
                "`{key}` objects must be a list, got a {}",
                other.kind()
            )))
        }
    };
    let object_ids = objects
        .iter()
        .map(|o| match o.get("id") {
            Some(Value::Int(i)) => {
                u32::try_from(*i).map_err(|_| bad(format!("bad object id {i} in `{key}`")))
            }
            _ => Err(bad(format!("an object of `{key}` has no int `id`"))),
        })
        .collect::<Result<Vec<u32>>>()?;
    let (robot_ids, gripper_ids) = (id_list(seg, "robot")?, id_list(seg, "gripper")?);
    // Only listed ids get a mask: an id image with thousands of distinct values must not
    // make thousands of full-size masks.
    let mut wanted: Vec<u32> = [&object_ids[..], &robot_ids, &gripper_ids].concat();
    wanted.sort_unstable();
    wanted.dedup();
    if wanted.len() > MAX_IDS {
        return Err(bad(format!(
            "`{key}` lists {} instance ids; at most {MAX_IDS} are accepted",
            wanted.len()
        )));
    }
    let ids = match seg.get("ids") {
        Some(Value::NdArray(a)) if a.shape == [height as usize, width as usize] => match a.dtype {
            DType::U8 | DType::I32 | DType::I64 => listed_ids(a, &wanted)
                .ok_or_else(|| bad(format!("negative instance id in `{key}` ids")))?,
            other => {
                return Err(bad(format!(
                    "`{key}` ids must be an integer array, got {}",
                    other.numpy_str()
                )))
            }
        },
        Some(Value::NdArray(a)) => {
            return Err(bad(format!(
                "`{key}` ids have shape {:?} but the image is ({height}, {width})",
                a.shape
            )))
        }
        _ => {
            return Err(bad(format!(
                "`{key}` segmentation needs an `ids` (H, W) int array"
            )))
        }
    };
    let mut masks = Mask::split_instance_ids(&ids, width, height)?;
    let empty = Mask::new(width, height)?;
    let union = |list: &[u32]| -> Result<Mask> {
        let mut m = empty.clone();
        for id in list {
            if let Some(part) = masks.get(id) {
                m.union_in_place(part)?;
            }
        }
        Ok(m)
    };
    let robot = union(&robot_ids)?;
    let gripper = union(&gripper_ids)?;
    let mut detections = Vec::new();
    for (object, &id) in objects.iter().zip(&object_ids) {
        let label = object
            .get("label")
            .and_then(Value::as_str)
            .ok_or_else(|| bad(format!("object {id} of `{key}` has no `label`")))?;
        // Listed but not visible here (or a sliver): no detection, as in the simulator.
        let Some(mask) = masks.remove(&id).filter(|m| m.area() >= MIN_AREA_PX) else {
            continue;
        };
        let colour = object.get("color").and_then(Value::as_str);
        let embedding = match object.get("embedding") {
            Some(Value::Array(xs)) => Some(
                xs.iter()
                    .filter_map(Value::as_f64)
                    .map(|x| x as f32)
                    .collect(),
            ),
            Some(Value::NdArray(a)) => Some(a.to_f64().iter().map(|x| *x as f32).collect()),
            _ => None,
        };
        let mut d = instance_detection(label, colour, embedding, mask, (rgb, width));
        if let Some(score) = object.get("score").and_then(Value::as_f64) {
            d.score = score as f32;
        }
        detections.push(d);
    }
    Ok((
        ViewDetections {
            view: view.clone(),
            detections,
            gripper: (!gripper.is_empty()).then_some(gripper),
        },
        robot,
    ))
}
