//! A minimal OpenAI-compatible chat-completions client (`POST {base_url}/chat/completions`), so
//! OpenAI, vLLM, Ollama, llama.cpp server and LiteLLM all work: text and image messages (image
//! parts as base64 PNG data URLs), `response_format` JSON schemas, timeouts, retries with
//! exponential backoff on 429 and 5xx, and clear errors for everything else. Used by planner
//! synthesis and by perception's Set-of-Mark relevance.

use base64::Engine as _;
use serde::{Deserialize, Serialize};
use std::time::Duration;
use thiserror::Error;

/// Environment variable holding the API key.
pub const API_KEY_ENV: &str = "OPENAI_API_KEY";
/// Environment variable holding the endpoint's base URL (e.g. `http://localhost:8000/v1`).
pub const BASE_URL_ENV: &str = "OPENAI_BASE_URL";

/// What went wrong talking to the model.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum LlmError {
    /// No endpoint, a refused request, a malformed answer, or retries exhausted.
    #[error("{reason}")]
    Failed {
        /// What happened, with the URL and a snippet of the answer.
        reason: String,
    },
}

impl LlmError {
    fn new(reason: impl Into<String>) -> Self {
        Self::Failed {
            reason: reason.into(),
        }
    }

    /// The message.
    pub fn reason(&self) -> &str {
        match self {
            Self::Failed { reason } => reason,
        }
    }
}

/// Result alias of this crate.
pub type Result<T, E = LlmError> = std::result::Result<T, E>;

/// One part of a multimodal message.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Part {
    /// Text.
    Text {
        /// The text.
        text: String,
    },
    /// An image, as a URL (here always a `data:image/png;base64,...` URL).
    ImageUrl {
        /// `{ "url": ... }`.
        image_url: ImageUrl,
    },
}

/// An image reference of a message part.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImageUrl {
    /// The URL.
    pub url: String,
}

/// A message's content: plain text, or parts (text and images).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Content {
    /// Plain text.
    Text(String),
    /// Text and image parts, in order.
    Parts(Vec<Part>),
}

/// One chat message.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Message {
    /// `system`, `user` or `assistant`.
    pub role: String,
    /// Its content.
    pub content: Content,
}

impl Message {
    /// A text message.
    pub fn new(role: &str, content: impl Into<String>) -> Self {
        Self {
            role: role.to_owned(),
            content: Content::Text(content.into()),
        }
    }

    /// A message of parts.
    pub fn parts(role: &str, parts: Vec<Part>) -> Self {
        Self {
            role: role.to_owned(),
            content: Content::Parts(parts),
        }
    }

    /// The text of the message (parts' texts joined by newlines; images left out).
    pub fn text(&self) -> String {
        match &self.content {
            Content::Text(t) => t.clone(),
            Content::Parts(parts) => parts
                .iter()
                .filter_map(|p| match p {
                    Part::Text { text } => Some(text.as_str()),
                    Part::ImageUrl { .. } => None,
                })
                .collect::<Vec<_>>()
                .join("\n"),
        }
    }
}

impl Part {
    /// A text part.
    pub fn text(text: impl Into<String>) -> Self {
        Self::Text { text: text.into() }
    }

    /// A PNG image part, as a base64 data URL.
    pub fn png(png: &[u8]) -> Self {
        Self::ImageUrl {
            image_url: ImageUrl {
                url: format!(
                    "data:image/png;base64,{}",
                    base64::engine::general_purpose::STANDARD.encode(png)
                ),
            },
        }
    }
}

/// A structured-output request (`response_format: {type: json_schema, json_schema: ...}`).
#[derive(Clone, Debug, PartialEq)]
pub struct JsonSchemaFormat {
    /// Schema name.
    pub name: String,
    /// The JSON Schema of the answer.
    pub schema: serde_json::Value,
    /// Ask the server to enforce it strictly.
    pub strict: bool,
}

