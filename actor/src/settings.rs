//! Rollout settings; defaults are the paper's (T = 15, m = 3, OU θ 0.15 σ 0.2).

use rand::Rng;
use serde::{Deserialize, Serialize};

/// How an agent's attention probability `p` decides whether it initiates a group.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitiatorRule {
    /// `p >= threshold` in training and evaluation alike; training flips each decision with
    /// probability `flip_prob` to explore it. The path used at test time is the one trained.
    #[default]
    Threshold,
    /// Training draws Bernoulli(p), evaluation still thresholds: the two disagree whenever p sits
    /// near the threshold (kept to compare against, not as a default).
    Bernoulli,
    /// Every agent initiates in training, evaluation thresholds. The attention then learns from
    /// the ΔQ of every group the agents could form, not only of those its own `p` already chose
    /// (whose labels say little about the groups it leaves out): on the compass it ranked
    /// messages better in every seed (docs/results.md, "When to talk"). Not the paper's.
    Everyone,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ActorSettings {
    /// Independent envs stepped together by one actor process.
    pub envs: usize,
    /// `T`: groups are formed every `comm_period` steps and kept fixed in between.
    pub comm_period: usize,
    /// `m`: collaborators an initiator may pick.
    pub max_collaborators: usize,
    /// Attention probability at or above which an agent initiates.
    pub threshold: f32,
    /// The initiator rule in training (evaluation always thresholds).
    pub initiator_rule: InitiatorRule,
    /// `threshold` rule, training only: chance that an agent's decision is flipped (exploration).
    pub flip_prob: f32,
    pub ou_theta: f32,
    pub ou_sigma: f32,
    /// Env steps per published experience batch.
    pub chunk_steps: usize,
}

impl Default for ActorSettings {
    fn default() -> Self {
        Self {
            envs: 4,
            comm_period: 15,
            max_collaborators: 3,
            threshold: 0.5,
            initiator_rule: InitiatorRule::Threshold,
            flip_prob: 0.1,
            ou_theta: 0.15,
            ou_sigma: 0.2,
            chunk_steps: 25,
        }
    }
}

/// A setting outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("actor.{field} = {value} is invalid: {allowed}")]
pub struct SettingsError {
    pub field: &'static str,
    pub value: String,
    pub allowed: &'static str,
}

