//! The client against a Rust test upstream speaking openpi's protocol.

#![allow(clippy::unwrap_used)]

use codegraph_policy::{
    decode, encode, ActionChunkBroker, ClientConfig, CodecLimits, NdArray, PolicyClient,
    PolicyError, Value,
};
use std::net::TcpListener;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tungstenite::Message;

#[derive(Clone, Copy)]
enum Mode {
    /// `(10, 7)` actions filled with the request number.
    Actions,
    /// A text-frame traceback, then close 1011.
    Error,
    /// Drops the connection at the second request.
    DieOnSecond,
    /// Answers with bytes that are not msgpack.
    Garbage,
    /// Waits 1.2 s before answering.
    Slow,
}

fn upstream(mode: Mode) -> (String, Arc<Mutex<Vec<Value>>>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("ws://{}", listener.local_addr().unwrap());
    let seen = Arc::new(Mutex::new(Vec::new()));
    let log = Arc::clone(&seen);
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(stream) = stream else { return };
            let log = Arc::clone(&log);
            std::thread::spawn(move || {
                let Ok(mut ws) = tungstenite::accept(stream) else {
                    return;
                };
                let _ = ws.send(Message::binary(encode(&Value::Map(vec![]))));
                let mut n = 0;
                while let Ok(msg) = ws.read() {
                    let Message::Binary(bytes) = msg else {
                        continue;
                    };
                    n += 1;
                    log.lock()
                        .unwrap()
                        .push(decode(&bytes, &CodecLimits::default()).unwrap());
                    match mode {
                        Mode::Error => {
                            let _ = ws.send(Message::text("Traceback (most recent call last):\n  ...\nValueError: observation/image missing"));
                            let _ = ws.close(Some(tungstenite::protocol::CloseFrame {
                                code: 1011u16.into(),
                                reason: "internal error".into(),
                            }));
                            let _ = ws.flush();
                            return;
                        }
                        Mode::DieOnSecond if n == 2 => return,
                        Mode::Garbage => {
                            let _ = ws.send(Message::binary(vec![0xc1, 0x00, 0x01]));
                            continue;
                        }
                        Mode::Slow => std::thread::sleep(Duration::from_millis(1200)),
                        _ => {}
                    }
                    let actions = NdArray::from_f64(vec![10, 7], &vec![f64::from(n); 70]);
                    let reply = Value::Map(vec![
                        ("actions".into(), Value::NdArray(actions)),
                        (
                            "policy_timing".into(),
                            Value::Map(vec![("infer_ms".into(), Value::Float(3.5))]),
                        ),
                    ]);
                    if ws.send(Message::binary(encode(&reply))).is_err() {
                        return;
                    }
                }
            });
        }
    });
    (url, seen)
}

fn observation() -> Value {
    Value::Map(vec![
        (
            "observation/image".into(),
            Value::NdArray(NdArray {
                dtype: codegraph_policy::DType::U8,
                shape: vec![4, 4, 3],
                data: vec![9; 48].into(),
            }),
        ),
        (
            "observation/state".into(),
            Value::NdArray(NdArray::from_f32(vec![7], &[0.0; 7])),
        ),
        ("prompt".into(), Value::Str("pick up the blue cup".into())),
    ])
}

fn fast() -> ClientConfig {
    ClientConfig {
        connect_attempts: 3,
        backoff_ms: 20,
        infer_timeout: Duration::from_secs(5),
        ping_interval: Duration::from_millis(200),
        ..ClientConfig::default()
    }
}

#[test]
fn metadata_then_inference() {
    let (url, seen) = upstream(Mode::Actions);
    let mut client = PolicyClient::connect(&url, fast()).unwrap();
    assert_eq!(client.metadata(), &Value::Map(vec![]));
    let response = client.infer(&observation()).unwrap();
    assert_eq!(codegraph_policy::actions(&response).unwrap().len(), 10);
    assert_eq!(
        seen.lock().unwrap()[0].get("prompt"),
        Some(&Value::Str("pick up the blue cup".into()))
    );
}

#[test]
fn the_broker_requeries_every_h_ticks() {
    let (url, seen) = upstream(Mode::Actions);
    let mut broker = ActionChunkBroker::new(PolicyClient::connect(&url, fast()).unwrap(), 10);
    let rows: Vec<Vec<f64>> = (0..25)
        .map(|_| broker.act(&observation()).unwrap())
        .collect();
    assert_eq!(seen.lock().unwrap().len(), 3);
    assert_eq!(
        (rows[0][0], rows[9][0], rows[10][0], rows[24][0]),
        (1.0, 1.0, 2.0, 3.0)
    );
    assert_eq!(rows[0].len(), 7);
}

#[test]
fn server_errors_come_back_with_their_traceback() {
    let (url, _) = upstream(Mode::Error);
    let mut client = PolicyClient::connect(&url, fast()).unwrap();
    let err = client.infer(&observation()).unwrap_err();
    assert!(
        matches!(&err, PolicyError::Server { traceback } if traceback.contains("ValueError: observation/image missing")),
        "{err}"
    );
}

