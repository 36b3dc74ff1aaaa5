//! An openpi websocket client: connect (with retries and backoff), read the server's metadata
//! frame, `infer` (keepalive pings while waiting, server text-frame errors surfaced with their
//! traceback), and an action-chunk broker as openpi's `ActionChunkBroker`.

use crate::codec::{CodecError, CodecLimits, NdArray, Value};
use crate::decode::decode_shared;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use thiserror::Error;
use tungstenite::protocol::frame::coding::{Data, OpCode};
use tungstenite::protocol::frame::Frame;
use tungstenite::Bytes;
use tungstenite::{Message, WebSocket};

/// Largest websocket frame the client sends; longer messages are fragmented.
pub const MAX_FRAME_BYTES: usize = 1 << 20;

/// What can go wrong talking to a policy server.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PolicyError {
    /// Could not connect (after retries).
    #[error("cannot connect to {url}: {reason}")]
    Connect {
        /// The server.
        url: String,
        /// The last failure.
        reason: String,
    },
    /// The server sent an error (a text frame with its traceback) and closed.
    #[error("policy server error:\n{traceback}")]
    Server {
        /// The server's traceback.
        traceback: String,
    },
    /// The server went away.
    #[error("policy server disconnected: {0}")]
    Disconnected(String),
    /// No answer in time.
    #[error("no response within {0:?}")]
    Timeout(Duration),
    /// A frame that is not valid openpi msgpack.
    #[error(transparent)]
    Codec(#[from] CodecError),
    /// A response without usable `actions`.
    #[error("bad response: {0}")]
    BadResponse(String),
}

/// Client settings.
#[derive(Clone, PartialEq)]
pub struct ClientConfig {
    /// Connection attempts before giving up.
    pub connect_attempts: u32,
    /// First backoff between attempts; doubles each time.
    pub backoff_ms: u64,
    /// Longest wait for one inference.
    pub infer_timeout: Duration,
    /// Keepalive ping interval while waiting (openpi clients ping every 20 s).
    pub ping_interval: Duration,
    /// Decoder limits.
    pub limits: CodecLimits,
    /// Sent as `Authorization: Api-Key KEY`, as openpi_client does with `api_key`.
    pub api_key: Option<String>,
    /// One deadline for connecting, all attempts together: TCP connect, websocket handshake
    /// and the metadata frame. A server that accepts and never answers fails within it.
    /// Default 10 s.
    pub connect_timeout: Duration,
}

impl std::fmt::Debug for ClientConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never print the key.
        f.debug_struct("ClientConfig")
            .field("connect_attempts", &self.connect_attempts)
            .field("backoff_ms", &self.backoff_ms)
            .field("infer_timeout", &self.infer_timeout)
            .field("ping_interval", &self.ping_interval)
            .field("limits", &self.limits)
            .field("api_key", &self.api_key.as_ref().map(|_| "<set>"))
            .field("connect_timeout", &self.connect_timeout)
            .finish()
    }
}

impl Default for ClientConfig {
    fn default() -> Self {
        Self {
            api_key: None,
            connect_timeout: Duration::from_secs(10),
            connect_attempts: 5,
            backoff_ms: 500,
            infer_timeout: Duration::from_mins(1),
            ping_interval: Duration::from_secs(20),
            limits: CodecLimits::default(),
        }
    }
}

/// A connected client.
pub struct PolicyClient {
    url: String,
    config: ClientConfig,
    socket: WebSocket<TcpStream>,
    metadata: Value,
}

impl std::fmt::Debug for PolicyClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PolicyClient")
            .field("url", &self.url)
            .finish_non_exhaustive()
    }
}

/// Time left until `deadline`, at least 1 ms (a zero timeout means "none" to the socket API).
fn left(deadline: Instant) -> Duration {
    deadline
        .saturating_duration_since(Instant::now())
        .max(Duration::from_millis(1))
}