impl ActorSettings {
    pub fn validate(&self) -> Result<(), SettingsError> {
        let bad = |field, value: String, allowed| {
            Err(SettingsError {
                field,
                value,
                allowed,
            })
        };
        if !(1..=4096).contains(&self.envs) {
            return bad("envs", self.envs.to_string(), "must be in 1..=4096");
        }
        if !(1..=100_000).contains(&self.comm_period) {
            return bad(
                "comm_period",
                self.comm_period.to_string(),
                "must be in 1..=100000",
            );
        }
        if self.max_collaborators > 64 {
            return bad(
                "max_collaborators",
                self.max_collaborators.to_string(),
                "must be in 0..=64",
            );
        }
        if !(0.0..=1.0).contains(&self.threshold) {
            return bad("threshold", self.threshold.to_string(), "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.flip_prob) {
            return bad("flip_prob", self.flip_prob.to_string(), "must be in [0, 1]");
        }
        if !(self.ou_theta.is_finite() && (0.0..=1.0).contains(&self.ou_theta)) {
            return bad("ou_theta", self.ou_theta.to_string(), "must be in [0, 1]");
        }
        if !(self.ou_sigma.is_finite() && self.ou_sigma >= 0.0) {
            return bad(
                "ou_sigma",
                self.ou_sigma.to_string(),
                "must be finite and >= 0",
            );
        }
        if !(1..=atoc_proto::MAX_STEPS_PER_BATCH).contains(&self.chunk_steps) {
            return bad(
                "chunk_steps",
                self.chunk_steps.to_string(),
                "must be in 1..=1024 (proto::MAX_STEPS_PER_BATCH)",
            );
        }
        Ok(())
    }
}

impl ActorSettings {
    /// Which agents initiate, given their attention probabilities: `p >= threshold`, the same in
    /// training and evaluation; in training each decision is flipped with `flip_prob` (or, with
    /// the `bernoulli` rule, drawn from Bernoulli(p); with `everyone`, all initiate).
    pub fn initiators(&self, probs: &[f32], training: bool, rng: &mut impl Rng) -> Vec<bool> {
        match (training, self.initiator_rule) {
            (false, _) => probs.iter().map(|&p| p >= self.threshold).collect(),
            (true, InitiatorRule::Threshold) => probs
                .iter()
                .map(|&p| (p >= self.threshold) ^ (rng.random::<f32>() < self.flip_prob))
                .collect(),
            (true, InitiatorRule::Bernoulli) => {
                probs.iter().map(|&p| rng.random::<f32>() < p).collect()
            }
            (true, InitiatorRule::Everyone) => vec![true; probs.len()],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_errors_name_the_field_and_range() {
        ActorSettings::default().validate().unwrap();
        let e = ActorSettings {
            comm_period: 0,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "comm_period");
        assert!(e.to_string().contains("1..=100000"), "{e}");
        let e = ActorSettings {
            threshold: f32::NAN,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "threshold");
        let e = ActorSettings {
            flip_prob: 1.5,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "flip_prob");
    }

    fn rng() -> rand::rngs::StdRng {
        rand::SeedableRng::seed_from_u64(4)
    }

    #[test]
    fn training_and_evaluation_use_the_same_rule_without_flips() {
        // p just under the threshold everywhere: the case where Bernoulli training communicated
        // almost always and thresholded evaluation never.
        let probs = vec![0.44f32; 1000];
        let s = ActorSettings {
            flip_prob: 0.0,
            ..Default::default()
        };
        assert_eq!(
            s.initiators(&probs, true, &mut rng()),
            s.initiators(&probs, false, &mut rng())
        );
        assert!(s.initiators(&probs, true, &mut rng()).iter().all(|&i| !i));
        let mixed: Vec<f32> = (0..1000).map(|i| i as f32 / 1000.0).collect();
        assert_eq!(
            s.initiators(&mixed, true, &mut rng()),
            s.initiators(&mixed, false, &mut rng())
        );
    }

    #[test]
    fn flips_happen_at_their_rate_and_only_in_training() {
        let probs = vec![0.9f32; 10_000];
        let s = ActorSettings::default();
        let on = s
            .initiators(&probs, true, &mut rng())
            .iter()
            .filter(|&&i| i)
            .count();
        assert!(
            (8_800..=9_200).contains(&on),
            "flip_prob 0.1 left {on} of 10000 initiating"
        );
        assert!(s.initiators(&probs, false, &mut rng()).iter().all(|&i| i));
        let b = ActorSettings {
            initiator_rule: InitiatorRule::Bernoulli,
            ..Default::default()
        };
        let on = b
            .initiators(&vec![0.44f32; 10_000], true, &mut rng())
            .iter()
            .filter(|&&i| i)
            .count();
        assert!(
            (4_100..=4_700).contains(&on),
            "bernoulli(0.44) gave {on} of 10000"
        );
    }

    #[test]
    fn everyone_initiates_in_training_and_the_threshold_decides_at_test() {
        let s = ActorSettings {
            initiator_rule: InitiatorRule::Everyone,
            threshold: 0.75,
            ..Default::default()
        };
        let probs: Vec<f32> = (0..100).map(|i| i as f32 / 100.0).collect();
        assert!(s.initiators(&probs, true, &mut rng()).iter().all(|&i| i));
        let at_test = s.initiators(&probs, false, &mut rng());
        assert_eq!(at_test.iter().filter(|&&i| i).count(), 25);
        assert!(at_test[75] && !at_test[74]);
    }
}
