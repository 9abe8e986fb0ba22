//! Rollout settings; defaults are the paper's (T = 15, m = 3, OU θ 0.15 σ 0.2).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ActorSettings {
    /// Independent envs stepped together by one actor process.
    pub envs: usize,
    /// `T`: groups are formed every `comm_period` steps and kept fixed in between.
    pub comm_period: usize,
    /// `m`: collaborators an initiator may pick.
    pub max_collaborators: usize,
    /// Attention probability at or above which an agent initiates (evaluation, and training when
    /// `sample_initiators` is off).
    pub threshold: f32,
    /// During training, draw initiators from Bernoulli(p) instead of thresholding (exploration of
    /// the communication decision).
    pub sample_initiators: bool,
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
            sample_initiators: true,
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
        let bad = |field, value: String, allowed| Err(SettingsError { field, value, allowed });
        if !(1..=4096).contains(&self.envs) {
            return bad("envs", self.envs.to_string(), "must be in 1..=4096");
        }
        if !(1..=100_000).contains(&self.comm_period) {
            return bad("comm_period", self.comm_period.to_string(), "must be in 1..=100000");
        }
        if self.max_collaborators > 64 {
            return bad("max_collaborators", self.max_collaborators.to_string(), "must be in 0..=64");
        }
        if !(0.0..=1.0).contains(&self.threshold) {
            return bad("threshold", self.threshold.to_string(), "must be in [0, 1]");
        }
        if !(self.ou_theta.is_finite() && (0.0..=1.0).contains(&self.ou_theta)) {
            return bad("ou_theta", self.ou_theta.to_string(), "must be in [0, 1]");
        }
        if !(self.ou_sigma.is_finite() && self.ou_sigma >= 0.0) {
            return bad("ou_sigma", self.ou_sigma.to_string(), "must be finite and >= 0");
        }
        if !(1..=atoc_proto::MAX_STEPS_PER_BATCH).contains(&self.chunk_steps) {
            return bad("chunk_steps", self.chunk_steps.to_string(), "must be in 1..=1024 (proto::MAX_STEPS_PER_BATCH)");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_errors_name_the_field_and_range() {
        ActorSettings::default().validate().unwrap();
        let e = ActorSettings { comm_period: 0, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e.field, "comm_period");
        assert!(e.to_string().contains("1..=100000"), "{e}");
        let e = ActorSettings { threshold: f32::NAN, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e.field, "threshold");
    }
}
