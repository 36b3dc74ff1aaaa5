//! PNG encoding of frames: RGB as is, instance ids colourized (a stable colour per id).

use crate::error::Result;
use crate::raster::Frame;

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
}
