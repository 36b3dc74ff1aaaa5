//! The serve transform (`codegraph-serve`) on simulator requests, without a network. It lives
//! here because `codegraph-serve` does not depend on the simulator, not even for its tests.

use codegraph_core::ViewId;
use codegraph_policy::{NdArray, Value};
use codegraph_serve::{
    CodeGraphServe, PlannerSource, ServeConfig, ViewKeys, GRIPPER_KEY, SEGMENTATION_KEY,
};
use codegraph_sim::TaskKind;
use codegraph_test_support::{FakeChat, TempDir};

mod common;

use common::{error, reference_planner, request, shoulder_segmentation, transform};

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
        assert_eq!(entry.step, step);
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
    assert_eq!(entry.step, 0, "a new instruction is a new task");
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
    assert_eq!(t.keys(), Some(&ViewKeys::droid()));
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
    if let Some(seg) = shoulder_segmentation(&mut r) {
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
    assert!(error(&mut t, r).contains("no `codegraph/segmentation.observation/wrist_image`"));
    let mut r = request(TaskKind::PickPlaceTwice);
    if let Some(seg) = shoulder_segmentation(&mut r) {
        seg.insert(
            "objects",
            Value::Array(vec![Value::Map(vec![("id".into(), Value::Int(10))])]),
        );
    }
    let e = error(&mut t, r);
    assert!(
        e.contains("missing field `label`") && e.contains("observation/image.objects"),
        "{e}"
    );
    // An empty image is refused, not a panic in the masking.
    let mut r = request(TaskKind::PickPlaceTwice);
    r.insert(
        "observation/image",
        Value::NdArray(NdArray::from_u8(vec![0, 0, 3], Vec::new())),
    );
    assert!(error(&mut t, r).contains("uint8 (H, W, 3)"));
}

#[test]
fn without_a_planner_file_one_is_synthesized_at_the_first_request_and_shared() {
    let chat = FakeChat::answering(common::MOVE_ONCE);
    let endpoint = common::fake_endpoint(&chat.url);
    let serve = CodeGraphServe::new(ServeConfig::new(
        PlannerSource::Synthesize {
            endpoint,
            cache_dir: None,
        },
        None,
    ));
    for _connection in 0..2 {
        let mut t = serve.transform();
        let mut r = request(TaskKind::PickPlaceTwice);
        r.insert(
            "prompt",
            Value::Str("put the red cube on the other plate".into()),
        );
        let entry = t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(entry.subtask, "pick up the red cube");
    }
    assert_eq!(chat.calls(), 1, "synthesized once, then shared");
}

#[test]
fn the_log_has_a_line_per_request_and_pictures_when_the_subtask_changes() {
    let tmp = TempDir::new("serve-log");
    let dir = tmp.path().to_owned();
    let (name, source) = reference_planner(TaskKind::PickPlaceTwice);
    let mut config = ServeConfig::new(PlannerSource::File(name.into(), source.into()), None);
    config.log_dir = Some(dir.clone());
    let mut t = CodeGraphServe::new(config).transform();
    for _ in 0..2 {
        let mut r = request(TaskKind::PickPlaceTwice);
        t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
    }
    let text = std::fs::read_to_string(dir.join("connection-0000.jsonl"))
        .unwrap_or_else(|e| panic!("{e}"));
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}")))
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[1]["step"], 1);
    assert_eq!(lines[0]["subtask"], "pick up the red cube");
    assert_eq!(lines[0]["graph"]["schema"], "codegraph.graph/v1");
    let mut pictures: Vec<String> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| {
            std::path::Path::new(n)
                .extension()
                .is_some_and(|x| x == "png")
        })
        .collect();
    pictures.sort();
    assert_eq!(
        pictures,
        [
            "connection-0000-step-0000-shoulder.png",
            "connection-0000-step-0000-wrist.png"
        ],
        "one picture per view, only when the subtask changes"
    );
    let png = std::fs::read(dir.join(&pictures[0])).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn only_listed_ids_are_segmented_and_their_number_is_bounded() {
    // Every background pixel gets its own unlisted id: no mask is made for them.
    let mut r = request(TaskKind::PickPlaceTwice);
    if let Some(Value::NdArray(ids)) = shoulder_segmentation(&mut r).and_then(|v| v.get_mut("ids"))
    {
        ids.modify(|data| {
            for (i, px) in data.chunks_exact_mut(4).enumerate() {
                if px == [0, 0, 0, 0] || px == [1, 0, 0, 0] {
                    px.copy_from_slice(&(5000 + i as i32).to_le_bytes());
                }
            }
        });
    }
    let entry = transform()
        .rewrite(&mut r)
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(entry.subtask, "pick up the red cube");
    let mut r = request(TaskKind::PickPlaceTwice);
    let many: Vec<Value> = (0..300)
        .map(|i| {
            Value::Map(vec![
                ("id".into(), Value::Int(1000 + i)),
                ("label".into(), Value::Str("cube".into())),
            ])
        })
        .collect();
    if let Some(seg) = shoulder_segmentation(&mut r) {
        seg.insert("objects", Value::Array(many));
    }
    assert!(error(&mut transform(), r).contains("at most 256"));
}

