//! Pixel-space boxes and points.

use serde::{Deserialize, Serialize};

/// A half-open pixel box `[x0, x1) x [y0, y1)`; serialized as `[x0, y0, x1, y1]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(from = "[u32; 4]", into = "[u32; 4]")]
pub struct PixelBox {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// One past the last column.
    pub x1: u32,
    /// One past the last row.
    pub y1: u32,
}

impl PixelBox {
    /// A box from its corners.
    pub fn new(x0: u32, y0: u32, x1: u32, y1: u32) -> Self {
        Self { x0, y0, x1, y1 }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.x1.saturating_sub(self.x0)
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.y1.saturating_sub(self.y0)
    }

    /// Whether the box holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.width() == 0 || self.height() == 0
    }

    /// The overlap of two boxes, `None` when they share no pixel.
    pub fn intersect(&self, other: &PixelBox) -> Option<PixelBox> {
        let b = PixelBox {
            x0: self.x0.max(other.x0),
            y0: self.y0.max(other.y0),
            x1: self.x1.min(other.x1),
            y1: self.y1.min(other.y1),
        };
        (!b.is_empty()).then_some(b)
    }

    /// The box grown by `margin_px` on every side, clipped to `width x height`.
    #[must_use]
    pub fn expand(&self, margin_px: u32, width: u32, height: u32) -> PixelBox {
        PixelBox {
            x0: self.x0.saturating_sub(margin_px),
            y0: self.y0.saturating_sub(margin_px),
            x1: self.x1.saturating_add(margin_px).min(width),
            y1: self.y1.saturating_add(margin_px).min(height),
        }
    }

    /// Length of the overlap of the two x-ranges.
    pub fn x_overlap(&self, other: &PixelBox) -> u32 {
        self.x1.min(other.x1).saturating_sub(self.x0.max(other.x0))
    }
}

impl From<[u32; 4]> for PixelBox {
    fn from([x0, y0, x1, y1]: [u32; 4]) -> Self {
        Self { x0, y0, x1, y1 }
    }
}

impl From<PixelBox> for [u32; 4] {
    fn from(b: PixelBox) -> Self {
        [b.x0, b.y0, b.x1, b.y1]
    }
}

/// A point in pixel coordinates (x right, y down; pixel `(i, j)` has its centre at
/// `(i + 0.5, j + 0.5)`); serialized as `[x, y]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "[f32; 2]", into = "[f32; 2]")]
pub struct PixelPoint {
    /// Column coordinate.
    pub x: f32,
    /// Row coordinate.
    pub y: f32,
}

impl PixelPoint {
    /// A point from its coordinates.
    pub fn new(x: f32, y: f32) -> Self {
        Self { x, y }
    }

    /// Euclidean distance in pixels.
    pub fn distance(&self, other: &PixelPoint) -> f32 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

impl From<[f32; 2]> for PixelPoint {
    fn from([x, y]: [f32; 2]) -> Self {
        Self { x, y }
    }
}

impl From<PixelPoint> for [f32; 2] {
    fn from(p: PixelPoint) -> Self {
        [p.x, p.y]
    }
}
