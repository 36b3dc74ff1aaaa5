//! The policy server and the proxy, driven by our client and by raw websocket/TCP clients.

#![allow(clippy::unwrap_used)]

use codegraph_policy::{
    decode, encode, ClientConfig, CodecLimits, Handler, NdArray, Passthrough, PolicyClient,
    PolicyError, Proxy, Server, ServerConfig, ServerHandle, Service, Value,
};
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tungstenite::Message;

/// Counts requests per connection; `fail` makes the handler fail, `sleep_ms` slows it.
struct Counter {
    n: i64,
    sleep_ms: u64,
}

impl Handler for Counter {
    fn infer(&mut self, request: Value) -> Result<Value, codegraph_policy::HandlerError> {
        self.n += 1;
        std::thread::sleep(Duration::from_millis(self.sleep_ms));
        if request.get("fail").is_some() {
            return Err("Traceback (most recent call last):\nValueError: asked to fail".into());
        }
        assert!(request.get("panic").is_none(), "handler bug");
        let echo = request.get("image").cloned().unwrap_or(Value::Nil);
        Ok(Value::Map(vec![
            (
                "actions".into(),
                Value::NdArray(NdArray::from_f64(vec![10, 7], &[self.n as f64; 70])),
            ),
            ("request".into(), Value::Int(self.n)),
            ("echo_len".into(), Value::Int(image_len(&echo))),
        ]))
    }
}

fn image_len(v: &Value) -> i64 {
    match v {
        Value::NdArray(a) => a.data.len() as i64,
        _ => 0,
    }
}

struct Counting {
    sleep_ms: u64,
}

impl Service for Counting {
    fn connect(&self) -> (Value, Box<dyn Handler>) {
        (
            Value::Map(vec![("model".into(), Value::Str("counter".into()))]),
            Box::new(Counter {
                n: 0,
                sleep_ms: self.sleep_ms,
            }),
        )
    }
}

fn spawn(service: impl Service + 'static, config: ServerConfig) -> ServerHandle {
    Server::bind("127.0.0.1:0", Arc::new(service), config)
        .unwrap()
        .spawn()
        .unwrap()
}

fn fast() -> ClientConfig {
    ClientConfig {
        connect_attempts: 2,
        backoff_ms: 20,
        infer_timeout: Duration::from_secs(10),
        ping_interval: Duration::from_millis(100),
        ..ClientConfig::default()
    }
}

fn request() -> Value {
    Value::Map(vec![("prompt".into(), Value::Str("go".into()))])
}

fn http_get(addr: std::net::SocketAddr, path: &str) -> String {
    let mut s = TcpStream::connect(addr).unwrap();
    // One write, and its failure tolerated: a capped address is answered and closed without
    // its request being read, so a request written in pieces (`write!`) could meet a closed
    // socket halfway (EPIPE). The answer is what the test checks.
    let _ = s.write_all(format!("GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").as_bytes());
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    String::from_utf8_lossy(&out).into_owned()
}

fn raw_client(url: &str) -> tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>> {
    let (mut ws, _) = tungstenite::connect(url).unwrap();
    assert!(
        matches!(ws.read().unwrap(), Message::Binary(_)),
        "metadata first"
    );
    ws
}

/// Reads until the server's text frame and close code.
fn read_failure(
    ws: &mut tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>,
) -> (String, Option<u16>) {
    let mut text = String::new();
    loop {
        match ws.read() {
            Ok(Message::Text(t)) => text = t.to_string(),
            Ok(Message::Close(frame)) => return (text, frame.map(|f| f.code.into())),
            Ok(_) => {}
            Err(_) => return (text, None),
        }
    }
}

#[test]
fn healthz_and_plain_http() {
    let server = spawn(Counting { sleep_ms: 0 }, ServerConfig::default());
    let ok = http_get(server.addr(), "/healthz");
    assert!(ok.starts_with("HTTP/1.1 200 OK"), "{ok}");
    assert!(ok.ends_with("\r\n\r\nOK\n"), "{ok}");
    let other = http_get(server.addr(), "/");
    assert!(other.starts_with("HTTP/1.1 426"), "{other}");
}