fn open(
    url: &str,
    config: &ClientConfig,
    deadline: Instant,
) -> Result<WebSocket<TcpStream>, String> {
    use std::net::ToSocketAddrs;
    use tungstenite::client::IntoClientRequest;
    use tungstenite::HandshakeError;
    let limits = &config.limits;
    let authority = url
        .strip_prefix("ws://")
        .ok_or("only ws:// URLs are supported (openpi servers are plain websocket)")?;
    let host = authority.split('/').next().unwrap_or(authority);
    let mut last = format!("cannot resolve {host}");
    let mut connected = None;
    for addr in host.to_socket_addrs().map_err(|e| e.to_string())? {
        match TcpStream::connect_timeout(&addr, left(deadline)) {
            Ok(s) => {
                connected = Some(s);
                break;
            }
            Err(e) => last = e.to_string(),
        }
    }
    let stream = connected.ok_or(last)?;
    stream.set_nodelay(true).map_err(|e| e.to_string())?;
    // The handshake may not outlast the deadline either.
    stream
        .set_read_timeout(Some(left(deadline)))
        .and_then(|()| stream.set_write_timeout(Some(left(deadline))))
        .map_err(|e| e.to_string())?;
    // openpi sets no message size limit; ours is the codec's byte limit.
    let mut request = url.into_client_request().map_err(|e| e.to_string())?;
    if let Some(key) = &config.api_key {
        let value = format!("Api-Key {key}")
            .parse()
            .map_err(|_| "the API key is not a valid header value".to_owned())?;
        request.headers_mut().insert("Authorization", value);
    }
    let ws_config = tungstenite::protocol::WebSocketConfig::default()
        .max_message_size(Some(limits.max_bytes))
        .max_frame_size(Some(limits.max_bytes));
    let (socket, _) = tungstenite::client::client_with_config(request, stream, Some(ws_config))
        .map_err(|e| match e {
            HandshakeError::Interrupted(_) => format!(
                "the websocket handshake did not complete within {:?}",
                config.connect_timeout
            ),
            HandshakeError::Failure(e) => e.to_string(),
        })?;
    let _ = socket.get_ref().set_write_timeout(None);
    Ok(socket)
}

impl PolicyClient {
    /// Connects and reads the metadata frame, retrying with exponential backoff.
    pub fn connect(url: &str, config: ClientConfig) -> Result<Self, PolicyError> {
        let deadline = Instant::now() + config.connect_timeout;
        let mut last = String::new();
        for attempt in 0..config.connect_attempts.max(1) {
            if attempt > 0 {
                let backoff = Duration::from_millis(config.backoff_ms << (attempt - 1).min(6));
                if Instant::now() + backoff >= deadline {
                    break;
                }
                std::thread::sleep(backoff);
            }
            match open(url, &config, deadline) {
                Ok(socket) => {
                    let limit = config.connect_timeout;
                    let mut client = Self {
                        url: url.to_owned(),
                        config,
                        socket,
                        metadata: Value::Nil,
                    };
                    client.metadata = match client.receive(deadline, limit) {
                        Err(PolicyError::Timeout(_)) => {
                            return Err(PolicyError::Connect {
                                url: url.to_owned(),
                                reason: format!("no metadata frame within {limit:?}"),
                            })
                        }
                        other => other?,
                    };
                    return Ok(client);
                }
                Err(e) => last = e,
            }
            if Instant::now() >= deadline {
                break;
            }
        }
        Err(PolicyError::Connect {
            url: url.to_owned(),
            reason: last,
        })
    }

    /// The server's metadata (often an empty map).
    pub fn metadata(&self) -> &Value {
        &self.metadata
    }

    /// One inference: sends the observation, returns the server's response.
    ///
    /// The observation is encoded straight into websocket frames of at most
    /// [`MAX_FRAME_BYTES`] (RFC 6455 fragmentation; openpi's server reassembles them), so its
    /// encoding never exists whole: sending costs about one frame of memory whatever its size.
    pub fn infer(&mut self, observation: &Value) -> Result<Value, PolicyError> {
        let mut sink = FrameSink {
            socket: &mut self.socket,
            buffer: Vec::new(),
            started: false,
            error: None,
        };
        crate::encode::encode_into(&mut sink, observation);
        sink.finish()
            .map_err(|e| PolicyError::Disconnected(e.to_string()))?;
        self.receive(
            Instant::now() + self.config.infer_timeout,
            self.config.infer_timeout,
        )
    }

    /// Waits until `deadline` (reported as `limit`) for a binary frame, answering and sending
    /// pings meanwhile.
    fn receive(&mut self, deadline: Instant, limit: Duration) -> Result<Value, PolicyError> {
        let tick = Duration::from_millis(200);
        let _ = self.socket.get_ref().set_read_timeout(Some(tick));
        let mut last_ping = Instant::now();
        loop {
            if Instant::now() > deadline {
                return Err(PolicyError::Timeout(limit));
            }
            if last_ping.elapsed() >= self.config.ping_interval {
                let _ = self.socket.send(Message::Ping(Vec::new().into()));
                last_ping = Instant::now();
            }
            match self.socket.read() {
                Ok(Message::Binary(bytes)) => {
                    return Ok(decode_shared(&bytes, &self.config.limits)?)
                }
                Ok(Message::Text(text)) => {
                    return Err(PolicyError::Server {
                        traceback: text.to_string(),
                    })
                }
                Ok(Message::Close(frame)) => {
                    return Err(PolicyError::Disconnected(frame.map_or_else(
                        || "closed".into(),
                        |f| format!("closed {}: {}", f.code, f.reason),
                    )))
                }
                Ok(_) => {}
                Err(e) if crate::client::is_read_timeout(&e) => {}
                Err(e) => return Err(PolicyError::Disconnected(e.to_string())),
            }
        }
    }

