//! `cargo bench -p codegraph-eval --bench serve`: what `codegraph serve` adds per request.
//! A LIBERO-style request of two 320x240 views with their segmentation (Pick-and-Place Twice,
//! clutter 4): the CodeGraph rewrite alone (perception from the id images, graph update,
//! in-process planner, masking), the msgpack codec, and a loopback round trip to a trivial
//! upstream, direct and through the CodeGraph proxy (compare those two in one run).

#![allow(missing_docs)]

use codegraph_policy::{
    decode, encode, ClientConfig, CodecLimits, PolicyClient, ServerHandle, Value,
};
use codegraph_serve::{StateDirConfig, EPISODE_KEY};
use std::sync::OnceLock;

#[path = "support/mod.rs"]
mod support;

use support::{request, serve, upstream_and_proxy};

fn main() {
    divan::main();
}

#[divan::bench]
fn rewrite(bencher: divan::Bencher) {
    let mut request = request();
    request.insert(EPISODE_KEY, Value::Str("bench".into()));
    let mut t = serve().transform();
    let mut warm = request.clone();
    t.rewrite(&mut warm).unwrap_or_else(|e| panic!("{e}"));
    bencher
        .with_inputs(|| request.clone())
        .bench_local_refs(|r| t.rewrite(r).unwrap_or_else(|e| panic!("{e}")));
}

/// The rewrite when the task is frozen to a state directory after every request (what
/// `--state-dir` adds: tracker and planner state to JSON, write, fsync, rename).
#[divan::bench]
fn rewrite_with_state_dir(bencher: divan::Bencher) {
    let mut request = request();
    request.insert(EPISODE_KEY, Value::Str("bench".into()));
    let dir = std::env::temp_dir().join(format!("codegraph-bench-state-{}", std::process::id()));
    let mut t = serve()
        .with_state_dir(StateDirConfig::new(&dir))
        .unwrap_or_else(|e| panic!("{e}"))
        .transform();
    let mut warm = request.clone();
    t.rewrite(&mut warm).unwrap_or_else(|e| panic!("{e}"));
    bencher
        .with_inputs(|| request.clone())
        .bench_local_refs(|r| t.rewrite(r).unwrap_or_else(|e| panic!("{e}")));
    let _ = std::fs::remove_dir_all(&dir);
}

#[divan::bench]
fn encode_request(bencher: divan::Bencher) {
    let request = request();
    bencher.bench(|| encode(&request));
}

#[divan::bench]
fn decode_request(bencher: divan::Bencher) {
    let bytes = encode(&request());
    bencher.bench(|| decode(&bytes, &CodecLimits::default()).unwrap_or_else(|e| panic!("{e}")));
}

/// The upstream and the proxy in front of it, started once.
fn servers() -> &'static (ServerHandle, ServerHandle) {
    static SERVERS: OnceLock<(ServerHandle, ServerHandle)> = OnceLock::new();
    SERVERS.get_or_init(upstream_and_proxy)
}

#[divan::bench]
fn round_trip_direct(bencher: divan::Bencher) {
    let request = request();
    let mut client = PolicyClient::connect(&servers().0.url(), ClientConfig::default())
        .unwrap_or_else(|e| panic!("{e}"));
    bencher.bench_local(|| client.infer(&request).unwrap_or_else(|e| panic!("{e}")));
}

#[divan::bench]
fn round_trip_through_codegraph_serve(bencher: divan::Bencher) {
    let request = request();
    let mut client = PolicyClient::connect(&servers().1.url(), ClientConfig::default())
        .unwrap_or_else(|e| panic!("{e}"));
    bencher.bench_local(|| client.infer(&request).unwrap_or_else(|e| panic!("{e}")));
}

#[divan::bench]
fn round_trip_direct_tiny(bencher: divan::Bencher) {
    let request = Value::Map(vec![("prompt".into(), Value::Str("x".into()))]);
    let mut client = PolicyClient::connect(&servers().0.url(), ClientConfig::default())
        .unwrap_or_else(|e| panic!("{e}"));
    bencher.bench_local(|| client.infer(&request).unwrap_or_else(|e| panic!("{e}")));
}
