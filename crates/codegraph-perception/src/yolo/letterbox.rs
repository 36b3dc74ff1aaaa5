//! Letterboxing: fit an image into the model's input keeping its aspect ratio, padded with
//! grey 114, as ultralytics' `LetterBox` (centred, `round(pad - 0.1)` on the top-left).

use codegraph_core::ImageRef;

/// The grey of the padding, as ultralytics pads.
pub const PAD_VALUE: u8 = 114;

/// How an image maps into the model's input: `input = image * scale + pad`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Letterbox {
    /// Image size in pixels.
    pub image_wh: (u32, u32),
    /// Model input size in pixels.
    pub input_wh: (u32, u32),
    /// Input pixels per image pixel.
    pub scale: f32,
    /// The resized image's size inside the input.
    pub resized_wh: (u32, u32),
    /// Left and top padding in input pixels.
    pub pad_px: (u32, u32),
}

impl Letterbox {
    /// The letterbox of an image of `image_wh` into an input of `input_wh` (both non-zero).
    pub fn new(image_wh: (u32, u32), input_wh: (u32, u32)) -> Self {
        let (w, h) = (image_wh.0.max(1) as f32, image_wh.1.max(1) as f32);
        let (iw, ih) = (input_wh.0 as f32, input_wh.1 as f32);
        let scale = (iw / w).min(ih / h);
        let rw = ((w * scale).round() as u32).clamp(1, input_wh.0.max(1));
        let rh = ((h * scale).round() as u32).clamp(1, input_wh.1.max(1));
        let dw = (input_wh.0 - rw) as f32 / 2.0;
        let dh = (input_wh.1 - rh) as f32 / 2.0;
        Self {
            image_wh,
            input_wh,
            scale,
            resized_wh: (rw, rh),
            pad_px: (
                (dw - 0.1).round().max(0.0) as u32,
                (dh - 0.1).round().max(0.0) as u32,
            ),
        }
    }

    /// An input-space point in image coordinates.
    pub fn to_image(&self, x_in: f32, y_in: f32) -> (f32, f32) {
        (
            (x_in - self.pad_px.0 as f32) / self.scale,
            (y_in - self.pad_px.1 as f32) / self.scale,
        )
    }

    /// An image-space point in input coordinates.
    pub fn to_input(&self, x: f32, y: f32) -> (f32, f32) {
        (
            x * self.scale + self.pad_px.0 as f32,
            y * self.scale + self.pad_px.1 as f32,
        )
    }

    /// The model input: planar RGB (`[3, H, W]`, values in [0, 1]) written into `out`
    /// (resized to `3 * W * H`). The resize is bilinear with half-pixel centres (OpenCV's
    /// `INTER_LINEAR`, which ultralytics uses).
    pub fn write_chw(&self, image: ImageRef<'_>, out: &mut Vec<f32>) {
        let (iw, ih) = (self.input_wh.0 as usize, self.input_wh.1 as usize);
        let plane = iw * ih;
        out.clear();
        out.resize(3 * plane, f32::from(PAD_VALUE) / 255.0);
        let (rw, rh) = (self.resized_wh.0 as usize, self.resized_wh.1 as usize);
        let (px, py) = (self.pad_px.0 as usize, self.pad_px.1 as usize);
        let (w, h) = (image.width() as usize, image.height() as usize);
        if w == 0 || h == 0 {
            return;
        }
        let rgb = image.rgb();
        let taps = |dst: usize, src: usize| -> Vec<(usize, usize, f32)> {
            let ratio = src as f32 / dst as f32;
            (0..dst)
                .map(|i| {
                    let s = ((i as f32 + 0.5) * ratio - 0.5).max(0.0);
                    let i0 = (s.floor() as usize).min(src - 1);
                    let i1 = (i0 + 1).min(src - 1);
                    (i0, i1, s - i0 as f32)
                })
                .collect()
        };
        let xs = taps(rw, w);
        let ys = taps(rh, h);
        let (r_plane, rest) = out.split_at_mut(plane);
        let (g_plane, b_plane) = rest.split_at_mut(plane);
        let mut row0 = vec![0f32; rw * 3];
        let mut row1 = vec![0f32; rw * 3];
        let horizontal = |y: usize, row: &mut [f32]| {
            let line = &rgb[y * w * 3..(y + 1) * w * 3];
            for (x, &(x0, x1, fx)) in xs.iter().enumerate() {
                for c in 0..3 {
                    let a = f32::from(line[x0 * 3 + c]);
                    let b = f32::from(line[x1 * 3 + c]);
                    row[x * 3 + c] = a + (b - a) * fx;
                }
            }
        };
        let mut cached: (usize, usize) = (usize::MAX, usize::MAX);
        for (y, &(y0, y1, fy)) in ys.iter().enumerate() {
            if cached != (y0, y1) {
                if cached.1 == y0 {
                    std::mem::swap(&mut row0, &mut row1);
                } else {
                    horizontal(y0, &mut row0);
                }
                horizontal(y1, &mut row1);
                cached = (y0, y1);
            }
            let base = (y + py) * iw + px;
            for x in 0..rw {
                let v = |c: usize| {
                    let a = row0[x * 3 + c];
                    (a + (row1[x * 3 + c] - a) * fy) / 255.0
                };
                r_plane[base + x] = v(0);
                g_plane[base + x] = v(1);
                b_plane[base + x] = v(2);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn letterbox_centres_and_maps_back() {
        let lb = Letterbox::new((640, 480), (640, 640));
        assert_eq!(lb.resized_wh, (640, 480));
        assert_eq!(lb.pad_px, (0, 80));
        let (x, y) = lb.to_image(320.0, 400.0);
        assert!((x - 320.0).abs() < 1e-4 && (y - 320.0).abs() < 1e-4);
        let lb = Letterbox::new((320, 240), (320, 256));
        assert_eq!((lb.resized_wh, lb.pad_px), ((320, 240), (0, 8)));
        let lb = Letterbox::new((400, 300), (320, 320));
        assert!((lb.scale - 0.8).abs() < 1e-6);
        assert_eq!((lb.resized_wh, lb.pad_px), ((320, 240), (0, 40)));
    }

    #[test]
    fn identity_letterbox_copies_and_pads_grey() {
        let rgb: Vec<u8> = (0..4 * 2 * 3).map(|i| (i * 10) as u8).collect();
        let image = ImageRef::new(4, 2, &rgb).unwrap_or_else(|e| panic!("{e}"));
        let lb = Letterbox::new((4, 2), (4, 4));
        let mut out = Vec::new();
        lb.write_chw(image, &mut out);
        assert_eq!(out.len(), 48);
        // Row 0 is padding, rows 1-2 the image, row 3 padding.
        assert!((out[0] - 114.0 / 255.0).abs() < 1e-6);
        for (i, px) in rgb.chunks(3).enumerate() {
            let (x, y) = (i % 4, i / 4);
            for (c, &v) in px.iter().enumerate() {
                let got = out[c * 16 + (y + 1) * 4 + x];
                assert!((got - f32::from(v) / 255.0).abs() < 1e-6, "{x},{y},{c}");
            }
        }
    }
}
