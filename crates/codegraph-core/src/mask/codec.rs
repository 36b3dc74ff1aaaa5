//! Mask interchange: COCO uncompressed RLE, instance-id buffers and PNG.

use super::{Mask, MAX_MASK_SIDE_PX};
use crate::error::{CoreError, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// COCO uncompressed RLE: `size = [height, width]`; `counts` are run lengths over the pixels in
/// column-major (Fortran) order, alternating background/foreground and starting with background
/// (a leading 0 when the first pixel is set). Readable by `pycocotools.mask.frPyObjects`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CocoRle {
    /// `[height, width]`.
    pub size: [u32; 2],
    /// Alternating run lengths, background first.
    pub counts: Vec<u32>,
}

impl Mask {
    /// Encodes as COCO uncompressed RLE. Runs outside the bounding box are computed
    /// arithmetically, so the cost is proportional to the box, not the image.
    pub fn to_coco_rle(&self) -> CocoRle {
        let (w, h) = (self.width, self.height);
        let mut counts = Vec::new();
        let Some(bbox) = self.bbox() else {
            counts.push(w * h);
            return CocoRle {
                size: [h, w],
                counts,
            };
        };
        let mut current = false; // the value of the open run
        let mut run: u32 = bbox.x0 * h; // full background columns before the box
        for x in bbox.x0..bbox.x1 {
            // Rows above the box are background.
            push_pixels(&mut counts, &mut current, &mut run, false, bbox.y0);
            let (word, bit) = (x as usize / 64, x % 64);
            for y in bbox.y0..bbox.y1 {
                let value = (self.row(y)[word] >> bit) & 1 == 1;
                push_pixels(&mut counts, &mut current, &mut run, value, 1);
            }
            push_pixels(&mut counts, &mut current, &mut run, false, h - bbox.y1);
        }
        push_pixels(
            &mut counts,
            &mut current,
            &mut run,
            false,
            (w - bbox.x1) * h,
        );
        counts.push(run);
        CocoRle {
            size: [h, w],
            counts,
        }
    }

    /// Decodes COCO uncompressed RLE, rejecting counts that do not cover exactly `h * w` pixels.
    pub fn from_coco_rle(rle: &CocoRle) -> Result<Mask> {
        let [h, w] = rle.size;
        if w > MAX_MASK_SIDE_PX || h > MAX_MASK_SIDE_PX {
            return Err(CoreError::MaskTooLarge {
                width: u64::from(w),
                height: u64::from(h),
                max: MAX_MASK_SIDE_PX,
            });
        }
        let total = u64::from(w) * u64::from(h);
        let sum: u64 = rle.counts.iter().map(|&c| u64::from(c)).sum();
        if sum != total {
            return Err(CoreError::InvalidRle(format!(
                "counts sum to {sum} pixels but size [{h}, {w}] has {total}"
            )));
        }
        let mut mask = Mask::new(w, h)?;
        let mut position: u64 = 0;
        for (i, &count) in rle.counts.iter().enumerate() {
            if i % 2 == 1 {
                for p in position..position + u64::from(count) {
                    let (x, y) = ((p / u64::from(h)) as u32, (p % u64::from(h)) as u32);
                    mask.set_unchecked(x, y);
                }
            }
            position += u64::from(count);
        }
        Ok(mask)
    }

    /// The mask of the pixels equal to `id` in a row-major instance-id buffer.
    pub fn from_instance_ids(ids: &[u32], width: u32, height: u32, id: u32) -> Result<Mask> {
        check_buffer(ids.len(), width, height)?;
        let mut mask = Mask::new(width, height)?;
        for (y, row) in ids
            .chunks_exact(width.max(1) as usize)
            .enumerate()
            .take(height as usize)
        {
            for (x, &value) in row.iter().enumerate() {
                if value == id {
                    mask.set_unchecked(x as u32, y as u32);
                }
            }
        }
        Ok(mask)
    }

    /// Splits a row-major instance-id buffer into one mask per non-zero id, in one pass
    /// (0 is background). A run of equal ids in a row costs one lookup and one span fill.
    pub fn split_instance_ids(ids: &[u32], width: u32, height: u32) -> Result<BTreeMap<u32, Mask>> {
        check_buffer(ids.len(), width, height)?;
        let empty = Mask::new(width, height)?;
        let mut masks: BTreeMap<u32, Mask> = BTreeMap::new();
        for (y, row) in ids
            .chunks_exact(width.max(1) as usize)
            .enumerate()
            .take(height as usize)
        {
            let mut x0 = 0;
            while x0 < row.len() {
                let value = row[x0];
                let run = row[x0..].iter().take_while(|&&v| v == value).count();
                if value != 0 {
                    masks
                        .entry(value)
                        .or_insert_with(|| empty.clone())
                        .fill_row_span(y as u32, x0 as u32, (x0 + run) as u32);
                }
                x0 += run;
            }
        }
        Ok(masks)
    }

    /// Like [`Mask::split_instance_ids`], but only for the ids in `wanted` (sorted, deduplicated):
    /// a buffer with many distinct ids makes no more masks than were asked for. Runs of equal
    /// ids cost one lookup. The ids are read where they are ([`IdBuffer`]): an id image that
    /// arrived as numpy bytes is not converted first.
    pub fn split_listed_ids(
        ids: IdBuffer<'_>,
        width: u32,
        height: u32,
        wanted: &[u32],
    ) -> Result<BTreeMap<u32, Mask>> {
        check_buffer(ids.len(), width, height)?;
        split_listed(ids.ids(), width, height, wanted)
    }

