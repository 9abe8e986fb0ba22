//! Samples-per-insert limiter: keeps the ratio of learner updates to collected env steps at the
//! configured value however many actors feed the learner (as Reverb's rate limiter does). The
//! learner may update only while it is behind the ratio; actors must wait while they are ahead.

/// Ratio bookkeeping; counts are env steps (one joint step per team per env step).
#[derive(Debug, Clone)]
pub struct Limiter {
    updates_per_step: f64,
    /// How many env steps actors may run ahead of the learner before they must wait.
    slack_steps: u64,
    /// Env steps collected when warm-up ended; `None` while warming up.
    warmup_end: Option<u64>,
}

impl Limiter {
    pub fn new(updates_per_step: f64, slack_steps: u64) -> Self {
        Self {
            updates_per_step,
            slack_steps,
            warmup_end: None,
        }
    }

    pub fn warming_up(&self) -> bool {
        self.warmup_end.is_none()
    }

    /// Ends warm-up at `collected` env steps with `updates` already done (0 on a fresh run; a
    /// resumed run's count after its refill): the ratio counts from here, so the steps collected
    /// while warming up are not owed updates. Later calls keep the first value.
    pub fn end_warmup(&mut self, collected: u64, updates: u64) {
        let paid = (updates as f64 / self.updates_per_step).ceil() as u64;
        self.warmup_end
            .get_or_insert(collected.saturating_sub(paid));
    }

    /// Warms up again (a resumed run refills its replay before it updates).
    pub fn restart_warmup(&mut self) {
        self.warmup_end = None;
    }

    pub fn warmup_end(&self) -> Option<u64> {
        self.warmup_end
    }

    /// Whether one more update keeps the ratio at or below the target.
    pub fn may_update(&self, collected: u64, updates: u64) -> bool {
        match self.warmup_end {
            None => false,
            Some(w) => {
                (updates + 1) as f64 <= self.updates_per_step * collected.saturating_sub(w) as f64
            }
        }
    }

    /// Whether the learner takes a batch of `steps` env steps when `collected` have arrived:
    /// always in warm-up, afterwards while the total stays within `allowed_steps + overshoot`.
    /// Refusing what lies beyond is what keeps a sender that ignores the pace (a flood) from
    /// running up a debt of updates that every paced actor would then wait on.
    pub fn takes(&self, collected: u64, steps: u64, updates: u64, overshoot: u64) -> bool {
        collected.saturating_add(steps) <= self.allowed_steps(updates).saturating_add(overshoot)
    }

    /// Env steps the actors may have delivered in total by now; unbounded during warm-up.
    pub fn allowed_steps(&self, updates: u64) -> u64 {
        match self.warmup_end {
            None => u64::MAX,
            Some(w) => {
                w + (updates as f64 / self.updates_per_step).ceil() as u64 + self.slack_steps
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_updates_during_warmup_and_actors_unbounded() {
        let l = Limiter::new(1.0, 64);
        assert!(!l.may_update(10_000, 0));
        assert_eq!(l.allowed_steps(0), u64::MAX);
    }

    #[test]
    fn ratio_is_enforced_on_both_sides() {
        let mut l = Limiter::new(0.5, 10);
        l.end_warmup(1500, 0);
        l.end_warmup(9999, 0); // ignored: warm-up ends once
        assert!(!l.may_update(1500, 0));
        assert!(l.may_update(1502, 0));
        assert!(!l.may_update(1502, 1));
        assert!(l.may_update(1600, 49));
        assert!(!l.may_update(1600, 50));
        // 50 updates at 0.5 updates/step pay for 100 steps after warm-up, plus the slack.
        assert_eq!(l.allowed_steps(50), 1500 + 100 + 10);
    }

    #[test]
    fn batches_past_the_allowance_and_its_overshoot_are_not_taken() {
        let mut l = Limiter::new(1.0, 10);
        assert!(
            l.takes(u64::MAX - 5, 1_000, 0, 7),
            "warm-up takes everything"
        );
        l.end_warmup(100, 0);
        // 100 + 0 updates + 10 slack = 110 allowed, + 5 overshoot.
        assert!(l.takes(110, 5, 0, 5));
        assert!(!l.takes(110, 6, 0, 5));
        assert!(
            l.takes(110, 6, 1, 5),
            "one more update pays for one more step"
        );
    }

    #[test]
    fn a_warm_up_that_ends_after_updates_owes_none_for_its_steps() {
        let mut l = Limiter::new(0.5, 10);
        // A resumed run: 400 updates done, its replay refilled up to 5,000 env steps.
        l.end_warmup(5_000, 400);
        assert!(!l.may_update(5_000, 400), "the refill is not owed updates");
        assert!(l.may_update(5_002, 400));
        assert_eq!(l.allowed_steps(400), 5_000 + 10);
    }
}
