//! Soak and fault test of the `codegraph serve` binary (loopback only, ~20 s): robot clients
//! send simulator frames through serve to a stand-in upstream that is killed and restarted,
//! stalls past serve's upstream timeout and answers garbage, while idle TCP sockets, idle
//! websockets and oversized frames arrive and `/healthz` is probed. Every request must be
//! answered or get an openpi error (text frame, close 1011); afterwards no slot has leaked,
//! serve is healthy and ready, and its peak RSS stayed under a stated bound. The figures are
//! printed (`cargo test -p codegraph --test soak -- --nocapture`). `state.rs` soaks the state
//! directory: hostile files at task paths, resets, two serves sharing one directory, hostile
//! `Authorization` headers.

#![allow(clippy::unwrap_used)]

mod state;

use codegraph_eval::ground_truth_request;
use codegraph_policy::{encode, ClientConfig, NdArray, PolicyClient, PolicyError, Value};
use codegraph_sim::{Sim, SimConfig, TaskKind};
use codegraph_test_support::{repo, Listening};
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tungstenite::Message;

/// What the stand-in upstream does with a request.
const NORMAL: u8 = 0;
const STALL: u8 = 1;
const GARBAGE: u8 = 2;

/// A stand-in openpi upstream on a fixed port that can be killed (listener closed, every
/// connection shut down) and restarted, and switched between answering, stalling for 3 s and
/// answering bytes that are not msgpack.
struct Chaos {
    port: u16,
    mode: Arc<AtomicU8>,
    up: Arc<AtomicBool>,
    connections: Arc<Mutex<Vec<TcpStream>>>,
    served: Arc<AtomicUsize>,
}

impl Chaos {
    fn start() -> Self {
        let port = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let chaos = Self {
            port,
            mode: Arc::new(AtomicU8::new(NORMAL)),
            up: Arc::new(AtomicBool::new(false)),
            connections: Arc::default(),
            served: Arc::default(),
        };
        chaos.restart();
        chaos
    }

    fn url(&self) -> String {
        format!("ws://127.0.0.1:{}", self.port)
    }

    fn restart(&self) {
        // std sets SO_REUSEADDR on Unix, so the port can be bound again at once.
        let listener = TcpListener::bind(("127.0.0.1", self.port)).unwrap();
        listener.set_nonblocking(true).unwrap();
        self.up.store(true, Ordering::SeqCst);
        let (up, mode, connections, served) = (
            Arc::clone(&self.up),
            Arc::clone(&self.mode),
            Arc::clone(&self.connections),
            Arc::clone(&self.served),
        );
        std::thread::spawn(move || {
            while up.load(Ordering::SeqCst) {
                let Ok((stream, _)) = listener.accept() else {
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                };
                stream.set_nonblocking(false).unwrap();
                connections
                    .lock()
                    .unwrap()
                    .push(stream.try_clone().unwrap());
                let (mode, served) = (Arc::clone(&mode), Arc::clone(&served));
                std::thread::spawn(move || upstream_connection(stream, &mode, &served));
            }
        });
    }

