//! The realistic segmentation noise makes the mistakes it documents, at about its rates.

use codegraph_core::ViewId;
use codegraph_perception::Segmenter;
use codegraph_sim::{GroundTruthSegmenter, SegmentationNoise, Sim, SimConfig, TaskKind};

#[test]
fn realistic_noise_confuses_labels_and_reads_colours_from_pixels() {
    // Two plates and a red cube, no clutter: a "disc" or a "block" can only be a confusion.
    let sim = Sim::new(TaskKind::PickPlaceTwice, 0, SimConfig::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let obs = sim.observe();
    let noise = SegmentationNoise::realistic();
    let mut segmenter = GroundTruthSegmenter::new(&sim, Some(noise.clone()), 7);
    let view = ViewId::new("shoulder");
    let (mut detections, mut confused, mut red_cubes, mut cubes) = (0usize, 0usize, 0usize, 0usize);
    for step in 0..400 {
        let input = GroundTruthSegmenter::input(&view, &obs.shoulder, step)
            .unwrap_or_else(|e| panic!("{e}"));
        let out = segmenter.segment(&input).unwrap_or_else(|e| panic!("{e}"));
        for d in &out.detections.detections {
            if d.score < 1.0 {
                continue; // a false positive
            }
            detections += 1;
            confused += usize::from(d.label == "disc" || d.label == "block");
            if d.label == "cube" {
                cubes += 1;
                red_cubes +=
                    usize::from(d.attributes.get("color").map(String::as_str) == Some("red"));
            }
        }
    }
    let rate = confused as f64 / detections as f64;
    assert!(
        (0.01..0.06).contains(&rate),
        "{confused} of {detections} labels confused, the documented rate is {}",
        noise.label_confusion
    );
    // Colours come from the pixels: the red cube reads red nearly always, and not always
    // (hue confusions).
    let red = red_cubes as f64 / cubes as f64;
    assert!(
        (0.9..1.0).contains(&red),
        "{red_cubes} of {cubes} cubes read red"
    );
}
