//! The workspace's one PNG writer and its one stable hash (both small and dependency-free here,
//! so every crate agrees on bytes and seeds).

use crate::error::{CoreError, Result};

/// Channels of an 8-bit PNG.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PngColour {
    /// One byte per pixel.
    Grey,
    /// Three bytes per pixel.
    Rgb,
}

/// Encodes 8-bit pixels as PNG: the workspace's one PNG writer.
pub fn encode_png(width: u32, height: u32, colour: PngColour, pixels: &[u8]) -> Result<Vec<u8>> {
    let channels = match colour {
        PngColour::Grey => 1,
        PngColour::Rgb => 3,
    };
    let expected = width as usize * height as usize * channels;
    if pixels.len() != expected {
        return Err(CoreError::Png(format!(
            "{width}x{height} needs {expected} bytes, got {}",
            pixels.len()
        )));
    }
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(match colour {
        PngColour::Grey => png::ColorType::Grayscale,
        PngColour::Rgb => png::ColorType::Rgb,
    });
    encoder.set_depth(png::BitDepth::Eight);
    let png_err = |e: png::EncodingError| CoreError::Png(e.to_string());
    let mut writer = encoder.write_header().map_err(png_err)?;
    writer.write_image_data(pixels).map_err(png_err)?;
    writer.finish().map_err(png_err)?;
    Ok(out)
}

/// FNV-1a 64 over bytes: the workspace's one stable, dependency-free hash (seeds, cache keys,
/// fingerprints). Not cryptographic.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_and_fnv() {
        let png = encode_png(2, 1, PngColour::Rgb, &[1, 2, 3, 4, 5, 6]).unwrap_or_default();
        assert_eq!(&png[1..4], b"PNG");
        assert!(encode_png(2, 1, PngColour::Rgb, &[1, 2, 3]).is_err());
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