    /// Reconnects after a failure (same URL and settings).
    pub fn reconnect(&mut self) -> Result<(), PolicyError> {
        *self = Self::connect(&self.url, self.config.clone())?;
        Ok(())
    }
}

impl Drop for PolicyClient {
    /// Says goodbye with a close frame, so the server sees a normal close.
    fn drop(&mut self) {
        let _ = self.socket.close(None);
        let _ = self.socket.flush();
    }
}

/// A read that found no data in time (a read timeout or a non-blocking socket): try again.
pub(crate) fn is_read_timeout(e: &tungstenite::Error) -> bool {
    matches!(e, tungstenite::Error::Io(io) if matches!(
        io.kind(),
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
    ))
}

/// Hands out one action row per control tick, re-querying the server every `horizon` ticks.
#[derive(Debug)]
pub struct ActionChunkBroker {
    client: PolicyClient,
    horizon: usize,
    chunk: Vec<Vec<f64>>,
    next: usize,
    last_response: Option<Value>,
}

impl ActionChunkBroker {
    /// A broker with chunk length `horizon` (the paper's H = 10).
    pub fn new(client: PolicyClient, horizon: usize) -> Self {
        Self {
            client,
            horizon: horizon.max(1),
            chunk: Vec::new(),
            next: 0,
            last_response: None,
        }
    }

    /// The action for this tick.
    pub fn act(&mut self, observation: &Value) -> Result<Vec<f64>, PolicyError> {
        if self.next >= self.chunk.len().min(self.horizon) {
            let response = self.client.infer(observation)?;
            self.chunk = actions(&response)?;
            self.next = 0;
            self.last_response = Some(response);
        }
        let row = self.chunk[self.next].clone();
        self.next += 1;
        Ok(row)
    }

    /// The response the current chunk came from.
    pub fn last_response(&self) -> Option<&Value> {
        self.last_response.as_ref()
    }
}

/// The `(H, D)` `actions` array of a response, as rows.
pub fn actions(response: &Value) -> Result<Vec<Vec<f64>>, PolicyError> {
    let Some(Value::NdArray(a)) = response.get("actions") else {
        return Err(PolicyError::BadResponse("no `actions` array".into()));
    };
    actions_of(a)
}

fn actions_of(a: &NdArray) -> Result<Vec<Vec<f64>>, PolicyError> {
    let [h, d] = a.shape[..] else {
        return Err(PolicyError::BadResponse(format!(
            "`actions` has shape {:?}, expected (H, D)",
            a.shape
        )));
    };
    if h == 0 || d == 0 {
        return Err(PolicyError::BadResponse(format!(
            "`actions` has shape {:?}",
            a.shape
        )));
    }
    Ok(a.to_f64().chunks(d).map(<[f64]>::to_vec).collect())
}

/// Writes one binary websocket message as frames of at most [`MAX_FRAME_BYTES`]; keeps the
/// first send error (later writes are dropped) for [`FrameSink::finish`].
struct FrameSink<'a> {
    socket: &'a mut WebSocket<TcpStream>,
    buffer: Vec<u8>,
    /// Whether a first (non-final) frame went out.
    started: bool,
    error: Option<tungstenite::Error>,
}

impl FrameSink<'_> {
    fn emit(&mut self, last: bool) {
        if self.error.is_some() {
            return;
        }
        let opcode = if self.started {
            OpCode::Data(Data::Continue)
        } else {
            OpCode::Data(Data::Binary)
        };
        let payload = Bytes::from(std::mem::take(&mut self.buffer));
        if let Err(e) = self
            .socket
            .send(Message::Frame(Frame::message(payload, opcode, last)))
        {
            self.error = Some(e);
        }
        self.started = true;
    }

    /// Sends the last frame; the first error of the message, if any.
    fn finish(mut self) -> tungstenite::Result<()> {
        self.emit(true);
        self.error.map_or(Ok(()), Err)
    }
}

impl std::io::Write for FrameSink<'_> {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        if self.error.is_some() {
            return Ok(data.len());
        }
        if self.buffer.len() == MAX_FRAME_BYTES {
            self.emit(false); // full, and more is coming
        }
        if self.buffer.capacity() == 0 {
            self.buffer
                .reserve_exact(MAX_FRAME_BYTES.min(data.len().max(64 * 1024)));
        }
        let n = data.len().min(MAX_FRAME_BYTES - self.buffer.len());
        self.buffer.extend_from_slice(&data[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}