#[test]
fn the_wire_contracts_validate_against_their_schemas() {
    use codegraph_serve::{to_json, ServeLogLine};
    use codegraph_test_support::{schema, schema_errors};
    // The segmentation a robot sends, for each image.
    let r = request(TaskKind::SwapCupsBlueFirst);
    let seg = schema("serve-segmentation.v1.schema.json");
    let Some(Value::Map(per_image)) = r.get(SEGMENTATION_KEY) else {
        panic!("no segmentation")
    };
    for (key, entry) in per_image {
        let errors = schema_errors(&seg, &to_json(entry));
        assert!(errors.is_empty(), "{key}: {errors:?}");
    }
    let bad = serde_json::json!({"ids": [0, 1], "objects": [{"id": 1}]});
    assert!(!schema_errors(&seg, &bad).is_empty(), "a label is required");
    // The response entry and the log line, as written.
    let tmp = TempDir::new("serve-schema");
    let (name, source) = reference_planner(TaskKind::SwapCupsBlueFirst);
    let mut config = ServeConfig::new(PlannerSource::File(name.into(), source.into()), None);
    config.log_dir = Some(tmp.path().to_owned());
    let mut t = CodeGraphServe::new(config).transform();
    let entry_schema = schema("serve-entry.v1.schema.json");
    for _ in 0..2 {
        let mut r = request(TaskKind::SwapCupsBlueFirst);
        let entry = t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
        let json = serde_json::to_value(&entry).unwrap_or_else(|e| panic!("{e}"));
        let errors = schema_errors(&entry_schema, &json);
        assert!(errors.is_empty(), "{errors:?}");
    }
    let log_schema = schema("serve-log.v1.schema.json");
    let text = std::fs::read_to_string(tmp.join("connection-0000.jsonl")).unwrap_or_default();
    assert_eq!(text.lines().count(), 2);
    for line in text.lines() {
        let value: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}"));
        let errors = schema_errors(&log_schema, &value);
        assert!(errors.is_empty(), "{errors:?}");
        serde_json::from_str::<ServeLogLine>(line).unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn one_server_serves_each_instruction_with_its_own_planner() {
    let serve = CodeGraphServe::new(ServeConfig::new(codegraph_eval::reference_planners(), None));
    for (task, first) in [
        (TaskKind::PickPlaceTwice, "pick up the red cube"),
        (TaskKind::SwapCupsBlueFirst, "pick up the blue cup"),
    ] {
        let mut r = request(task);
        let entry = serve
            .transform()
            .rewrite(&mut r)
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(entry.subtask, first);
    }
    let mut r = request(TaskKind::PickPlaceTwice);
    r.insert("prompt", Value::Str("juggle the cups".into()));
    let e = error(&mut serve.transform(), r);
    assert!(
        e.contains("no planner for the instruction \"juggle the cups\""),
        "{e}"
    );
}

#[test]
fn nan_ids_and_embeddings_are_refused_with_the_field_named() {
    let mut r = request(TaskKind::PickPlaceTwice);
    if let Some(seg) = shoulder_segmentation(&mut r) {
        seg.insert(
            "robot",
            Value::NdArray(NdArray::from_f64(vec![2], &[100.0, f64::NAN])),
        );
    }
    let e = error(&mut transform(), r);
    assert!(e.contains("observation/image.robot"), "{e}");
    let mut r = request(TaskKind::PickPlaceTwice);
    if let Some(seg) = shoulder_segmentation(&mut r) {
        seg.insert(
            "objects",
            Value::Array(vec![Value::Map(vec![
                ("id".into(), Value::Int(10)),
                ("label".into(), Value::Str("plate".into())),
                (
                    "embedding".into(),
                    Value::Array(vec![Value::Float(f64::NAN)]),
                ),
            ])]),
        );
    }
    let e = error(&mut transform(), r);
    assert!(e.contains("observation/image.objects"), "{e}");
    let mut r = request(TaskKind::PickPlaceTwice);
    if let Some(seg) = shoulder_segmentation(&mut r) {
        seg.insert(
            "objects",
            Value::Array(vec![Value::Map(vec![
                ("id".into(), Value::Int(10)),
                ("label".into(), Value::Str(String::new())),
            ])]),
        );
    }
    assert!(error(&mut transform(), r).contains("empty label"));
}

#[test]
fn a_negative_instance_id_is_refused_with_its_pixel() {
    let mut r = request(TaskKind::PickPlaceTwice);
    if let Some(Value::NdArray(ids)) = shoulder_segmentation(&mut r).and_then(|v| v.get_mut("ids"))
    {
        ids.modify(|data| data[40..44].copy_from_slice(&(-5i32).to_le_bytes()));
    }
    let e = error(&mut transform(), r);
    assert!(e.contains("instance id -5 at pixel 10"), "{e}");
    assert!(
        e.contains("codegraph/segmentation.observation/image.ids"),
        "{e}"
    );
}

#[test]
fn depth_and_cameras_in_the_request_decide_relations_in_3d_and_are_stripped() {
    // A robot with calibrated RGB-D cameras sends codegraph/depth and codegraph/cameras; serve
    // reads them (the graph's cup-on-plate edges come out as with masks alone) and never
    // forwards them. Garbage in either is a request error naming the key.
    use codegraph_eval::{ground_truth_request_with, GeometryInput};
    use codegraph_serve::{CAMERAS_KEY, DEPTH_KEY};
    let task = TaskKind::SwapCupsBlackFirst;
    let sim = codegraph_sim::Sim::new(task, 1, codegraph_sim::SimConfig::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let (name, source) = common::reference_planner(task);
    let serve = CodeGraphServe::new(ServeConfig::new(
        PlannerSource::File(name.into(), source.into()),
        None,
    ));
    let edges = |geometry| {
        let mut t = serve.transform();
        let mut r = ground_truth_request_with(&sim, task.instruction(), geometry);
        t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
        assert!(r.get(DEPTH_KEY).is_none() && r.get(CAMERAS_KEY).is_none());
        let g = t.graph().unwrap_or_else(|| panic!("no graph"));
        let mut e: Vec<String> = g
            .edges()
            .iter()
            .filter(|e| e.rel != codegraph_core::Relation::Near)
            .map(|e| format!("{} {} {}", e.src, e.rel, e.dst))
            .collect();
        e.sort();
        e
    };
    let masks = edges(GeometryInput::None);
    assert_eq!(masks.len(), 2, "{masks:?}");
    assert_eq!(edges(GeometryInput::Cameras), masks);
    assert_eq!(edges(GeometryInput::Depth), masks);

    let mut t = serve.transform();
    let mut r = ground_truth_request_with(&sim, task.instruction(), GeometryInput::Depth);
    r.remove(CAMERAS_KEY);
    let e = common::error(&mut t, r);
    assert!(
        e.contains("codegraph/depth.observation/image") && e.contains("camera"),
        "{e}"
    );
    let mut r = ground_truth_request_with(&sim, task.instruction(), GeometryInput::Cameras);
    if let Some(codegraph_policy::Value::Map(entries)) = r.get_mut(CAMERAS_KEY) {
        entries[0].0 = "observation/imgae".into();
    }
    let e = common::error(&mut serve.transform(), r);
    assert!(
        e.contains("codegraph/cameras.observation/imgae") && e.contains("observation/image"),
        "{e}"
    );
    let mut r = ground_truth_request_with(&sim, task.instruction(), GeometryInput::Depth);
    r.insert(DEPTH_KEY, codegraph_policy::Value::Int(3));
    let e = common::error(&mut serve.transform(), r);
    assert!(e.contains("codegraph/depth") && e.contains("dict"), "{e}");
}

/// A segmenter that records the views it segments (finding nothing) and the crops it embeds.
struct Recording {
    views: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
    embedded: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl codegraph_perception::Segmenter for Recording {
    fn segment(
        &mut self,
        input: &codegraph_perception::SegmentInput<'_>,
    ) -> codegraph_perception::Result<codegraph_perception::Segmented> {
        if let Ok(mut views) = self.views.lock() {
            views.push(input.view.as_str().to_owned());
        }
        let (w, h) = (input.image.width(), input.image.height());
        Ok(codegraph_perception::Segmented {
            detections: codegraph_core::ViewDetections {
                view: input.view.clone(),
                detections: Vec::new(),
                gripper: None,
                geometry: codegraph_core::ViewGeometry::default(),
            },
            robot: codegraph_core::Mask::new(w, h)?,
        })
    }

    fn embed(
        &mut self,
        crops: &[(codegraph_core::ImageRef<'_>, &codegraph_core::Mask)],
    ) -> Option<codegraph_perception::Result<Vec<Vec<f32>>>> {
        self.embedded
            .fetch_add(crops.len(), std::sync::atomic::Ordering::SeqCst);
        Some(Ok(crops.iter().map(|_| vec![1.0; 8]).collect()))
    }
}

#[test]
fn serve_segments_only_the_views_the_robot_did_not_and_embeds_none_the_robot_segmented() {
    let views = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let embedded = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let (name, source) = reference_planner(TaskKind::PickPlaceTwice);
    let mut config = ServeConfig::new(PlannerSource::File(name.into(), source.into()), None);
    config.perception = std::sync::Arc::new(
        codegraph_serve::ServePerception::default().with_segmenter(Box::new(Recording {
            views: std::sync::Arc::clone(&views),
            embedded: std::sync::Arc::clone(&embedded),
        })),
    );
    let mut t = CodeGraphServe::new(config).transform();
    for step in 0..2 {
        // The robot segments its shoulder camera only; serve segments the wrist view.
        let mut r = request(TaskKind::PickPlaceTwice);
        let wrist = r
            .get_mut(SEGMENTATION_KEY)
            .and_then(|s| s.remove("observation/wrist_image"));
        assert!(
            wrist.is_some(),
            "the simulator's request segments the wrist view"
        );
        let entry = t.rewrite(&mut r).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(entry.step, step);
        assert_eq!(entry.subtask, "pick up the red cube");
    }
    let seen = views.lock().map(|v| v.clone()).unwrap_or_default();
    assert_eq!(seen, ["wrist", "wrist"], "the shoulder view came segmented");
    // The wrist view found nothing, and the shoulder view's objects keep the robot's appearance.
    assert_eq!(embedded.load(std::sync::atomic::Ordering::SeqCst), 0);
}
