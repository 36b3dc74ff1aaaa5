//! Admission of incoming TCP connections: a bounded reception for connections that have not
//! sent their HTTP request head yet, and a per-address cap.
//!
//! A connection that idles before its head (slowloris, a port scanner, a half-open socket) must
//! never keep a prober from `GET /healthz`. So when the reception is full, or an address is at
//! its cap, the *oldest* connection still waiting for its head is evicted (its socket is shut
//! down) to admit the new one: a client that sends its head at once is read within
//! milliseconds, so only idlers are ever evicted. An address at its cap with no waiting
//! connection to evict (all its connections are websocket sessions) is refused.

use std::collections::{BTreeMap, HashMap};
use std::net::{IpAddr, Shutdown, TcpStream};
use std::sync::{Arc, Mutex, PoisonError};

/// Where a connection is.
enum Phase {
    /// Its HTTP head is awaited; the clone lets the reception shut it down.
    Waiting(TcpStream),
    /// Its head was read (a websocket session, or an HTTP reply on its way).
    Routed,
}

struct Entry {
    ip: IpAddr,
    phase: Phase,
}

#[derive(Default)]
struct State {
    next_id: u64,
    /// By admission order (ids grow), so the first waiting entry is the oldest.
    entries: BTreeMap<u64, Entry>,
    per_ip: HashMap<IpAddr, usize>,
    waiting: usize,
}

impl State {
    fn remove(&mut self, id: u64) -> Option<Entry> {
        let entry = self.entries.remove(&id)?;
        if let Some(n) = self.per_ip.get_mut(&entry.ip) {
            *n = n.saturating_sub(1);
            if *n == 0 {
                self.per_ip.remove(&entry.ip);
            }
        }
        if matches!(entry.phase, Phase::Waiting(_)) {
            self.waiting = self.waiting.saturating_sub(1);
        }
        Some(entry)
    }

    /// Shuts down the oldest waiting connection (of `ip`, if given); whether there was one.
    fn evict_oldest(&mut self, ip: Option<IpAddr>) -> bool {
        let victim = self
            .entries
            .iter()
            .find(|(_, e)| matches!(e.phase, Phase::Waiting(_)) && ip.is_none_or(|ip| e.ip == ip))
            .map(|(id, _)| *id);
        let Some(id) = victim else { return false };
        if let Some(Entry {
            phase: Phase::Waiting(stream),
            ..
        }) = self.remove(id)
        {
            let _ = stream.shutdown(Shutdown::Both);
        }
        tracing::debug!("evicted a connection that sent no request head");
        true
    }
}

/// Why a connection was not admitted.
#[derive(Debug, PartialEq, Eq)]
pub(crate) enum Refusal {
    /// Its address already has this many connections, none of them waiting.
    AddressFull(usize),
    /// The socket has no peer address or cannot be cloned.
    Socket,
}

/// The admission bookkeeping shared by the accept loop and the connection threads.
#[derive(Clone)]
pub(crate) struct Reception {
    state: Arc<Mutex<State>>,
    max_waiting: usize,
    max_per_address: usize,
}

impl Reception {
    pub(crate) fn new(max_waiting: usize, max_per_address: usize) -> Self {
        Self {
            state: Arc::default(),
            max_waiting: max_waiting.max(1),
            max_per_address: max_per_address.max(1),
        }
    }

    /// Admits `stream` as waiting for its head, evicting older waiting connections as needed.
    pub(crate) fn admit(&self, stream: &TcpStream) -> Result<Ticket, Refusal> {
        let ip = stream.peer_addr().map_err(|_| Refusal::Socket)?.ip();
        let clone = stream.try_clone().map_err(|_| Refusal::Socket)?;
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if state.per_ip.get(&ip).copied().unwrap_or(0) >= self.max_per_address
            && !state.evict_oldest(Some(ip))
        {
            return Err(Refusal::AddressFull(self.max_per_address));
        }
        while state.waiting >= self.max_waiting && state.evict_oldest(None) {}
        let id = state.next_id;
        state.next_id += 1;
        state.entries.insert(
            id,
            Entry {
                ip,
                phase: Phase::Waiting(clone),
            },
        );
        *state.per_ip.entry(ip).or_insert(0) += 1;
        state.waiting += 1;
        Ok(Ticket {
            id,
            state: Arc::clone(&self.state),
        })
    }

    /// Connections admitted and not yet ended.
    #[cfg(test)]
    fn open(&self) -> usize {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .entries
            .len()
    }
}

/// A connection's place in the reception; dropping it (when the connection ends) frees it.
pub(crate) struct Ticket {
    id: u64,
    state: Arc<Mutex<State>>,
}

impl Ticket {
    /// The head was read: the connection can no longer be evicted. `false` if it already was.
    pub(crate) fn routed(&self) -> bool {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        let was_waiting = match state.entries.get_mut(&self.id) {
            None => return false,
            Some(entry) => {
                let was = matches!(entry.phase, Phase::Waiting(_));
                entry.phase = Phase::Routed;
                was
            }
        };
        if was_waiting {
            state.waiting = state.waiting.saturating_sub(1);
        }
        true
    }
}

impl Drop for Ticket {
    fn drop(&mut self) {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        state.remove(self.id);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use std::io::Read;
    use std::net::TcpListener;

    /// A connected pair: (the server side, the client side).
    fn pair(listener: &TcpListener) -> (TcpStream, TcpStream) {
        let client = TcpStream::connect(listener.local_addr().unwrap()).unwrap();
        let (server, _) = listener.accept().unwrap();
        (server, client)
    }

    fn is_closed(mut client: &TcpStream) -> bool {
        client
            .set_read_timeout(Some(std::time::Duration::from_secs(2)))
            .unwrap();
        matches!(client.read(&mut [0u8; 1]), Ok(0) | Err(_))
    }

    #[test]
    fn a_full_reception_evicts_its_oldest_waiting_connection() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let reception = Reception::new(2, 100);
        let (s1, c1) = pair(&listener);
        let (s2, _c2) = pair(&listener);
        let (s3, _c3) = pair(&listener);
        let (s4, _c4) = pair(&listener);
        let t1 = reception.admit(&s1).unwrap();
        let t2 = reception.admit(&s2).unwrap();
        assert!(t2.routed());
        let t3 = reception.admit(&s3).unwrap();
        // Two wait (t1, t3): the fourth evicts t1, the oldest waiting one, not routed t2.
        let _t4 = reception.admit(&s4).unwrap();
        assert!(!t1.routed(), "evicted");
        assert!(t3.routed(), "still there");
        drop(s1);
        assert!(is_closed(&c1));
        assert_eq!(reception.open(), 3);
        drop((t1, t2));
        assert_eq!(reception.open(), 2);
    }

    #[test]
    fn an_address_at_its_cap_evicts_its_own_idler_or_is_refused() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let reception = Reception::new(100, 2);
        let (s1, _c1) = pair(&listener);
        let (s2, _c2) = pair(&listener);
        let (s3, _c3) = pair(&listener);
        let (s4, _c4) = pair(&listener);
        let t1 = reception.admit(&s1).unwrap();
        let t2 = reception.admit(&s2).unwrap();
        assert!(t1.routed() && t2.routed());
        assert_eq!(reception.admit(&s3).err(), Some(Refusal::AddressFull(2)));
        drop(t2);
        let t3 = reception.admit(&s3).unwrap();
        // t3 waits, so a fourth connection from the address evicts it.
        let _t4 = reception.admit(&s4).unwrap();
        assert!(!t3.routed());
        assert_eq!(reception.open(), 2);
    }
}
