//! One function per relation, over per-view object features. Each returns a [`Verdict`]: yes
//! with a score in `[0, 1]`, no, or abstain when this view cannot tell.

use super::{RelationConfig, SceneObject};
use crate::error::Result;
use crate::ids::ObjectId;
use crate::mask::{Mask, PixelBox, PixelPoint};

/// One view's vote on one candidate relation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Verdict {
    /// The view shows it, with the rule's score in `[0, 1]`.
    Yes(f32),
    /// The view shows it does not hold.
    No,
    /// The view cannot tell (e.g. the subject may stand behind the support); not counted.
    Abstain,
}

/// How a view looks at the scene, which decides the rules it may apply.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Orientation {
    /// Looking down: only containment and overlap, never image-up ordering.
    TopDown,
    /// A side or oblique view: "higher in the image" is "above".
    Side,
    /// Not known: the side rules, and enclosure by a flat support as in a top-down view.
    Unknown,
}

/// What the rules need of one object in one view, computed once per step.
pub(super) struct Features<'a> {
    pub(super) id: &'a ObjectId,
    pub(super) mask: &'a Mask,
    pub(super) container: bool,
    pub(super) support: bool,
    /// A flat support class ([`RelationConfig::is_flat_support`]), so it may show only as a
    /// sliver under what stands on it ([`Features::sliver_under`]).
    flat: bool,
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
    /// How far the middle of the base rises above its sides, over the box width
    /// ([`base_bulge`]).
    base_bulge: f32,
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
            flat: config.is_support(object.class) && config.is_flat_support(object.class),
            area: summary.area,
            bbox,
            centroid: summary.centroid,
            diagonal_px: (w as f32).hypot(h as f32),
            hull_area: hull.area_within(bbox),
            hull,
            dilated: mask.dilate(tolerance_px),
            dilated_bbox: bbox.expand(tolerance_px, w, h),
            tolerance_px,
            base_bulge: base_bulge(mask, bbox),
        })
    }

    /// The mask touches the image border: the object may extend beyond the view.
    fn truncated(&self) -> bool {
        let (w, h) = self.mask.size();
        let b = self.bbox;
        b.x0 == 0 || b.y0 == 0 || b.x1 >= w || b.y1 >= h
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

    /// Whether at least `abstain_hidden_support` of `self`'s pixels lie within a quarter of
    /// `other`'s width of `other`'s box: `self` is seen as a rim around it, mostly hidden under
    /// it.
    fn mostly_hidden_by(&self, other: &Features<'_>, config: &RelationConfig) -> bool {
        // The band is measured to `other`'s box, not its mask: a popcount over a box instead
        // of a wide dilation per pair (the same answer for the compact shapes objects have).
        let (w, h) = self.mask.size();
        let band_px = (other.bbox.width() / 4).max(self.tolerance_px);
        let Some(region) = other.bbox.expand(band_px, w, h).intersect(&self.bbox) else {
            return false;
        };
        self.mask.area_within(region) as f32 >= config.abstain_hidden_support * self.area as f32
    }

    /// Whether `self`, a flat support class, shows only as a sliver at `other`'s base: at most
    /// [`SLIVER_MAX_AREA_RATIO`] of `other`'s area, mostly within a quarter of `other`'s width
    /// of its box ([`Features::mostly_hidden_by`]), its centroid in `other`'s lowest quarter or
    /// below, and at least [`SURROUND_MIN_PX`] of its pixels right under `other`'s bottom edge
    /// (a quarter of `other`'s height, its columns). That is a support mostly hidden under the
    /// object standing on it, the rest hidden by what stands in front: a support behind the
    /// object shows nothing below its base, and one beside or in front of it shows far more of
    /// itself.
    fn sliver_under(&self, other: &Features<'_>, config: &RelationConfig) -> bool {
        if !self.flat
            || self.container
            || self.area as f32 > SLIVER_MAX_AREA_RATIO * other.area as f32
            || !self.mostly_hidden_by(other, config)
        {
            return false;
        }
        let (_, h) = self.mask.size();
        let b = other.bbox;
        let lowest_quarter = b.y1 as f32 - 0.25 * b.height() as f32;
        let band = (b.height() / 4).max(other.tolerance_px).max(1);
        let under = PixelBox::new(b.x0, b.y1, b.x1, (b.y1 + band).min(h));
        self.centroid.y >= lowest_quarter
            && under.width() > 0
            && under.height() > 0
            && self.mask.area_within(under) >= SURROUND_MIN_PX
    }

    /// Whether `other`'s visible pixels surround `self` (in bands of a quarter of `self`'s size
    /// beyond its box, at least `SURROUND_MIN_PX` each): on all four sides, or on three with
    /// `self`'s centroid inside `other`'s filled hull (from above, a tall object near the image
    /// edge leans out over one side of its support), the missing one not below `self` in a
    /// view that may be a side view. Then `self` stands on `other`: seen from the side, an
    /// object in front of a support has none below it and one behind has none above it (and
    /// its centroid off the support); from above, one beside a support has none on its far
    /// side.
    fn surrounded_by(&self, other: &Features<'_>, orientation: Orientation) -> bool {
        let (w, h) = self.mask.size();
        let b = self.bbox;
        let band_x = (b.width() / 4).max(self.tolerance_px).max(1);
        let band_y = (b.height() / 4).max(self.tolerance_px).max(1);
        // Left, right, above, below.
        let sides = [
            PixelBox::new(b.x0.saturating_sub(band_x), b.y0, b.x0, b.y1),
            PixelBox::new(b.x1, b.y0, (b.x1 + band_x).min(w), b.y1),
            PixelBox::new(b.x0, b.y0.saturating_sub(band_y), b.x1, b.y0),
            PixelBox::new(b.x0, b.y1, b.x1, (b.y1 + band_y).min(h)),
        ]
        .map(|side| {
            side.width() > 0 && side.height() > 0 && other.mask.area_within(side) >= SURROUND_MIN_PX
        });
        match sides.iter().filter(|s| **s).count() {
            4 => true,
            3 => {
                let below_seen = sides[3];
                let (cx, cy) = (self.centroid.x.floor(), self.centroid.y.floor());
                let inside_hull = cx >= 0.0 && cy >= 0.0 && other.hull.get(cx as u32, cy as u32);
                inside_hull && (orientation == Orientation::TopDown || below_seen)
            }
            _ => false,
        }
    }

    /// Whether `self`'s top edge is what ends `other` below: in at least
    /// [`CUT_MIN_COLUMNS`] of `other`'s columns, `self` has a pixel within the contact
    /// tolerance under `other`'s lowest pixel. With a base that rises in the middle
    /// ([`base_bulge`]), that is the outline of `self` in front of `other` cutting it off.
    fn cuts_base_of(&self, other: &Features<'_>) -> bool {
        let a = other.bbox;
        let (_, h) = self.mask.size();
        let (mut columns, mut cut) = (0u32, 0u32);
        for x in a.x0..a.x1 {
            let Some(lowest) = (a.y0..a.y1).rev().find(|&y| other.mask.get(x, y)) else {
                continue;
            };
            columns += 1;
            let below = (lowest + 1)..(lowest + 1 + other.tolerance_px).min(h);
            if below.into_iter().any(|y| self.mask.get(x, y)) {
                cut += 1;
            }
        }
        columns > 0 && cut as f32 >= CUT_MIN_COLUMNS * columns as f32
    }

    /// Whether the two could be in a support relation at all in this view: their boxes,
    /// grown by the contact tolerance, meet (far-apart objects are a clear no, cut or not).
    fn support_like(&self, other: &Features<'_>) -> bool {
        self.dilated_bbox.intersect(&other.bbox).is_some()
    }

    /// Overlap of the x-ranges as a fraction of `self`'s width.
    fn horizontal_overlap(&self, other: &Features<'_>) -> f32 {
        self.bbox.x_overlap(&other.bbox) as f32 / self.bbox.width().max(1) as f32
    }

    fn fits_inside(&self, container: &Features<'_>, config: &RelationConfig) -> bool {
        self.area as f32 <= config.in_max_area_ratio * container.hull_area as f32
    }
}

