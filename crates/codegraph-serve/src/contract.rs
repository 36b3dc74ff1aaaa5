//! The wire contracts of `codegraph serve`, defined once as serde types, each with a JSON
//! Schema in `schemas/` (validated against real output in the tests):
//! - [`SegmentationObject`]: one object of a `codegraph/segmentation` entry
//!   (`schemas/serve-segmentation.v1.schema.json` describes the whole entry);
//! - [`ServeEntry`]: the `codegraph` entry of every response
//!   (`schemas/serve-entry.v1.schema.json`);
//! - [`ServeLogLine`]: one line of `--log-dir`'s JSON-lines log
//!   (`schemas/serve-log.v1.schema.json`).
//!
//! Requests and responses are msgpack ([`Value`]); the non-array parts cross into serde through
//! [`to_json`] / [`from_json`], so a missing or mistyped field is an error that names it.

use crate::error::RequestError;
use codegraph_core::ObjectId;
use codegraph_policy::Value;
use serde::{Deserialize, Serialize};

/// One object of a view's `codegraph/segmentation` entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentationObject {
    /// Its instance id in `ids` (non-negative int).
    pub id: u32,
    /// Class label (non-empty).
    pub label: String,
    /// Colour attribute.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub color: Option<String>,
    /// Detector confidence in [0, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f32>,
    /// Appearance embedding (finite floats).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub embedding: Option<Vec<f32>>,
}

/// Milliseconds per stage of one request (`upstream` is added by the proxy).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServeTimings {
    /// Reading the segmentation into detections.
    pub perception: f64,
    /// Graph init or update.
    pub graph: f64,
    /// `policy(graph)`.
    pub planner: f64,
    /// Masking the images and the prompt.
    pub prompt: f64,
    /// The upstream VLA round trip.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upstream: Option<f64>,
}

/// The `codegraph` entry of each response.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServeEntry {
    /// The graph's step (0 at a new task).
    pub step: u64,
    /// The task's instruction (the robot's prompt).
    pub instruction: String,
    /// The planner's subtask (`done` when finished; the VLA then keeps the last one).
    pub subtask: String,
    /// Its relevant object ids.
    pub relevant: Vec<ObjectId>,
    /// The planner said done.
    pub done: bool,
    /// This request resumed a parked task.
    pub resumed: bool,
    /// Stage timings.
    pub timing_ms: ServeTimings,
}

/// One line of a `--log-dir` connection log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServeLogLine {
    /// The graph's step.
    pub step: u64,
    /// The instruction.
    pub instruction: String,
    /// The planner's subtask.
    pub subtask: String,
    /// Its relevant ids.
    pub relevant: Vec<ObjectId>,
    /// The planner said done.
    pub done: bool,
    /// Task memory after the step.
    pub task_memory: Vec<serde_json::Value>,
    /// Stage timings, microseconds.
    pub timing_us: LogTimings,
    /// The graph (`codegraph.graph/v1`).
    pub graph: serde_json::Value,
}

/// Stage timings of a log line, microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogTimings {
    /// Perception.
    pub perception: u64,
    /// Graph.
    pub graph: u64,
    /// Planner.
    pub planner: u64,
    /// Prompt.
    pub prompt: u64,
}

/// JSON of a msgpack value (numpy arrays become their values as a list, flattened; bytes a
/// list of ints; numpy scalars their value; non-finite floats `null`).
pub fn to_json(value: &Value) -> serde_json::Value {
    use serde_json::Value as J;
    match value {
        Value::Nil => J::Null,
        Value::Bool(b) => J::Bool(*b),
        Value::Int(i) => J::from(*i),
        Value::Float(f) => serde_json::Number::from_f64(*f).map_or(J::Null, J::Number),
        Value::Str(s) => J::String(s.clone()),
        Value::Bin(b) => J::Array(b.iter().map(|x| J::from(*x)).collect()),
        Value::Array(items) => J::Array(items.iter().map(to_json).collect()),
        Value::Map(entries) => J::Object(
            entries
                .iter()
                .map(|(k, v)| (k.clone(), to_json(v)))
                .collect(),
        ),
        Value::NdArray(a) => J::Array(
            a.to_f64()
                .into_iter()
                .map(|x| serde_json::Number::from_f64(x).map_or(J::Null, J::Number))
                .collect(),
        ),
        Value::Scalar(_, v) => to_json(v),
    }
}

/// A msgpack value of JSON (integers stay ints, other numbers floats).
pub fn from_json(json: &serde_json::Value) -> Value {
    use serde_json::Value as J;
    match json {
        J::Null => Value::Nil,
        J::Bool(b) => Value::Bool(*b),
        J::Number(n) => n
            .as_i64()
            .map_or_else(|| Value::Float(n.as_f64().unwrap_or(f64::NAN)), Value::Int),
        J::String(s) => Value::Str(s.clone()),
        J::Array(items) => Value::Array(items.iter().map(from_json).collect()),
        J::Object(map) => Value::Map(map.iter().map(|(k, v)| (k.clone(), from_json(v))).collect()),
    }
}

/// Decodes a contract type from a msgpack value; the error names `key` and the field.
pub fn decode<T: serde::de::DeserializeOwned>(key: &str, value: &Value) -> Result<T, RequestError> {
    serde_json::from_value(to_json(value)).map_err(|e| RequestError::Invalid {
        key: key.to_owned(),
        reason: e.to_string(),
    })
}

/// Encodes a contract type as a msgpack value (always a map for the structs above).
pub fn encode<T: Serialize>(value: &T) -> Value {
    serde_json::to_value(value).map_or(Value::Nil, |j| from_json(&j))
}

impl ServeEntry {
    /// Reads the `codegraph` entry of a response.
    pub fn from_response(response: &Value) -> Result<Self, RequestError> {
        let entry = response
            .get(crate::ENTRY_KEY)
            .ok_or_else(|| RequestError::Missing {
                key: crate::ENTRY_KEY.into(),
                hint: "the response is not from a codegraph serve".into(),
            })?;
        decode(crate::ENTRY_KEY, entry)
    }
}