/// Anything that answers a chat (the HTTP client, or a scripted stand-in).
pub trait Chat {
    /// The model's reply to `messages`, optionally constrained to a JSON schema.
    fn complete_with(
        &self,
        messages: &[Message],
        format: Option<&JsonSchemaFormat>,
    ) -> Result<String>;
    /// The model's reply to `messages`.
    fn complete(&self, messages: &[Message]) -> Result<String> {
        self.complete_with(messages, None)
    }
    /// The model name (part of cache keys).
    fn model(&self) -> &str;
}

/// Why [`complete_checked`] got no usable answer.
#[derive(Debug, thiserror::Error)]
pub enum CheckedError {
    /// The endpoint failed (after its retries).
    #[error("{}", .0.reason())]
    Chat(LlmError),
    /// The second answer was still invalid: what was wrong with it.
    #[error("the answer is still invalid after one repair round: {0}")]
    Invalid(String),
}

/// Asks `chat` and checks the answer with `parse`; an invalid answer is shown back with what is
/// wrong with it, once (one repair round), and the second answer must pass. `transcript` ends
/// with whatever was exchanged.
pub fn complete_checked<T>(
    chat: &dyn Chat,
    transcript: &mut Vec<Message>,
    format: Option<&JsonSchemaFormat>,
    parse: impl Fn(&str) -> std::result::Result<T, String>,
) -> std::result::Result<T, CheckedError> {
    let reply = chat
        .complete_with(transcript, format)
        .map_err(CheckedError::Chat)?;
    match parse(&reply) {
        Ok(found) => Ok(found),
        Err(problem) => {
            transcript.push(Message::new("assistant", reply));
            transcript.push(Message::new(
                "user",
                format!(
                    "That answer is invalid: {problem}. Answer again with only the JSON object."
                ),
            ));
            let reply = chat
                .complete_with(transcript, format)
                .map_err(CheckedError::Chat)?;
            parse(&reply).map_err(CheckedError::Invalid)
        }
    }
}

/// Where and how to reach the model.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Endpoint {
    /// Base URL, e.g. `https://api.openai.com/v1`.
    pub base_url: String,
    /// Model name.
    pub model: String,
    /// Bearer token, if any.
    pub api_key: Option<String>,
    /// Per-request timeout.
    pub timeout_secs: u64,
    /// Retries after 429 / 5xx / transport errors.
    pub max_retries: u32,
    /// First backoff; doubles each retry.
    pub backoff_ms: u64,
}

impl Endpoint {
    /// From explicit values, falling back to `OPENAI_BASE_URL` and `OPENAI_API_KEY`.
    pub fn configure(base_url: Option<String>, model: Option<String>) -> Result<Self> {
        Self::configure_for("--base-url", base_url, model)
    }

    /// As [`Endpoint::configure`], naming `flag` in the error when no URL is configured.
    pub fn configure_for(
        flag: &str,
        base_url: Option<String>,
        model: Option<String>,
    ) -> Result<Self> {
        let base_url = base_url
            .or_else(|| std::env::var(BASE_URL_ENV).ok())
            .filter(|u| !u.trim().is_empty())
            .ok_or_else(|| {
                LlmError::new(format!(
                    "no LLM endpoint configured: pass {flag} URL (an OpenAI-compatible API, \
                     e.g. http://localhost:8000/v1) or set {BASE_URL_ENV}"
                ))
            })?;
        Ok(Self {
            base_url: base_url.trim_end_matches('/').to_owned(),
            model: model.unwrap_or_else(|| "gpt-5".to_owned()),
            api_key: std::env::var(API_KEY_ENV).ok().filter(|k| !k.is_empty()),
            timeout_secs: 120,
            max_retries: 4,
            backoff_ms: 500,
        })
    }
}

/// The HTTP client.
#[derive(Debug)]
pub struct HttpChat {
    endpoint: Endpoint,
    agent: ureq::Agent,
}

impl HttpChat {
    /// A client for `endpoint`.
    pub fn new(endpoint: Endpoint) -> Self {
        let config = ureq::Agent::config_builder()
            .timeout_global(Some(Duration::from_secs(endpoint.timeout_secs)))
            .http_status_as_error(false)
            .build();
        Self {
            agent: config.into(),
            endpoint,
        }
    }