/// Share of an object's columns in which a support's pixels lie right under its lowest
/// pixel for the support's outline to be what cuts the object off ([`Features::cuts_base_of`]).
const CUT_MIN_COLUMNS: f32 = 0.8;

/// Fewest pixels of a support on each side of an object for it to surround the object.
const SURROUND_MIN_PX: u64 = 3;

/// Largest visible area of a flat support, as a fraction of an object's, for a sliver of it at
/// the object's base to be read as the support hidden under it ([`Features::sliver_under`]).
/// Swap Cups (realistic, clutter 8): a plate under a cup and behind its look-alike shows 20-80
/// px next to a 300-600 px cup; a free plate beside one shows 100-900.
const SLIVER_MAX_AREA_RATIO: f32 = 0.25;

/// `a in b`: `b` is a container class and encloses most of `a` (its mask or its convex hull,
/// so contents seen through an opening count), and `a` is smaller than `b`'s extent. A view
/// abstains when `a` only partly overlaps `b` but could be inside it: from above, when at least
/// `abstain_min_overlap` of `a` lies over `b`; from the side, when `a`'s bottom edge is within
/// `b`'s rows and x-range (contents showing over the rim).
pub(super) fn inside(
    a: &Features<'_>,
    b: &Features<'_>,
    orientation: Orientation,
    config: &RelationConfig,
) -> Verdict {
    if !b.container {
        return Verdict::No;
    }
    let enclosure = a.enclosure_in(b);
    if !a.fits_inside(b, config) {
        return Verdict::No;
    }
    if enclosure >= config.in_min_containment {
        return Verdict::Yes(enclosure);
    }
    let maybe = match orientation {
        Orientation::TopDown => enclosure >= config.abstain_min_overlap,
        Orientation::Side | Orientation::Unknown => {
            enclosure >= config.abstain_min_overlap
                && a.bbox.y1 > b.bbox.y0
                && a.bbox.y1 <= b.bbox.y1 + a.tolerance_px
                && a.horizontal_overlap(b) >= config.on_min_horizontal_overlap
        }
    };
    if maybe {
        Verdict::Abstain
    } else {
        Verdict::No
    }
}