#[test]
fn metadata_first_then_one_response_per_request() {
    let server = spawn(Counting { sleep_ms: 0 }, ServerConfig::default());
    let mut client = PolicyClient::connect(&server.url(), fast()).unwrap();
    assert_eq!(
        client.metadata().get("model"),
        Some(&Value::Str("counter".into()))
    );
    for n in 1..=3 {
        let r = client.infer(&request()).unwrap();
        assert_eq!(r.get("request"), Some(&Value::Int(n)));
    }
}

#[test]
fn handler_errors_are_a_text_frame_then_close_1011() {
    let server = spawn(Counting { sleep_ms: 0 }, ServerConfig::default());
    let mut ws = raw_client(&server.url());
    let bad = Value::Map(vec![("fail".into(), Value::Bool(true))]);
    ws.send(Message::binary(encode(&bad))).unwrap();
    let (text, code) = read_failure(&mut ws);
    assert!(text.contains("ValueError: asked to fail"), "{text}");
    assert_eq!(code, Some(1011));
    // Our client surfaces it as a server error.
    let mut client = PolicyClient::connect(&server.url(), fast()).unwrap();
    let err = client.infer(&bad).unwrap_err();
    assert!(matches!(err, PolicyError::Server { .. }), "{err}");
}

#[test]
fn a_panicking_handler_ends_only_its_connection() {
    let server = spawn(Counting { sleep_ms: 0 }, ServerConfig::default());
    let mut ws = raw_client(&server.url());
    let boom = Value::Map(vec![("panic".into(), Value::Bool(true))]);
    ws.send(Message::binary(encode(&boom))).unwrap();
    let (text, code) = read_failure(&mut ws);
    assert!(text.contains("handler crashed"), "{text}");
    assert_eq!(code, Some(1011));
    let mut client = PolicyClient::connect(&server.url(), fast()).unwrap();
    assert!(client.infer(&request()).is_ok());
}

#[test]
fn garbage_clients_get_an_error_and_the_server_keeps_serving() {
    let server = spawn(Counting { sleep_ms: 0 }, ServerConfig::default());
    let cases: Vec<(Message, &str)> = vec![
        (Message::binary(vec![0x92, 0x01]), "malformed msgpack"),
        (Message::binary(encode(&Value::Int(3))), "expected a dict"),
        (Message::text("{\"prompt\": 1}"), "binary msgpack"),
        (
            Message::binary({
                let mut b = encode(&request());
                b.push(0);
                b
            }),
            "trailing",
        ),
    ];
    for (msg, expected) in cases {
        let mut ws = raw_client(&server.url());
        ws.send(msg).unwrap();
        let (text, code) = read_failure(&mut ws);
        assert!(text.contains(expected), "{expected}: {text}");
        assert_eq!(code, Some(1011));
    }
    // Not even websocket: random bytes on the socket.
    let mut s = TcpStream::connect(server.addr()).unwrap();
    s.write_all(b"\x16\x03\x01 not http at all\r\n\r\n")
        .unwrap();
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    assert!(out.starts_with("HTTP/1.1 4"), "{out}");
    let mut client = PolicyClient::connect(&server.url(), fast()).unwrap();
    assert!(client.infer(&request()).is_ok());
}

#[test]
fn pings_are_answered_while_a_request_is_handled() {
    let server = spawn(Counting { sleep_ms: 800 }, ServerConfig::default());
    let mut ws = raw_client(&server.url());
    ws.send(Message::binary(encode(&request()))).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let sent = Instant::now();
    ws.send(Message::Ping(b"alive?".to_vec().into())).unwrap();
    loop {
        match ws.read().unwrap() {
            Message::Pong(payload) => {
                assert_eq!(&payload[..], b"alive?");
                assert!(
                    sent.elapsed() < Duration::from_millis(500),
                    "pong came late"
                );
                break;
            }
            Message::Binary(_) => panic!("the response came before the pong"),
            _ => {}
        }
    }
    assert!(matches!(ws.read().unwrap(), Message::Binary(_)));
}

