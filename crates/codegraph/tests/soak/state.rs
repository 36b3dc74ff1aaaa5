//! Soak of `codegraph serve --state-dir` (loopback only): two serves share one state
//! directory and one API key in front of the scripted VLA, while
//! - robots run whole episodes, switching serve every few requests: each must see exactly the
//!   steps and subtasks of the same episode run on one serve (no step repeated or skipped, the
//!   newest state wins across processes);
//! - a robot resets its episode again and again, reconnecting to either serve: after a reset it
//!   never resumes the task it abandoned (parked here or on the other serve);
//! - hostile files are planted at task paths before a robot's first request (a FIFO, symlinks
//!   to `/dev/zero` and to a file outside the directory, a 600 MB sparse file, a directory,
//!   garbage, a state of another task): each request is answered as a new task within the
//!   client's timeout and the symlinked file is never written;
//! - clients without the key, with a wrong or empty key, or with two `Authorization` headers
//!   are refused, and `/readyz` (open, no key needed) says only READY.
//!
//! Afterwards both serves are healthy, no temporary file is left, and each peak RSS stayed
//! under a bound.

use super::{http, status_kib};
use codegraph_eval::{actions_from_rows, ground_truth_request, ScriptedVla};
use codegraph_policy::{ClientConfig, PolicyClient, Value};
use codegraph_serve::{ServeEntry, EPISODE_KEY, RESET_KEY};
use codegraph_sim::{Sim, SimConfig, TaskKind};
use codegraph_test_support::{Listening, TempDir};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

const KEY: &str = "soak-state-key";
const TASK: TaskKind = TaskKind::PickPlaceTwice;
/// A robot switches serve after this many requests.
const SWITCH_EVERY: usize = 2;
/// Requests per episode at most (the scripted VLA finishes well within it).
const MAX_REQUESTS: usize = 200;
const RSS_BOUND_MIB: u64 = 256;

fn client_config(api_key: &str) -> ClientConfig {
    ClientConfig {
        connect_attempts: 5,
        backoff_ms: 50,
        infer_timeout: Duration::from_secs(20),
        api_key: Some(api_key.to_owned()),
        ..ClientConfig::default()
    }
}

fn connect(url: &str) -> PolicyClient {
    PolicyClient::connect(url, client_config(KEY)).unwrap()
}

/// One request of `episode`'s robot; the actions move `sim` on.
fn request(client: &mut PolicyClient, sim: &mut Sim, episode: &str, reset: bool) -> ServeEntry {
    let mut request = ground_truth_request(sim, TASK.instruction());
    request.insert(EPISODE_KEY, Value::Str(episode.into()));
    if reset {
        request.insert(RESET_KEY, Value::Bool(true));
    }
    let response = client
        .infer(&request)
        .unwrap_or_else(|e| panic!("episode {episode}: {e}"));
    let entry = ServeEntry::from_response(&response).unwrap();
    let rows = codegraph_policy::actions(&response).unwrap();
    for action in actions_from_rows(&rows).unwrap() {
        sim.step(&action);
    }
    entry
}

/// A whole episode of `seed`, switching between `urls` every `switch_every` requests (a new
/// connection each time). Returns (step, subtask) per request and the resumed flags.
fn episode(
    urls: &[String],
    seed: u64,
    name: &str,
    switch_every: usize,
) -> (Vec<(u64, String)>, Vec<bool>) {
    let mut sim = Sim::new(TASK, seed, SimConfig::default()).unwrap();
    let (mut trace, mut resumed) = (Vec::new(), Vec::new());
    let mut client = connect(&urls[0]);
    for i in 0..MAX_REQUESTS {
        if i > 0 && i % switch_every == 0 {
            client = connect(&urls[(i / switch_every) % urls.len()]);
        }
        let entry = request(&mut client, &mut sim, name, false);
        trace.push((entry.step, entry.subtask.clone()));
        resumed.push(entry.resumed);
        if entry.done {
            return (trace, resumed);
        }
    }
    panic!("episode {name} did not finish in {MAX_REQUESTS} requests: {trace:?}");
}

/// Where serve keeps `episode`'s task (`StateStore::path_for`).
fn task_path(dir: &Path, episode: &str) -> PathBuf {
    let key = format!(
        "{}\0{}",
        TASK.instruction(),
        serde_json::Value::from(episode)
    );
    dir.join(format!(
        "task-{:016x}.json",
        codegraph_core::fnv1a64(key.as_bytes())
    ))
}

