//! One function per relation, over per-view object features. Each returns `Some(score)` in
//! `[0, 1]` when the view votes yes, `None` when it votes no.

use super::{RelationConfig, SceneObject};
use crate::error::Result;
use crate::ids::ObjectId;
use crate::mask::{Mask, PixelBox, PixelPoint};

/// What the rules need of one object in one view, computed once per step.
pub(super) struct Features<'a> {
    pub(super) id: &'a ObjectId,
    pub(super) mask: &'a Mask,
    container: bool,
    support: bool,
    area: u64,
    bbox: PixelBox,
    centroid: PixelPoint,
    diagonal_px: f32,
    hull: Mask,
    hull_area: u64,
    /// The mask dilated by the contact tolerance.
    dilated: Mask,
    dilated_bbox: PixelBox,
    tolerance_px: u32,
}

impl<'a> Features<'a> {
    /// `None` for an empty mask.
    pub(super) fn new(object: &SceneObject<'a>, config: &RelationConfig) -> Option<Self> {
        let mask = object.mask;
        let summary = mask.summary()?;
        let bbox = summary.bbox;
        let hull = mask.convex_hull();
        let tolerance_px = config.contact_tolerance_px;
        let (w, h) = mask.size();
        Some(Self {
            id: object.id,
            mask,
            container: config.is_container(object.class),
            support: config.is_support(object.class),
            area: summary.area,
            bbox,
            centroid: summary.centroid,
            diagonal_px: (w as f32).hypot(h as f32),
            hull_area: hull.area_within(bbox),
            hull,
            dilated: mask.dilate(tolerance_px),
            dilated_bbox: bbox.expand(tolerance_px, w, h),
            tolerance_px,
        })
    }

    /// Fraction of `self`'s pixels inside `other`'s mask or filled hull.
    fn enclosure_in(&self, other: &Features<'_>) -> f32 {
        let Some(region) = self.bbox.intersect(&other.bbox) else {
            return 0.0;
        };
        let direct = self.mask.intersection_area_within(other.mask, region);
        let hull = self.mask.intersection_area_within(&other.hull, region);
        direct.max(hull) as f32 / self.area as f32
    }

    /// Touching pixels of `other` per pixel of `self`'s width and of the tolerance, capped at 1.
    fn contact_with(&self, other: &Features<'_>) -> f32 {
        let Some(region) = self.dilated_bbox.intersect(&other.bbox) else {
            return 0.0;
        };
        let touching = self.dilated.intersection_area_within(other.mask, region);
        let band = (self.bbox.width() * self.tolerance_px).max(1);
        (touching as f32 / band as f32).min(1.0)
    }

    fn fits_inside(&self, container: &Features<'_>, config: &RelationConfig) -> bool {
        self.area as f32 <= config.in_max_area_ratio * container.hull_area as f32
    }
}

/// `a in b`: `b` is a container class and encloses most of `a` (its mask or its convex hull,
/// so contents seen through an opening count), and `a` is smaller than `b`'s extent.
pub(super) fn inside(a: &Features<'_>, b: &Features<'_>, config: &RelationConfig) -> Option<f32> {
    if !b.container {
        return None;
    }
    let enclosure = a.enclosure_in(b);
    (enclosure >= config.in_min_containment && a.fits_inside(b, config)).then_some(enclosure)
}

/// `a on b`: the masks touch, and either `a` sits above `b` in the image (centroid higher, bottom
/// edge not below `b`'s, x-ranges overlapping, `b` about as wide or wider: the side view), or `b` is a non-container support
/// whose extent encloses `a` (the top-down view of a cube on a plate).
pub(super) fn on(a: &Features<'_>, b: &Features<'_>, config: &RelationConfig) -> Option<f32> {
    if !b.support {
        return None;
    }
    let contact = a.contact_with(b);
    if contact < config.on_min_contact {
        return None;
    }
    let stacked = a.centroid.y < b.centroid.y
        && b.bbox.width() as f32 >= config.on_min_support_width * a.bbox.width() as f32
        && a.bbox.y1 <= b.bbox.y1 + a.tolerance_px
        && a.bbox.x_overlap(&b.bbox) as f32
            >= config.on_min_horizontal_overlap * a.bbox.width() as f32;
    let enclosed =
        !b.container && a.enclosure_in(b) >= config.in_min_containment && a.fits_inside(b, config);
    (stacked || enclosed).then_some(contact)
}

/// `a near b`: centroid distance over the image diagonal at most `near_max_distance`.
pub(super) fn near(a: &Features<'_>, b: &Features<'_>, config: &RelationConfig) -> Option<f32> {
    let distance = a.centroid.distance(&b.centroid) / a.diagonal_px;
    (distance <= config.near_max_distance).then(|| 1.0 - distance / config.near_max_distance)
}

/// The gripper's grasp region (the filled convex hull of the finger masks) and the band of
/// pixels around the fingers within the holding tolerance.
pub(super) struct GripperRegion {
    grasp: Mask,
    band: Mask,
    /// Box of `grasp` (which contains `band`).
    bbox: Option<PixelBox>,
}

impl GripperRegion {
    pub(super) fn new(gripper: &Mask, tolerance_px: u32) -> Self {
        let band = gripper.dilate(tolerance_px);
        let grasp = band.convex_hull();
        Self {
            bbox: band.bbox(),
            grasp,
            band,
        }
    }
}

/// `holding a`: `a` touches the fingers and at least `holding_min_fraction` of its pixels lie in
/// the grasp region between them (called only while the gripper is closed).
pub(super) fn holding(
    gripper: &GripperRegion,
    a: &Features<'_>,
    config: &RelationConfig,
) -> Result<Option<f32>> {
    gripper.band.check_same_size(a.mask)?;
    let Some(region) = gripper.bbox.and_then(|b| b.intersect(&a.bbox)) else {
        return Ok(None);
    };
    if gripper.band.intersection_area_within(a.mask, region) == 0 {
        return Ok(None);
    }
    let inside = a.mask.intersection_area_within(&gripper.grasp, region) as f32 / a.area as f32;
    Ok((inside >= config.holding_min_fraction).then_some(inside))
}
