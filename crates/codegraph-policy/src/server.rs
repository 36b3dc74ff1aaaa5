//! An openpi-compatible policy server (BRIEF 3.4): `GET /healthz` answers `200 OK\n`; a
//! websocket client first gets one binary metadata frame, then one binary response per binary
//! request. A failed request gets a text frame with the error, then close code 1011, exactly as
//! openpi's `WebsocketPolicyServer`. Pings are answered while a request is being handled (the
//! handler runs on its own thread), frames are unbounded up to the codec's byte limit, and the
//! number of concurrent clients is bounded (extra ones get HTTP 503 before the upgrade).

use crate::budget::{ByteBudget, Held};
use crate::codec::{CodecLimits, Value};
use crate::decode::decode_shared;
use crate::encode::encode;
use crate::http::{authorized, http_reply, route, Route};
use crate::reception::{Reception, Refusal, Ticket};
use std::collections::VecDeque;
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};
use tungstenite::protocol::frame::coding::CloseCode;
use tungstenite::protocol::{CloseFrame, WebSocketConfig};
use tungstenite::{Message, WebSocket};

/// The error of a [`Handler`] or a proxy `Transform`: any error type; its display text is sent
/// to the client as openpi's error text frame (it should read like a traceback: what failed and
/// why), then the connection closes.
pub type HandlerError = Box<dyn std::error::Error + Send + Sync>;

/// Answers the requests of one connection, in order.
pub trait Handler: Send {
    /// One request (a str-keyed map) to one response. An `Err` is sent to the client as a text
    /// frame and ends the connection.
    fn infer(&mut self, request: Value) -> Result<Value, HandlerError>;
}

/// Makes a handler (and its metadata frame) for each new connection.
pub trait Service: Send + Sync {
    /// Called once per websocket connection, after the handshake.
    fn connect(&self) -> (Value, Box<dyn Handler>);

    /// Whether the service can answer requests now (`GET /readyz`); the error says why not.
    /// Default: always ready.
    fn ready(&self) -> Result<(), String> {
        Ok(())
    }
}

/// Server settings.
#[derive(Clone, PartialEq)]
pub struct ServerConfig {
    /// Most concurrent websocket clients. Default 8.
    pub max_clients: usize,
    /// When set, websocket clients must send `Authorization: Api-Key KEY` (what
    /// `openpi_client.WebsocketClientPolicy(api_key=KEY)` sends); others get HTTP 401 before
    /// the handshake. `GET /healthz` stays open. Default: none.
    pub api_key: Option<String>,
    /// A websocket client that sends no request for this long is closed (code 1000, "idle"),
    /// freeing its slot; pings do not count as requests. `None` never closes. Default 600 s.
    pub idle_timeout: Option<Duration>,
    /// Longest wait for a client's HTTP request head and websocket handshake. Default 10 s.
    pub handshake_timeout: Duration,
    /// Most connections still waiting for their HTTP request head; past it, the oldest waiting
    /// one is dropped, so a prober's `GET /healthz` is always read. Default 32.
    pub max_waiting: usize,
    /// Most open connections from one IP address (websocket sessions and waiting ones); past
    /// it, that address's oldest waiting connection is dropped, or the new one is refused with
    /// HTTP 429. Default 16.
    pub max_connections_per_address: usize,
    /// Most request bytes being decoded or handled at once, across all clients; a request
    /// past it gets an openpi error ("server busy") and its connection closes. Default 1 GiB.
    pub max_inflight_bytes: usize,
    /// Decoder limits (also the websocket message size limit). Default: the codec's, with
    /// frames of at most 64 MiB (openpi frames of a few cameras are a few hundred KB to a few
    /// MB; a larger one is refused before it is decoded).
    pub limits: CodecLimits,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            max_clients: 8,
            api_key: None,
            idle_timeout: Some(Duration::from_mins(10)),
            handshake_timeout: Duration::from_secs(10),
            max_waiting: 32,
            max_connections_per_address: 16,
            max_inflight_bytes: 1 << 30,
            limits: CodecLimits {
                max_bytes: DEFAULT_MAX_FRAME_BYTES,
                ..CodecLimits::default()
            },
        }
    }
}

impl std::fmt::Debug for ServerConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never print the key.
        f.debug_struct("ServerConfig")
            .field("max_clients", &self.max_clients)
            .field("api_key", &self.api_key.as_ref().map(|_| "<set>"))
            .field("idle_timeout", &self.idle_timeout)
            .field("handshake_timeout", &self.handshake_timeout)
            .field("max_waiting", &self.max_waiting)
            .field(
                "max_connections_per_address",
                &self.max_connections_per_address,
            )
            .field("max_inflight_bytes", &self.max_inflight_bytes)
            .field("limits", &self.limits)
            .finish()
    }
}