#[test]
fn large_frames_pass() {
    let server = spawn(Counting { sleep_ms: 0 }, ServerConfig::default());
    let mut client = PolicyClient::connect(&server.url(), fast()).unwrap();
    // 24 MiB: above tungstenite's default 16 MiB frame limit.
    let big = NdArray::from_u8(vec![2048, 4096, 3], vec![7; 2048 * 4096 * 3]);
    let r = client
        .infer(&Value::Map(vec![("image".into(), Value::NdArray(big))]))
        .unwrap();
    assert_eq!(r.get("echo_len"), Some(&Value::Int(2048 * 4096 * 3)));
}

#[test]
fn two_clients_at_once_have_their_own_state_and_extra_clients_are_refused() {
    let server = spawn(
        Counting { sleep_ms: 300 },
        ServerConfig {
            max_clients: 2,
            ..ServerConfig::default()
        },
    );
    let url = server.url();
    let started = Instant::now();
    let threads: Vec<_> = (0..2)
        .map(|_| {
            let url = url.clone();
            std::thread::spawn(move || {
                let mut c = PolicyClient::connect(&url, fast()).unwrap();
                let a = c.infer(&request()).unwrap();
                let b = c.infer(&request()).unwrap();
                (a.get("request").cloned(), b.get("request").cloned(), c)
            })
        })
        .collect();
    std::thread::sleep(Duration::from_millis(150));
    // A third client while two are connected: HTTP 503 before the upgrade.
    let err = tungstenite::connect(&url).unwrap_err();
    assert!(err.to_string().contains("503"), "{err}");
    let mut held = Vec::new();
    for t in threads {
        let (a, b, c) = t.join().unwrap();
        assert_eq!((a, b), (Some(Value::Int(1)), Some(Value::Int(2))));
        held.push(c);
    }
    // Served concurrently: two clients x two 300 ms requests in well under 4 x 300 ms.
    assert!(started.elapsed() < Duration::from_millis(1100));
    drop(held);
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        PolicyClient::connect(&url, fast()).is_ok(),
        "slots are freed"
    );
}

#[test]
fn the_proxy_relays_and_adds_its_entry() {
    let upstream = spawn(Counting { sleep_ms: 0 }, ServerConfig::default());
    let proxy = Proxy::new(
        upstream.url(),
        fast(),
        "codegraph",
        Box::new(|| Box::new(Passthrough)),
    );
    let proxy = spawn(proxy, ServerConfig::default());
    let mut client = PolicyClient::connect(&proxy.url(), fast()).unwrap();
    assert_eq!(
        client.metadata().get("model"),
        Some(&Value::Str("counter".into())),
        "the upstream's metadata is forwarded"
    );
    let r = client.infer(&request()).unwrap();
    assert_eq!(codegraph_policy::actions(&r).unwrap().len(), 10);
    let entry = r.get("codegraph").unwrap();
    assert!(entry.get("timing_ms").unwrap().get("upstream").is_some());
}

/// An upstream that accepts connections on `listener` and drops each after `die_after`
/// requests; stops listening when `die_after` connections have been served.
fn dying_upstream(listener: TcpListener, die_after: usize, connections: usize) {
    std::thread::spawn(move || {
        for stream in listener.incoming().take(connections) {
            let Ok(stream) = stream else { return };
            let Ok(mut ws) = tungstenite::accept(stream) else {
                return;
            };
            let _ = ws.send(Message::binary(encode(&Value::Map(vec![]))));
            for _ in 0..die_after {
                let Ok(Message::Binary(bytes)) = ws.read() else {
                    return;
                };
                decode(&bytes, &CodecLimits::default()).unwrap();
                let reply = Value::Map(vec![(
                    "actions".into(),
                    Value::NdArray(NdArray::from_f64(vec![1, 2], &[0.0, 1.0])),
                )]);
                let _ = ws.send(Message::binary(encode(&reply)));
            }
        }
    });
}