/// Plants hostile thing `kind` at `path`; returns its name.
fn plant(kind: usize, path: &Path, victim: &Path, foreign: &[u8]) -> &'static str {
    match kind % 7 {
        0 => {
            let made = std::process::Command::new("mkfifo").arg(path).status();
            assert!(made.unwrap().success(), "mkfifo failed");
            "a FIFO"
        }
        1 => {
            std::os::unix::fs::symlink("/dev/zero", path).unwrap();
            "a symlink to /dev/zero"
        }
        2 => {
            std::os::unix::fs::symlink(victim, path).unwrap();
            "a symlink to a file outside the directory"
        }
        3 => {
            let f = std::fs::File::create(path).unwrap();
            f.set_len(600 << 20).unwrap(); // sparse: no disk used
            "a 600 MB file"
        }
        4 => {
            std::fs::create_dir(path).unwrap();
            "a directory"
        }
        5 => {
            std::fs::write(path, b"{\"schema\": \"codegraph.serve-task/v1\", garbage").unwrap();
            "garbage"
        }
        _ => {
            std::fs::write(path, foreign).unwrap();
            "the state of another task"
        }
    }
}

/// The websocket handshake's status line with these extra header lines.
fn handshake_status(addr: &str, headers: &str) -> String {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    write!(
        s,
        "GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n{headers}\r\n"
    )
    .unwrap();
    let (mut line, mut byte) = (Vec::new(), [0u8; 1]);
    while line.len() < 256 && !line.ends_with(b"\r\n") && s.read(&mut byte).unwrap_or(0) == 1 {
        line.push(byte[0]);
    }
    String::from_utf8_lossy(&line).trim_end().to_owned()
}

