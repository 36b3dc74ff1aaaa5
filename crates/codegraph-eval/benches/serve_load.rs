//! `cargo bench -p codegraph-eval --bench serve_load`: what `codegraph serve` adds to a
//! request's round trip at p50 and p99, with 1 and with 8 robot clients at once. Each client
//! has its own connection (its own graph and planner session) and sends a LIBERO-style request
//! of two 320x240 views with their segmentation (Pick-and-Place Twice, clutter 4) in a closed
//! loop, to a trivial upstream directly and through the CodeGraph proxy (in process, loopback).
//! Direct and proxied runs alternate, twice each, and their samples are pooled; "added" is the
//! difference of the two percentiles. Divan does not report percentiles, hence a plain main.

#![allow(missing_docs)]

#[path = "support/mod.rs"]
mod support;

use support::{request, upstream_and_proxy};

use codegraph_policy::{ClientConfig, PolicyClient, Value};
use codegraph_serve::EPISODE_KEY;
use std::time::Instant;

/// `clients` closed-loop clients, `per_client` requests each after a warm-up; latencies, ms.
fn run(url: &str, clients: usize, per_client: usize) -> Vec<f64> {
    let threads: Vec<_> = (0..clients)
        .map(|c| {
            let url = url.to_owned();
            std::thread::spawn(move || {
                let mut request = request();
                request.insert(EPISODE_KEY, Value::Int(c as i64));
                let mut client = PolicyClient::connect(&url, ClientConfig::default())
                    .unwrap_or_else(|e| panic!("{e}"));
                for _ in 0..20 {
                    client.infer(&request).unwrap_or_else(|e| panic!("{e}"));
                }
                (0..per_client)
                    .map(|_| {
                        let started = Instant::now();
                        client.infer(&request).unwrap_or_else(|e| panic!("{e}"));
                        started.elapsed().as_secs_f64() * 1e3
                    })
                    .collect::<Vec<f64>>()
            })
        })
        .collect();
    threads
        .into_iter()
        .flat_map(|t| t.join().unwrap_or_else(|_| panic!("a client panicked")))
        .collect()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

fn main() {
    // `cargo test --benches` runs this with `--bench` absent: keep that run short.
    let quick = !std::env::args().any(|a| a == "--bench");
    let (upstream, proxy) = upstream_and_proxy();
    println!("| clients | requests | direct p50 / p99 ms | through serve p50 / p99 ms | serve adds p50 / p99 ms |");
    println!("|---|---|---|---|---|");
    for clients in [1, 8] {
        let per_client = if quick { 5 } else { 2400 / clients };
        let (mut direct, mut served) = (Vec::new(), Vec::new());
        for _ in 0..2 {
            direct.extend(run(&upstream.url(), clients, per_client / 2));
            served.extend(run(&proxy.url(), clients, per_client / 2));
        }
        direct.sort_by(f64::total_cmp);
        served.sort_by(f64::total_cmp);
        let (d50, d99) = (percentile(&direct, 0.5), percentile(&direct, 0.99));
        let (s50, s99) = (percentile(&served, 0.5), percentile(&served, 0.99));
        println!(
            "| {clients} | {} + {} | {d50:.2} / {d99:.2} | {s50:.2} / {s99:.2} | {:.2} / {:.2} |",
            direct.len(),
            served.len(),
            s50 - d50,
            s99 - d99
        );
    }
}
