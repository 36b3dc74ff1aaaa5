//! The id features of a dataset recorded with ground truth (`sim record --with-ids`, or a
//! robot with its own segmenter): per camera an image feature `KEY.<camera>` holding instance
//! ids as RGB PNG (id = R + 256 G + 65536 B: lossless, unlike the videos), and the string column
//! `KEY.objects` (JSON: `objects` as `codegraph/segmentation` lists them, `robot` and
//! `gripper` ids). Written and read only here.

use crate::error::{RelabelError, Result};
use codegraph_core::{encode_png, PngColour};

/// The id image feature of a camera feature (`observation.images.wrist` with prefix
/// `observation.ids` -> `observation.ids.wrist`).
pub fn ids_key(prefix: &str, camera_key: &str) -> String {
    let camera = camera_key.rsplit('.').next().unwrap_or(camera_key);
    format!("{prefix}.{camera}")
}

/// The objects column of an id prefix.
pub fn objects_key(prefix: &str) -> String {
    format!("{prefix}.objects")
}

/// The id prefix of the segmentation a dataset carries, if it carries exactly one: `KEY` with
/// a string feature `KEY.objects` and an image feature `KEY.<camera>` for every video feature
/// (`observation.ids` in what `sim record --with-ids` writes). `None` when there is none or
/// more than one (then the caller must be told which to use).
pub fn carried_segmentation(features: &codegraph_lerobot::Features) -> Option<String> {
    let cameras = features.video_keys();
    let mut found = features.0.iter().filter_map(|(key, f)| {
        let prefix = key.strip_suffix(".objects")?;
        let all_cameras = !cameras.is_empty()
            && cameras.iter().all(|c| {
                features
                    .get(&ids_key(prefix, c))
                    .is_some_and(|i| i.dtype == "image")
            });
        (f.dtype == "string" && all_cameras).then(|| prefix.to_owned())
    });
    let first = found.next()?;
    found.next().is_none().then_some(first)
}

/// Instance ids (row-major, `width * height`) as an RGB PNG; ids must be below 2^24.
pub fn ids_png(width: u32, height: u32, ids: &[u32]) -> Result<Vec<u8>> {
    if let Some(id) = ids.iter().find(|&&id| id >= 1 << 24) {
        return Err(RelabelError::Invalid(format!(
            "instance id {id} does not fit an RGB id image"
        )));
    }
    let rgb: Vec<u8> = ids
        .iter()
        .flat_map(|&id| [id as u8, (id >> 8) as u8, (id >> 16) as u8])
        .collect();
    encode_png(width, height, PngColour::Rgb, &rgb)
        .map_err(|e| RelabelError::Invalid(e.to_string()))
}

/// Ids back from such a PNG's RGB.
pub fn ids_of_rgb(rgb: &[u8]) -> Vec<u32> {
    rgb.chunks_exact(3)
        .map(|p| u32::from(p[0]) | (u32::from(p[1]) << 8) | (u32::from(p[2]) << 16))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_segmentation_a_dataset_carries_is_found_when_it_is_the_only_one() {
        use codegraph_lerobot::{Feature, Features};
        let feature = |dtype: &str| Feature {
            dtype: dtype.into(),
            shape: vec![1],
            names: serde_json::Value::Null,
            info: None,
        };
        let mut features = Features(vec![
            ("observation.images.front".into(), feature("video")),
            ("observation.images.wrist".into(), feature("video")),
            ("observation.ids.front".into(), feature("image")),
            ("observation.ids.wrist".into(), feature("image")),
            ("observation.ids.objects".into(), feature("string")),
        ]);
        assert_eq!(
            carried_segmentation(&features).as_deref(),
            Some("observation.ids")
        );
        // Two candidates: ambiguous, so none is picked.
        features.0.push(("gt.front".into(), feature("image")));
        features.0.push(("gt.wrist".into(), feature("image")));
        features.0.push(("gt.objects".into(), feature("string")));
        assert_eq!(carried_segmentation(&features), None);
        // A camera without its id image: none.
        features
            .0
            .retain(|(k, _)| !k.starts_with("gt.") && k != "observation.ids.wrist");
        assert_eq!(carried_segmentation(&features), None);
    }

    #[test]
    fn ids_round_trip_through_the_png() {
        let ids = [0, 10, 100, 201, 70_000, (1 << 24) - 1];
        let png = ids_png(3, 2, &ids).unwrap_or_default();
        let (w, h, rgb) = codegraph_core::decode_png_rgb(&png, 16).unwrap_or_default();
        assert_eq!((w, h), (3, 2));
        assert_eq!(ids_of_rgb(&rgb), ids);
        assert!(ids_png(1, 1, &[1 << 24]).is_err());
    }
}
