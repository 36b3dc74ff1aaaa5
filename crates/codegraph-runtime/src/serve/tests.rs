//! The serve transform on simulator requests, without a network.

use super::*;
use crate::episode::reference_planner;
use crate::openpi::{add_ground_truth_segmentation, sim_request};
use codegraph_policy::NdArray;
use codegraph_sim::{Sim, SimConfig, TaskKind};

fn request(task: TaskKind) -> Value {
    let sim = Sim::new(task, 1, SimConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let obs = sim.observe();
    let (w, h) = (obs.shoulder.width, obs.shoulder.height);
    let mut r = sim_request(
        [&obs.shoulder.rgb, &obs.wrist.rgb],
        w,
        h,
        &obs.proprio,
        task.instruction(),
    );
    add_ground_truth_segmentation(&mut r, &sim, [&obs.shoulder, &obs.wrist]);
    r
}

fn transform() -> CodeGraphTransform {
    let (name, source) = reference_planner(TaskKind::PickPlaceTwice);
    CodeGraphServe::new(ServeConfig::new(
        PlannerSource::File(name.into(), source.into()),
        None,
    ))
    .transform()
}

fn error(t: &mut CodeGraphTransform, mut r: Value) -> String {
    match t.rewrite(&mut r) {
        Ok(_) => panic!("accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn view_keys_parse() {
    assert_eq!(ViewKeys::parse("libero").ok(), Some(ViewKeys::libero()));
    assert_eq!(ViewKeys::parse("droid").ok(), Some(ViewKeys::droid()));
    let custom = ViewKeys::parse("top=cam/top, hand=cam/hand").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        custom.views[1],
        (ViewId::new("hand"), "cam/hand".to_owned())
    );
    assert!(ViewKeys::parse("top").is_err() && ViewKeys::parse("=x").is_err());
}

#[test]
fn rewrites_prompt_and_steps_the_graph_and_a_new_prompt_starts_over() {
    let mut t = transform();
    for step in 0..2 {
        let mut r = request(TaskKind::PickPlaceTwice);
        let entry = t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(entry.get("step"), Some(&Value::Int(step)));
        assert_eq!(
            r.get("prompt").and_then(Value::as_str),
            Some("pick up the red cube")
        );
        assert!(r.get(SEGMENTATION_KEY).is_none() && r.get(GRIPPER_KEY).is_none());
    }
    let mut r = request(TaskKind::PickPlaceTwice);
    r.insert(
        "prompt",
        Value::Str("pick up the red cube, place it on the other plate, then put it back".into()),
    );
    let entry = t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        entry.get("step"),
        Some(&Value::Int(0)),
        "a new instruction is a new task"
    );
}

#[test]
fn droid_keys_are_detected() {
    let mut r = request(TaskKind::PickPlaceTwice);
    for (from, to) in [
        ("observation/image", "observation/exterior_image_1_left"),
        ("observation/wrist_image", "observation/wrist_image_left"),
    ] {
        let image = r.remove(from).unwrap_or(Value::Nil);
        r.insert(to, image);
        if let Some(seg) = r.get_mut(SEGMENTATION_KEY) {
            let entry = seg.remove(from).unwrap_or(Value::Nil);
            seg.insert(to, entry);
        }
    }
    let mut t = transform();
    assert!(t.rewrite(&mut r).is_ok());
    assert_eq!(t.keys, Some(ViewKeys::droid()));
}

#[test]
fn bad_requests_say_what_is_wrong() {
    let mut t = transform();
    let mut r = request(TaskKind::PickPlaceTwice);
    r.remove("prompt");
    assert!(error(&mut t, r).contains("no `prompt`"));
    let mut r = request(TaskKind::PickPlaceTwice);
    r.remove("observation/image");
    r.remove("observation/wrist_image");
    assert!(error(&mut transform(), r).contains("neither LIBERO"));
    let mut r = request(TaskKind::PickPlaceTwice);
    r.insert(GRIPPER_KEY, Value::Int(1));
    assert!(error(&mut t, r).contains("must be a bool"));
    let mut r = request(TaskKind::PickPlaceTwice);
    if let Some(seg) = r
        .get_mut(SEGMENTATION_KEY)
        .and_then(|s| s.get_mut("observation/image"))
    {
        seg.insert(
            "ids",
            Value::NdArray(NdArray::from_u8(vec![2, 2], vec![0; 4])),
        );
    }
    assert!(error(&mut t, r).contains("but the image is (240, 320)"));
    let mut r = request(TaskKind::PickPlaceTwice);
    if let Some(seg) = r.get_mut(SEGMENTATION_KEY) {
        seg.remove("observation/wrist_image");
    }
    assert!(error(&mut t, r).contains("no entry for `observation/wrist_image`"));
    let mut r = request(TaskKind::PickPlaceTwice);
    if let Some(seg) = r
        .get_mut(SEGMENTATION_KEY)
        .and_then(|s| s.get_mut("observation/image"))
    {
        seg.insert(
            "objects",
            Value::Array(vec![Value::Map(vec![("id".into(), Value::Int(10))])]),
        );
    }
    assert!(error(&mut t, r).contains("has no `label`"));
}
