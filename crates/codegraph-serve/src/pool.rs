//! A fixed set of model sessions leased to requests first come, first served.
//!
//! Each session runs one model at a time (ONNX Runtime's `Run` on one session is not shared
//! here), so concurrent robots need several; a lease takes one or more sessions at once and
//! gives them back when dropped. Leases are granted strictly in arrival order (a ticket
//! queue): a robot never waits behind more requests than arrived before it, which a plain
//! mutex, free to wake any waiter, does not promise.

use std::sync::{Condvar, Mutex, MutexGuard, PoisonError};

/// The pool.
pub(crate) struct Pool<T> {
    slots: Vec<Mutex<T>>,
    queue: Mutex<Queue>,
    turn: Condvar,
}

#[derive(Default)]
struct Queue {
    free: Vec<usize>,
    next_ticket: u64,
    serving: u64,
}

/// Sessions leased to one request; returned to the pool when dropped.
pub(crate) struct Lease<'a, T> {
    pool: &'a Pool<T>,
    slots: Vec<usize>,
}

impl<T> Pool<T> {
    /// A pool of `items` (at least one).
    pub(crate) fn new(items: Vec<T>) -> Self {
        let queue = Queue {
            free: (0..items.len()).rev().collect(),
            ..Queue::default()
        };
        Self {
            slots: items.into_iter().map(Mutex::new).collect(),
            queue: Mutex::new(queue),
            turn: Condvar::new(),
        }
    }

    /// How many sessions the pool holds.
    pub(crate) fn len(&self) -> usize {
        self.slots.len()
    }

    fn queue(&self) -> MutexGuard<'_, Queue> {
        // The queue holds plain numbers, valid whatever panicked while it was locked.
        self.queue.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Waits for this caller's turn, then takes `wanted` sessions (clamped to 1..=len).
    pub(crate) fn lease(&self, wanted: usize) -> Lease<'_, T> {
        let wanted = wanted.clamp(1, self.slots.len().max(1));
        let mut queue = self.queue();
        let ticket = queue.next_ticket;
        queue.next_ticket += 1;
        while queue.serving != ticket || queue.free.len() < wanted {
            queue = self
                .turn
                .wait(queue)
                .unwrap_or_else(PoisonError::into_inner);
        }
        let at = queue.free.len() - wanted;
        let slots = queue.free.split_off(at);
        queue.serving += 1;
        drop(queue);
        // The next in line may find enough sessions free already.
        self.turn.notify_all();
        Lease { pool: self, slots }
    }
}

impl<T> Lease<'_, T> {
    /// The leased sessions (locking one never waits: the lease owns it). `Err` for a session
    /// that panicked in an earlier run.
    pub(crate) fn sessions(&self) -> impl Iterator<Item = &Mutex<T>> {
        self.slots.iter().map(|&i| &self.pool.slots[i])
    }
}

impl<T> Drop for Lease<'_, T> {
    fn drop(&mut self) {
        self.pool.queue().free.append(&mut self.slots);
        self.pool.turn.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::time::Duration;

    #[test]
    fn leases_are_granted_in_arrival_order_and_sessions_come_back() {
        let pool = Arc::new(Pool::new(vec![0u32, 1]));
        let first = pool.lease(2);
        assert_eq!(first.sessions().count(), 2);
        let order = Arc::new(Mutex::new(Vec::new()));
        // Five waiters queue behind the lease, in a known order, each for both sessions (so
        // one runs at a time and the order they run in is the order they were served).
        let waiters: Vec<_> = (0..5)
            .map(|i| {
                let (mine, order) = (Arc::clone(&pool), Arc::clone(&order));
                let handle = std::thread::spawn(move || {
                    let lease = mine.lease(2);
                    order.lock().unwrap_or_else(PoisonError::into_inner).push(i);
                    std::thread::sleep(Duration::from_millis(5));
                    drop(lease);
                });
                // Wait until this waiter holds its ticket before starting the next.
                while pool.queue().next_ticket < 2 + i as u64 {
                    std::thread::yield_now();
                }
                handle
            })
            .collect();
        drop(first);
        for w in waiters {
            w.join().unwrap_or_else(|_| panic!("a waiter panicked"));
        }
        let order = order.lock().unwrap_or_else(PoisonError::into_inner).clone();
        assert_eq!(order, [0, 1, 2, 3, 4]);
        assert_eq!(pool.queue().free.len(), 2, "every session is back");
    }

    #[test]
    fn a_lease_asks_for_at_least_one_and_at_most_all() {
        let pool = Pool::new(vec!['a', 'b', 'c']);
        assert_eq!(pool.lease(0).sessions().count(), 1);
        assert_eq!(pool.lease(9).sessions().count(), 3);
        assert_eq!(pool.len(), 3);
    }
}