    /// The endpoint.
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    fn once(&self, body: &serde_json::Value) -> Result<Attempt> {
        let url = format!("{}/chat/completions", self.endpoint.base_url);
        let mut request = self
            .agent
            .post(&url)
            .header("Content-Type", "application/json");
        if let Some(key) = &self.endpoint.api_key {
            request = request.header("Authorization", &format!("Bearer {key}"));
        }
        let mut response = match request.send_json(body) {
            Ok(r) => r,
            Err(e) => return Ok(Attempt::Retry(format!("{url}: {e}"))),
        };
        let status = response.status().as_u16();
        let text = response.body_mut().read_to_string().unwrap_or_default();
        if status == 429 || status >= 500 {
            return Ok(Attempt::Retry(format!(
                "{url} answered {status}: {}",
                snippet(&text)
            )));
        }
        if status != 200 {
            return Err(LlmError::new(format!(
                "{url} answered {status}: {}",
                snippet(&text)
            )));
        }
        let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            LlmError::new(format!(
                "malformed response (not JSON: {e}): {}",
                snippet(&text)
            ))
        })?;
        let content = value
            .pointer("/choices/0/message/content")
            .and_then(serde_json::Value::as_str)
            .ok_or_else(|| {
                LlmError::new(format!(
                    "malformed response (no choices[0].message.content): {}",
                    snippet(&text)
                ))
            })?;
        Ok(Attempt::Done(content.to_owned()))
    }
}

enum Attempt {
    Done(String),
    Retry(String),
}

fn snippet(text: &str) -> String {
    text.chars().take(300).collect()
}

impl Chat for HttpChat {
    fn complete_with(
        &self,
        messages: &[Message],
        format: Option<&JsonSchemaFormat>,
    ) -> Result<String> {
        let mut body = serde_json::json!({"model": self.endpoint.model, "messages": messages});
        if let Some(f) = format {
            body["response_format"] = serde_json::json!({
                "type": "json_schema",
                "json_schema": {"name": f.name, "schema": f.schema, "strict": f.strict},
            });
        }
        let mut last = String::new();
        for attempt in 0..=self.endpoint.max_retries {
            if attempt > 0 {
                std::thread::sleep(Duration::from_millis(
                    self.endpoint.backoff_ms << (attempt - 1).min(6),
                ));
            }
            match self.once(&body)? {
                Attempt::Done(text) => return Ok(text),
                Attempt::Retry(why) => last = why,
            }
        }
        Err(LlmError::new(format!(
            "gave up after {} retries: {last}",
            self.endpoint.max_retries
        )))
    }

    fn model(&self) -> &str {
        &self.endpoint.model
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_serialize_as_openai_expects() {
        let m = Message::new("user", "hi");
        assert_eq!(
            serde_json::to_value(&m).unwrap_or_default(),
            serde_json::json!({"role": "user", "content": "hi"})
        );
        let m = Message::parts("user", vec![Part::text("look"), Part::png(b"\x89PNG")]);
        assert_eq!(
            serde_json::to_value(&m).unwrap_or_default(),
            serde_json::json!({"role": "user", "content": [
                {"type": "text", "text": "look"},
                {"type": "image_url", "image_url": {"url": "data:image/png;base64,iVBORw=="}},
            ]})
        );
        assert_eq!(m.text(), "look");
    }

    #[test]
    fn a_json_schema_request_carries_response_format() {
        let chat = codegraph_test_support::FakeChat::answering("{}");
        let client = HttpChat::new(Endpoint {
            base_url: chat.url.clone(),
            model: "m".into(),
            api_key: None,
            timeout_secs: 5,
            max_retries: 0,
            backoff_ms: 1,
        });
        let format = JsonSchemaFormat {
            name: "answer".into(),
            schema: serde_json::json!({"type": "object"}),
            strict: true,
        };
        assert_eq!(
            client
                .complete_with(&[Message::new("user", "q")], Some(&format))
                .ok(),
            Some("{}".into())
        );
        let body: serde_json::Value = serde_json::from_str(&chat.requests()[0]).unwrap_or_default();
        assert_eq!(body["response_format"]["type"], "json_schema");
        assert_eq!(body["response_format"]["json_schema"]["name"], "answer");
    }
}