#[test]
fn the_proxy_reports_an_upstream_that_is_down_or_dies() {
    // Down at start: the client still gets metadata, then a clear error at the first request.
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let dead = format!("ws://127.0.0.1:{port}");
    let proxy = spawn(
        Proxy::new(
            &dead,
            fast(),
            "codegraph",
            Box::new(|| Box::new(Passthrough)),
        ),
        ServerConfig::default(),
    );
    let mut client = PolicyClient::connect(&proxy.url(), fast()).unwrap();
    let meta = client.metadata().get("codegraph").unwrap();
    assert_eq!(meta.get("upstream_connected"), Some(&Value::Bool(false)));
    let err = client.infer(&request()).unwrap_err().to_string();
    assert!(err.contains("unavailable") && err.contains(&dead), "{err}");

    // Dies mid-run and comes back: one transparent reconnect.
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("ws://{}", listener.local_addr().unwrap());
    dying_upstream(listener, 1, 2);
    let proxy = spawn(
        Proxy::new(
            &url,
            fast(),
            "codegraph",
            Box::new(|| Box::new(Passthrough)),
        ),
        ServerConfig::default(),
    );
    let mut client = PolicyClient::connect(&proxy.url(), fast()).unwrap();
    assert!(client.infer(&request()).is_ok());
    assert!(client.infer(&request()).is_ok(), "reconnected once");
    // Then dies for good: the client gets the error, the proxy stays up.
    let err = client.infer(&request()).unwrap_err().to_string();
    assert!(err.contains("unavailable"), "{err}");
    let health = http_get(proxy.addr(), "/healthz");
    assert!(health.starts_with("HTTP/1.1 200"), "{health}");
}

#[test]
fn idle_connections_never_keep_healthz_out() {
    let server = spawn(
        Counting { sleep_ms: 0 },
        ServerConfig {
            max_clients: 2,
            max_connections_per_address: 1000,
            handshake_timeout: Duration::from_secs(30),
            ..ServerConfig::default()
        },
    );
    // Both websocket slots are held by idle sessions, and 100 TCP connections (3x the
    // reception) never send their HTTP head...
    let _sessions: Vec<_> = (0..2).map(|_| raw_client(&server.url())).collect();
    let idle: Vec<TcpStream> = (0..100)
        .map(|_| TcpStream::connect(server.addr()).unwrap())
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    // ...yet every probe is answered: the oldest idlers are dropped to make room.
    for _ in 0..20 {
        let ok = http_get(server.addr(), "/healthz");
        assert!(ok.starts_with("HTTP/1.1 200 OK"), "{ok}");
    }
    // The evicted idlers see their connection closed (the newest 31 may still wait).
    let closed = idle
        .iter()
        .filter(|s| {
            s.set_read_timeout(Some(Duration::from_millis(100)))
                .unwrap();
            matches!((&mut &**s).read(&mut [0u8; 1]), Ok(0) | Err(_))
        })
        .count();
    assert!(closed >= 100 - 32, "{closed} of 100 idlers closed");
}

#[test]
fn one_address_is_capped_and_told_so() {
    let server = spawn(
        Counting { sleep_ms: 0 },
        ServerConfig {
            max_connections_per_address: 2,
            ..ServerConfig::default()
        },
    );
    let sessions: Vec<_> = (0..2).map(|_| raw_client(&server.url())).collect();
    let refused = http_get(server.addr(), "/healthz");
    assert!(
        refused.starts_with("HTTP/1.1 429 Too Many Requests"),
        "{refused}"
    );
    assert!(refused.contains("at most 2"), "{refused}");
    drop(sessions);
    std::thread::sleep(Duration::from_millis(300));
    let ok = http_get(server.addr(), "/healthz");
    assert!(ok.starts_with("HTTP/1.1 200 OK"), "{ok}");
}

