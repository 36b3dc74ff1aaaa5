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
    fn ids_round_trip_through_the_png() {
        let ids = [0, 10, 100, 201, 70_000, (1 << 24) - 1];
        let png = ids_png(3, 2, &ids).unwrap_or_default();
        let (w, h, rgb) = codegraph_core::decode_png_rgb(&png, 16).unwrap_or_default();
        assert_eq!((w, h), (3, 2));
        assert_eq!(ids_of_rgb(&rgb), ids);
        assert!(ids_png(1, 1, &[1 << 24]).is_err());
    }
}
