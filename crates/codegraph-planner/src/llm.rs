//! A minimal OpenAI-compatible chat-completions client (`POST {base_url}/chat/completions`), so
//! OpenAI, vLLM, Ollama, llama.cpp server and LiteLLM all work: timeouts, retries with
//! exponential backoff on 429 and 5xx, and clear errors for everything else.

use crate::error::{PlannerError, Result};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// Environment variable holding the API key.
pub const API_KEY_ENV: &str = "OPENAI_API_KEY";
/// Environment variable holding the endpoint's base URL (e.g. `http://localhost:8000/v1`).
pub const BASE_URL_ENV: &str = "OPENAI_BASE_URL";

/// One chat message.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Message {
    /// `system`, `user` or `assistant`.
    pub role: String,
    /// Its text.
    pub content: String,
}

impl Message {
    /// A message.
    pub fn new(role: &str, content: impl Into<String>) -> Self {
        Self {
            role: role.to_owned(),
            content: content.into(),
        }
    }
}

/// Anything that answers a chat (the HTTP client, or a scripted stand-in).
pub trait Chat {
    /// The model's reply to `messages`.
    fn complete(&self, messages: &[Message]) -> Result<String>;
    /// The model name (part of the synthesis cache key).
    fn model(&self) -> &str;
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
        let base_url = base_url.or_else(|| std::env::var(BASE_URL_ENV).ok()).filter(|u| !u.trim().is_empty()).ok_or_else(|| {
            PlannerError::Llm {
                reason: format!("no LLM endpoint configured: pass --base-url URL (an OpenAI-compatible API, e.g. http://localhost:8000/v1) or set {BASE_URL_ENV}"),
            }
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
            return Err(PlannerError::Llm {
                reason: format!("{url} answered {status}: {}", snippet(&text)),
            });
        }
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| PlannerError::Llm {
                reason: format!("malformed response (not JSON: {e}): {}", snippet(&text)),
            })?;
        let content = value
            .pointer("/choices/0/message/content")
            .and_then(serde_json::Value::as_str)
            .ok_or_else(|| PlannerError::Llm {
                reason: format!(
                    "malformed response (no choices[0].message.content): {}",
                    snippet(&text)
                ),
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
    fn complete(&self, messages: &[Message]) -> Result<String> {
        let body = serde_json::json!({"model": self.endpoint.model, "messages": messages});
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
        Err(PlannerError::Llm {
            reason: format!(
                "gave up after {} retries: {last}",
                self.endpoint.max_retries
            ),
        })
    }

    fn model(&self) -> &str {
        &self.endpoint.model
    }
}
