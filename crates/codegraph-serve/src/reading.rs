//! One request read and checked: the instruction, the task controls (`codegraph/reset`,
//! `codegraph/episode`), and each view's detections (the robot's segmentation, else serve's
//! segmenter) with the geometry the request gives.

use crate::error::{RequestError, Result};
use crate::keys::{
    ViewKeys, CAMERAS_KEY, DEPTH_KEY, EPISODE_KEY, GRIPPER_KEY, RESET_KEY, SEGMENTATION_KEY,
};
use crate::perceive::ServePerception;
use crate::request::{droid_gripper_closed, image_of, segment_view, take_bool};
use codegraph_core::{ImageRef, Mask, Observation, ViewId};
use codegraph_policy::Value;
use std::time::Instant;

/// What a request says (its `codegraph/*` keys removed from it).
pub(crate) struct Reading {
    /// The instruction (the prompt), exactly.
    pub(crate) instruction: String,
    /// `codegraph/reset`: start the task over.
    pub(crate) reset: bool,
    /// `codegraph/episode`: the robot's episode id (a str or an int).
    pub(crate) episode: Option<Value>,
    /// Every view's detections and the gripper state.
    pub(crate) obs: Observation,
    /// Each view's robot pixels, in view order.
    pub(crate) robots: Vec<Mask>,
    /// Per view: serve's segmenter segmented it (else the robot sent its segmentation, with
    /// the appearance the robot gave or the crop colour, which serve's encoder must not mix
    /// with its own: a node's embeddings stay of one kind per view).
    pub(crate) served: Vec<bool>,
    /// Time spent reading and segmenting the views.
    pub(crate) perception_us: u64,
}

/// Reads and checks `request` for views `keys`.
pub(crate) fn read_request(
    request: &mut Value,
    keys: &ViewKeys,
    perception: &ServePerception,
) -> Result<Reading> {
    let instruction = request
        .get(&keys.prompt)
        .and_then(Value::as_str)
        .ok_or_else(|| RequestError::Missing {
            key: keys.prompt.clone(),
            hint: "the instruction, a str".into(),
        })?
        .to_owned();
    let segmentation = match request.remove(SEGMENTATION_KEY) {
        Some(s) => s,
        None if perception.has_segmenter() => Value::Map(Vec::new()),
        None => {
            return Err(RequestError::Missing {
                key: SEGMENTATION_KEY.into(),
                hint: "send per-image instance-id images, or start serve with --seg-model".into(),
            }
            .into())
        }
    };
    let (depth, cameras) = (request.remove(DEPTH_KEY), request.remove(CAMERAS_KEY));
    crate::geometry::check_image_keys(keys, [(DEPTH_KEY, &depth), (CAMERAS_KEY, &cameras)])?;
    let gripper_closed = match take_bool(request, GRIPPER_KEY)? {
        Some(closed) => closed,
        None => droid_gripper_closed(request),
    };
    let reset = take_bool(request, RESET_KEY)?.unwrap_or(false);
    let episode = match request.remove(EPISODE_KEY) {
        None => None,
        Some(v @ (Value::Str(_) | Value::Int(_))) => Some(v),
        Some(other) => {
            return Err(RequestError::WrongType {
                key: EPISODE_KEY.into(),
                expected: "a str or an int",
                got: format!("a {}", other.kind()),
            }
            .into())
        }
    };

    let started = Instant::now();
    let images = keys
        .views
        .iter()
        .map(|(_, key)| image_of(request, key))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    // The robot's own segmentation wins; serve's segmenter, if any, runs on the other views
    // (all of them in one lease of its pool).
    let unsegmented: Vec<(&ViewId, ImageRef<'_>)> = keys
        .views
        .iter()
        .zip(&images)
        .filter(|((_, key), _)| segmentation.get(key).is_none())
        .map(|((view, _), image)| (view, *image))
        .collect();
    let mut segmented_here = match perception.segment_views(&unsegmented) {
        Some(result) => result?.into_iter(),
        None => Vec::new().into_iter(),
    };
    let mut views = Vec::new();
    let mut robots = Vec::new();
    let mut served = Vec::new();
    for ((view, key), image) in keys.views.iter().zip(&images) {
        let image = *image;
        served.push(segmentation.get(key).is_none());
        let mut segmented = match segmentation.get(key) {
            Some(seg) => segment_view(view, key, image, seg)?,
            None => segmented_here.next().ok_or_else(|| RequestError::Missing {
                key: format!("{SEGMENTATION_KEY}.{key}"),
                hint: "the segmentation of that image".into(),
            })?,
        };
        segmented.detections.geometry = crate::geometry::view_geometry(
            &format!("{DEPTH_KEY}.{key}"),
            &format!("{CAMERAS_KEY}.{key}"),
            (image.width(), image.height()),
            depth.as_ref().and_then(|d| d.get(key)),
            cameras.as_ref().and_then(|c| c.get(key)),
        )?;
        segmented.detections.geometry.wrist = view.is_wrist();
        views.push(segmented.detections);
        robots.push(segmented.robot);
    }
    let obs = Observation {
        views,
        gripper_closed,
    };
    Ok(Reading {
        instruction,
        reset,
        episode,
        obs,
        robots,
        served,
        perception_us: u64::try_from(started.elapsed().as_micros()).unwrap_or(u64::MAX),
    })
}
