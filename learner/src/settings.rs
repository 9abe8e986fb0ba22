//! Learner settings; defaults are the paper's (batch 2560, replay 10^5 joint steps, warm-up
//! of 30 episodes, one update per collected env step).

use serde::{Deserialize, Serialize};

use crate::trainer::Hyper;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct LearnerSettings {
    /// Optimisation (`[learner.hyper]` in TOML).
    pub hyper: Hyper,
    /// Agent samples per minibatch (whole joint steps are drawn until at least this many).
    pub batch_rows: usize,
    /// Replay capacity in joint steps (all agents of one env step).
    pub replay_capacity: usize,
    /// Episodes (summed over envs and actors) collected before the first update.
    pub warmup_episodes: u64,
    /// Updates per collected env step, enforced across all actors.
    pub updates_per_step: f64,
    /// Env steps actors may run ahead of the ratio before they wait.
    pub slack_steps: u64,
    /// Env steps past what the limiter allows (`slack_steps` included) that the learner still
    /// takes; a batch beyond is refused as `over_limit`. Actors that pace themselves overshoot by
    /// at most about one chunk per env each, so keep it above actors × envs × `chunk_steps`
    /// (the default suits up to 8 actors of 4 envs and 25-step chunks); a sender that ignores the
    /// pace (a flood) is held here, so the updates the learner owes stay bounded and paced actors
    /// never wait long.
    pub overshoot_steps: u64,
    /// Publish weights after this many updates, or after `publish_every_s`, whichever is first.
    pub publish_every_updates: u64,
    pub publish_every_s: f64,
    pub checkpoint_every_s: f64,
    pub metrics_every_s: f64,
    /// Budget: the learner stops (with a checkpoint) when any is reached; 0 = unlimited.
    pub max_updates: u64,
    pub max_episodes: u64,
    pub max_minutes: f64,
}

impl Default for LearnerSettings {
    fn default() -> Self {
        Self {
            hyper: Hyper::default(),
            batch_rows: 2560,
            replay_capacity: 100_000,
            warmup_episodes: 30,
            updates_per_step: 1.0,
            slack_steps: 200,
            overshoot_steps: 1000,
            publish_every_updates: 50,
            publish_every_s: 1.0,
            checkpoint_every_s: 300.0,
            metrics_every_s: 5.0,
            max_updates: 0,
            max_episodes: 0,
            max_minutes: 0.0,
        }
    }
}

/// A setting outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("learner.{field} = {value} is invalid: {allowed}")]
pub struct SettingsError {
    pub field: &'static str,
    pub value: String,
    pub allowed: &'static str,
}

fn positive(field: &'static str, v: f64, allowed: &'static str) -> Result<(), SettingsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SettingsError {
            field,
            value: v.to_string(),
            allowed,
        })
    }
}

impl LearnerSettings {
    pub fn validate(&self) -> Result<(), SettingsError> {
        let h = &self.hyper;
        positive("lr_actor", h.lr_actor, "must be finite and > 0")?;
        positive("lr_critic", h.lr_critic, "must be finite and > 0")?;
        positive("lr_attention", h.lr_attention, "must be finite and > 0")?;
        positive("adam_epsilon", h.adam_epsilon, "must be finite and > 0")?;
        if !(h.action_reg.is_finite() && h.action_reg >= 0.0) {
            return Err(SettingsError {
                field: "action_reg",
                value: h.action_reg.to_string(),
                allowed: "must be finite and >= 0 (0: no penalty)",
            });
        }
        if !(0.0..=1.0).contains(&h.gamma) {
            return Err(SettingsError {
                field: "gamma",
                value: h.gamma.to_string(),
                allowed: "must be in [0, 1]",
            });
        }
        if !(h.tau > 0.0 && h.tau <= 1.0) {
            return Err(SettingsError {
                field: "tau",
                value: h.tau.to_string(),
                allowed: "must be in (0, 1]",
            });
        }
        if !(1..=1 << 20).contains(&self.batch_rows) {
            return Err(SettingsError {
                field: "batch_rows",
                value: self.batch_rows.to_string(),
                allowed: "must be in 1..=1048576",
            });
        }
        if !(1..=10_000_000).contains(&self.replay_capacity) {
            return Err(SettingsError {
                field: "replay_capacity",
                value: self.replay_capacity.to_string(),
                allowed: "must be in 1..=10000000 joint steps",
            });
        }
        positive(
            "updates_per_step",
            self.updates_per_step,
            "must be finite and > 0",
        )?;
        positive(
            "publish_every_s",
            self.publish_every_s,
            "must be finite and > 0",
        )?;
        positive(
            "checkpoint_every_s",
            self.checkpoint_every_s,
            "must be finite and > 0",
        )?;
        positive(
            "metrics_every_s",
            self.metrics_every_s,
            "must be finite and > 0",
        )?;
        if self.publish_every_updates == 0 {
            return Err(SettingsError {
                field: "publish_every_updates",
                value: "0".into(),
                allowed: "must be >= 1",
            });
        }
        if !(self.max_minutes.is_finite() && self.max_minutes >= 0.0) {
            return Err(SettingsError {
                field: "max_minutes",
                value: self.max_minutes.to_string(),
                allowed: "must be >= 0 (0 = unlimited)",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let s = LearnerSettings::default();
        s.validate().unwrap();
        assert_eq!((s.batch_rows, s.warmup_episodes), (2560, 30));
        assert_eq!(
            (s.hyper.gamma, s.hyper.tau, s.hyper.lr_actor),
            (0.96, 0.001, 1e-3)
        );
    }

    #[test]
    fn bad_values_name_field_and_range() {
        let mut s = LearnerSettings::default();
        s.hyper.gamma = 1.5;
        let e = s.validate().unwrap_err();
        assert_eq!(e.field, "gamma");
        assert!(e.to_string().contains("[0, 1]"));
        let s = LearnerSettings {
            replay_capacity: 0,
            ..Default::default()
        };
        assert_eq!(s.validate().unwrap_err().field, "replay_capacity");
        let mut s = LearnerSettings::default();
        s.hyper.action_reg = -1e-3;
        let e = s.validate().unwrap_err();
        assert_eq!(e.field, "action_reg");
        assert!(e.to_string().contains(">= 0"), "{e}");
        s.hyper.action_reg = 0.0;
        s.validate().unwrap();
    }
}
