//! Colour names from rendered pixels (perception's `colour_of`) against the simulator's own
//! object colours, on shaded renders of every task with clutter, in both views. The palette's
//! references for these colours are the simulator's own (see `codegraph_perception::PALETTE`),
//! so this checks tolerance to shading and highlights, not naming accuracy on real objects.

use codegraph_core::Mask;
use codegraph_perception::colour_of;
use codegraph_sim::{Sim, SimConfig, TaskKind, OBJECT_ID_BASE};

#[test]
fn rendered_objects_get_their_colour_names() {
    let (mut right, mut wrong) = (0, Vec::new());
    for task in TaskKind::ALL {
        for seed in 0..8 {
            let config = SimConfig {
                clutter: 4,
                ..SimConfig::default()
            };
            let sim = Sim::new(task, seed, config).unwrap_or_else(|e| panic!("{e}"));
            let obs = sim.observe();
            for (view, frame) in [("shoulder", &obs.shoulder), ("wrist", &obs.wrist)] {
                let masks = Mask::split_instance_ids(&frame.ids, frame.width, frame.height)
                    .unwrap_or_else(|e| panic!("{e}"));
                let image = frame.image().unwrap_or_else(|e| panic!("{e}"));
                for (i, object) in sim.objects().iter().enumerate() {
                    let Some(mask) = masks.get(&(OBJECT_ID_BASE + i as u32)) else {
                        continue;
                    };
                    if mask.area() < 100 {
                        continue; // a sliver: too little to name
                    }
                    let estimate = colour_of(image, mask);
                    let got = estimate.as_ref().map(|e| e.name);
                    if got == Some(object.colour.word()) {
                        right += 1;
                    } else {
                        wrong.push(format!(
                            "{} seed {seed} {view}: {} {} ({} px) read as {got:?} {:?}",
                            task.name(),
                            object.colour.word(),
                            object.shape.class(),
                            mask.area(),
                            estimate.map(|e| e.lab)
                        ));
                    }
                }
            }
        }
    }
    let total = right + wrong.len();
    println!("{right} of {total} rendered objects named right");
    assert!(total > 400, "only {total} objects checked");
    assert!(
        wrong.is_empty(),
        "{} wrong:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}
