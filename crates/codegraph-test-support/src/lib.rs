//! Dev-only helpers shared by CodeGraph's test suites (never a dependency of a library):
//! - [`FakeChat`]: an OpenAI-compatible chat endpoint on 127.0.0.1 that answers scripted
//!   replies and records the request bodies;
//! - [`Recorder`] / [`recorder`] and [`dies_after_one`]: fake openpi upstreams;
//! - [`TempDir`]: a fresh directory, removed on drop;
//! - [`repo`]: the repository root;
//! - [`Listening`]: a server process started and waited for until it listens;
//! - [`schema`]: validators for the JSON Schemas in `schemas/`.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use codegraph_policy::{
    decode, encode, CodecLimits, Handler, HandlerError, NdArray, Server, ServerConfig,
    ServerHandle, Service, Value,
};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// One scripted HTTP answer.
#[derive(Clone, Debug)]
pub struct Reply {
    /// HTTP status.
    pub status: u16,
    /// JSON body.
    pub body: String,
    /// Delay before answering, milliseconds.
    pub delay_ms: u64,
}

impl Reply {
    /// A 200 chat completion whose message is `content`.
    pub fn completion(content: &str) -> Self {
        Self {
            status: 200,
            body: serde_json::json!({"choices": [{"message": {"role": "assistant", "content": content}}]})
                .to_string(),
            delay_ms: 0,
        }
    }

    /// Any status and body.
    pub fn raw(status: u16, body: impl Into<String>) -> Self {
        Self {
            status,
            body: body.into(),
            delay_ms: 0,
        }
    }

    /// The same reply after `ms` milliseconds.
    #[must_use]
    pub fn delayed(mut self, ms: u64) -> Self {
        self.delay_ms = ms;
        self
    }
}

/// A fenced Python block, as an LLM would answer.
pub fn fenced(code: &str) -> String {
    format!("Here is the planner.\n```python\n{code}```\n")
}

/// An OpenAI-compatible endpoint on 127.0.0.1 answering scripted replies in order (the last
/// repeats), one thread per connection so a slow reply holds nothing else up.
#[derive(Debug)]
pub struct FakeChat {
    /// `http://127.0.0.1:PORT/v1`.
    pub url: String,
    requests: Arc<Mutex<Vec<String>>>,
}

impl FakeChat {
    /// Starts serving `replies` (at least one).
    pub fn start(replies: Vec<Reply>) -> Self {
        assert!(!replies.is_empty(), "FakeChat needs a reply");
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!("http://{}/v1", listener.local_addr().unwrap());
        let requests = Arc::new(Mutex::new(Vec::new()));
        let log = Arc::clone(&requests);
        let next = Arc::new(AtomicUsize::new(0));
        std::thread::spawn(move || {
            for stream in listener.incoming() {
                let Ok(mut stream) = stream else { return };
                let (log, replies, next) = (Arc::clone(&log), replies.clone(), Arc::clone(&next));
                std::thread::spawn(move || {
                    let Ok(clone) = stream.try_clone() else {
                        return;
                    };
                    let mut reader = BufReader::new(clone);
                    let mut length = 0usize;
                    loop {
                        let mut line = String::new();
                        if reader.read_line(&mut line).unwrap_or(0) == 0 || line == "\r\n" {
                            break;
                        }
                        if let Some(v) = line.to_ascii_lowercase().strip_prefix("content-length:") {
                            length = v.trim().parse().unwrap_or(0);
                        }
                    }
                    let mut body = vec![0u8; length];
                    let _ = reader.read_exact(&mut body);
                    log.lock()
                        .unwrap()
                        .push(String::from_utf8_lossy(&body).into_owned());
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let reply = replies[i.min(replies.len() - 1)].clone();
                    std::thread::sleep(Duration::from_millis(reply.delay_ms));
                    let _ = write!(
                        stream,
                        "HTTP/1.1 {} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{}",
                        reply.status,
                        reply.body.len(),
                        reply.body
                    );
                });
            }
        });
        Self { url, requests }
    }

    /// Always answers `content` as a completion.
    pub fn answering(content: &str) -> Self {
        Self::start(vec![Reply::completion(content)])
    }

