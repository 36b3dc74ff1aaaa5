//! A plain RGB image type: what perception, masking and the executors exchange (no simulator or
//! wire types).

use crate::error::{CoreError, Result};
use crate::mask::Mask;
use crate::png::{encode_png, PngColour};

/// A borrowed row-major 8-bit RGB image whose buffer is `width * height * 3` bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageRef<'a> {
    width: u32,
    height: u32,
    rgb: &'a [u8],
}

impl<'a> ImageRef<'a> {
    /// Checks the buffer length against the size.
    pub fn new(width: u32, height: u32, rgb: &'a [u8]) -> Result<Self> {
        let expected = width as usize * height as usize * 3;
        if rgb.len() != expected {
            return Err(CoreError::ImageSize {
                width,
                height,
                expected,
                actual: rgb.len(),
            });
        }
        Ok(Self { width, height, rgb })
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The row-major RGB bytes.
    pub fn rgb(&self) -> &'a [u8] {
        self.rgb
    }

    /// The pixel at `(x, y)`; `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = 3 * (y as usize * self.width as usize + x as usize);
        Some([self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]])
    }

    /// A copy with every pixel outside `keep` black (the clutter-free visual cue).
    ///
    /// The copy starts as zeroed memory and only kept pixels are written, so the pages of its
    /// black rows are never touched: a mostly black copy costs little more than the rows its
    /// objects cover (the operating system maps untouched zero pages lazily).
    pub fn masked(&self, keep: &Mask) -> Result<Vec<u8>> {
        if keep.width() != self.width || keep.height() != self.height {
            return Err(CoreError::MaskSizeMismatch {
                left_width: keep.width(),
                left_height: keep.height(),
                right_width: self.width,
                right_height: self.height,
            });
        }
        let mut out = vec![0u8; self.rgb.len()];
        let row_bytes = 3 * self.width as usize;
        for y in 0..self.height {
            let start = y as usize * row_bytes;
            for (i, &word) in keep.row(y).iter().enumerate() {
                let mut bits = word;
                while bits != 0 {
                    // A run of set bits is copied in one go.
                    let x0 = bits.trailing_zeros() as usize;
                    let run = (bits >> x0).trailing_ones() as usize;
                    let (a, b) = (start + 3 * (i * 64 + x0), start + 3 * (i * 64 + x0 + run));
                    out[a..b].copy_from_slice(&self.rgb[a..b]);
                    bits = if x0 + run >= 64 {
                        0
                    } else {
                        bits & (u64::MAX << (x0 + run))
                    };
                }
            }
        }
        Ok(out)
    }

    /// Encodes as PNG.
    pub fn to_png(&self) -> Result<Vec<u8>> {
        encode_png(self.width, self.height, PngColour::Rgb, self.rgb)
    }
}

/// Blacks out every pixel of a row-major RGB buffer outside `keep` (same size).
pub fn black_out(rgb: &mut [u8], width: u32, height: u32, keep: &Mask) -> Result<()> {
    if keep.width() != width || keep.height() != height {
        return Err(CoreError::MaskSizeMismatch {
            left_width: keep.width(),
            left_height: keep.height(),
            right_width: width,
            right_height: height,
        });
    }
    ImageRef::new(width, height, rgb)?;
    for (y, row) in rgb
        .chunks_exact_mut(3 * (width as usize).max(1))
        .enumerate()
    {
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            if !keep.get(x as u32, y as u32) {
                px.fill(0);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The run-copying `masked` agrees with the per-pixel `black_out`, across word
        /// boundaries and runs that end at bit 63.
        #[test]
        fn masked_equals_black_out(
            (width, height, bits) in (1u32..150, 1u32..6).prop_flat_map(|(w, h)| {
                (Just(w), Just(h), prop::collection::vec(any::<bool>(), (w * h) as usize))
            }),
            seed in any::<u8>(),
        ) {
            let rgb: Vec<u8> = (0..3 * width * height).map(|i| (i as u8).wrapping_mul(31) ^ seed).collect();
            let keep = Mask::from_fn(width, height, |x, y| bits[(y * width + x) as usize])
                .unwrap_or_else(|e| panic!("{e}"));
            let img = ImageRef::new(width, height, &rgb).unwrap_or_else(|e| panic!("{e}"));
            let mut expected = rgb.clone();
            black_out(&mut expected, width, height, &keep).unwrap_or_else(|e| panic!("{e}"));
            prop_assert_eq!(img.masked(&keep).unwrap_or_else(|e| panic!("{e}")), expected);
        }
    }

    #[test]
    fn sizes_are_checked_and_masking_keeps_only_the_mask() {
        assert!(ImageRef::new(2, 2, &[0; 11]).is_err());
        let rgb: Vec<u8> = (0..12).collect();
        let img = ImageRef::new(2, 2, &rgb).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(img.pixel(1, 1), Some([9, 10, 11]));
        assert_eq!(img.pixel(2, 0), None);
        let keep = Mask::from_fn(2, 2, |x, y| x == 1 && y == 0).unwrap_or_else(|e| panic!("{e}"));
        let out = img.masked(&keep).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(out, vec![0, 0, 0, 3, 4, 5, 0, 0, 0, 0, 0, 0]);
        let wrong = Mask::new(3, 2).unwrap_or_else(|e| panic!("{e}"));
        assert!(img.masked(&wrong).is_err());
        // Full words (a run to bit 63, then across the word boundary) and a full row.
        let rgb: Vec<u8> = (0..3 * 130 * 2).map(|i| (i % 255) as u8 + 1).collect();
        let img = ImageRef::new(130, 2, &rgb).unwrap_or_else(|e| panic!("{e}"));
        let all = Mask::from_fn(130, 2, |_, _| true).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(img.masked(&all).unwrap_or_else(|e| panic!("{e}")), rgb);
        let mut empty: Vec<u8> = Vec::new();
        let none = Mask::new(0, 0).unwrap_or_else(|e| panic!("{e}"));
        assert!(black_out(&mut empty, 0, 0, &none).is_ok());
    }
}
