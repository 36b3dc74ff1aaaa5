//! The `vlm-loop` baseline against a local OpenAI-compatible stub: what it sends, what it
//! accepts, and how a broken VLM ends an episode.

#![allow(clippy::unwrap_used)]

use codegraph_eval::{run_episode, EpisodeConfig, Method, VlmLoopSpec, VLM_LOOP_SCHEMA_NAME};
use codegraph_sim::TaskKind;
use codegraph_test_support::{FakeChat, Reply};

fn config(chat: &FakeChat) -> EpisodeConfig {
    let mut c = EpisodeConfig::new(TaskKind::PickPlaceTwice, 0, Method::VlmLoop);
    c.vlm = Some(VlmLoopSpec {
        base_url: chat.url.clone(),
        model: "stub-vlm".into(),
    });
    c.max_steps = 6;
    c
}

#[test]
fn the_vlm_gets_marked_views_and_its_answers_drive_the_loop() {
    let pick = r#"{"subtask": "pick up the red cube", "relevant": [1], "done": false}"#;
    let chat = FakeChat::start(vec![
        Reply::completion(pick),
        Reply::completion(pick),
        Reply::completion(r#"{"subtask": "done", "relevant": [], "done": true}"#),
    ]);
    let r = run_episode(&config(&chat), None, None).unwrap();
    let subtasks: Vec<&str> = r.records.iter().map(|s| s.subtask.as_str()).collect();
    assert_eq!(
        subtasks,
        ["pick up the red cube", "pick up the red cube", "done"]
    );
    assert_eq!(r.failure.as_deref(), Some("done_but_failed"));
    assert_eq!(r.records[0].relevant[0].as_str(), "cube_1");
    assert!(r.records.iter().all(|s| s.timings.planner_us > 0));
    let requests = chat.requests();
    assert_eq!(requests.len(), 3);
    let body: serde_json::Value = serde_json::from_str(&requests[1]).unwrap();
    assert_eq!(body["model"], "stub-vlm");
    assert_eq!(
        body["response_format"]["json_schema"]["name"],
        VLM_LOOP_SCHEMA_NAME
    );
    let text = requests[1].as_str();
    assert!(
        text.contains(TaskKind::PickPlaceTwice.instruction()),
        "{text:.300}"
    );
    assert!(text.contains("1: red cube"), "{text:.300}");
    assert!(text.contains("Subtasks you gave so far: pick up the red cube"));
    assert_eq!(
        text.matches("data:image/png;base64,").count(),
        2,
        "both views, marked"
    );
}

#[test]
fn a_vlm_that_keeps_answering_nonsense_ends_the_episode_with_the_cause() {
    let chat = FakeChat::start(vec![
        Reply::completion("the cube, I think"),
        Reply::completion(
            r#"{"subtask": "pick up the red cube", "relevant": [42], "done": false}"#,
        ),
    ]);
    let r = run_episode(&config(&chat), None, None).unwrap();
    let cause = r.failure.unwrap();
    assert!(
        cause.starts_with("vlm_error") && cause.contains("object 42"),
        "{cause}"
    );
    assert_eq!(chat.calls(), 2, "one repair round, no more");
    // One bad answer is repaired.
    let chat = FakeChat::start(vec![
        Reply::completion("not json"),
        Reply::completion(r#"{"subtask": "done", "relevant": [], "done": true}"#),
    ]);
    let r = run_episode(&config(&chat), None, None).unwrap();
    assert_eq!(r.records.len(), 1);
    assert!(r.records[0].done);
}

#[test]
fn vlm_loop_without_an_endpoint_is_a_clear_error() {
    let mut c = EpisodeConfig::new(TaskKind::PickPlaceTwice, 0, Method::VlmLoop);
    c.vlm = None;
    let e = run_episode(&c, None, None).err().unwrap().to_string();
    assert!(e.contains("--base-url"), "{e}");
}