    /// Writes `id` into a row-major instance-id buffer wherever the mask is set.
    pub fn paint_instance_id(&self, ids: &mut [u32], id: u32) -> Result<()> {
        check_buffer(ids.len(), self.width, self.height)?;
        for y in 0..self.height {
            for (i, &word) in self.row(y).iter().enumerate() {
                let mut bits = word;
                while bits != 0 {
                    let x = i * 64 + bits.trailing_zeros() as usize;
                    ids[y as usize * self.width as usize + x] = id;
                    bits &= bits - 1;
                }
            }
        }
        Ok(())
    }

    /// Encodes as an 8-bit greyscale PNG (set = 255, unset = 0).
    pub fn to_png(&self) -> Result<Vec<u8>> {
        let mut pixels = vec![0u8; self.width as usize * self.height as usize];
        for y in 0..self.height {
            for x in 0..self.width {
                if self.get(x, y) {
                    pixels[y as usize * self.width as usize + x as usize] = 255;
                }
            }
        }
        crate::png::encode_png(
            self.width,
            self.height,
            crate::png::PngColour::Grey,
            &pixels,
        )
    }

    /// Decodes a PNG of any colour type and depth: a pixel is set when any colour channel is
    /// non-zero (alpha is ignored).
    pub fn from_png(bytes: &[u8]) -> Result<Mask> {
        let (width, height, rgb) = crate::png::decode_png_rgb(bytes, MAX_MASK_SIDE_PX)?;
        let mut pixels = rgb.chunks_exact(3);
        Mask::from_fn(width, height, |_, _| {
            pixels.next().is_some_and(|px| px.iter().any(|&v| v != 0))
        })
    }
}

/// Appends `n` pixels of `value` to the run-length encoding being built.
fn push_pixels(counts: &mut Vec<u32>, current: &mut bool, run: &mut u32, value: bool, n: u32) {
    if n == 0 {
        return;
    }
    if value != *current {
        counts.push(*run);
        *run = 0;
        *current = value;
    }
    *run += n;
}

/// Checks a row-major buffer of one value per pixel has `width * height` entries.
pub(crate) fn check_buffer(len: usize, width: u32, height: u32) -> Result<()> {
    let expected = width as usize * height as usize;
    if len == expected {
        Ok(())
    } else {
        Err(CoreError::BufferLength {
            width,
            height,
            expected,
            actual: len,
        })
    }
}

/// A row-major instance-id image, read in place: `u32`s, or the little-endian bytes of a
/// numpy `uint8`, `int32` or `int64` array.
#[derive(Clone, Copy, Debug)]
pub enum IdBuffer<'a> {
    /// One `u32` per pixel.
    U32(&'a [u32]),
    /// One byte per pixel.
    U8(&'a [u8]),
    /// Four little-endian bytes per pixel (`<i4`).
    I32Le(&'a [u8]),
    /// Eight little-endian bytes per pixel (`<i8`).
    I64Le(&'a [u8]),
}

impl IdBuffer<'_> {
    /// Pixels (whole ones).
    pub fn len(&self) -> usize {
        match self {
            Self::U32(v) => v.len(),
            Self::U8(v) => v.len(),
            Self::I32Le(v) => v.len() / 4,
            Self::I64Le(v) => v.len() / 8,
        }
    }

    /// Whether it has no pixels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The ids as stored, signed (so a negative one stays visible), in pixel order.
    fn raw(&self) -> impl Iterator<Item = i64> + '_ {
        let (words, bytes, width): (&[u32], &[u8], usize) = match *self {
            Self::U32(v) => (v, &[], 1),
            Self::U8(v) => (&[], v, 1),
            Self::I32Le(v) => (&[], v, 4),
            Self::I64Le(v) => (&[], v, 8),
        };
        // `chunks_exact` yields only whole chunks, so the indexing below cannot fail.
        let from_bytes = bytes.chunks_exact(width).map(|c| match c.len() {
            1 => i64::from(c[0]),
            4 => i64::from(i32::from_le_bytes([c[0], c[1], c[2], c[3]])),
            _ => i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]),
        });
        words.iter().map(|&w| i64::from(w)).chain(from_bytes)
    }

    /// The ids as `u32`s, in pixel order; an invalid one (see [`IdBuffer::first_invalid`])
    /// reads as 0, background.
    pub fn ids(&self) -> impl Iterator<Item = u32> + '_ {
        self.raw().map(|id| u32::try_from(id).unwrap_or(0))
    }

    /// The first pixel whose id is not a valid id (negative, or past `u32`), and that id.
    pub fn first_invalid(&self) -> Option<(usize, i64)> {
        self.raw()
            .enumerate()
            .find(|(_, id)| u32::try_from(*id).is_err())
    }
}

fn split_listed(
    ids: impl Iterator<Item = u32>,
    width: u32,
    height: u32,
    wanted: &[u32],
) -> Result<BTreeMap<u32, Mask>> {
    let empty = Mask::new(width, height)?;
    let mut masks: Vec<Option<Mask>> = vec![None; wanted.len()];
    let mut last: Option<(u32, Option<usize>)> = None;
    let w = width.max(1) as usize;
    for (i, value) in ids.enumerate().take(w * height as usize) {
        let slot = match last {
            Some((prev, slot)) if prev == value => slot,
            _ => {
                let slot = (value != 0)
                    .then(|| wanted.binary_search(&value).ok())
                    .flatten();
                last = Some((value, slot));
                slot
            }
        };
        if let Some(k) = slot {
            masks[k]
                .get_or_insert_with(|| empty.clone())
                .set_unchecked((i % w) as u32, (i / w) as u32);
        }
    }
    Ok(wanted
        .iter()
        .zip(masks)
        .filter_map(|(id, m)| m.map(|m| (*id, m)))
        .collect())
}
