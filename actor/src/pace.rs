//! The actor's view of the learner's samples-per-insert limiter: the actor may step while the
//! steps the learner has counted, plus this actor's steps still in flight, stay within what the
//! learner's status allows (docs/architecture.md, "Limiter").
//!
//! In-flight batches are acknowledged when the learner's count of this actor's sequence numbers
//! passes them. A batch that never arrives (learner restarted, router restarted, a network cut)
//! is never acknowledged, so each entry also expires after `INFLIGHT_TTL`: without that, an actor
//! whose last batches were lost would wait forever for acknowledgements that cannot come.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// What the actor needs of the learner's status: its step counts and what it has received of
/// this actor (`None`: nothing yet, or this actor was forgotten).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LearnerView {
    pub env_steps: u64,
    /// `u64::MAX` during warm-up: no limit.
    pub allowed_steps: u64,
    pub mine: Option<Received>,
}

/// This actor's batches as the learner counted them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Received {
    pub batches: u64,
    /// Highest sequence number of the pacing stream received.
    pub last_seq: u64,
}

/// How long a sent batch counts as in flight at most.
pub const INFLIGHT_TTL: Duration = Duration::from_secs(10);
/// In-flight batches remembered at most (older ones are forgotten first).
const MAX_INFLIGHT: usize = 256;
/// How long published experience may go unacknowledged while the learner is visible before the
/// actor says so: what a router's access control denying this actor's puts looks like (Zenoh
/// drops a denied put silently; the sender's `put` still succeeds).
const DELIVERY_GRACE: Duration = Duration::from_secs(10);
const WARN_EVERY: Duration = Duration::from_secs(30);

#[derive(Debug, Clone, Copy)]
struct InFlight {
    seq: u64,
    steps: u64,
    sent: Instant,
}

#[derive(Debug)]
pub struct Pace {
    actor: String,
    learner_timeout: Duration,
    learner: Option<(LearnerView, Instant)>,
    inflight: VecDeque<InFlight>,
    /// This actor's batch count in the learner's status, and when it last changed.
    delivered: u64,
    delivery_seen: Instant,
    last_warning: Option<Instant>,
}

impl Pace {
    pub fn new(actor: &str, learner_timeout: Duration, now: Instant) -> Self {
        Self {
            actor: actor.to_string(),
            learner_timeout,
            learner: None,
            inflight: VecDeque::new(),
            delivered: 0,
            delivery_seen: now,
            last_warning: None,
        }
    }

    /// Records a batch of the pacing team's stream as sent.
    pub fn sent(&mut self, seq: u64, steps: u64, now: Instant) {
        self.inflight.push_back(InFlight {
            seq,
            steps,
            sent: now,
        });
        if self.inflight.len() > MAX_INFLIGHT {
            self.inflight.pop_front();
        }
    }

    /// Takes a learner status. Returns a warning when the learner is visible but has counted
    /// none of this actor's batches for a while (`batches_sent` so far, `waiting` now).
    pub fn on_status(
        &mut self,
        s: LearnerView,
        now: Instant,
        batches_sent: u64,
        waiting: bool,
    ) -> Option<String> {
        let got = s.mine.map_or(0, |c| c.batches);
        self.learner = Some((s, now));
        if got != self.delivered || batches_sent == 0 {
            self.delivered = got;
            self.delivery_seen = now;
            return None;
        }
        let quiet = now.duration_since(self.delivery_seen);
        let recently_warned = self
            .last_warning
            .is_some_and(|t| now.duration_since(t) < WARN_EVERY);
        if quiet <= DELIVERY_GRACE || waiting || recently_warned {
            return None;
        }
        self.last_warning = Some(now);
        Some(format!(
            "experience from actor {} is not reaching the learner ({batches_sent} batches sent, the learner has counted {got} \
             and none for {:.0} s although its status arrives): a router's access control may deny this actor's put \
             (check the router's access_control rules for this user), or the learner rejects it (see its log)",
            self.actor,
            quiet.as_secs_f64()
        ))
    }

