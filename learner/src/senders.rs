//! What the learner remembers per sending actor: batches, steps and the last sequence number,
//! reported back in its status so each actor can tell which of its batches arrived.
//!
//! Bounded: names come from the wire, and a peer that invents a new name per batch must not grow
//! the learner's memory or its status message without limit. Past `capacity` senders the one
//! heard from least recently is forgotten; a live actor is heard from several times a second, so
//! only an idle or invented name is evicted (an evicted live actor gets a fresh entry with its next
//! batch, and its in-flight accounting recovers by expiry: docs/architecture.md, "Limiter").

use std::collections::BTreeMap;

/// What the learner received from one sender.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SenderCounts {
    pub batches: u64,
    /// Joint env steps received on the paced stream.
    pub steps: u64,
    /// Highest sequence number received on the paced stream.
    pub last_seq: u64,
}

/// Senders remembered at most (well inside the status message's map limit).
pub const MAX_SENDERS: usize = 256;

#[derive(Debug, Clone)]
pub struct SenderBook {
    capacity: usize,
    counts: BTreeMap<String, SenderCounts>,
    /// When each sender was last heard, in batches received (a logical clock).
    heard: BTreeMap<String, u64>,
    clock: u64,
    seq_gaps: u64,
    evicted: u64,
}

impl SenderBook {
    pub fn new(capacity: usize) -> Self {
        assert!(capacity > 0, "a sender book needs room for one sender");
        Self {
            capacity,
            counts: BTreeMap::new(),
            heard: BTreeMap::new(),
            clock: 0,
            seq_gaps: 0,
            evicted: 0,
        }
    }

    /// Records one batch of `steps` env steps with sequence number `seq` from `actor`.
    /// `paced`: the batch is on the stream whose steps and sequence numbers are followed.
    pub fn record(&mut self, actor: &str, seq: u64, steps: u64, paced: bool) {
        if !self.counts.contains_key(actor) && self.counts.len() >= self.capacity {
            self.evict_oldest();
        }
        self.clock += 1;
        self.heard.insert(actor.to_string(), self.clock);
        let c = self.counts.entry(actor.to_string()).or_default();
        if paced && c.steps > 0 && seq != c.last_seq + 1 {
            self.seq_gaps += 1;
        }
        c.batches += 1;
        if paced {
            c.last_seq = seq;
            c.steps += steps;
        }
    }

    fn evict_oldest(&mut self) {
        if let Some(name) = self
            .heard
            .iter()
            .min_by_key(|&(_, &t)| t)
            .map(|(n, _)| n.clone())
        {
            self.heard.remove(&name);
            self.counts.remove(&name);
            self.evicted += 1;
        }
    }

    pub fn counts(&self) -> &BTreeMap<String, SenderCounts> {
        &self.counts
    }

    /// Paced batches whose sequence number did not follow the sender's previous one.
    pub fn seq_gaps(&self) -> u64 {
        self.seq_gaps
    }

    /// Senders forgotten to stay within capacity.
    pub fn evicted(&self) -> u64 {
        self.evicted
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_follow_the_paced_stream_and_gaps() {
        let mut b = SenderBook::new(4);
        b.record("a0", 0, 25, true);
        b.record("a0", 0, 25, false); // another team's stream: counted as a batch only
        b.record("a0", 1, 25, true);
        b.record("a0", 3, 25, true);
        let c = &b.counts()["a0"];
        assert_eq!((c.batches, c.steps, c.last_seq), (4, 75, 3));
        assert_eq!(b.seq_gaps(), 1);
    }

    #[test]
    fn a_flood_of_names_keeps_the_book_bounded_and_the_live_sender() {
        let mut b = SenderBook::new(8);
        for i in 0..10_000u64 {
            b.record(&format!("fake-{i}"), 0, 1, true);
            if i % 4 == 0 {
                b.record("live", i / 4, 25, true);
            }
        }
        assert_eq!(b.counts().len(), 8);
        assert!(
            b.counts().contains_key("live"),
            "the sender heard most often stays"
        );
        assert_eq!(b.counts()["live"].last_seq, 9_999 / 4);
        assert_eq!(b.evicted(), 10_001 - 8);
    }
}
