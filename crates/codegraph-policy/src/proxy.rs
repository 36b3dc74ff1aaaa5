//! A policy server that sits in front of another one: each request is rewritten by a
//! [`Transform`] (CodeGraph: graph, planner, masking, subtask prompt), forwarded to the upstream
//! policy server, and its response returned with the transform's report added under one key.
//! Each client connection gets its own transform state and its own upstream connection.

use crate::client::{ClientConfig, PolicyClient, PolicyError};
use crate::codec::Value;
use crate::server::{Handler, HandlerError, Service};
use std::time::Instant;

/// Why the proxy could not forward a request.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ProxyError {
    /// No connection to the upstream.
    #[error("upstream policy server unavailable: {0}")]
    Unavailable(#[source] PolicyError),
    /// The upstream answered with an error (openpi's text frame).
    #[error("upstream policy server {url} failed:\n{traceback}")]
    Failed {
        /// The upstream.
        url: String,
        /// Its error text.
        traceback: String,
    },
    /// Another upstream failure (timeout, garbage).
    #[error("upstream policy server {url}: {source}")]
    Upstream {
        /// The upstream.
        url: String,
        /// The cause.
        source: PolicyError,
    },
    /// The upstream's response is not a dict.
    #[error("upstream policy server {url} answered a {kind}, not a dict")]
    NotADict {
        /// The upstream.
        url: String,
        /// What it sent.
        kind: &'static str,
    },
}

/// Rewrites requests before they are forwarded.
pub trait Transform: Send {
    /// Rewrites `request` in place; returns a str-keyed map to add to the response (no numpy
    /// arrays in it: openpi's `ActionChunkBroker` slices every array of a response per tick).
    fn request(&mut self, request: &mut Value) -> Result<Value, HandlerError>;
}

/// Makes one transform per client connection.
pub type TransformFactory = Box<dyn Fn() -> Box<dyn Transform> + Send + Sync>;

/// Where to forward and how.
pub struct Proxy {
    upstream: String,
    client: ClientConfig,
    entry_key: String,
    make: TransformFactory,
    /// The last `/readyz` probe: when it ran and what it found.
    last_probe: std::sync::Mutex<Option<(Instant, Result<(), String>)>>,
}

impl std::fmt::Debug for Proxy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Proxy")
            .field("upstream", &self.upstream)
            .field("entry_key", &self.entry_key)
            .finish_non_exhaustive()
    }
}

impl Proxy {
    /// Forwards to `upstream` (`ws://host:port`), adding each transform's report under
    /// `entry_key` of the response.
    pub fn new(
        upstream: impl Into<String>,
        client: ClientConfig,
        entry_key: impl Into<String>,
        make: TransformFactory,
    ) -> Self {
        Self {
            upstream: upstream.into(),
            client,
            entry_key: entry_key.into(),
            make,
            last_probe: std::sync::Mutex::new(None),
        }
    }
}

/// Longest a `/readyz` probe waits for the upstream.
const READY_PROBE: std::time::Duration = std::time::Duration::from_secs(2);

/// How long a `/readyz` answer is reused: however often it is probed, the upstream sees at
/// most one probe connection per this interval.
pub const READY_CACHE: std::time::Duration = std::time::Duration::from_secs(1);

impl Service for Proxy {
    /// Ready when the upstream answered a websocket handshake with its metadata within 2 s, at
    /// the last probe (one upstream connection, opened and closed, per [`READY_CACHE`]; probes
    /// in between, and concurrent ones, get its answer).
    fn ready(&self) -> Result<(), String> {
        let Ok(mut last) = self.last_probe.lock() else {
            return Err("readiness probe state poisoned".into());
        };
        if let Some((at, answer)) = &*last {
            if at.elapsed() < READY_CACHE {
                return answer.clone();
            }
        }
        let probe = ClientConfig {
            connect_attempts: 1,
            connect_timeout: READY_PROBE.min(self.client.connect_timeout),
            ..self.client.clone()
        };
        let answer = PolicyClient::connect(&self.upstream, probe)
            .map(drop)
            .map_err(|e| format!("upstream {}: {e}", self.upstream));
        *last = Some((Instant::now(), answer.clone()));
        answer
    }