    /// The request bodies so far.
    pub fn requests(&self) -> Vec<String> {
        self.requests.lock().unwrap().clone()
    }

    /// How many requests it has answered (or is answering).
    pub fn calls(&self) -> usize {
        self.requests.lock().unwrap().len()
    }
}

/// Requests seen by a [`Recorder`].
pub type Seen = Arc<Mutex<Vec<Value>>>;

/// A fake VLA upstream: records each request, answers `(10, 7)` actions filled with the
/// request's number (1, 2, ...) and a `policy_timing`.
#[derive(Debug, Default)]
pub struct Recorder {
    seen: Seen,
}

impl Service for Recorder {
    fn connect(&self) -> (Value, Box<dyn Handler>) {
        (
            Value::Map(vec![("model".into(), Value::Str("recorder".into()))]),
            Box::new(Recorder {
                seen: Arc::clone(&self.seen),
            }),
        )
    }
}

impl Handler for Recorder {
    fn infer(&mut self, request: Value) -> Result<Value, HandlerError> {
        let mut seen = self.seen.lock().unwrap();
        seen.push(request);
        let n = seen.len() as f64;
        Ok(Value::Map(vec![
            (
                "actions".into(),
                Value::NdArray(NdArray::from_f64(vec![10, 7], &[n; 70])),
            ),
            (
                "policy_timing".into(),
                Value::Map(vec![("infer_ms".into(), Value::Float(1.0))]),
            ),
        ]))
    }
}

/// Starts a [`Recorder`] on 127.0.0.1.
pub fn recorder() -> (ServerHandle, Seen) {
    let seen = Seen::default();
    let server = spawn(Recorder {
        seen: Arc::clone(&seen),
    });
    (server, seen)
}

/// Serves `service` on 127.0.0.1 (an ephemeral port) with default settings.
pub fn spawn(service: impl Service + 'static) -> ServerHandle {
    Server::bind("127.0.0.1:0", Arc::new(service), ServerConfig::default())
        .and_then(Server::spawn)
        .unwrap()
}

/// An upstream that answers one request, then drops the connection and stops listening.
pub fn dies_after_one() -> String {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("ws://{}", listener.local_addr().unwrap());
    std::thread::spawn(move || {
        let (stream, _) = listener.accept().unwrap();
        drop(listener);
        let mut ws = tungstenite::accept(stream).unwrap();
        ws.send(tungstenite::Message::binary(encode(&Value::Map(vec![]))))
            .unwrap();
        if let Ok(tungstenite::Message::Binary(bytes)) = ws.read() {
            decode(&bytes, &CodecLimits::default()).unwrap();
            let reply = Value::Map(vec![(
                "actions".into(),
                Value::NdArray(NdArray::from_f64(vec![10, 7], &[0.0; 70])),
            )]);
            ws.send(tungstenite::Message::binary(encode(&reply)))
                .unwrap();
        }
    });
    url
}

/// A fresh directory under the system temp dir, removed (with its contents) on drop.
#[derive(Debug)]
pub struct TempDir(PathBuf);

