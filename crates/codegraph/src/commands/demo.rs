//! `codegraph demo`. Until the simulator and closed loop land, it exercises the semantic-graph
//! core on a built-in scene and says what the full demo will do.

use crate::cli::DemoArgs;
use codegraph_core::{induce_relations, Mask, ObjectId, PixelBox, PixelPoint, RelationConfig};
use codegraph_core::{SceneObject, ViewId, ViewScene};

pub(crate) fn run(args: &DemoArgs) -> anyhow::Result<()> {
    eprintln!("codegraph demo: the closed loop (simulator + planner + masking) is not built yet.");
    eprintln!("When it is, this runs Pick-and-Place Twice, Place-and-Stack and Swap Cups with the");
    eprintln!(
        "codegraph, markovian and no-mask methods and writes {}/report.md.",
        args.out.display()
    );
    eprintln!();
    eprintln!(
        "Today: relation induction on a built-in top-down scene (a cube in a cup on a plate):"
    );
    let (w, h) = (320, 240);
    let mut plate = Mask::new(w, h)?;
    plate.fill_disk(PixelPoint::new(160.0, 120.0), 80.0);
    let mut cup = Mask::new(w, h)?;
    cup.fill_disk(PixelPoint::new(160.0, 120.0), 40.0);
    let mut cube = Mask::new(w, h)?;
    cube.fill_box(PixelBox::new(150, 110, 170, 130));
    let cup = cup.difference(&cube)?;
    let plate = plate.difference(&cup)?.difference(&cube)?;
    let ids = [
        ObjectId::new("plate_1"),
        ObjectId::new("cup_1"),
        ObjectId::new("cube_1"),
    ];
    let view = ViewId::new("wrist");
    let scene = ViewScene {
        view: &view,
        objects: vec![
            SceneObject {
                id: &ids[0],
                class: "plate",
                mask: &plate,
            },
            SceneObject {
                id: &ids[1],
                class: "cup",
                mask: &cup,
            },
            SceneObject {
                id: &ids[2],
                class: "cube",
                mask: &cube,
            },
        ],
        gripper: None,
    };
    let relations = induce_relations(&[scene], false, &RelationConfig::default())?;
    for edge in &relations.edges {
        println!("{} {} {}", edge.src, edge.rel, edge.dst);
    }
    Ok(())
}
