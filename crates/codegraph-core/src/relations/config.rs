//! Thresholds of the relation rules, in one place.

use crate::error::{CoreError, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The default container classes: what `in` accepts as the container.
pub const DEFAULT_CONTAINER_CLASSES: [&str; 12] = [
    "cup", "mug", "bowl", "basket", "box", "tray", "drawer", "pot", "pan", "caddy", "bin", "jar",
];

/// The default enclosure classes: fixtures with compartments (drawers, shelves, a door).
pub const DEFAULT_ENCLOSURE_CLASSES: [&str; 6] = [
    "cabinet",
    "shelf",
    "microwave",
    "cupboard",
    "oven",
    "fridge",
];

/// The default fixture classes besides the enclosures (which are fixtures too): what is built
/// into the scene.
pub const DEFAULT_FIXTURE_CLASSES: [&str; 5] = ["stove", "table", "counter", "countertop", "sink"];

/// The default flat support classes: what may show only as a sliver under what stands on it.
pub const DEFAULT_FLAT_SUPPORT_CLASSES: [&str; 7] = [
    "plate", "saucer", "dish", "platter", "coaster", "mat", "board",
];

/// The default table from labels real segmenters say to the classes above (label -> class).
/// A label not in the table that has several words is read by its last word ("storage bin" is
/// a bin, "coffee mug" a mug), so only synonyms need an entry.
pub const DEFAULT_CLASS_ALIASES: [(&str, &str); 16] = [
    ("beaker", "cup"),
    ("bucket", "bin"),
    ("carton", "box"),
    ("container", "box"),
    ("crate", "box"),
    ("glass", "cup"),
    ("hamper", "basket"),
    ("holder", "caddy"),
    ("saucepan", "pot"),
    ("skillet", "pan"),
    ("teacup", "cup"),
    ("tote", "bin"),
    ("trash can", "bin"),
    ("tumbler", "cup"),
    ("wastebasket", "bin"),
    ("wok", "pan"),
];

/// Thresholds for relation induction. Every field has a documented default; [`validate`] rejects
/// NaN, infinite, negative or out-of-range values by name.
///
/// [`validate`]: RelationConfig::validate
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RelationConfig {
    /// `near`: centroid distance divided by the image diagonal must be at most this. Default 0.2.
    pub near_max_distance: f32,
    /// `near`: a view abstains (instead of voting no) up to this multiple of
    /// `near_max_distance`. Default 1.5.
    pub near_abstain_factor: f32,
    /// `in`: fraction of the subject's pixels inside the container's mask or its filled convex
    /// hull (so a cube seen through a cup's opening counts). Default 0.8.
    pub in_min_containment: f32,
    /// `in` (and enclosed `on`): the subject's area may be at most this fraction of the
    /// container hull's area, so a cup covering another is not "in" it. Default 0.9.
    pub in_max_area_ratio: f32,
    /// `on`: distance in pixels within which two masks count as touching. Default 3 (a
    /// segmenter's masks of two objects that touch often leave a pixel or two between them).
    pub contact_tolerance_px: u32,
    /// `on`: touching pixels of the support, per pixel of subject width and of tolerance, at
    /// least this (1 = a full-width contact band). Default 0.3.
    pub on_min_contact: f32,
    /// `on` (stacked case): overlap of the x-ranges as a fraction of the subject's width.
    /// Default 0.5.
    pub on_min_horizontal_overlap: f32,
    /// `on` (stacked case): the support's width as a fraction of the subject's, at least this
    /// (a cup does not rest on a cube in front of it). Default 0.8.
    pub on_min_support_width: f32,
    /// `on` (side views): how far the support's visible top edge must lie above the subject's
    /// bottom edge, as a fraction of the subject's width (at least `on_min_base_inset_px`): the
    /// support's surface shows behind the subject's base. Less, and the subject may stand
    /// behind the support, partly hidden by it: the view abstains. Default 0.08.
    pub on_min_base_inset: f32,
    /// `on` (side views): the smallest inset in pixels, whatever the subject's width (mask
    /// edges are uncertain by a pixel or two). Default 2.
    pub on_min_base_inset_px: f32,
    /// `on` (side views) a wide flat support (not a container, wider than tall, at least 1.5
    /// times as wide as the subject: a plate): the smallest inset in pixels. An object standing
    /// just behind a plate has its base right at the plate's far edge, and two masks' edges
    /// jittering by 2 px each make that an inset of up to 4 px. Measured on the relation
    /// benchmark (`codegraph sim relations`, masks only, noisy): `on` precision 0.898 -> 0.930,
    /// recall 228 -> 227 of 270, cups behind plates read as on them 9 -> 1. Default 5.
    pub on_min_flat_inset_px: f32,
    /// `on` (side views): the subject's bottom edge must lie in this top fraction of the
    /// support's visible height (lower, and it stands in front of it). Default 0.9.
    pub on_top_region: f32,
    /// `on` a container (side views): a stacked object rests on the rim, so its bottom edge
    /// lies in this top fraction of the container's visible height. Deeper, and it more likely
    /// stands behind the container, its base hidden by it (a cup behind its look-alike): the
    /// view abstains. Default 0.35.
    pub on_rim_region: f32,
    /// In a side or unknown view, `a on b` for a container `b` abstains when `a`'s base bulges
    /// up in the middle by more than this fraction of `a`'s width (middle fifth of its columns
    /// against the outer fifths): its own base is an arc that sags; an edge that bulges is the
    /// top of something in front hiding it (a cup just behind another looks stacked on it).
    /// Default 0.03 (0.015 and 0.05 gave Swap Cups the same, within 6 of 1200 episodes).
    pub on_max_base_bulge: f32,
    /// `in`, and `on` from above: a view abstains instead of voting no when at least this
    /// fraction of the subject lies over the container or support without meeting the full
    /// threshold (contents seen over a rim, an object overhanging an edge). Default 0.3.
    pub abstain_min_overlap: f32,
    /// `on`, from above or an unknown view: a view abstains instead of voting no when at least
    /// this fraction of the support's pixels lie within a quarter of the subject's width of its box
    /// (the support is seen as a rim: mostly hidden under the subject). Default 0.6.
    pub abstain_hidden_support: f32,
    /// A view whose optical axis is within `acos(top_down_min_cos)` of straight down is
    /// top-down (used when the view's orientation is not declared but its camera is known).
    /// Default 0.866 (30 degrees).
    pub top_down_min_cos: f32,
    /// 3D (views with depth): the subject's base is its points within this height of its
    /// lowest point, metres. Default 0.01.
    pub base_band_m: f32,
    /// 3D `on`: the subject's lowest points must be within this height of the support's
    /// surface under and around it, metres (covers a camera's depth error and the subject's
    /// bottom edge hidden by a pixel or two). Default 0.02.
    pub on_max_gap_m: f32,
    /// 3D: horizontal tolerance for footprints and support lookups, metres. Default 0.01.
    pub xy_tolerance_m: f32,
    /// 3D `in`: the subject's points may rise this far above the container's top and still
    /// count as inside it (a cube sticking out of a bowl), metres. Default 0.03.
    pub in_max_above_rim_m: f32,
    /// 3D `near`: horizontal centroid distance at most this, metres. Default 0.15.
    pub near_max_distance_m: f32,
    /// `holding`: distance in pixels within which an object touches the fingers. Default 3.
    pub holding_tolerance_px: u32,
    /// `holding`: fraction of the object's pixels inside the grasp region (the filled convex hull
    /// of the fingers). Default 0.2.
    pub holding_min_fraction: f32,
    /// `holding` without finger masks, in a wrist view (camera on the gripper): the grasp
    /// region as fractions of the image `[x0, y0, x1, y1]`, where a held object sits between
    /// the fingers. Default `[0.3, 0.45, 0.7, 1.0]` (centre, lower half).
    pub wrist_grasp_region: [f32; 4],
    /// `holding` in a wrist view without finger masks: the fraction of the grasp region an
    /// object must cover (the one covering most is held). Default 0.25.
    pub wrist_grasp_min_cover: f32,
    /// Classes that can contain things (`in` needs one of them as container; a support of
    /// another class may have things `on` it seen from above). Empty = every class. Default
    /// [`DEFAULT_CONTAINER_CLASSES`].
    pub container_classes: Vec<String>,
    /// Classes that can support things (`on` needs one of them as support). Empty (the
    /// default) = every class.
    pub support_classes: Vec<String>,
    /// Flat supports (a plate): seen from the side, such a support almost hidden under an
    /// object, showing only as a sliver at its base, is what it stands on (a box or a cube
    /// behind an object shows so too, so not every support qualifies). Empty = none. Default
    /// [`DEFAULT_FLAT_SUPPORT_CLASSES`].
    pub flat_support_classes: Vec<String>,
    /// Fixtures with compartments (a cabinet's drawers, a shelf's layers, a microwave): in 3D,
    /// an object within such a fixture's footprint and entirely below its top (highest point
    /// at most `in_max_above_rim_m` over it) is in it, one on its top is on it. A mask alone
    /// cannot tell a compartment from the fixture's front, so the 2D rules take them as
    /// supports. Default [`DEFAULT_ENCLOSURE_CLASSES`].
    pub enclosure_classes: Vec<String>,
    /// Fixtures besides the `enclosure_classes` (which are fixtures too): built into the scene,
    /// so never `on` or `in` anything that is not a fixture itself, in any view or in 3D (a
    /// stove seen behind a pan's handle is not on the pan). Default [`DEFAULT_FIXTURE_CLASSES`].
    pub fixture_classes: Vec<String>,
    /// A segmenter's labels mapped onto the classes above (lower-case label -> class), looked up
    /// before the container and support checks; see [`RelationConfig::class_of`]. Default
    /// [`DEFAULT_CLASS_ALIASES`].
    pub class_aliases: BTreeMap<String, String>,
}

impl Default for RelationConfig {
    fn default() -> Self {
        Self {
            near_max_distance: 0.2,
            near_abstain_factor: 1.5,
            in_min_containment: 0.8,
            in_max_area_ratio: 0.9,
            contact_tolerance_px: 3,
            on_min_contact: 0.3,
            on_min_horizontal_overlap: 0.5,
            on_min_support_width: 0.8,
            on_min_base_inset: 0.08,
            on_min_base_inset_px: 2.0,
            on_min_flat_inset_px: 5.0,
            on_top_region: 0.9,
            on_rim_region: 0.35,
            on_max_base_bulge: 0.03,
            abstain_min_overlap: 0.3,
            abstain_hidden_support: 0.6,
            top_down_min_cos: 0.866,
            base_band_m: 0.01,
            on_max_gap_m: 0.02,
            xy_tolerance_m: 0.01,
            in_max_above_rim_m: 0.03,
            near_max_distance_m: 0.15,
            holding_tolerance_px: 3,
            holding_min_fraction: 0.2,
            wrist_grasp_region: [0.3, 0.45, 0.7, 1.0],
            wrist_grasp_min_cover: 0.25,
            container_classes: DEFAULT_CONTAINER_CLASSES.map(String::from).to_vec(),
            support_classes: Vec::new(),
            flat_support_classes: DEFAULT_FLAT_SUPPORT_CLASSES.map(String::from).to_vec(),
            enclosure_classes: default_enclosure_classes(),
            fixture_classes: DEFAULT_FIXTURE_CLASSES.map(String::from).to_vec(),
            class_aliases: DEFAULT_CLASS_ALIASES
                .iter()
                .map(|(label, class)| ((*label).to_owned(), (*class).to_owned()))
                .collect(),
        }
    }
}

impl RelationConfig {
    /// Checks every threshold is finite and in range.
    pub fn validate(&self) -> Result<()> {
        // (field, value, smallest allowed, largest allowed, whether the smallest is allowed)
        let ranges = [
            ("near_max_distance", self.near_max_distance, 0.0, 2.0, false),
            (
                "near_abstain_factor",
                self.near_abstain_factor,
                1.0,
                10.0,
                true,
            ),
            (
                "in_min_containment",
                self.in_min_containment,
                0.0,
                1.0,
                false,
            ),
            (
                "in_max_area_ratio",
                self.in_max_area_ratio,
                0.0,
                100.0,
                false,
            ),
            ("on_min_contact", self.on_min_contact, 0.0, 1.0, false),
            (
                "on_min_horizontal_overlap",
                self.on_min_horizontal_overlap,
                0.0,
                1.0,
                true,
            ),
            ("on_min_base_inset", self.on_min_base_inset, 0.0, 10.0, true),
            (
                "on_min_base_inset_px",
                self.on_min_base_inset_px,
                0.0,
                1000.0,
                true,
            ),
            (
                "on_min_flat_inset_px",
                self.on_min_flat_inset_px,
                0.0,
                1000.0,
                true,
            ),
            ("on_top_region", self.on_top_region, 0.0, 1.0, false),
            ("on_rim_region", self.on_rim_region, 0.0, 1.0, false),
            ("on_max_base_bulge", self.on_max_base_bulge, 0.0, 1.0, false),
            (
                "abstain_min_overlap",
                self.abstain_min_overlap,
                0.0,
                1.0,
                true,
            ),
            (
                "abstain_hidden_support",
                self.abstain_hidden_support,
                0.0,
                1.0,
                false,
            ),
            ("top_down_min_cos", self.top_down_min_cos, 0.0, 1.0, false),
            ("base_band_m", self.base_band_m, 0.0, 1.0, false),
            ("on_max_gap_m", self.on_max_gap_m, 0.0, 1.0, false),
            ("xy_tolerance_m", self.xy_tolerance_m, 0.0, 1.0, false),
            (
                "in_max_above_rim_m",
                self.in_max_above_rim_m,
                0.0,
                1.0,
                true,
            ),
            (
                "near_max_distance_m",
                self.near_max_distance_m,
                0.0,
                100.0,
                false,
            ),
            (
                "holding_min_fraction",
                self.holding_min_fraction,
                0.0,
                1.0,
                false,
            ),
            (
                "wrist_grasp_min_cover",
                self.wrist_grasp_min_cover,
                0.0,
                1.0,
                false,
            ),
        ];
        let [x0, y0, x1, y1] = self.wrist_grasp_region;
        if !(0.0 <= x0 && x0 < x1 && x1 <= 1.0 && 0.0 <= y0 && y0 < y1 && y1 <= 1.0) {
            return Err(invalid(
                "wrist_grasp_region",
                x0,
                "must be [x0, y0, x1, y1] fractions with 0 <= x0 < x1 <= 1, 0 <= y0 < y1 <= 1",
            ));
        }
        for (name, value, lo, hi, lo_allowed) in ranges {
            if !value.is_finite() {
                return Err(invalid(name, value, "must be a finite number"));
            }
            if value < 0.0 {
                return Err(invalid(name, value, "must not be negative"));
            }
            if value > hi || value < lo || (value <= lo && !lo_allowed) {
                return Err(invalid(
                    name,
                    value,
                    "is out of range (see RelationConfig docs)",
                ));
            }
        }
        for (name, value) in [
            ("contact_tolerance_px", self.contact_tolerance_px),
            ("holding_tolerance_px", self.holding_tolerance_px),
        ] {
            if value == 0 || value > 64 {
                return Err(invalid(
                    name,
                    f64::from(value) as f32,
                    "must be 1..=64 pixels",
                ));
            }
        }
        Ok(())
    }

    /// Whether a `label` can contain other objects.
    pub fn is_container(&self, label: &str) -> bool {
        self.container_classes.is_empty() || self.class_of(label, &self.container_classes).is_some()
    }

    /// Whether a `label` can support other objects.
    pub fn is_support(&self, label: &str) -> bool {
        self.support_classes.is_empty() || self.class_of(label, &self.support_classes).is_some()
    }

    /// Whether a `label` is an enclosure (see `enclosure_classes`).
    pub fn is_enclosure(&self, label: &str) -> bool {
        self.class_of(label, &self.enclosure_classes).is_some()
    }

    /// Whether a `label` is a fixture (an enclosure, or see `fixture_classes`).
    pub fn is_fixture(&self, label: &str) -> bool {
        self.is_enclosure(label) || self.class_of(label, &self.fixture_classes).is_some()
    }

    /// Whether a `label` is a flat support (see `flat_support_classes`).
    pub fn is_flat_support(&self, label: &str) -> bool {
        self.class_of(label, &self.flat_support_classes).is_some()
    }

    /// Which of `classes` a segmenter's `label` is: the label itself (lower-cased, trimmed),
    /// else its entry in `class_aliases`, else (for a label of several words) its last word or
    /// that word's alias.
    pub fn class_of<'c>(&self, label: &str, classes: &'c [String]) -> Option<&'c str> {
        let label = label.trim().to_lowercase();
        let last = label.rsplit(' ').next().unwrap_or_default().to_owned();
        [label.clone(), last]
            .into_iter()
            .flat_map(|l| {
                let alias = self.class_aliases.get(&l).cloned();
                [Some(l), alias]
            })
            .flatten()
            .find_map(|l| classes.iter().find(|c| **c == l).map(String::as_str))
    }
}

fn invalid(name: &'static str, value: f32, reason: &'static str) -> CoreError {
    CoreError::InvalidThreshold {
        name,
        value: f64::from(value),
        reason,
    }
}

fn default_enclosure_classes() -> Vec<String> {
    DEFAULT_ENCLOSURE_CLASSES.map(String::from).to_vec()
}
