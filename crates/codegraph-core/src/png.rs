//! The workspace's one PNG writer and its one stable hash (both small and dependency-free here,
//! so every crate agrees on bytes and seeds), and its one bounded image-file decoder (PNG with
//! the `png` crate, JPEG with `zune-jpeg`: photos and many robot logs are JPEG).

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

/// `width x height` within `max_side_px` a side, else the error every decoder here gives.
fn check_sides(width: u32, height: u32, max_side_px: u32) -> Result<()> {
    if width > max_side_px || height > max_side_px {
        return Err(CoreError::Png(format!(
            "{width}x{height} image: sides of at most {max_side_px} px are accepted"
        )));
    }
    Ok(())
}

/// A PNG's first frame with `transformations` applied, after `accept` has seen its header and
/// the size bound was checked (nothing is allocated for a refused image): `(width, height,
/// frame, buffer)`.
fn read_png_frame(
    bytes: &[u8],
    max_side_px: u32,
    transformations: png::Transformations,
    accept: impl FnOnce(&png::Info<'_>) -> Result<()>,
) -> Result<(u32, u32, png::OutputInfo, Vec<u8>)> {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(transformations);
    let mut reader = decoder
        .read_info()
        .map_err(|e| CoreError::Png(e.to_string()))?;
    let (width, height) = (reader.info().width, reader.info().height);
    accept(reader.info())?;
    check_sides(width, height, max_side_px)?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| CoreError::Png("image too large to decode".into()))?;
    let mut buffer = vec![0u8; size];
    let frame = reader
        .next_frame(&mut buffer)
        .map_err(|e| CoreError::Png(e.to_string()))?;
    Ok((width, height, frame, buffer))
}

/// Decodes a PNG of any colour type and depth into 8-bit RGB (grey is replicated, alpha is
/// dropped, 16-bit is reduced), refusing images with a side over `max_side_px`. Returns
/// `(width, height, rgb)`.
pub fn decode_png_rgb(bytes: &[u8], max_side_px: u32) -> Result<(u32, u32, Vec<u8>)> {
    let (width, height, frame, buffer) = read_png_frame(
        bytes,
        max_side_px,
        png::Transformations::EXPAND | png::Transformations::STRIP_16,
        |_| Ok(()),
    )?;
    let channels = frame.color_type.samples();
    let mut rgb = Vec::with_capacity(width as usize * height as usize * 3);
    for y in 0..height as usize {
        let row = &buffer[y * frame.line_size..y * frame.line_size + width as usize * channels];
        for px in row.chunks_exact(channels) {
            match frame.color_type {
                png::ColorType::Grayscale | png::ColorType::GrayscaleAlpha => {
                    rgb.extend_from_slice(&[px[0], px[0], px[0]]);
                }
                _ => rgb.extend_from_slice(&px[..3]),
            }
        }
    }
    Ok((width, height, rgb))
}

/// Decodes a PNG or a JPEG file (by its signature) into 8-bit RGB, refusing images with a side
/// over `max_side_px` before decoding their pixels. Returns `(width, height, rgb)`.
pub fn decode_image_rgb(bytes: &[u8], max_side_px: u32) -> Result<(u32, u32, Vec<u8>)> {
    if bytes.starts_with(&[0x89, b'P', b'N', b'G']) {
        decode_png_rgb(bytes, max_side_px)
    } else if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        decode_jpeg_rgb(bytes, max_side_px)
    } else {
        Err(CoreError::Png(
            "neither a PNG nor a JPEG (no PNG or JPEG signature)".into(),
        ))
    }
}

/// A JPEG (baseline or progressive; greyscale, YCbCr or CMYK) into 8-bit RGB; its EXIF
/// orientation is not applied (robot cameras write none).
fn decode_jpeg_rgb(bytes: &[u8], max_side_px: u32) -> Result<(u32, u32, Vec<u8>)> {
    use zune_jpeg::zune_core::{
        bytestream::ZCursor, colorspace::ColorSpace, options::DecoderOptions,
    };
    let jpeg_err = |e: zune_jpeg::errors::DecodeErrors| CoreError::Png(format!("JPEG: {e}"));
    // The headers are read without the pixels; the size bound is checked before decoding them
    // (JPEG's own limit, 65535, is the decoder's).
    let options = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::RGB)
        .set_max_width(usize::from(u16::MAX))
        .set_max_height(usize::from(u16::MAX));
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), options);
    decoder.decode_headers().map_err(jpeg_err)?;
    let (width, height) = decoder
        .info()
        .map(|i| (u32::from(i.width), u32::from(i.height)))
        .ok_or_else(|| CoreError::Png("JPEG without a frame header".into()))?;
    if width == 0 || height == 0 {
        return Err(CoreError::Png(format!("JPEG of {width}x{height} pixels")));
    }
    check_sides(width, height, max_side_px)?;
    let rgb = decoder.decode().map_err(jpeg_err)?;
    if rgb.len() != width as usize * height as usize * 3 {
        return Err(CoreError::Png(format!(
            "JPEG of {width}x{height} decoded to {} bytes, not RGB",
            rgb.len()
        )));
    }
    Ok((width, height, rgb))
}