#[test]
fn an_api_key_is_required_the_openpi_way_and_healthz_stays_open() {
    let config = ServerConfig {
        api_key: Some("s3cret".into()),
        ..ServerConfig::default()
    };
    let server = spawn(Counting { sleep_ms: 0 }, config);
    assert!(http_get(server.addr(), "/healthz").starts_with("HTTP/1.1 200 OK"));
    // No header, a wrong key, a wrong scheme: 401 before any handshake.
    for header in [
        "",
        "Authorization: Api-Key wrong\r\n",
        "Authorization: Bearer s3cret\r\n",
        "Authorization: Api-Key s3cret2\r\n",
    ] {
        let mut s = TcpStream::connect(server.addr()).unwrap();
        write!(
            s,
            "GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n{header}\r\n"
        )
        .unwrap();
        let mut out = String::new();
        s.read_to_string(&mut out).unwrap();
        assert!(out.starts_with("HTTP/1.1 401"), "{header:?}: {out}");
        assert!(out.contains("api_key=KEY"), "{out}");
    }
    let wrong = PolicyClient::connect(
        &server.url(),
        ClientConfig {
            api_key: Some("nope".into()),
            ..fast()
        },
    );
    assert!(
        matches!(wrong, Err(PolicyError::Connect { .. })),
        "{wrong:?}"
    );
    let mut right = PolicyClient::connect(
        &server.url(),
        ClientConfig {
            api_key: Some("s3cret".into()),
            ..fast()
        },
    )
    .unwrap();
    let response = right.infer(&Value::Map(vec![])).unwrap();
    assert_eq!(response.get("request"), Some(&Value::Int(1)));
    // The key is never printed.
    assert!(!format!(
        "{:?} {:?}",
        ServerConfig {
            api_key: Some("s3cret".into()),
            ..ServerConfig::default()
        },
        right
    )
    .contains("s3cret"));
}

#[test]
fn an_idle_client_is_closed_and_its_slot_freed() {
    let config = ServerConfig {
        max_clients: 1,
        idle_timeout: Some(Duration::from_millis(300)),
        ..ServerConfig::default()
    };
    let server = spawn(Counting { sleep_ms: 0 }, config);
    let mut idle = raw_client(&server.url());
    // Pings are not requests: the client is still idle.
    idle.send(Message::Ping(Vec::new().into())).unwrap();
    let started = Instant::now();
    let close = loop {
        match idle.read() {
            Ok(Message::Close(frame)) => break frame,
            Ok(_) => {}
            Err(e) => panic!("{e}"),
        }
    };
    assert!(started.elapsed() < Duration::from_secs(10));
    let frame = close.unwrap();
    assert_eq!(u16::from(frame.code), 1000);
    assert!(frame.reason.contains("idle"), "{}", frame.reason);
    drop(idle);
    // The only slot is free again, and an active client is not closed while it works.
    let mut client = PolicyClient::connect(&server.url(), fast()).unwrap();
    for _ in 0..3 {
        client.infer(&Value::Map(vec![])).unwrap();
        std::thread::sleep(Duration::from_millis(150));
    }
}

#[test]
fn readyz_says_whether_the_upstream_answers_and_healthz_stays_ok() {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let dead = spawn(
        Proxy::new(
            format!("ws://127.0.0.1:{port}"),
            fast(),
            "codegraph",
            Box::new(|| Box::new(Passthrough)),
        ),
        ServerConfig::default(),
    );
    let not_ready = http_get(dead.addr(), "/readyz");
    assert!(not_ready.starts_with("HTTP/1.1 503"), "{not_ready}");
    // Only ready or not: the reason (it names the upstream) goes to the log.
    assert!(not_ready.ends_with("\r\n\r\nNOT READY\n"), "{not_ready}");
    assert!(!not_ready.contains("ws://"), "{not_ready}");
    assert!(http_get(dead.addr(), "/healthz").starts_with("HTTP/1.1 200 OK"));
    let upstream = spawn(Counting { sleep_ms: 0 }, ServerConfig::default());
    let live = spawn(
        Proxy::new(
            upstream.url(),
            fast(),
            "codegraph",
            Box::new(|| Box::new(Passthrough)),
        ),
        ServerConfig::default(),
    );
    let ready = http_get(live.addr(), "/readyz");
    assert!(
        ready.starts_with("HTTP/1.1 200 OK") && ready.ends_with("READY\n"),
        "{ready}"
    );
    // A plain service is always ready.
    assert!(http_get(upstream.addr(), "/readyz").starts_with("HTTP/1.1 200 OK"));
}