/// `a on b` needs `b` to be a support class and the masks to touch. Then, by view:
/// - **top-down**: `b` is not a container and encloses `a` (mask or hull); abstain when only
///   part of `a` (at least `abstain_min_overlap`) lies over `b`; never image-up ordering;
/// - **side**: evidence of support, not contact alone. `a` is above `b` (centroid higher,
///   x-ranges overlapping, `b` about as wide or wider) and its bottom edge rests in `b`'s top
///   region: not below `b`'s visible bottom (else `a` stands in front of `b`), not in the lowest
///   `1 - on_top_region` of `b`, and inset into `b` by at least `on_min_base_inset` of `a`'s
///   width, i.e. `b`'s surface shows behind `a`'s base. A bottom edge *at* `b`'s top edge is
///   what an object standing behind `b`, partly hidden by it, looks like: the view abstains;
///   so does one below a container's rim region (`on_rim_region`: a stacked object rests on
///   the rim; deeper, its base is more likely hidden by the container in front of it);
/// - **unknown**: the side rule, or the top-down enclosure of a flat support.
///
/// First, in a side or unknown view, a flat support class seen only as a sliver at `a`'s base
/// ([`Features::sliver_under`]) is under `a`: yes, whatever the contact (a plate under a cup,
/// hidden by the cup's look-alike in front).
///
/// From above (or not knowing), a support seen mostly as a rim around `a` (at least
/// `abstain_hidden_support` of its pixels within a quarter of `a`'s width of `a`) is mostly
/// hidden under `a`: the view abstains rather than vote no (a cup stacked on a cup).
pub(super) fn on(
    a: &Features<'_>,
    b: &Features<'_>,
    orientation: Orientation,
    config: &RelationConfig,
) -> Verdict {
    if !b.support {
        return Verdict::No;
    }
    let contact = a.contact_with(b);
    if orientation != Orientation::TopDown && b.sliver_under(a, config) {
        return Verdict::Yes(contact);
    }
    if contact < config.on_min_contact {
        return Verdict::No;
    }
    let enclosure = a.enclosure_in(b);
    let enclosed =
        !b.container && enclosure >= config.in_min_containment && a.fits_inside(b, config);
    // A flat support seen all around the object: it stands on it, in any view.
    if !b.container && a.fits_inside(b, config) && a.surrounded_by(b, orientation) {
        return Verdict::Yes(contact);
    }
    if orientation == Orientation::TopDown {
        if enclosed {
            return Verdict::Yes(contact);
        }
        let partly_over = !b.container && enclosure >= config.abstain_min_overlap;
        return if partly_over || b.mostly_hidden_by(a, config) {
            Verdict::Abstain
        } else {
            Verdict::No
        };
    }
    let above = a.centroid.y < b.centroid.y
        && b.bbox.width() as f32 >= config.on_min_support_width * a.bbox.width() as f32
        && a.horizontal_overlap(b) >= config.on_min_horizontal_overlap;
    let side = if !above || a.bbox.y1 > b.bbox.y1 + a.tolerance_px {
        Verdict::No
    } else {
        let inset = a.bbox.y1 as f32 - b.bbox.y0 as f32;
        let flat = !b.container
            && b.bbox.height() < b.bbox.width()
            && 2 * b.bbox.width() >= 3 * a.bbox.width();
        let min_inset = (config.on_min_base_inset * a.bbox.width() as f32)
            .max(config.on_min_base_inset_px)
            .max(if flat {
                config.on_min_flat_inset_px
            } else {
                0.0
            });
        if inset < min_inset {
            Verdict::Abstain
        } else {
            let within_top =
                |region: f32| inset <= region * b.bbox.height() as f32 + a.tolerance_px as f32;
            if !within_top(config.on_top_region) {
                Verdict::No
            } else if b.container && !within_top(config.on_rim_region) {
                Verdict::Abstain
            } else if a.base_bulge > config.on_max_base_bulge && (b.container || b.cuts_base_of(a))
            {
                // Its base is cut off by the top of `b` in front of it, not resting on it.
                Verdict::Abstain
            } else {
                Verdict::Yes(contact)
            }
        }
    };
    match (side, orientation) {
        (Verdict::Yes(_), _) | (_, Orientation::Side) => side,
        _ if enclosed => Verdict::Yes(contact),
        (Verdict::No, _) if b.mostly_hidden_by(a, config) => Verdict::Abstain,
        _ => side,
    }
}