    fn kill(&self) {
        self.up.store(false, Ordering::SeqCst);
        for s in self.connections.lock().unwrap().drain(..) {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
        std::thread::sleep(Duration::from_millis(20)); // the accept loop has let go of the port
    }

    fn set(&self, mode: u8) {
        self.mode.store(mode, Ordering::SeqCst);
    }
}

fn upstream_connection(stream: TcpStream, mode: &AtomicU8, served: &AtomicUsize) {
    let config = tungstenite::protocol::WebSocketConfig::default()
        .max_message_size(Some(64 << 20))
        .max_frame_size(Some(64 << 20));
    let Ok(mut ws) = tungstenite::accept_with_config(stream, Some(config)) else {
        return;
    };
    if ws
        .send(Message::binary(encode(&Value::Map(vec![]))))
        .is_err()
    {
        return;
    }
    let actions = encode(&Value::Map(vec![(
        "actions".into(),
        Value::NdArray(NdArray::from_f64(vec![10, 5], &[0.0; 50])),
    )]));
    loop {
        match ws.read() {
            Ok(Message::Binary(_)) => {}
            Ok(_) => continue,
            Err(_) => return,
        }
        let reply = match mode.load(Ordering::SeqCst) {
            STALL => {
                std::thread::sleep(Duration::from_secs(3));
                actions.clone()
            }
            GARBAGE => b"\xc1 this is not msgpack".to_vec(),
            _ => actions.clone(),
        };
        if ws.send(Message::binary(reply)).is_err() {
            return;
        }
        served.fetch_add(1, Ordering::SeqCst);
    }
}

/// How each robot request ended.
#[derive(Default, Debug)]
struct Outcomes {
    answered: usize,
    /// openpi errors by cause.
    upstream_down: usize,
    upstream_timeout: usize,
    upstream_garbage: usize,
    other_openpi: Vec<String>,
    /// Neither an answer nor an openpi error: must stay empty.
    lost: Vec<String>,
    round_trip_ms: Vec<f64>,
}

fn classify(outcomes: &Mutex<Outcomes>, result: Result<Value, PolicyError>, ms: f64) {
    let mut o = outcomes.lock().unwrap();
    match result {
        Ok(r) if codegraph_policy::actions(&r).is_ok() => {
            o.answered += 1;
            o.round_trip_ms.push(ms);
        }
        Ok(r) => o.lost.push(format!("a response without actions: {r:?}")),
        Err(PolicyError::Server { traceback }) => {
            if traceback.contains("unavailable") || traceback.contains("disconnected") {
                o.upstream_down += 1;
            } else if traceback.contains("no response within") {
                o.upstream_timeout += 1;
            } else if traceback.contains("msgpack") {
                o.upstream_garbage += 1;
            } else {
                o.other_openpi
                    .push(traceback.lines().next().unwrap_or("").to_owned());
            }
        }
        Err(e) => o.lost.push(e.to_string()),
    }
}

fn status_kib(pid: u32, key: &str) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with(key))
        .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        .unwrap_or(0)
}

fn http(addr: &str, path: &str) -> Option<String> {
    let mut s = TcpStream::connect(addr).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(2))).ok()?;
    write!(s, "GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").ok()?;
    let mut out = String::new();
    s.read_to_string(&mut out).ok()?;
    Some(out)
}

const CLIENTS: usize = 6;
const MAX_CLIENTS: usize = 12;
/// Peak RSS serve may reach in this run (its requests are ~1 MiB; about 15 are in flight).
const RSS_BOUND_MIB: u64 = 256;