/// Counts the websocket connections it is given.
struct Connections(Arc<std::sync::atomic::AtomicUsize>);

impl Service for Connections {
    fn connect(&self) -> (Value, Box<dyn Handler>) {
        self.0.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        Counting { sleep_ms: 0 }.connect()
    }
}

#[test]
fn readyz_probes_reach_the_upstream_at_most_once_per_cache_interval() {
    let count = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let upstream = spawn(Connections(Arc::clone(&count)), ServerConfig::default());
    let proxy = spawn(
        Proxy::new(
            upstream.url(),
            fast(),
            "codegraph",
            Box::new(|| Box::new(Passthrough)),
        ),
        ServerConfig::default(),
    );
    let connections = || count.load(std::sync::atomic::Ordering::SeqCst);
    for _ in 0..5 {
        assert!(http_get(proxy.addr(), "/readyz").starts_with("HTTP/1.1 200 OK"));
    }
    assert_eq!(connections(), 1, "five probes, one upstream connection");
    std::thread::sleep(codegraph_policy::READY_CACHE + Duration::from_millis(100));
    assert!(http_get(proxy.addr(), "/readyz").starts_with("HTTP/1.1 200 OK"));
    assert_eq!(
        connections(),
        2,
        "a probe after the interval asks the upstream again"
    );
}

#[test]
fn past_the_in_flight_byte_budget_a_request_gets_an_openpi_error() {
    let server = spawn(
        Counting { sleep_ms: 600 },
        ServerConfig {
            max_inflight_bytes: 1 << 20,
            ..ServerConfig::default()
        },
    );
    let image = |n: usize| {
        Value::Map(vec![(
            "image".into(),
            Value::NdArray(NdArray::from_u8(vec![n], vec![1; n])),
        )])
    };
    let url = server.url();
    let first = std::thread::spawn(move || {
        let mut client = PolicyClient::connect(&url, fast()).unwrap();
        client
            .infer(&image(700_000))
            .map(|r| r.get("echo_len").cloned())
    });
    std::thread::sleep(Duration::from_millis(200)); // the first one is being handled
    let mut ws = raw_client(&server.url());
    ws.send(Message::binary(encode(&image(700_000)))).unwrap();
    let (text, code) = read_failure(&mut ws);
    assert!(text.starts_with("server busy:"), "{text}");
    assert!(text.contains("limit of 1 MiB"), "{text}");
    assert_eq!(code, Some(1011));
    assert_eq!(first.join().unwrap().unwrap(), Some(Value::Int(700_000)));
    // The budget was given back: the same request now passes.
    let mut client = PolicyClient::connect(&server.url(), fast()).unwrap();
    assert!(client.infer(&image(700_000)).is_ok());
}

#[test]
fn frames_over_the_default_64_mib_are_refused_before_decoding() {
    let server = spawn(Counting { sleep_ms: 0 }, ServerConfig::default());
    let mut ws = raw_client(&server.url());
    let n = codegraph_policy::DEFAULT_MAX_FRAME_BYTES + 1;
    ws.send(Message::binary(vec![0u8; n])).unwrap();
    let (text, code) = read_failure(&mut ws);
    assert!(text.starts_with("bad request:"), "{text}");
    assert!(text.contains(&n.to_string()), "says the size: {text}");
    assert_eq!(code, Some(1011));
}
