use super::*;
use crate::mask::IdBuffer;
use proptest::prelude::*;

fn random_mask(width: u32, height: u32, bits: &[bool]) -> Mask {
    Mask::from_fn(width, height, |x, y| {
        bits[(y * width + x) as usize % bits.len()]
    })
    .unwrap_or_else(|e| panic!("{e}"))
}

prop_compose! {
    fn mask_pair()(width in 1u32..150, height in 1u32..40)
        (a in prop::collection::vec(any::<bool>(), (width * height) as usize),
         b in prop::collection::vec(prop::bool::weighted(0.3), (width * height) as usize),
         width in Just(width), height in Just(height)) -> (Mask, Mask) {
        (random_mask(width, height, &a), random_mask(width, height, &b))
    }
}

/// A blob-like mask: a union of a few random boxes, more like a segment than noise.
fn blob_mask() -> impl Strategy<Value = Mask> {
    (
        1u32..130,
        1u32..70,
        prop::collection::vec((0u32..130, 0u32..70, 1u32..40, 1u32..30), 0..4),
    )
        .prop_map(|(w, h, boxes)| {
            let mut m = Mask::new(w, h).unwrap_or_else(|e| panic!("{e}"));
            for (x, y, bw, bh) in boxes {
                m.fill_box(PixelBox::new(x, y, x + bw, y + bh));
            }
            m
        })
}

proptest! {
    #[test]
    fn iou_is_symmetric_and_bounded((a, b) in mask_pair()) {
        let ab = a.iou(&b).unwrap_or_else(|e| panic!("{e}"));
        let ba = b.iou(&a).unwrap_or_else(|e| panic!("{e}"));
        prop_assert!((ab - ba).abs() < 1e-12);
        prop_assert!((0.0..=1.0).contains(&ab));
        prop_assert_eq!(a.intersection(&b).map(|m| m.area()).ok(), a.intersection_area(&b).ok());
        prop_assert_eq!(a.union(&b).map(|m| m.area()).ok(), a.union_area(&b).ok());
    }

    #[test]
    fn containment_is_monotone_under_dilation((a, b) in mask_pair(), r in 0u32..4) {
        let before = a.containment_in(&b).unwrap_or_else(|e| panic!("{e}"));
        let after = a.containment_in(&b.dilate(r)).unwrap_or_else(|e| panic!("{e}"));
        prop_assert!(after + 1e-12 >= before);
    }

    #[test]
    fn rle_round_trip_is_identity((a, _b) in mask_pair()) {
        let rle = a.to_coco_rle();
        prop_assert_eq!(rle.counts.iter().map(|&c| u64::from(c)).sum::<u64>(),
                        u64::from(a.width()) * u64::from(a.height()));
        prop_assert_eq!(Mask::from_coco_rle(&rle).ok(), Some(a));
    }

    #[test]
    fn rle_round_trip_on_blobs(m in blob_mask()) {
        prop_assert_eq!(Mask::from_coco_rle(&m.to_coco_rle()).ok(), Some(m));
    }

    #[test]
    fn png_round_trip_is_identity(m in blob_mask()) {
        let bytes = m.to_png().unwrap_or_else(|e| panic!("{e}"));
        prop_assert_eq!(Mask::from_png(&bytes).ok(), Some(m));
    }

    #[test]
    fn dilation_matches_brute_force((a, _b) in mask_pair(), r in 0u32..3) {
        let d = a.dilate(r);
        let ri = i64::from(r);
        for y in 0..a.height() {
            for x in 0..a.width() {
                let expected = (-ri..=ri).any(|dy| (-ri..=ri).any(|dx| {
                    let (px, py) = (i64::from(x) + dx, i64::from(y) + dy);
                    px >= 0 && py >= 0 && a.get(px as u32, py as u32)
                }));
                prop_assert_eq!(d.get(x, y), expected, "pixel ({}, {})", x, y);
            }
        }
    }

    #[test]
    fn erosion_is_inside_and_closing_covers(m in blob_mask(), r in 0u32..3) {
        prop_assert!(m.erode(r).difference(&m).unwrap().is_empty());
        prop_assert_eq!(m.erode(r), m.complement().dilate(r).complement());
        prop_assert!(m.difference(&m.dilate(r).erode(r)).unwrap().is_empty());
    }

    #[test]
    fn hull_contains_mask_and_is_inside_bbox(m in blob_mask()) {
        let hull = m.convex_hull();
        prop_assert!(m.difference(&hull).unwrap().is_empty());
        if let Some(b) = m.bbox() {
            let mut boxed = m.empty_like();
            boxed.fill_box(b);
            prop_assert!(hull.difference(&boxed).unwrap().is_empty());
        }
    }

    #[test]
    fn instance_ids_round_trip(ids in prop::collection::vec(0u32..4, 1..2000), width in 1u32..150) {
        let height = (ids.len() as u32) / width;
        prop_assume!(height > 0);
        let ids = &ids[..(width * height) as usize];
        let masks = Mask::split_instance_ids(ids, width, height).unwrap_or_else(|e| panic!("{e}"));
        let mut rebuilt = vec![0u32; ids.len()];
        for (id, m) in &masks {
            let single = Mask::from_instance_ids(ids, width, height, *id).ok();
            prop_assert_eq!(Some(m), single.as_ref());
            m.paint_instance_id(&mut rebuilt, *id).unwrap_or_else(|e| panic!("{e}"));
        }
        prop_assert_eq!(rebuilt.as_slice(), ids);
        // Listed ids only: the same masks for the wanted ids, none for the rest.
        let listed = Mask::split_listed_ids(IdBuffer::U32(ids), width, height, &[1, 3]).unwrap_or_else(|e| panic!("{e}"));
        let expected: std::collections::BTreeMap<u32, Mask> =
            masks.into_iter().filter(|(id, _)| *id == 1 || *id == 3).collect();
        prop_assert_eq!(listed, expected);
    }
}