/// How far the middle fifth of `mask`'s columns ends above the outer fifths (mean lowest row),
/// over the box width: below 0 for an object's own base (an arc that sags in an oblique view,
/// or a flat edge), above 0 where the top of something in front cuts it off. 0 for boxes
/// under 5 columns wide.
pub(super) fn base_bulge(mask: &Mask, bbox: PixelBox) -> f32 {
    let width = bbox.width();
    if width < 5 {
        return 0.0;
    }
    let lowest = |x: u32| (bbox.y0..bbox.y1).rev().find(|&y| mask.get(x, y));
    let mean = |xs: std::ops::Range<u32>| {
        let rows: Vec<f32> = xs.filter_map(|x| lowest(x).map(|y| y as f32)).collect();
        (!rows.is_empty()).then(|| rows.iter().sum::<f32>() / rows.len() as f32)
    };
    let fifth = (width / 5).max(1);
    let (x0, x1) = (bbox.x0, bbox.x1);
    let middle = x0 + (width - fifth) / 2;
    let (Some(left), Some(mid), Some(right)) = (
        mean(x0..x0 + fifth),
        mean(middle..middle + fifth),
        mean(x1 - fifth..x1),
    ) else {
        return 0.0;
    };
    (f32::midpoint(left, right) - mid) / width as f32
}

/// A side (or unknown) view in which something else hides the support right under `a`'s base
/// cannot see whether `a` stands on `b`: a `no` becomes an abstention. Hidden: at least a third
/// of the band under `a`'s box (a quarter of its height, its columns) is covered by other
/// objects: in `seen` (everything the segmenter found in the view, task-relevant or not) less
/// `a` and `b`, else by the other objects of the scene; or an object of the scene stands in
/// front of `b` (its bottom edge lower in the image), touching it, across a third of `a`'s
/// columns.
pub(super) fn unless_occluded(
    verdict: Verdict,
    a: &Features<'_>,
    b: &Features<'_>,
    others: &[Features<'_>],
    seen: Option<&Mask>,
    orientation: Orientation,
) -> Verdict {
    if verdict != Verdict::No || orientation == Orientation::TopDown || !a.support_like(b) {
        return verdict;
    }
    let (_, h) = a.mask.size();
    let band = (a.bbox.height() / 4).max(a.tolerance_px).max(1);
    let under = PixelBox::new(a.bbox.x0, a.bbox.y1, a.bbox.x1, (a.bbox.y1 + band).min(h));
    let room = u64::from(under.width()) * u64::from(under.height());
    if room == 0 {
        return verdict;
    }
    let covered = match seen {
        Some(all) => all
            .area_within(under)
            .saturating_sub(a.mask.area_within(under))
            .saturating_sub(b.mask.area_within(under)),
        None => others
            .iter()
            .filter(|c| !std::ptr::eq(*c, a) && !std::ptr::eq(*c, b))
            .map(|c| c.mask.area_within(under))
            .sum(),
    };
    // Or an object of the scene stands in front of `b` (its bottom edge lower), touching it,
    // across at least a third of `a`'s columns: it hides the part of `b` under `a`.
    let in_front = |c: &&Features<'_>| {
        !std::ptr::eq(*c, a)
            && !std::ptr::eq(*c, b)
            && c.bbox.y1 > b.bbox.y1
            && c.contact_with(b) > 0.0
            && 3 * a.bbox.x_overlap(&c.bbox) >= a.bbox.width()
    };
    // Other objects' pixels under `a` only count where the view is known to be a side view: a
    // view that may look down sees the table under `a`'s image box, not under `a`.
    let band_hidden = orientation == Orientation::Side && 3 * covered >= room;
    if band_hidden || others.iter().any(|c| in_front(&c)) {
        Verdict::Abstain
    } else {
        verdict
    }
}

