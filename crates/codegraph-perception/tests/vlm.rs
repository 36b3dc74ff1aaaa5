#![allow(clippy::unwrap_used)]
//! Set-of-Mark relevance against a local OpenAI-compatible stub: good, malformed, unknown ids,
//! slow answers, and the cache.

use codegraph_core::{Detection, ImageRef, Mask, RelevanceFilter, ViewDetections, ViewId};
use codegraph_llm::{Endpoint, HttpChat};
use codegraph_perception::{apply_selection, mark_ids, MarkedView, VlmRelevance};
use codegraph_test_support::{FakeChat, Reply, TempDir};

fn client(chat: &FakeChat, timeout_secs: u64, retries: u32) -> HttpChat {
    HttpChat::new(Endpoint {
        base_url: chat.url.clone(),
        model: "vlm".into(),
        api_key: None,
        timeout_secs,
        max_retries: retries,
        backoff_ms: 1,
    })
}

/// Two views of a black cup, a blue cup and a plate.
fn scene() -> (Vec<ViewDetections>, Vec<MarkedView>) {
    let rgb = vec![90u8; 64 * 48 * 3];
    let image = ImageRef::new(64, 48, &rgb).unwrap();
    let object = |x0: u32, label: &str, colour: &str| {
        let mut d = Detection::new(
            label,
            Mask::from_fn(64, 48, |x, y| {
                (x0..x0 + 12).contains(&x) && (10..30).contains(&y)
            })
            .unwrap(),
        );
        d.attributes.insert("color".into(), colour.into());
        d
    };
    let views: Vec<ViewDetections> = ["front", "wrist"]
        .into_iter()
        .map(|name| ViewDetections {
            view: ViewId::new(name),
            detections: vec![
                object(2, "cup", "black"),
                object(20, "cup", "blue"),
                object(40, "plate", "white"),
            ],
            gripper: None,
            geometry: codegraph_core::ViewGeometry::default(),
        })
        .collect();
    let ids = mark_ids(&views);
    let marked = views
        .iter()
        .zip(&ids)
        .map(|(v, ids)| MarkedView::draw(v, ids, image).unwrap())
        .collect();
    (views, marked)
}

const GOOD: &str = r#"{"relevant": [
  {"id": 1, "name": "black cup", "attributes": {"color": "black"}},
  {"id": 3, "name": "plate", "attributes": {"color": "white"}},
  {"id": 4, "name": "black cup", "attributes": {"color": "black"}}]}"#;

#[test]
fn a_good_answer_selects_the_marked_objects_and_the_request_is_openai_shaped() {
    let chat = FakeChat::answering(GOOD);
    let (mut views, marked) = scene();
    let http = client(&chat, 5, 0);
    let picked = VlmRelevance::new(&http, None)
        .select("put the black cup on the plate", &marked)
        .unwrap();
    assert_eq!(picked.iter().map(|o| o.id).collect::<Vec<_>>(), [1, 3, 4]);
    let body: serde_json::Value = serde_json::from_str(&chat.requests()[0]).unwrap();
    assert_eq!(body["response_format"]["type"], "json_schema");
    let content = body["messages"][1]["content"].as_array().unwrap();
    let images: Vec<&str> = content
        .iter()
        .filter(|p| p["type"] == "image_url")
        .map(|p| p["image_url"]["url"].as_str().unwrap())
        .collect();
    assert_eq!(images.len(), 2);
    assert!(images
        .iter()
        .all(|u| u.starts_with("data:image/png;base64,iVBOR")));
    assert!(content[0]["text"]
        .as_str()
        .unwrap()
        .contains("black cup on the plate"));
    let ids = mark_ids(&views);
    let rule = apply_selection(&mut views, &ids, &picked);
    assert_eq!(
        views[0].detections.len(),
        2,
        "black cup and plate of the front view"
    );
    assert_eq!(views[1].detections.len(), 1, "the wrist view's black cup");
    let mut blue = Detection::new("cup", views[0].detections[0].mask.clone());
    blue.attributes.insert("color".into(), "blue".into());
    assert!(rule.is_relevant(&views[0].detections[0]) && !rule.is_relevant(&blue));
}

#[test]
fn a_malformed_answer_gets_one_repair_round() {
    let chat = FakeChat::start(vec![
        Reply::completion("Sure! The black cup is mark 1."),
        Reply::completion(GOOD),
    ]);
    let (_, marked) = scene();
    let http = client(&chat, 5, 0);
    let picked = VlmRelevance::new(&http, None).select("put the black cup on the plate", &marked);
    assert_eq!(picked.map(|p| p.len()).ok(), Some(3));
    assert_eq!(chat.calls(), 2);
    let repair: serde_json::Value = serde_json::from_str(&chat.requests()[1]).unwrap();
    let last = repair["messages"].as_array().unwrap().last().unwrap()["content"]
        .as_str()
        .unwrap()
        .to_owned();
    assert!(last.contains("invalid") && last.contains("JSON"), "{last}");
}

#[test]
fn unknown_ids_twice_are_a_clear_error() {
    let chat =
        FakeChat::answering(r#"{"relevant": [{"id": 42, "name": "cup", "attributes": {}}]}"#);
    let (_, marked) = scene();
    let http = client(&chat, 5, 0);
    let e = VlmRelevance::new(&http, None)
        .select("put the black cup on the plate", &marked)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("id 42 is not a mark") && e.contains("after one repair round"),
        "{e}"
    );
    assert_eq!(chat.calls(), 2);
}

#[test]
fn a_slow_endpoint_times_out_with_the_url_in_the_error() {
    let chat = FakeChat::start(vec![Reply::completion(GOOD).delayed(3_000)]);
    let (_, marked) = scene();
    let http = client(&chat, 1, 1);
    let e = VlmRelevance::new(&http, None)
        .select("put the black cup on the plate", &marked)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("gave up after 1 retries") && e.contains("127.0.0.1"),
        "{e}"
    );
}

#[test]
fn answers_are_cached_by_images_and_instruction() {
    let chat = FakeChat::answering(GOOD);
    let dir = TempDir::new("som-cache");
    let (_, marked) = scene();
    let http = client(&chat, 5, 0);
    let vlm = VlmRelevance::new(&http, Some(dir.path().to_owned()));
    let a = vlm
        .select("put the black cup on the plate", &marked)
        .unwrap();
    let b = vlm
        .select("put the black cup on the plate", &marked)
        .unwrap();
    assert_eq!((a, chat.calls()), (b, 1));
    vlm.select("put the blue cup on the plate", &marked)
        .unwrap();
    assert_eq!(chat.calls(), 2, "another instruction asks again");
}