    /// Whether to wait before the next step of `step_size` env steps: no fresh learner status is
    /// known, or the learner's count plus this actor's in-flight steps would pass what it allows.
    pub fn must_wait(&mut self, now: Instant, step_size: u64) -> bool {
        let Some((s, seen)) = &self.learner else {
            return true;
        };
        if now.duration_since(*seen) > self.learner_timeout {
            return true;
        }
        let acked = s.mine.map(|c| c.last_seq);
        self.inflight.retain(|b| {
            acked.is_none_or(|last| b.seq > last) && now.duration_since(b.sent) < INFLIGHT_TTL
        });
        let inflight: u64 = self.inflight.iter().map(|b| b.steps).sum();
        s.allowed_steps != u64::MAX && s.env_steps + inflight + step_size > s.allowed_steps
    }

    /// Env steps sent and neither acknowledged nor expired (as of the last `must_wait`).
    pub fn in_flight_steps(&self) -> u64 {
        self.inflight.iter().map(|b| b.steps).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(env_steps: u64, allowed: u64, last_seq: Option<u64>, batches: u64) -> LearnerView {
        LearnerView {
            env_steps,
            allowed_steps: allowed,
            mine: last_seq.map(|last_seq| Received { batches, last_seq }),
        }
    }

    #[test]
    fn waits_until_a_learner_is_seen_and_again_when_it_goes_quiet() {
        let t0 = Instant::now();
        let mut p = Pace::new("a0", Duration::from_secs(5), t0);
        assert!(p.must_wait(t0, 4), "no learner status yet");
        p.on_status(status(0, u64::MAX, None, 0), t0, 0, true);
        assert!(
            !p.must_wait(t0 + Duration::from_secs(1), 4),
            "warm-up: unbounded"
        );
        assert!(
            p.must_wait(t0 + Duration::from_secs(6), 4),
            "status older than the timeout"
        );
    }

    #[test]
    fn in_flight_steps_hold_the_actor_until_acknowledged() {
        let t0 = Instant::now();
        let mut p = Pace::new("a0", Duration::from_secs(60), t0);
        p.on_status(status(100, 200, Some(3), 4), t0, 4, false);
        for seq in 4..8 {
            p.sent(seq, 25, t0); // 100 steps in flight: the learner's 100 + 100 = its allowance
        }
        assert!(p.must_wait(t0, 4));
        // The learner counted seq 4 and 5 (50 steps) and allows no more yet.
        p.on_status(status(150, 200, Some(5), 6), t0, 8, true);
        assert_eq!(
            p.in_flight_steps(),
            100,
            "acknowledgement is applied when deciding"
        );
        assert!(p.must_wait(t0, 4));
        assert_eq!(p.in_flight_steps(), 50);
        p.on_status(status(150, 260, Some(5), 6), t0, 8, true);
        assert!(!p.must_wait(t0, 4), "150 + 50 in flight + 4 fits 260");
    }

    #[test]
    fn lost_batches_stop_counting_after_the_ttl() {
        let t0 = Instant::now();
        let mut p = Pace::new("a0", Duration::from_secs(60), t0);
        p.on_status(status(100, 150, Some(3), 4), t0, 4, false);
        p.sent(4, 25, t0);
        p.sent(5, 25, t0); // both lost: the learner will never count them
        assert!(p.must_wait(t0 + Duration::from_secs(1), 4));
        let later = t0 + INFLIGHT_TTL + Duration::from_secs(1);
        p.on_status(status(100, 150, Some(3), 4), later, 6, true);
        assert!(
            !p.must_wait(later, 4),
            "expired in-flight batches no longer hold the actor"
        );
        assert_eq!(p.in_flight_steps(), 0);
    }

    #[test]
    fn warns_once_when_the_learner_counts_nothing_of_this_actor() {
        let t0 = Instant::now();
        let mut p = Pace::new("a0", Duration::from_secs(60), t0);
        assert!(
            p.on_status(status(0, u64::MAX, None, 0), t0, 3, false)
                .is_none()
        );
        let late = t0 + DELIVERY_GRACE + Duration::from_secs(1);
        let w = p
            .on_status(status(0, u64::MAX, None, 0), late, 30, false)
            .expect("a warning");
        assert!(w.contains("access control"), "{w}");
        assert!(
            p.on_status(
                status(0, u64::MAX, None, 0),
                late + Duration::from_secs(1),
                31,
                false
            )
            .is_none(),
            "rate-limited"
        );
    }
}