proptest! {
    #[test]
    fn summary_matches_brute_force(m in blob_mask()) {
        let pixels: Vec<(u32, u32)> = (0..m.height())
            .flat_map(|y| (0..m.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| m.get(x, y))
            .collect();
        let summary = m.summary();
        prop_assert_eq!(summary.is_none(), pixels.is_empty());
        if let Some(s) = summary {
            let n = pixels.len() as f64;
            let cx = pixels.iter().map(|p| f64::from(p.0) + 0.5).sum::<f64>() / n;
            let cy = pixels.iter().map(|p| f64::from(p.1) + 0.5).sum::<f64>() / n;
            prop_assert_eq!(s.area, pixels.len() as u64);
            prop_assert_eq!(Some(s.bbox), m.bbox());
            prop_assert!((f64::from(s.centroid.x) - cx).abs() < 1e-3);
            prop_assert!((f64::from(s.centroid.y) - cy).abs() < 1e-3);
            prop_assert_eq!(m.area_within(s.bbox), s.area);
        }
    }
}

#[test]
fn area_bbox_centroid_of_a_box() {
    let mut m = Mask::new(200, 100).unwrap_or_else(|e| panic!("{e}"));
    m.fill_box(PixelBox::new(60, 10, 70, 30));
    assert_eq!(m.area(), 200);
    assert_eq!(m.bbox(), Some(PixelBox::new(60, 10, 70, 30)));
    let c = m.centroid().unwrap_or_else(|| panic!("non-empty"));
    assert!(
        (c.x - 65.0).abs() < 1e-4 && (c.y - 20.0).abs() < 1e-4,
        "{c:?}"
    );
}

#[test]
fn empty_mask_has_no_bbox_or_centroid() {
    let m = Mask::new(10, 10).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(m.bbox(), None);
    assert_eq!(m.centroid(), None);
    assert_eq!(m.iou(&m).ok(), Some(0.0));
    assert_eq!(m.to_coco_rle().counts, vec![100]);
}

#[test]
fn coco_rle_matches_pycocotools_layout() {
    // 3x2 (h=3, w=2) mask with pixels (x=0,y=1) and (x=1,y=0): column-major order is
    // [0,1,0, 1,0,0] -> counts [1,1,1,1,2].
    let mut m = Mask::new(2, 3).unwrap_or_else(|e| panic!("{e}"));
    m.set(0, 1, true).unwrap_or_else(|e| panic!("{e}"));
    m.set(1, 0, true).unwrap_or_else(|e| panic!("{e}"));
    let rle = m.to_coco_rle();
    assert_eq!(rle.size, [3, 2]);
    assert_eq!(rle.counts, vec![1, 1, 1, 1, 2]);
    // A set first pixel starts with a zero-length background run.
    let full = Mask::from_fn(2, 2, |_, _| true).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(full.to_coco_rle().counts, vec![0, 4]);
}

#[test]
fn bad_input_is_a_typed_error() {
    let a = Mask::new(10, 10).unwrap_or_else(|e| panic!("{e}"));
    let b = Mask::new(10, 11).unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(a.iou(&b), Err(CoreError::MaskSizeMismatch { .. })));
    assert!(matches!(
        a.boundary_contact(&b, 1),
        Err(CoreError::MaskSizeMismatch { .. })
    ));
    assert!(matches!(
        Mask::new(100_000, 2),
        Err(CoreError::MaskTooLarge { .. })
    ));
    assert!(matches!(
        Mask::from_coco_rle(&CocoRle {
            size: [2, 2],
            counts: vec![1, 2]
        }),
        Err(CoreError::InvalidRle(_))
    ));
    assert!(matches!(
        Mask::from_coco_rle(&CocoRle {
            size: [2, 2],
            counts: vec![u32::MAX, u32::MAX]
        }),
        Err(CoreError::InvalidRle(_))
    ));
    assert!(matches!(
        Mask::from_instance_ids(&[0, 1, 2], 2, 2, 1),
        Err(CoreError::BufferLength { .. })
    ));
    assert!(matches!(
        Mask::from_png(b"not a png"),
        Err(CoreError::Png(_))
    ));
    let mut m = Mask::new(4, 4).unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(
        m.set(4, 0, true),
        Err(CoreError::OutOfBounds { .. })
    ));
}

