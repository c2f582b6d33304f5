//! The discrete-event queue: events ordered by (time, sequence number), so two events at the same
//! time come out in the order they were scheduled; pending events can be cancelled.

use super::SimTime;
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};

/// The handle of a scheduled event, for cancelling it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct EventId(u64);

/// A queue of events of type `E`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct EventQueue<E> {
    order: BinaryHeap<Reverse<(SimTime, u64)>>,
    pending: BTreeMap<u64, E>,
    next: u64,
    now: SimTime,
}

impl<E> Default for EventQueue<E> {
    fn default() -> Self {
        EventQueue { order: BinaryHeap::new(), pending: BTreeMap::new(), next: 0, now: SimTime::EPOCH }
    }
}

impl<E> EventQueue<E> {
    pub fn new(start: SimTime) -> Self {
        EventQueue { now: start, ..Default::default() }
    }

    /// The time of the last event popped (or the start).
    pub fn now(&self) -> SimTime {
        self.now
    }

    /// Schedules `event` at `at`; an event in the past is scheduled now (time never goes back).
    pub fn schedule(&mut self, at: SimTime, event: E) -> EventId {
        let at = at.max(self.now);
        let seq = self.next;
        self.next += 1;
        self.order.push(Reverse((at, seq)));
        self.pending.insert(seq, event);
        EventId(seq)
    }

    /// Cancels a pending event; returns it, or `None` if it already ran or was cancelled.
    pub fn cancel(&mut self, id: EventId) -> Option<E> {
        self.pending.remove(&id.0)
    }

    /// The next event, advancing the clock to its time.
    pub fn pop(&mut self) -> Option<(SimTime, E)> {
        while let Some(Reverse((t, seq))) = self.order.pop() {
            if let Some(e) = self.pending.remove(&seq) {
                self.now = t;
                return Some((t, e));
            }
        }
        None
    }

    /// The time of the next pending event.
    pub fn peek_time(&mut self) -> Option<SimTime> {
        while let Some(Reverse((t, seq))) = self.order.peek().copied() {
            if self.pending.contains_key(&seq) {
                return Some(t);
            }
            self.order.pop();
        }
        None
    }

    pub fn len(&self) -> usize {
        self.pending.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_then_sequence_order_and_cancellation() {
        let mut q = EventQueue::new(SimTime(0));
        q.schedule(SimTime(20), "c");
        let b = q.schedule(SimTime(10), "b");
        q.schedule(SimTime(10), "b2");
        q.schedule(SimTime(5), "a");
        let gone = q.schedule(SimTime(7), "cancelled");
        assert_eq!(q.cancel(gone), Some("cancelled"));
        assert_eq!(q.cancel(gone), None);
        assert_eq!(q.peek_time(), Some(SimTime(5)));
        let order: Vec<_> = std::iter::from_fn(|| q.pop()).collect();
        assert_eq!(order, vec![(SimTime(5), "a"), (SimTime(10), "b"), (SimTime(10), "b2"), (SimTime(20), "c")]);
        assert_eq!(q.cancel(b), None);
        assert_eq!(q.now(), SimTime(20));
        // The past is now.
        q.schedule(SimTime(1), "late");
        assert_eq!(q.pop(), Some((SimTime(20), "late")));
    }
}
