//! PNG encoding of frames (RGB as is, instance ids colourized: a stable colour per id), and
//! what their id buffer shows.

use crate::error::Result;
use crate::raster::Frame;
use crate::scene::{OBJECT_ID_BASE, ROBOT_ID_BASE};
use codegraph_core::Mask;
use std::collections::BTreeMap;

/// Encodes 8-bit RGB pixels as PNG (the core's one PNG writer).
pub fn rgb_png(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>> {
    Ok(codegraph_core::encode_png(
        width,
        height,
        codegraph_core::PngColour::Rgb,
        rgb,
    )?)
}

/// A stable, well-spread colour for an instance id (0 stays black).
pub fn id_colour(id: u32) -> [u8; 3] {
    if id == 0 {
        return [0, 0, 0];
    }
    let h = id.wrapping_mul(0x9E37_79B1).rotate_left(13) ^ 0x5bd1_e995;
    [
        (h & 0xff) as u8 | 0x30,
        ((h >> 8) & 0xff) as u8 | 0x30,
        ((h >> 16) & 0xff) as u8 | 0x30,
    ]
}

impl Frame {
    /// The RGB image as PNG.
    pub fn rgb_png(&self) -> Result<Vec<u8>> {
        rgb_png(self.width, self.height, &self.rgb)
    }

    /// The id buffer as a colourized PNG.
    pub fn ids_png(&self) -> Result<Vec<u8>> {
        let rgb: Vec<u8> = self.ids.iter().flat_map(|&id| id_colour(id)).collect();
        rgb_png(self.width, self.height, &rgb)
    }

    /// The RGB image as a plain core image (an error only for a hand-built frame whose buffer
    /// does not match its size).
    pub fn image(&self) -> Result<codegraph_core::ImageRef<'_>> {
        Ok(codegraph_core::ImageRef::new(
            self.width,
            self.height,
            &self.rgb,
        )?)
    }

    /// Number of pixels showing instance `id`.
    pub fn pixel_count(&self, id: u32) -> usize {
        self.ids.iter().filter(|&&i| i == id).count()
    }

    /// The scene object (its index in `Sim::objects`) most of `mask`'s pixels show, ties to the
    /// lower index; `None` when most show no object (the table, the robot, nothing) or the mask
    /// is empty. Pixels of `mask` outside the frame count as nothing.
    pub fn object_under(&self, mask: &Mask) -> Option<usize> {
        let b = mask.bbox()?;
        let mut count: BTreeMap<u32, u64> = BTreeMap::new();
        for y in b.y0..b.y1 {
            for x in (b.x0..b.x1).filter(|&x| mask.get(x, y)) {
                let id = (x < self.width && y < self.height)
                    .then(|| self.ids.get((y * self.width + x) as usize).copied())
                    .flatten()
                    .unwrap_or(0);
                *count.entry(id).or_default() += 1;
            }
        }
        let (id, _) = count
            .into_iter()
            .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))?;
        (OBJECT_ID_BASE..ROBOT_ID_BASE)
            .contains(&id)
            .then(|| (id - OBJECT_ID_BASE) as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use codegraph_core::PixelBox;

    #[test]
    fn a_mask_shows_the_object_most_of_its_pixels_show() {
        // 4x2: object 0 on the left half, object 3 on the right, a robot link below.
        let (a, b, r) = (OBJECT_ID_BASE, OBJECT_ID_BASE + 3, ROBOT_ID_BASE);
        let frame = Frame {
            width: 4,
            height: 2,
            rgb: vec![0; 24],
            ids: vec![a, a, b, b, r, r, r, 0],
            depth_m: vec![0.0; 8],
        };
        let mut m = Mask::new(4, 2).unwrap_or_else(|e| panic!("{e}"));
        m.fill_box(PixelBox::new(1, 0, 4, 1));
        assert_eq!(frame.object_under(&m), Some(3));
        m.fill_box(PixelBox::new(0, 1, 4, 2));
        assert_eq!(
            frame.object_under(&m),
            None,
            "mostly the robot and the void"
        );
        assert_eq!(
            frame.object_under(&Mask::new(4, 2).unwrap_or_else(|e| panic!("{e}"))),
            None
        );
    }
}