impl TempDir {
    /// `codegraph-{name}-{pid}-{n}`, empty.
    pub fn new(name: &str) -> Self {
        static N: AtomicUsize = AtomicUsize::new(0);
        let path = std::env::temp_dir().join(format!(
            "codegraph-{name}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::SeqCst)
        ));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).unwrap();
        Self(path)
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// A path inside it.
    pub fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// Writes a file inside it; returns its path.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let path = self.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A server process (e.g. `codegraph serve`) that printed `listening on ws://ADDR`; killed on
/// drop. Its stderr keeps being drained so it never blocks on a full pipe.
pub struct Listening {
    pub child: std::process::Child,
    pub url: String,
    pub addr: String,
}

impl Listening {
    /// Runs `program args` and waits for its "listening on ws://ADDR" line on stderr.
    pub fn start(program: impl AsRef<std::ffi::OsStr>, args: &[&str]) -> Self {
        let mut child = std::process::Command::new(program)
            .args(args)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
        let addr = loop {
            let line = lines
                .next()
                .expect("the server exited before listening")
                .unwrap();
            if let Some(rest) = line.split("listening on ws://").nth(1) {
                break rest.split_whitespace().next().unwrap().to_owned();
            }
        };
        std::thread::spawn(move || for _ in lines {});
        Self {
            child,
            url: format!("ws://{addr}"),
            addr,
        }
    }
}

impl Drop for Listening {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A validator for `schemas/{name}`, with every other schema of `schemas/` registered under its
/// `$id` (so `$ref`s between them resolve offline).
pub fn schema(name: &str) -> jsonschema::Validator {
    let dir = repo().join("schemas");
    let read = |path: &Path| -> serde_json::Value {
        let text =
            std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    };
    let mut options = jsonschema::options();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let doc = read(&path);
        if let Some(id) = doc.get("$id").and_then(serde_json::Value::as_str) {
            options = options.with_resource(
                id.to_owned(),
                jsonschema::Resource::from_contents(doc.clone()),
            );
        }
    }
    options
        .build(&read(&dir.join(name)))
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Every error of `value` against `validator`, as text.
pub fn schema_errors(validator: &jsonschema::Validator, value: &serde_json::Value) -> Vec<String> {
    validator
        .iter_errors(value)
        .map(|e| format!("{} at {}", e, e.instance_path()))
        .collect()
}

/// Set (to anything but `0`) where the shared test resources and ONNX Runtime are installed, as
/// `.ci/run` does: a test that would skip for want of them fails instead.
pub const REQUIRE_RESOURCES_ENV: &str = "CODEGRAPH_REQUIRE_TEST_RESOURCES";

fn resources_required() -> bool {
    std::env::var(REQUIRE_RESOURCES_ENV).is_ok_and(|v| !v.is_empty() && v != "0")
}

/// Skips (prints why, returns `None`) or, under [`REQUIRE_RESOURCES_ENV`], fails.
pub fn skip_or_fail<T>(reason: &str) -> Option<T> {
    assert!(
        !resources_required(),
        "{reason}, and {REQUIRE_RESOURCES_ENV} is set"
    );
    eprintln!("skipped: {reason}");
    None
}

/// A file of `../shared/` beside the repository (e.g. `models/yolov5s-seg-dyn.onnx`), or a
/// printed skip reason.
pub fn shared_file(relative: &str) -> Option<PathBuf> {
    let path = repo().join("../shared").join(relative);
    if path.is_file() {
        Some(path)
    } else {
        skip_or_fail(&format!("{} is absent", path.display()))
    }
}

/// The ONNX Runtime library named by `ORT_DYLIB_PATH`, or a printed skip reason.
pub fn onnx_runtime() -> Option<PathBuf> {
    match std::env::var_os("ORT_DYLIB_PATH").map(PathBuf::from) {
        Some(path) if path.is_file() => Some(path),
        Some(path) => skip_or_fail(&format!("ORT_DYLIB_PATH={} is not a file", path.display())),
        None => skip_or_fail("ONNX Runtime is not installed (ORT_DYLIB_PATH is unset)"),
    }
}

/// A directory of `../shared/` beside the repository, or a printed skip reason.
pub fn shared_dir(relative: &str) -> Option<PathBuf> {
    let path = repo().join("../shared").join(relative);
    if path.is_dir() {
        Some(path)
    } else {
        skip_or_fail(&format!("{} is absent", path.display()))
    }
}

/// `Some(())` when `ffmpeg` (or `$CODEGRAPH_FFMPEG`) has libsvtav1 and libdav1d, as lerobot's
/// AV1 videos need; else a printed skip reason.
pub fn ffmpeg_av1() -> Option<()> {
    let bin = std::env::var_os("CODEGRAPH_FFMPEG").unwrap_or_else(|| "ffmpeg".into());
    let has = |what: &str, codec: &str| {
        std::process::Command::new(&bin)
            .args(["-hide_banner", what])
            .output()
            .is_ok_and(|o| {
                String::from_utf8_lossy(&o.stdout)
                    .split_whitespace()
                    .any(|w| w == codec)
            })
    };
    if has("-encoders", "libsvtav1") && has("-decoders", "libdav1d") {
        Some(())
    } else {
        skip_or_fail("ffmpeg with libsvtav1 and libdav1d is not installed (apt install ffmpeg)")
    }
}