#[test]
fn boundary_contact_counts_the_touching_band() {
    let mut top = Mask::new(100, 100).unwrap_or_else(|e| panic!("{e}"));
    let mut bottom = top.clone();
    top.fill_box(PixelBox::new(20, 10, 40, 50));
    bottom.fill_box(PixelBox::new(10, 50, 90, 60));
    assert_eq!(top.intersection_area(&bottom).ok(), Some(0));
    // Tolerance 1 reaches the first row of `bottom` under `top`, plus one column each side.
    assert_eq!(top.boundary_contact(&bottom, 1).ok(), Some(22));
    assert_eq!(top.boundary_contact(&bottom, 2).ok(), Some(48));
    let mut far = top.empty_like();
    far.fill_box(PixelBox::new(60, 10, 70, 20));
    assert_eq!(top.boundary_contact(&far, 3).ok(), Some(0));
}

#[test]
fn convex_hull_fills_a_ring() {
    let mut ring = Mask::new(64, 64).unwrap_or_else(|e| panic!("{e}"));
    ring.fill_disk(PixelPoint::new(32.0, 32.0), 20.0);
    let mut hole = ring.empty_like();
    hole.fill_disk(PixelPoint::new(32.0, 32.0), 12.0);
    let ring = ring.difference(&hole).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(hole.containment_in(&ring).ok(), Some(0.0));
    assert_eq!(hole.containment_in(&ring.convex_hull()).ok(), Some(1.0));
}

#[test]
fn wide_masks_cross_word_boundaries() {
    let mut m = Mask::new(200, 3).unwrap_or_else(|e| panic!("{e}"));
    m.set(63, 1, true).unwrap_or_else(|e| panic!("{e}"));
    m.set(128, 1, true).unwrap_or_else(|e| panic!("{e}"));
    let d = m.dilate(1);
    for x in [62, 63, 64, 127, 128, 129] {
        assert!(d.get(x, 0) && d.get(x, 1) && d.get(x, 2), "x={x}");
    }
    assert_eq!(d.area(), 18);
    assert_eq!(m.complement().area(), 598);
}

#[test]
fn translation_moves_and_clips() {
    let mut m = Mask::new(100, 50).unwrap();
    m.fill_box(PixelBox::new(10, 10, 20, 20));
    let t = m.translated(85, -5);
    assert_eq!(t.bbox(), Some(PixelBox::new(95, 5, 100, 15)));
    assert_eq!(t.area(), 50);
    assert_eq!(m.translated(3, 4).translated(-3, -4), m);
}

#[test]
fn id_buffers_read_numpy_bytes_in_place() {
    let i32s: Vec<u8> = [0i32, 7, -3, 7]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let i64s: Vec<u8> = [5i64, 1 << 40, 0, 5]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let cases = [
        (IdBuffer::U32(&[0, 7, 9, 7]), vec![0, 7, 9, 7], None),
        (IdBuffer::U8(&[0, 7, 9, 7]), vec![0, 7, 9, 7], None),
        (IdBuffer::I32Le(&i32s), vec![0, 7, 0, 7], Some((2, -3))),
        (IdBuffer::I64Le(&i64s), vec![5, 0, 0, 5], Some((1, 1 << 40))),
    ];
    for (buffer, ids, invalid) in cases {
        assert_eq!(buffer.len(), 4);
        assert_eq!(buffer.ids().collect::<Vec<_>>(), ids, "{buffer:?}");
        assert_eq!(buffer.first_invalid(), invalid, "{buffer:?}");
        let masks = Mask::split_listed_ids(buffer, 2, 2, &[7]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(masks.get(&7).map(Mask::area), ids.contains(&7).then_some(2));
    }
}