#[test]
fn serve_survives_upstream_faults_and_hostile_clients() {
    let chaos = Chaos::start();
    let planner = repo().join("planners/pick_place_twice.py");
    let serve = Listening::start(
        env!("CARGO_BIN_EXE_codegraph"),
        &[
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--upstream",
            &chaos.url(),
            "--planner",
            &planner.to_string_lossy(),
            "--max-clients",
            &MAX_CLIENTS.to_string(),
            // Everything here comes from 127.0.0.1.
            "--max-connections-per-address",
            "1000",
            "--upstream-timeout-secs",
            "1",
            "--upstream-connect-timeout-secs",
            "1",
            "--idle-timeout-secs",
            "3",
            "--max-frame-mb",
            "8",
        ],
    );
    let pid = serve.child.id();
    let idle_rss_kib = status_kib(pid, "VmRSS");
    let stop = Arc::new(AtomicBool::new(false));
    let outcomes = Arc::new(Mutex::new(Outcomes::default()));

    // Robot clients: each its own episode, reconnecting after an openpi error closes it.
    let clients: Vec<_> = (0..CLIENTS)
        .map(|c| {
            let (stop, outcomes, url) =
                (Arc::clone(&stop), Arc::clone(&outcomes), serve.url.clone());
            std::thread::spawn(move || {
                let sim =
                    Sim::new(TaskKind::PickPlaceTwice, c as u64, SimConfig::default()).unwrap();
                let mut request =
                    ground_truth_request(&sim, TaskKind::PickPlaceTwice.instruction());
                request.insert("codegraph/episode", Value::Int(c as i64));
                let config = ClientConfig {
                    connect_attempts: 5,
                    backoff_ms: 50,
                    infer_timeout: Duration::from_secs(10),
                    ..ClientConfig::default()
                };
                let mut client = None;
                while !stop.load(Ordering::SeqCst) {
                    let live = match client.as_mut() {
                        Some(c) => c,
                        None => client.insert(PolicyClient::connect(&url, config.clone()).unwrap()),
                    };
                    let started = Instant::now();
                    let result = live.infer(&request);
                    if result.is_err() {
                        client = None; // serve closed it after the error frame
                    }
                    classify(&outcomes, result, started.elapsed().as_secs_f64() * 1e3);
                }
            })
        })
        .collect();

    // Hostile traffic: idle TCP sockets held all along, idle websockets, oversized frames.
    let idlers: Vec<TcpStream> = (0..40)
        .map(|_| TcpStream::connect(&serve.addr).unwrap())
        .collect();
    let hostile = {
        let (stop, url) = (Arc::clone(&stop), serve.url.clone());
        std::thread::spawn(move || {
            let (mut oversized_refused, mut idle_closed) = (0, 0);
            while !stop.load(Ordering::SeqCst) {
                let (mut idle, _) = tungstenite::connect(&url).unwrap();
                let (mut big, _) = tungstenite::connect(&url).unwrap();
                let _ = big.read(); // metadata
                let _ = big.send(Message::binary(vec![0u8; 9 << 20]));
                let mut text = String::new();
                while let Ok(m) = big.read() {
                    if let Message::Text(t) = m {
                        text = t.to_string();
                    }
                }
                if text.starts_with("bad request") {
                    oversized_refused += 1;
                }
                // The idle session is closed by serve's idle timeout (3 s).
                let deadline = Instant::now() + Duration::from_secs(6);
                while Instant::now() < deadline {
                    match idle.read() {
                        Ok(Message::Close(_)) | Err(_) => {
                            idle_closed += 1;
                            break;
                        }
                        Ok(_) => {}
                    }
                }
            }
            (oversized_refused, idle_closed)
        })
    };
    let prober = {
        let (stop, addr) = (Arc::clone(&stop), serve.addr.clone());
        std::thread::spawn(move || {
            let (mut ok, mut failed, mut worst_ms) = (0, 0, 0.0f64);
            while !stop.load(Ordering::SeqCst) {
                let started = Instant::now();
                match http(&addr, "/healthz") {
                    Some(r) if r.starts_with("HTTP/1.1 200 OK") => ok += 1,
                    _ => failed += 1,
                }
                worst_ms = worst_ms.max(started.elapsed().as_secs_f64() * 1e3);
                std::thread::sleep(Duration::from_millis(50));
            }
            (ok, failed, worst_ms)
        })
    };

    // The upstream's schedule: normal, stall, normal, garbage, normal, killed, restarted...
    let mut peak_seen_kib = 0;
    let mut sample = || peak_seen_kib = peak_seen_kib.max(status_kib(pid, "VmRSS"));
    for (mode, secs) in [
        ("normal", 2.0),
        ("stall", 2.0),
        ("normal", 1.5),
        ("garbage", 1.5),
        ("normal", 1.5),
        ("kill", 2.0),
        ("normal", 1.5),
        ("stall", 1.5),
        ("kill", 1.5),
        ("normal", 2.5),
    ] {
        match mode {
            "kill" => chaos.kill(),
            other => {
                if !chaos.up.load(Ordering::SeqCst) {
                    chaos.restart();
                }
                chaos.set(match other {
                    "stall" => STALL,
                    "garbage" => GARBAGE,
                    _ => NORMAL,
                });
            }
        }
        let until = Instant::now() + Duration::from_secs_f64(secs);
        while Instant::now() < until {
            sample();
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    stop.store(true, Ordering::SeqCst);
    for c in clients {
        c.join().unwrap();
    }
    let (oversized_refused, idle_closed) = hostile.join().unwrap();
    let (probes_ok, probes_failed, probe_worst_ms) = prober.join().unwrap();
    drop(idlers);
    std::thread::sleep(Duration::from_millis(300));

    // Afterwards: healthy, ready, and every slot free (all MAX_CLIENTS connect at once).
    let health = http(&serve.addr, "/healthz").unwrap_or_default();
    let ready = http(&serve.addr, "/readyz").unwrap_or_default();
    let slots: Vec<_> = (0..MAX_CLIENTS)
        .map(|_| PolicyClient::connect(&serve.url, ClientConfig::default()))
        .collect();
    let free_slots = slots.iter().filter(|c| c.is_ok()).count();
    let peak_kib = status_kib(pid, "VmHWM");

    let mut o = outcomes.lock().unwrap();
    o.round_trip_ms.sort_by(f64::total_cmp);
    let pct = |p: f64| {
        let v = &o.round_trip_ms;
        v.get(((v.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let total = o.answered
        + o.upstream_down
        + o.upstream_timeout
        + o.upstream_garbage
        + o.other_openpi.len()
        + o.lost.len();
    println!(
        "soak: {total} requests from {CLIENTS} clients: {} answered (round trip p50 {:.1} ms, p99 {:.1} ms), openpi errors: {} upstream down, {} upstream timeout, {} upstream garbage, {} other {:?}; lost: {:?}",
        o.answered, pct(0.5), pct(0.99), o.upstream_down, o.upstream_timeout, o.upstream_garbage,
        o.other_openpi.len(), o.other_openpi.first(), o.lost
    );
    println!(
        "soak: upstream answered {}; oversized frames refused {oversized_refused}; idle websockets closed {idle_closed}; /healthz {probes_ok} ok, {probes_failed} failed, worst {probe_worst_ms:.1} ms; serve RSS idle {} MiB, peak {} MiB (bound {RSS_BOUND_MIB} MiB); free slots after: {free_slots}/{MAX_CLIENTS}",
        chaos.served.load(Ordering::SeqCst),
        idle_rss_kib / 1024,
        peak_kib.max(peak_seen_kib) / 1024
    );
    assert!(
        o.lost.is_empty(),
        "requests neither answered nor refused: {:?}",
        o.lost
    );
    assert!(
        o.other_openpi.is_empty(),
        "unexpected errors: {:?}",
        o.other_openpi
    );
    assert!(o.answered > 50, "too few answered: {}", o.answered);
    for (what, n) in [
        ("upstream down", o.upstream_down),
        ("upstream timeout", o.upstream_timeout),
        ("upstream garbage", o.upstream_garbage),
        ("oversized frames refused", oversized_refused),
        ("idle websockets closed", idle_closed),
    ] {
        assert!(
            n > 0,
            "the fault `{what}` never happened: the soak did not test it"
        );
    }
    assert_eq!(probes_failed, 0, "/healthz failed during the soak");
    assert!(health.starts_with("HTTP/1.1 200 OK"), "{health}");
    assert!(ready.starts_with("HTTP/1.1 200 OK"), "{ready}");
    assert_eq!(free_slots, MAX_CLIENTS, "a slot leaked");
    assert!(
        peak_kib > 0,
        "serve's peak RSS could not be read from /proc/{pid}/status, so its bound is unchecked"
    );
    assert!(
        peak_kib / 1024 < RSS_BOUND_MIB,
        "peak RSS {} MiB over the bound",
        peak_kib / 1024
    );
}