    /// Connects upstream for the new client. When the upstream is down, the client still gets
    /// metadata (so openpi_client starts) and the first request reports the failure clearly.
    fn connect(&self) -> (Value, Box<dyn Handler>) {
        let upstream = PolicyClient::connect(&self.upstream, self.client.clone());
        let mut metadata = match &upstream {
            Ok(c) if matches!(c.metadata(), Value::Map(_)) => c.metadata().clone(),
            _ => Value::Map(Vec::new()),
        };
        metadata.insert(
            &self.entry_key,
            Value::Map(vec![
                ("proxy".into(), Value::Str("codegraph".into())),
                ("upstream".into(), Value::Str(self.upstream.clone())),
                ("upstream_connected".into(), Value::Bool(upstream.is_ok())),
            ]),
        );
        let handler = ProxyHandler {
            url: self.upstream.clone(),
            config: self.client.clone(),
            upstream: upstream.ok(),
            entry_key: self.entry_key.clone(),
            transform: (self.make)(),
        };
        (metadata, Box::new(handler))
    }
}

struct ProxyHandler {
    url: String,
    config: ClientConfig,
    upstream: Option<PolicyClient>,
    entry_key: String,
    transform: Box<dyn Transform>,
}

impl ProxyHandler {
    /// Forwards one request; after a lost connection, reconnects once and resends.
    fn forward(&mut self, request: &Value) -> Result<Value, ProxyError> {
        // The client streams the request into frames: its encoding never exists whole.
        let mut retried = false;
        loop {
            let client = match &mut self.upstream {
                Some(c) => c,
                None => self.upstream.insert(
                    PolicyClient::connect(&self.url, self.config.clone())
                        .map_err(ProxyError::Unavailable)?,
                ),
            };
            match client.infer(request) {
                Ok(response) => return Ok(response),
                Err(PolicyError::Disconnected(reason)) if !retried => {
                    tracing::warn!(upstream = %self.url, "upstream dropped ({reason}); reconnecting");
                    self.upstream = None;
                    retried = true;
                }
                Err(e) => {
                    self.upstream = None;
                    return Err(match e {
                        PolicyError::Server { traceback } => ProxyError::Failed {
                            url: self.url.clone(),
                            traceback,
                        },
                        other => ProxyError::Upstream {
                            url: self.url.clone(),
                            source: other,
                        },
                    });
                }
            }
        }
    }
}

impl Handler for ProxyHandler {
    fn infer(&mut self, mut request: Value) -> Result<Value, HandlerError> {
        let mut entry = self.transform.request(&mut request)?;
        let started = Instant::now();
        let mut response = self.forward(&request)?;
        drop(request);
        if !matches!(response, Value::Map(_)) {
            return Err(ProxyError::NotADict {
                url: self.url.clone(),
                kind: response.kind(),
            }
            .into());
        }
        let upstream_ms = started.elapsed().as_secs_f64() * 1e3;
        match entry.get_mut("timing_ms") {
            Some(timing) => timing.insert("upstream", Value::Float(upstream_ms)),
            None => entry.insert(
                "timing_ms",
                Value::Map(vec![("upstream".into(), Value::Float(upstream_ms))]),
            ),
        }
        response.insert(&self.entry_key, entry);
        Ok(response)
    }
}

/// A transform that changes nothing (a plain relay; useful for tests and latency baselines).
#[derive(Clone, Copy, Debug, Default)]
pub struct Passthrough;

impl Transform for Passthrough {
    fn request(&mut self, _request: &mut Value) -> Result<Value, HandlerError> {
        Ok(Value::Map(Vec::new()))
    }
}
