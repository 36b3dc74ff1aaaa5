//! A byte budget shared by every connection of a server: request bytes being decoded or
//! handled. Past it a request is refused with an openpi error instead of growing memory
//! until the host kills the process.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// The bytes in flight across connections, against a limit.
#[derive(Clone, Debug)]
pub(crate) struct ByteBudget {
    used: Arc<AtomicUsize>,
    limit: usize,
}

/// Bytes taken from a [`ByteBudget`]; given back on drop.
#[derive(Debug)]
pub(crate) struct Held {
    used: Arc<AtomicUsize>,
    bytes: usize,
}

impl Drop for Held {
    fn drop(&mut self) {
        self.used.fetch_sub(self.bytes, Ordering::SeqCst);
    }
}

impl ByteBudget {
    pub(crate) fn new(limit: usize) -> Self {
        Self {
            used: Arc::default(),
            limit,
        }
    }

    /// Takes `bytes`, or says how many are in flight already.
    pub(crate) fn take(&self, bytes: usize) -> Result<Held, usize> {
        self.used
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |used| {
                used.checked_add(bytes).filter(|&total| total <= self.limit)
            })
            .map(|_| Held {
                used: Arc::clone(&self.used),
                bytes,
            })
    }

    /// The limit, bytes.
    pub(crate) fn limit(&self) -> usize {
        self.limit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_are_given_back_when_dropped() {
        let budget = ByteBudget::new(10);
        let a = budget.take(6);
        assert!(a.is_ok());
        assert_eq!(budget.take(5).err(), Some(6));
        drop(a);
        assert!(budget.take(10).is_ok());
        assert!(budget.take(usize::MAX).is_err(), "no overflow");
    }
}
