//! Scenario configurations: every size, count, radius, speed and episode length is a field with
//! the paper's value (or the MPE constant) as its default, and `validate` names the bad field.
//!
//! Each scenario's config lives in its own file with its rules; [`ScenarioConfig`] is the
//! registry that names them all (docs/architecture.md, "World").

use serde::de::value::{Error as ValueError, MapDeserializer};
use serde::{Deserialize, Serialize};

pub use crate::check::{ConfigError, MAX_AGENTS, MAX_OBSERVED};
pub use crate::navigation::NavigationConfig;
pub use crate::physics::PhysicsConfig;
pub use crate::predator_prey::PredatorPreyConfig;
pub use crate::pushball::{PushballConfig, PushballReward};
use crate::scenario::Scenario;

/// One of the paper's three scenarios with its parameters.
///
/// Serialised internally tagged by `scenario`, so a TOML file reads
/// `scenario = "navigation"` followed by any fields to override (the rest keep their defaults),
/// and `[physics]` for the integration constants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "scenario", rename_all = "snake_case")]
pub enum ScenarioConfig {
    /// Cooperative navigation.
    Navigation(NavigationConfig),
    /// Cooperative pushball.
    Pushball(PushballConfig),
    /// Predator–prey.
    PredatorPrey(PredatorPreyConfig),
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self::Navigation(NavigationConfig::default())
    }
}

impl ScenarioConfig {
    /// All scenario names, as `name()` returns them.
    pub const NAMES: [&'static str; 3] = ["navigation", "pushball", "predator_prey"];

    /// The chosen scenario's rules: the one dispatch from a config to its scenario's file.
    pub(crate) fn scenario(&self) -> &dyn Scenario {
        match self {
            Self::Navigation(c) => c,
            Self::Pushball(c) => c,
            Self::PredatorPrey(c) => c,
        }
    }

    fn scenario_mut(&mut self) -> &mut dyn Scenario {
        match self {
            Self::Navigation(c) => c,
            Self::Pushball(c) => c,
            Self::PredatorPrey(c) => c,
        }
    }

    /// Navigation with the paper's defaults except the counts (e.g. 100/100 for the transfer test).
    pub fn navigation(n_agents: usize, n_landmarks: usize) -> Self {
        Self::Navigation(NavigationConfig {
            n_agents,
            n_landmarks,
            ..NavigationConfig::default()
        })
    }

    /// Pushball with the paper's defaults except the agent count.
    pub fn pushball(n_agents: usize) -> Self {
        Self::Pushball(PushballConfig {
            n_agents,
            ..PushballConfig::default()
        })
    }

    /// Predator–prey with the paper's defaults except the team sizes.
    pub fn predator_prey(n_predators: usize, n_prey: usize) -> Self {
        Self::PredatorPrey(PredatorPreyConfig {
            n_predators,
            n_prey,
            ..PredatorPreyConfig::default()
        })
    }

    /// The paper's settings for a scenario named as `name()` returns it: what a config holding
    /// only `scenario = "<name>"` reads as, so the names are serde's by construction.
    pub fn by_name(name: &str) -> Result<Self, ConfigError> {
        let tag_only = MapDeserializer::<_, ValueError>::new(std::iter::once(("scenario", name)));
        Self::deserialize(tag_only).map_err(|_| {
            ConfigError::new(
                "scenario",
                name,
                &format!("one of {}", Self::NAMES.join(", ")),
            )
        })
    }

    /// `"navigation"`, `"pushball"` or `"predator_prey"`.
    pub fn name(&self) -> &'static str {
        self.scenario().name()
    }

    /// Checks every field of the chosen scenario.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.scenario().validate()
    }

    /// Steps per episode.
    pub fn episode_len(&self) -> usize {
        self.scenario().episode_len()
    }

    /// The teams a world of this config has, in its order, without building one (what a
    /// checkpoint's networks are sized by).
    pub fn team_specs(&self) -> Result<Vec<crate::TeamSpec>, ConfigError> {
        self.validate()?;
        Ok(self
            .scenario()
            .teams()
            .iter()
            .map(crate::TeamSpec::new)
            .collect())
    }

    /// The view radius where the scenario has one (navigation, predator_prey): `Some(None)` for
    /// unlimited, `Some(Some(r))` for `r`; `None` for pushball, whose agents see within
    /// `obs_radius` instead.
    pub fn view_radius(&self) -> Option<Option<f32>> {
        match self {
            Self::Navigation(c) => Some(c.view_radius),
            Self::PredatorPrey(c) => Some(c.view_radius),
            Self::Pushball(_) => None,
        }
    }

    /// This scenario with view radius `r` (`None`: unlimited), checked; an error for pushball,
    /// which has no view radius.
    pub fn with_view_radius(&self, r: Option<f32>) -> Result<Self, ConfigError> {
        let mut s = self.clone();
        match &mut s {
            Self::Navigation(c) => c.view_radius = r,
            Self::PredatorPrey(c) => c.view_radius = r,
            Self::Pushball(_) => {
                let shown = r.map_or(crate::view::UNLIMITED.to_string(), |r| r.to_string());
                return Err(ConfigError::new(
                    "view_radius",
                    shown,
                    "set only for navigation or predator_prey (pushball's agents see within \
                     obs_radius)",
                ));
            }
        }
        s.validate()?;
        Ok(s)
    }

    /// Whether `other` plays the same games as this config: for one seed the same spawns,
    /// dynamics, rewards and metrics, whatever each side's agents observe (`view_radius`, the
    /// observed counts, navigation's blind agents and privileged critic, pushball's `obs_radius`). Two policies that
    /// see differently, e.g. DDPG at full view and at a restricted one, are compared on the same
    /// test games only when it holds.
    pub fn same_games(&self, other: &Self) -> bool {
        self.without_observation() == other.without_observation()
    }

    /// This config with every observation-only field at its default (none of them is read by
    /// the spawn, the physics or the rewards).
    fn without_observation(&self) -> Self {
        let mut s = self.clone();
        match &mut s {
            Self::Navigation(c) => {
                let d = NavigationConfig::default();
                (c.obs_agents, c.obs_landmarks, c.view_radius) =
                    (d.obs_agents, d.obs_landmarks, d.view_radius);
                (c.blind_agents, c.privileged_critic) = (d.blind_agents, d.privileged_critic);
            }
            Self::Pushball(c) => {
                let d = PushballConfig::default();
                (c.obs_agents, c.obs_radius) = (d.obs_agents, d.obs_radius);
            }
            Self::PredatorPrey(c) => {
                let d = PredatorPreyConfig::default();
                (c.obs_predators, c.obs_prey, c.obs_landmarks, c.view_radius) =
                    (d.obs_predators, d.obs_prey, d.obs_landmarks, d.view_radius);
            }
        }
        s
    }

    /// This scenario with `n` agents: navigation also gets `n` landmarks (the paper's transfer
    /// test), predator_prey `n` predators (the prey stay).
    pub fn with_agents(&self, n: usize) -> Self {
        let mut s = self.clone();
        s.scenario_mut().set_agents(n);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `NAMES`, `name()` and the serde tag are three spellings of one name.
    #[test]
    fn every_name_is_the_serde_tag() {
        for name in ScenarioConfig::NAMES {
            let cfg = ScenarioConfig::by_name(name).unwrap();
            assert_eq!(cfg.name(), name);
            let tag = serde_json::to_value(&cfg).unwrap()["scenario"].clone();
            assert_eq!(tag, name);
        }
    }
}
