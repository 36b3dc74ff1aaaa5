//! The HTTP side of the server: routing a request head (`/healthz`, `/readyz`, a websocket
//! upgrade, anything else), the openpi API-key check, and plain replies.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

/// What the HTTP request head asks for.
#[derive(Debug, PartialEq, Eq)]
pub(crate) enum Route {
    Health,
    Ready,
    Websocket {
        /// The value of the `Authorization` header, if any.
        authorization: Option<String>,
    },
    NotWebsocket,
    Malformed,
}

/// Peeks (without consuming) the request head, so the websocket handshake can still read it;
/// returns the route and the bytes peeked.
pub(crate) fn route(stream: &TcpStream, timeout: Duration) -> (Route, usize) {
    let deadline = Instant::now() + timeout;
    let mut buf = vec![0u8; 16 * 1024];
    loop {
        let n = match stream.peek(&mut buf) {
            Ok(0) | Err(_) => return (Route::Malformed, 0),
            Ok(n) => n,
        };
        let head = &buf[..n];
        if let Some(end) = head.windows(4).position(|w| w == b"\r\n\r\n") {
            return (classify(&String::from_utf8_lossy(&head[..end])), n);
        }
        if n == buf.len() || Instant::now() > deadline {
            return (Route::Malformed, n);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn classify(head: &str) -> Route {
    let mut lines = head.lines();
    let mut request = lines.next().unwrap_or_default().split_whitespace();
    let (Some(_method), Some(target)) = (request.next(), request.next()) else {
        return Route::Malformed;
    };
    let path = target.split('?').next().unwrap_or(target);
    if path == "/healthz" {
        return Route::Health;
    }
    if path == "/readyz" {
        return Route::Ready;
    }
    let (mut upgrade, mut authorization, mut authorizations) = (false, None, 0u32);
    for (k, v) in lines.filter_map(|l| l.split_once(':')) {
        let key = k.trim();
        if key.eq_ignore_ascii_case("upgrade") && v.to_ascii_lowercase().contains("websocket") {
            upgrade = true;
        } else if key.eq_ignore_ascii_case("authorization") {
            authorizations += 1;
            authorization = Some(v.trim().to_owned());
        }
    }
    // Two `Authorization` headers are no authorization: which one counts would be a guess
    // (and a proxy in front may have added one).
    if authorizations > 1 {
        authorization = None;
    }
    if upgrade {
        Route::Websocket { authorization }
    } else {
        Route::NotWebsocket
    }
}

/// Whether `given` (an `Authorization` header value) is `Api-Key KEY`, compared in time that does
/// not depend on where they differ.
pub(crate) fn authorized(given: Option<&str>, key: &str) -> bool {
    let expected = format!("Api-Key {key}");
    let given = given.unwrap_or_default().as_bytes();
    let expected = expected.as_bytes();
    let mut diff = u8::from(given.len() != expected.len());
    for (i, e) in expected.iter().enumerate() {
        diff |= e ^ given.get(i).copied().unwrap_or(0);
    }
    diff == 0
}

/// Answers a plain HTTP request and closes. The peeked request bytes are consumed first: closing
/// a socket with unread input would reset the connection before the client reads the reply.
pub(crate) fn http_reply(mut stream: &TcpStream, peeked: usize, status: &str, body: &str) {
    let mut sink = vec![0u8; peeked];
    let _ = stream.read_exact(&mut sink);
    let _ = write!(
        stream,
        "HTTP/1.1 {status}\r\nContent-Type: text/plain\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = stream.flush();
    let _ = stream.shutdown(std::net::Shutdown::Write);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn routes_health_websocket_and_plain_http() {
        assert_eq!(classify("GET /healthz HTTP/1.1\r\nHost: x"), Route::Health);
        assert_eq!(classify("GET /healthz?probe=1 HTTP/1.1"), Route::Health);
        assert_eq!(classify("GET /readyz HTTP/1.1\r\nHost: x"), Route::Ready);
        let twice = "GET / HTTP/1.1\r\nUpgrade: websocket\r\nAuthorization: Api-Key a\r\nAuthorization: Api-Key b";
        assert_eq!(
            classify(twice),
            Route::Websocket {
                authorization: None
            }
        );
        assert_eq!(
            classify("GET / HTTP/1.1\r\nHost: x\r\nConnection: Upgrade\r\nUpgrade: WebSocket"),
            Route::Websocket {
                authorization: None
            }
        );
        assert_eq!(
            classify("GET / HTTP/1.1\r\nUpgrade: websocket\r\nauthorization:  Api-Key k "),
            Route::Websocket {
                authorization: Some("Api-Key k".into())
            }
        );
        assert_eq!(classify("GET / HTTP/1.1\r\nHost: x"), Route::NotWebsocket);
        assert_eq!(classify("garbage"), Route::Malformed);
        assert_eq!(classify(""), Route::Malformed);
    }

    #[test]
    fn the_key_must_match_exactly() {
        assert!(authorized(Some("Api-Key k3y"), "k3y"));
        for bad in [
            None,
            Some(""),
            Some("Api-Key k3"),
            Some("Api-Key k3yy"),
            Some("api-key k3y"),
            Some("Bearer k3y"),
        ] {
            assert!(!authorized(bad, "k3y"), "{bad:?}");
        }
    }
}