#[test]
fn a_server_that_is_down_fails_after_retries() {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let err = PolicyClient::connect(&format!("ws://127.0.0.1:{port}"), fast()).unwrap_err();
    assert!(matches!(&err, PolicyError::Connect { .. }), "{err}");
    assert!(err.to_string().contains(&port.to_string()));
    let err = PolicyClient::connect("http://127.0.0.1:1", fast()).unwrap_err();
    assert!(err.to_string().contains("ws://"), "{err}");
}

#[test]
fn a_server_dying_mid_run_is_reported_and_reconnect_works() {
    let (url, _) = upstream(Mode::DieOnSecond);
    let mut client = PolicyClient::connect(&url, fast()).unwrap();
    assert!(client.infer(&observation()).is_ok());
    let err = client.infer(&observation()).unwrap_err();
    assert!(matches!(err, PolicyError::Disconnected(_)), "{err}");
    client.reconnect().unwrap();
    assert!(client.infer(&observation()).is_ok());
}

#[test]
fn garbage_and_slow_servers() {
    let (url, _) = upstream(Mode::Garbage);
    let mut client = PolicyClient::connect(&url, fast()).unwrap();
    assert!(matches!(
        client.infer(&observation()),
        Err(PolicyError::Codec(_))
    ));
    // A response slower than several ping intervals still arrives (pings go out meanwhile).
    let (url, _) = upstream(Mode::Slow);
    let mut client = PolicyClient::connect(&url, fast()).unwrap();
    assert!(client.infer(&observation()).is_ok());
    let mut impatient = PolicyClient::connect(
        &url,
        ClientConfig {
            infer_timeout: Duration::from_millis(300),
            ..fast()
        },
    )
    .unwrap();
    assert!(matches!(
        impatient.infer(&observation()),
        Err(PolicyError::Timeout(_))
    ));
}

#[test]
fn a_server_that_accepts_and_never_answers_fails_within_the_connect_deadline() {
    // TCP accepted (the kernel's backlog does that), then silence: no handshake reply.
    let silent = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("ws://{}", silent.local_addr().unwrap());
    let config = ClientConfig {
        connect_timeout: Duration::from_millis(300),
        connect_attempts: 4,
        backoff_ms: 20,
        ..fast()
    };
    let err = PolicyClient::connect(&url, config.clone()).unwrap_err();
    assert!(
        matches!(&err, PolicyError::Connect { reason, .. } if reason.contains("handshake did not complete")),
        "{err:?}"
    );
    // Handshake done, metadata never sent.
    let mute = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("ws://{}", mute.local_addr().unwrap());
    std::thread::spawn(move || {
        let (stream, _) = mute.accept().unwrap();
        let _ws = tungstenite::accept(stream).unwrap();
        std::thread::sleep(Duration::from_secs(5));
    });
    let err = PolicyClient::connect(&url, config).unwrap_err();
    assert!(
        matches!(&err, PolicyError::Connect { reason, .. } if reason.contains("no metadata frame")),
        "{err:?}"
    );
    drop(silent);
}

#[test]
fn large_requests_go_out_as_frames_of_at_most_1_mib() {
    // A server that refuses any frame over 1 MiB but takes messages up to 64 MiB: a 20 MiB
    // request only passes if it arrives fragmented, and must arrive whole and unchanged.
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("ws://{}", listener.local_addr().unwrap());
    let server = std::thread::spawn(move || {
        let (stream, _) = listener.accept().unwrap();
        let config = tungstenite::protocol::WebSocketConfig::default()
            .max_frame_size(Some(codegraph_policy::MAX_FRAME_BYTES))
            .max_message_size(Some(64 << 20));
        let mut ws = tungstenite::accept_with_config(stream, Some(config)).unwrap();
        ws.send(Message::binary(encode(&Value::Map(vec![]))))
            .unwrap();
        let Message::Binary(bytes) = ws.read().unwrap() else {
            panic!("not binary")
        };
        let request = decode(&bytes, &CodecLimits::default()).unwrap();
        ws.send(Message::binary(encode(&Value::Map(vec![(
            "actions".into(),
            Value::NdArray(NdArray::from_f64(vec![1, 1], &[0.0])),
        )]))))
        .unwrap();
        request
    });
    let n = 20 << 20;
    let data: Vec<u8> = (0..n).map(|i| (i % 251) as u8).collect();
    let sent = Value::Map(vec![
        (
            "image".into(),
            Value::NdArray(NdArray::from_u8(vec![n], data)),
        ),
        ("prompt".into(), Value::Str("go".into())),
    ]);
    let mut client = PolicyClient::connect(&url, ClientConfig::default()).unwrap();
    client.infer(&sent).unwrap();
    assert_eq!(server.join().unwrap(), sent);
}