/// The server's default frame limit, bytes (64 MiB).
pub const DEFAULT_MAX_FRAME_BYTES: usize = 64 << 20;

/// A bound, not yet running server.
pub struct Server {
    listener: TcpListener,
    service: Arc<dyn Service>,
    config: ServerConfig,
}

impl std::fmt::Debug for Server {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Server")
            .field("addr", &self.listener.local_addr().ok())
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

/// A server running on a background thread; dropping it stops accepting connections.
#[derive(Debug)]
pub struct ServerHandle {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ServerHandle {
    /// The listening address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// `ws://` URL of the server.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }
}

impl Drop for ServerHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        // Wake the blocking accept.
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_secs(1));
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Server {
    /// Binds `addr` (use port 0 for any free port).
    pub fn bind(
        addr: impl ToSocketAddrs,
        service: Arc<dyn Service>,
        config: ServerConfig,
    ) -> std::io::Result<Self> {
        Ok(Self {
            listener: TcpListener::bind(addr)?,
            service,
            config,
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Serves forever on this thread (one thread per connection).
    pub fn run(self) {
        self.serve(&AtomicBool::new(false));
    }

    /// Serves on a background thread.
    pub fn spawn(self) -> std::io::Result<ServerHandle> {
        let addr = self.listener.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("openpi-server".into())
            .spawn(move || {
                self.serve(&flag);
            })?;
        Ok(ServerHandle {
            addr,
            stop,
            thread: Some(thread),
        })
    }

    fn serve(self, stop: &AtomicBool) {
        let active = Arc::new(AtomicUsize::new(0));
        let shared = Arc::new(self.config.clone());
        let budget = ByteBudget::new(self.config.max_inflight_bytes);
        let reception = Reception::new(
            self.config.max_waiting,
            self.config.max_connections_per_address,
        );
        for stream in self.listener.incoming() {
            if stop.load(Ordering::SeqCst) {
                return;
            }
            let Ok(stream) = stream else { continue };
            // Every admitted connection holds a thread; their number is bounded by
            // `max_waiting` (older idlers are evicted) plus the routed ones, which are at
            // most `max_clients` sessions and replies on their way out.
            let ticket = match reception.admit(&stream) {
                Ok(ticket) => ticket,
                Err(Refusal::AddressFull(cap)) => {
                    refuse(&stream, cap);
                    continue;
                }
                Err(Refusal::Socket) => continue,
            };
            let (service, config, active, budget) = (
                Arc::clone(&self.service),
                Arc::clone(&shared),
                Arc::clone(&active),
                budget.clone(),
            );
            let spawned = std::thread::Builder::new()
                .name("openpi-connection".into())
                .spawn(move || {
                    let shared = Shared {
                        service: service.as_ref(),
                        config: &config,
                        active: &active,
                        budget: &budget,
                    };
                    connection(stream, &ticket, &shared);
                    drop(ticket);
                });
            if let Err(e) = spawned {
                tracing::error!("cannot start a connection thread: {e}");
            }
        }
    }
}

/// Answers a connection from an address at its cap (without reading its request) and closes.
/// This runs on the accept loop, so a client that does not read cannot hold it up.
fn refuse(stream: &TcpStream, cap: usize) {
    let _ = stream.set_write_timeout(Some(Duration::from_millis(200)));
    let body = format!("too many connections from your address (at most {cap})\n");
    http_reply(stream, 0, "429 Too Many Requests", &body);
}

/// Releases a client slot when the connection ends, however it ends.
struct Slot<'a>(&'a AtomicUsize);

impl Drop for Slot<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// What every connection of a server shares.
struct Shared<'a> {
    service: &'a dyn Service,
    config: &'a ServerConfig,
    /// Websocket sessions open.
    active: &'a AtomicUsize,
    budget: &'a ByteBudget,
}

fn connection(stream: TcpStream, ticket: &Ticket, shared: &Shared<'_>) {
    let Shared {
        service,
        config,
        active,
        budget,
    } = *shared;
    let _ = stream.set_read_timeout(Some(config.handshake_timeout));
    let _ = stream.set_nodelay(true);
    let (route, peeked) = route(&stream, config.handshake_timeout);
    if !ticket.routed() {
        return; // evicted while waiting for its head
    }
    match route {
        Route::Health => return http_reply(&stream, peeked, "200 OK", "OK\n"),
        Route::Ready => {
            // The reason goes to the log, not to whoever can reach the port (it may name
            // the upstream's address).
            return match service.ready() {
                Ok(()) => http_reply(&stream, peeked, "200 OK", "READY\n"),
                Err(reason) => {
                    tracing::warn!("not ready: {reason}");
                    http_reply(&stream, peeked, "503 Service Unavailable", "NOT READY\n");
                }
            }
        }
        Route::NotWebsocket => {
            return http_reply(
                &stream,
                peeked,
                "426 Upgrade Required",
                "this is an openpi websocket policy server: connect with openpi_client, or GET /healthz\n",
            )
        }
        Route::Malformed => {
            return http_reply(&stream, peeked, "400 Bad Request", "malformed request\n")
        }
        Route::Websocket { authorization } => {
            if let Some(key) = &config.api_key {
                if !authorized(authorization.as_deref(), key) {
                    tracing::warn!(
                        "refused a client without the right `Authorization: Api-Key` header"
                    );
                    return http_reply(
                        &stream,
                        peeked,
                        "401 Unauthorized",
                        "this server needs `Authorization: Api-Key KEY` (openpi_client: WebsocketClientPolicy(api_key=KEY))\n",
                    );
                }
            }
        }
    }
    if active.fetch_add(1, Ordering::SeqCst) >= config.max_clients {
        active.fetch_sub(1, Ordering::SeqCst);
        return http_reply(
            &stream,
            peeked,
            "503 Service Unavailable",
            &format!("busy: already serving {} clients\n", config.max_clients),
        );
    }
    let _slot = Slot(active);
    let ws_config = WebSocketConfig::default()
        .max_message_size(Some(config.limits.max_bytes))
        .max_frame_size(Some(config.limits.max_bytes));
    let Ok(mut ws) = tungstenite::accept_with_config(stream, Some(ws_config)) else {
        return;
    };
    let (metadata, handler) = service.connect();
    if ws.send(Message::binary(encode(&metadata))).is_err() {
        return;
    }
    if let Err(reason) = session(
        &mut ws,
        handler,
        &config.limits,
        budget,
        config.idle_timeout,
    ) {
        // The operator sees what the client was told (its first line; the client gets it all).
        let peer = ws
            .get_ref()
            .peer_addr()
            .map_or_else(|_| "?".to_owned(), |a| a.to_string());
        tracing::warn!(
            "client {peer}: {}",
            reason.lines().next().unwrap_or_default()
        );
        fail(&mut ws, &reason);
    }
}

/// Requests a client may send ahead of their responses (openpi clients send one at a time).
const MAX_PIPELINED: usize = 4;

/// How often the socket is checked for pings while a request is being handled.
const PING_CHECK: Duration = Duration::from_millis(20);

/// What one websocket read brought.
enum Inbound {
    /// A request was queued, or a control frame handled.
    Progress,
    /// Nothing to read right now (non-blocking mode).
    Empty,
    /// The client closed the connection.
    Closed,
}

/// Reads one frame: queues requests, answers pings; `Err` is a client error.
fn read_frame(
    ws: &mut WebSocket<TcpStream>,
    pending: &mut VecDeque<(Value, Held)>,
    limits: &CodecLimits,
    budget: &ByteBudget,
) -> Result<Inbound, String> {
    match ws.read() {
        Ok(Message::Binary(bytes)) => {
            let held = budget.take(bytes.len()).map_err(|used| {
                format!(
                    "server busy: {} MiB of requests are in flight across clients, and this one's {} MiB would pass the limit of {} MiB; retry later",
                    used >> 20,
                    bytes.len() >> 20,
                    budget.limit() >> 20
                )
            })?;
            let request = decode_shared(&bytes, limits).map_err(|e| format!("bad request: {e}"))?;
            if !matches!(request, Value::Map(_)) {
                return Err(format!(
                    "bad request: expected a dict of observations, got a {}",
                    request.kind()
                ));
            }
            if pending.len() >= MAX_PIPELINED {
                return Err(format!(
                    "bad request: more than {MAX_PIPELINED} requests sent without waiting for responses"
                ));
            }
            pending.push_back((request, held));
            Ok(Inbound::Progress)
        }
        Ok(Message::Text(_)) => {
            Err("bad request: requests must be binary msgpack frames, not text".to_owned())
        }
        // A client that just went away without a close frame is a normal end too.
        Ok(Message::Close(_))
        | Err(
            tungstenite::Error::ConnectionClosed
            | tungstenite::Error::Protocol(
                tungstenite::error::ProtocolError::ResetWithoutClosingHandshake,
            ),
        ) => Ok(Inbound::Closed),
        Ok(_) => {
            // A ping: tungstenite queued the pong; push it out now.
            let _ = ws.flush();
            Ok(Inbound::Progress)
        }
        Err(e) if crate::client::is_read_timeout(&e) => {
            let _ = ws.flush();
            Ok(Inbound::Empty)
        }
        Err(tungstenite::Error::Capacity(e)) => Err(format!("bad request: {e}")),
        Err(tungstenite::Error::Protocol(e)) => Err(format!("bad request: {e}")),
        Err(_) => Ok(Inbound::Closed),
    }
}

/// Runs the request loop; `Err` carries the message for the client's error frame.
///
/// While idle it blocks on the socket. While a request is handled it waits on the handler's
/// channel and, every [`PING_CHECK`], drains the socket without blocking (pongs, a close,
/// pipelined requests), so responses leave as soon as they are ready: no polling delay.
fn session(
    ws: &mut WebSocket<TcpStream>,
    mut handler: Box<dyn Handler>,
    limits: &CodecLimits,
    budget: &ByteBudget,
    idle_timeout: Option<Duration>,
) -> Result<(), String> {
    let (requests, inbox) = mpsc::channel::<(Value, Held)>();
    let (outbox, responses) = mpsc::channel::<Result<Value, String>>();
    // The handler runs on its own thread so this one keeps answering pings meanwhile. A
    // panicking handler drops `outbox`, which ends the connection with an error frame.
    std::thread::Builder::new()
        .name("openpi-handler".into())
        .spawn(move || {
            for (request, held) in inbox {
                let response = handler.infer(request).map_err(|e| e.to_string());
                drop(held); // the request is gone; the response is small
                if outbox.send(response).is_err() {
                    return;
                }
            }
        })
        .map_err(|e| format!("cannot start the request handler: {e}"))?;
    let mut pending: VecDeque<(Value, Held)> = VecDeque::new();
    let mut busy = false;
    // While idle, the socket is read in slices so the idle deadline can be checked.
    let _ = ws
        .get_ref()
        .set_read_timeout(idle_timeout.map(|t| t.min(IDLE_CHECK)));
    let mut last_request = Instant::now();
    loop {
        if busy {
            match responses.recv_timeout(PING_CHECK) {
                Ok(Ok(response)) => {
                    ws.send(Message::binary(encode(&response)))
                        .map_err(|e| e.to_string())?;
                    busy = false;
                }
                Ok(Err(reason)) => return Err(reason),
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err("internal error: the request handler crashed".into())
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    let _ = ws.get_ref().set_nonblocking(true);
                    let drained = loop {
                        match read_frame(ws, &mut pending, limits, budget) {
                            Ok(Inbound::Progress) => {}
                            other => break other,
                        }
                    };
                    let _ = ws.get_ref().set_nonblocking(false);
                    if matches!(drained?, Inbound::Closed) {
                        return Ok(());
                    }
                }
            }
            continue;
        }
        if let Some(next) = pending.pop_front() {
            requests
                .send(next)
                .map_err(|_| "internal error: the request handler stopped".to_owned())?;
            busy = true;
            last_request = Instant::now();
            continue;
        }
        match read_frame(ws, &mut pending, limits, budget)? {
            Inbound::Closed => return Ok(()),
            Inbound::Empty if idle_timeout.is_some_and(|t| last_request.elapsed() >= t) => {
                let _ = ws.close(Some(CloseFrame {
                    code: CloseCode::Normal,
                    reason: "idle: no request within the server's idle timeout".into(),
                }));
                let _ = ws.flush();
                return Ok(());
            }
            _ => {}
        }
    }
}

/// How often an idle session checks its idle deadline.
const IDLE_CHECK: Duration = Duration::from_secs(1);

/// openpi's failure path: a text frame, then close 1011, then drain until the client closes.
///
/// The drain reads the raw socket, not the websocket: after some errors (a frame over the size
/// limit) tungstenite's reader is left mid-frame and must not be read again. Draining (rather
/// than closing at once) lets the client read the error before the connection goes: closing a
/// socket with unread input resets it.
fn fail(ws: &mut WebSocket<TcpStream>, reason: &str) {
    let _ = ws.send(Message::text(reason));
    let _ = ws.close(Some(CloseFrame {
        code: CloseCode::Error,
        reason: "Internal server error. Traceback included in previous frame.".into(),
    }));
    let _ = ws.flush();
    let stream = ws.get_mut();
    let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
    let deadline = Instant::now() + Duration::from_secs(2);
    let mut sink = vec![0u8; 64 * 1024];
    while Instant::now() < deadline {
        match std::io::Read::read(stream, &mut sink) {
            Ok(0) => return,
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return,
        }
    }
}