/// A view that cuts `a` or `b` at the image border sees only part of it: on `in` and `on` it
/// abstains rather than vote no (its yes still counts).
pub(super) fn unless_truncated(verdict: Verdict, a: &Features<'_>, b: &Features<'_>) -> Verdict {
    if verdict == Verdict::No && (a.truncated() || b.truncated()) && a.support_like(b) {
        Verdict::Abstain
    } else {
        verdict
    }
}

/// `a near b`: centroid distance over the image diagonal at most `near_max_distance`; a view
/// abstains up to `near_abstain_factor` times that (foreshortening makes image distance a poor
/// ruler: a pair near in one view may look a little farther in another).
pub(super) fn near(a: &Features<'_>, b: &Features<'_>, config: &RelationConfig) -> Verdict {
    let distance = a.centroid.distance(&b.centroid) / a.diagonal_px;
    if distance <= config.near_max_distance {
        Verdict::Yes(1.0 - distance / config.near_max_distance)
    } else if distance <= config.near_max_distance * config.near_abstain_factor {
        Verdict::Abstain
    } else {
        Verdict::No
    }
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

/// `holding a`: `a` touches the fingers and at least `min_fraction` of its pixels lie in the
/// grasp region between them (called only while the gripper is closed). The score is that
/// fraction times the share of the grasp region `a` fills: the object between the fingers
/// beats both a support mostly hidden behind it (a plate behind a held cup: a high fraction,
/// little of the region) and one spreading under it (a plate under a held cube: much of the
/// region, a low fraction).
pub(super) fn holding(
    gripper: &GripperRegion,
    a: &Features<'_>,
    min_fraction: f32,
) -> Result<Option<f32>> {
    gripper.band.check_same_size(a.mask)?;
    let Some(region) = gripper.bbox.and_then(|b| b.intersect(&a.bbox)) else {
        return Ok(None);
    };
    if gripper.band.intersection_area_within(a.mask, region) == 0 {
        return Ok(None);
    }
    let overlap = a.mask.intersection_area_within(&gripper.grasp, region) as f32;
    let inside = overlap / a.area as f32;
    let fills = overlap / (gripper.grasp.area() as f32).max(1.0);
    Ok((inside >= min_fraction).then_some(inside * fills))
}

/// The grasp region of a wrist view without finger masks, in pixels.
pub(super) fn wrist_grasp_box(size: (u32, u32), config: &RelationConfig) -> PixelBox {
    let [x0, y0, x1, y1] = config.wrist_grasp_region;
    let (w, h) = (size.0 as f32, size.1 as f32);
    PixelBox {
        x0: (x0 * w).floor() as u32,
        y0: (y0 * h).floor() as u32,
        x1: ((x1 * w).ceil() as u32).min(size.0),
        y1: ((y1 * h).ceil() as u32).min(size.1),
    }
}

/// `holding a` in a wrist view without finger masks (gripper closed): the fraction of the grasp
/// region `a` covers, when at least `wrist_grasp_min_cover`.
pub(super) fn wrist_holding(
    region: PixelBox,
    a: &Features<'_>,
    config: &RelationConfig,
) -> Option<f32> {
    let area = u64::from(region.width()) * u64::from(region.height());
    if area == 0 {
        return None;
    }
    let cover = a.mask.area_within(region) as f32 / area as f32;
    (cover >= config.wrist_grasp_min_cover).then_some(cover)
}