/// Decodes a single-channel 16-bit PNG (e.g. depth in millimetres, as RGB-D drivers and
/// `tools/libero` write it) into its samples, row-major, refusing images with a side over
/// `max_side_px` and any other colour type or depth. Returns `(width, height, samples)`.
pub fn decode_png_u16(bytes: &[u8], max_side_px: u32) -> Result<(u32, u32, Vec<u16>)> {
    let (width, height, frame, buffer) =
        read_png_frame(bytes, max_side_px, png::Transformations::IDENTITY, |info| {
            if (info.color_type, info.bit_depth)
                == (png::ColorType::Grayscale, png::BitDepth::Sixteen)
            {
                Ok(())
            } else {
                Err(CoreError::Png(format!(
                    "a 16-bit greyscale PNG is expected, this one is {:?} at {:?} bits",
                    info.color_type, info.bit_depth
                )))
            }
        })?;
    let mut samples = Vec::with_capacity(width as usize * height as usize);
    for y in 0..height as usize {
        let row = &buffer[y * frame.line_size..y * frame.line_size + width as usize * 2];
        samples.extend(
            row.chunks_exact(2)
                .map(|b| u16::from_be_bytes([b[0], b[1]])),
        );
    }
    Ok((width, height, samples))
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
        assert_eq!(
            decode_png_rgb(&png, 16).ok(),
            Some((2, 1, vec![1, 2, 3, 4, 5, 6]))
        );
        let grey = encode_png(1, 1, PngColour::Grey, &[7]).unwrap_or_default();
        assert_eq!(decode_png_rgb(&grey, 16).ok(), Some((1, 1, vec![7, 7, 7])));
        assert!(decode_png_rgb(&png, 1).is_err(), "too wide");
        assert!(decode_png_rgb(b"not a png", 16).is_err());
        assert!(encode_png(2, 1, PngColour::Rgb, &[1, 2, 3]).is_err());
        assert!(decode_png_u16(&png, 16).is_err(), "8-bit RGB is not depth");
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    }

    /// A `w` x `h` gradient as a JPEG of quality 95.
    fn jpeg(w: u16, h: u16) -> (Vec<u8>, Vec<u8>) {
        let rgb: Vec<u8> = (0..h)
            .flat_map(|y| (0..w).flat_map(move |x| [(x * 8) as u8, (y * 8) as u8, 128]))
            .collect();
        let mut bytes = Vec::new();
        let encoded = jpeg_encoder::Encoder::new(&mut bytes, 95).encode(
            &rgb,
            w,
            h,
            jpeg_encoder::ColorType::Rgb,
        );
        assert!(encoded.is_ok());
        (bytes, rgb)
    }

    #[test]
    fn jpeg_and_png_files_decode_to_rgb_within_the_size_bound() {
        let (bytes, rgb) = jpeg(24, 16);
        let (w, h, decoded) = decode_image_rgb(&bytes, 64).unwrap_or_default();
        assert_eq!((w, h, decoded.len()), (24, 16, rgb.len()));
        let worst = rgb.iter().zip(&decoded).map(|(a, b)| a.abs_diff(*b)).max();
        assert!(
            worst.is_some_and(|d| d <= 12),
            "lossy, but close: {worst:?}"
        );
        let e = decode_image_rgb(&bytes, 20)
            .map(|_| ())
            .unwrap_err()
            .to_string();
        assert!(e.contains("24x16 image: sides of at most 20 px"), "{e}");
        assert!(
            decode_image_rgb(&bytes[..bytes.len() / 2], 64).is_err(),
            "truncated"
        );
        let png = encode_png(2, 1, PngColour::Rgb, &[1, 2, 3, 4, 5, 6]).unwrap_or_default();
        assert_eq!(
            decode_image_rgb(&png, 16).ok(),
            Some((2, 1, vec![1, 2, 3, 4, 5, 6]))
        );
        let e = decode_image_rgb(b"GIF89a", 16)
            .map(|_| ())
            .unwrap_err()
            .to_string();
        assert!(e.contains("neither a PNG nor a JPEG"), "{e}");
    }

    #[test]
    fn sixteen_bit_grey_round_trips() {
        let samples: [u16; 3] = [0, 1234, 65535];
        let mut bytes = Vec::new();
        let mut encoder = png::Encoder::new(&mut bytes, 3, 1);
        encoder.set_color(png::ColorType::Grayscale);
        encoder.set_depth(png::BitDepth::Sixteen);
        let data: Vec<u8> = samples.iter().flat_map(|s| s.to_be_bytes()).collect();
        let written = encoder
            .write_header()
            .and_then(|mut w| w.write_image_data(&data).and_then(|()| w.finish()));
        assert!(written.is_ok());
        assert_eq!(
            decode_png_u16(&bytes, 16).ok(),
            Some((3, 1, samples.to_vec()))
        );
        assert!(decode_png_u16(&bytes, 2).is_err(), "too wide");
        assert!(decode_png_u16(b"junk", 16).is_err());
    }
}
