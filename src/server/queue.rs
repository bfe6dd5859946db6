//! The bounded scan input queue: when full, the oldest entry is dropped and counted, so the
//! mapper always works on the newest scans and memory stays bounded.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::Duration;

/// A bounded multi-producer single-consumer queue with a keep-newest drop policy.
#[derive(Debug)]
pub struct LatestQueue<T> {
    inner: Mutex<Inner<T>>,
    ready: Condvar,
    capacity: usize,
}

#[derive(Debug)]
struct Inner<T> {
    items: VecDeque<T>,
    dropped: u64,
    closed: bool,
}

/// What [`LatestQueue::pop_timeout`] found.
#[derive(Debug, PartialEq)]
pub enum Popped<T> {
    /// The oldest entry still queued.
    Item(T),
    /// Nothing arrived within the timeout.
    Timeout,
    /// The queue was closed and is empty.
    Closed,
}

impl<T> LatestQueue<T> {
    /// An empty queue of `capacity` entries (at least 1).
    pub fn new(capacity: usize) -> Self {
        Self {
            inner: Mutex::new(Inner {
                items: VecDeque::with_capacity(capacity.max(1)),
                dropped: 0,
                closed: false,
            }),
            ready: Condvar::new(),
            capacity: capacity.max(1),
        }
    }

    /// Appends `item`; when the queue is full the oldest entry is dropped and returned.
    pub fn push(&self, item: T) -> Option<T> {
        let mut inner = self.lock();
        let dropped = if inner.items.len() == self.capacity {
            inner.dropped += 1;
            inner.items.pop_front()
        } else {
            None
        };
        inner.items.push_back(item);
        drop(inner);
        self.ready.notify_one();
        dropped
    }

    /// Takes the oldest entry, waiting at most `timeout` for one.
    pub fn pop_timeout(&self, timeout: Duration) -> Popped<T> {
        let inner = self.lock();
        let (mut inner, _) = self
            .ready
            .wait_timeout_while(inner, timeout, |i| i.items.is_empty() && !i.closed)
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        match inner.items.pop_front() {
            Some(item) => Popped::Item(item),
            None if inner.closed => Popped::Closed,
            None => Popped::Timeout,
        }
    }

    /// Wakes the consumer; entries still queued are delivered, then [`Popped::Closed`].
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    /// Entries waiting now.
    pub fn len(&self) -> usize {
        self.lock().items.len()
    }

    /// `true` when nothing waits.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The capacity given at construction (at least 1).
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Entries dropped because the queue was full, since construction.
    pub fn dropped(&self) -> u64 {
        self.lock().dropped
    }

    fn lock(&self) -> MutexGuard<'_, Inner<T>> {
        self.inner
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_queue_drops_the_oldest_and_counts_it() {
        let queue = LatestQueue::new(2);
        assert_eq!(queue.push(1), None);
        assert_eq!(queue.push(2), None);
        assert_eq!(queue.push(3), Some(1));
        assert_eq!(queue.dropped(), 1);
        assert_eq!(queue.len(), 2);
        assert_eq!(queue.pop_timeout(Duration::ZERO), Popped::Item(2));
        assert_eq!(queue.pop_timeout(Duration::ZERO), Popped::Item(3));
        assert_eq!(queue.pop_timeout(Duration::from_millis(1)), Popped::Timeout);
    }

    #[test]
    fn close_delivers_the_rest_then_reports_closed() {
        let queue = std::sync::Arc::new(LatestQueue::new(4));
        queue.push("a");
        let consumer = {
            let queue = queue.clone();
            std::thread::spawn(move || {
                let mut seen = Vec::new();
                while let Popped::Item(item) = queue.pop_timeout(Duration::from_secs(5)) {
                    seen.push(item);
                }
                seen
            })
        };
        queue.push("b");
        queue.close();
        let seen = consumer.join().unwrap();
        assert_eq!(seen, ["a", "b"]);
        assert_eq!(queue.pop_timeout(Duration::ZERO), Popped::Closed);
    }
}