#[test]
fn serve_state_dir_survives_hostile_files_resets_and_a_second_serve() {
    let vla = codegraph_policy::Server::bind(
        "127.0.0.1:0",
        Arc::new(ScriptedVla),
        codegraph_policy::ServerConfig::default(),
    )
    .unwrap()
    .spawn()
    .unwrap();
    let upstream = vla.url();
    let dir = TempDir::new("soak-state");
    let state = dir.path().join("state");
    let victim = dir.path().join("victim.txt");
    std::fs::write(&victim, b"not serve's to write").unwrap();
    let state_arg = state.to_string_lossy().into_owned();
    let start = || {
        Listening::start(
            env!("CARGO_BIN_EXE_codegraph"),
            &[
                "serve",
                "--listen",
                "127.0.0.1:0",
                "--upstream",
                &upstream,
                "--reference-planners",
                "--state-dir",
                &state_arg,
                "--api-key",
                KEY,
                "--max-connections-per-address",
                "1000",
            ],
        )
    };
    let serves = [start(), start()];
    let urls: Vec<String> = serves.iter().map(|s| s.url.clone()).collect();
    let both = Arc::new(urls.clone());

    // Robots: each episode once on serve A alone, once switching between A and B.
    let robots: Vec<_> = (0..4u64)
        .map(|seed| {
            let urls = Arc::clone(&both);
            std::thread::spawn(move || {
                let alone = episode(&urls[..1], seed, &format!("alone-{seed}"), MAX_REQUESTS);
                let switching = episode(&urls, seed, &format!("switching-{seed}"), SWITCH_EVERY);
                (seed, alone, switching)
            })
        })
        .collect();

    // A robot that resets: each cycle a reset on one serve, `n` more requests, a reconnect to
    // either serve, which must resume the new task (step n + 1), not an abandoned one parked
    // on either serve (`n` falls from cycle to cycle, so an abandoned task is the further one).
    let resetter = {
        let urls = Arc::clone(&both);
        std::thread::spawn(move || {
            let mut stale = Vec::new();
            for cycle in 0..6usize {
                let n = 3 - (cycle % 3) as u64;
                let mut sim = Sim::new(TASK, 100 + cycle as u64, SimConfig::default()).unwrap();
                let mut client = connect(&urls[cycle % 2]);
                let first = request(&mut client, &mut sim, "resetter", true);
                if first.step != 0 || first.resumed {
                    stale.push(format!("cycle {cycle}: the reset gave {first:?}"));
                }
                for _ in 0..n {
                    request(&mut client, &mut sim, "resetter", false);
                }
                drop(client);
                let mut client = connect(&urls[(cycle / 2) % 2]);
                let next = request(&mut client, &mut sim, "resetter", false);
                if next.step != n + 1 || !next.resumed {
                    stale.push(format!(
                        "cycle {cycle}: after the reset and {n} requests, a reconnect gave step {} (resumed {})",
                        next.step, next.resumed
                    ));
                }
            }
            stale
        })
    };

    // Hostile files at the paths of episodes not started yet.
    let hostile = {
        let (urls, state, victim) = (Arc::clone(&both), state.clone(), victim.clone());
        std::thread::spawn(move || {
            // A real state file, of another episode: copied to a task's path, it must not be
            // resumed as that task.
            let mut sim = Sim::new(TASK, 7, SimConfig::default()).unwrap();
            let mut client = connect(&urls[0]);
            for _ in 0..2 {
                request(&mut client, &mut sim, "foreign", false);
            }
            drop(client);
            let foreign = std::fs::read(task_path(&state, "foreign")).unwrap();
            let mut results = Vec::new();
            for k in 0..14usize {
                let name = format!("hostile-{k}");
                let path = task_path(&state, &name);
                let what = plant(k, &path, &victim, &foreign);
                let mut sim = Sim::new(TASK, 200 + k as u64, SimConfig::default()).unwrap();
                let started = Instant::now();
                let mut client = connect(&urls[k % 2]);
                let first = request(&mut client, &mut sim, &name, false);
                let second = request(&mut client, &mut sim, &name, false);
                let secs = started.elapsed().as_secs_f64();
                let regular = std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_file());
                results.push((what, first.step, first.resumed, second.step, regular, secs));
            }
            results
        })
    };

    // Authorization: refused without the right single header; /readyz tells nothing else.
    let addr = serves[0].addr.clone();
    let mut auth = Vec::new();
    for (case, headers, expect) in [
        ("no key", String::new(), "401"),
        (
            "a wrong key",
            "Authorization: Api-Key wrong\r\n".to_owned(),
            "401",
        ),
        (
            "an empty key",
            "Authorization: Api-Key \r\n".to_owned(),
            "401",
        ),
        (
            "the key and a wrong one",
            format!("Authorization: Api-Key {KEY}\r\nAuthorization: Api-Key wrong\r\n"),
            "401",
        ),
        (
            "a wrong key and the key",
            format!("Authorization: Api-Key wrong\r\nAuthorization: Api-Key {KEY}\r\n"),
            "401",
        ),
        (
            "the key",
            format!("authorization: Api-Key {KEY}\r\n"),
            "101",
        ),
    ] {
        let status = handshake_status(&addr, &headers);
        auth.push((case, status.contains(expect), status));
    }
    let ready = http(&addr, "/readyz").unwrap_or_default();

    let mut failures = Vec::new();
    for robot in robots {
        let (seed, (alone, _), (switching, resumed)) = robot.join().unwrap();
        let steps: Vec<u64> = switching.iter().map(|s| s.0).collect();
        println!(
            "soak-state: seed {seed}: {} requests on one serve, {} switching ({} resumed)",
            alone.len(),
            switching.len(),
            resumed.iter().filter(|r| **r).count()
        );
        if switching != alone {
            failures.push(format!(
                "seed {seed}: switching serves changed the episode: steps {steps:?}"
            ));
        }
        let expected: Vec<bool> = (0..resumed.len())
            .map(|i| i > 0 && i % SWITCH_EVERY == 0)
            .collect();
        if resumed != expected {
            failures.push(format!("seed {seed}: resumed flags {resumed:?}"));
        }
    }
    failures.extend(resetter.join().unwrap());
    for (what, first, first_resumed, second, regular, secs) in hostile.join().unwrap() {
        println!(
            "soak-state: {what} at the task's path: answered as step {first} then {second} in {secs:.2} s"
        );
        if first != 0 || first_resumed || second != 1 || !regular {
            failures.push(format!(
                "{what}: step {first} (resumed {first_resumed}) then {second}; a task file written after: {regular}"
            ));
        }
    }
    for (case, ok, status) in &auth {
        if !ok {
            failures.push(format!("a client with {case}: {status}"));
        }
    }
    let only_ready = ready.starts_with("HTTP/1.1 200 OK") && ready.ends_with("\r\n\r\nREADY\n");
    if !only_ready || ready.contains(&upstream) {
        failures.push(format!("/readyz must say only READY: {ready:?}"));
    }
    if std::fs::read(&victim).unwrap() != b"not serve's to write" {
        failures.push("serve wrote through a symlink to a file outside its directory".into());
    }
    let leftovers: Vec<_> = std::fs::read_dir(&state)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| Path::new(n).extension().is_some_and(|x| x == "tmp"))
        .collect();
    if !leftovers.is_empty() {
        failures.push(format!("temporary files left: {leftovers:?}"));
    }
    for serve in &serves {
        let health = http(&serve.addr, "/healthz").unwrap_or_default();
        if !health.starts_with("HTTP/1.1 200 OK") {
            failures.push(format!("serve {} is not healthy: {health}", serve.addr));
        }
        let peak_mib = status_kib(serve.child.id(), "VmHWM") / 1024;
        println!("soak-state: serve {} peak RSS {peak_mib} MiB", serve.addr);
        if peak_mib == 0 || peak_mib >= RSS_BOUND_MIB {
            failures.push(format!(
                "serve {} peak RSS {peak_mib} MiB (bound {RSS_BOUND_MIB})",
                serve.addr
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
