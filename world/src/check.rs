//! Field checks shared by the scenario configs: the error that names the bad field, and the
//! limits every config respects.

/// A configuration value outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid {field} = {value}: must be {allowed}")]
pub struct ConfigError {
    /// Dotted path of the field, e.g. `navigation.agent_radius`.
    pub field: String,
    /// The offending value as written.
    pub value: String,
    /// The allowed range in words, e.g. `finite and > 0`.
    pub allowed: String,
}

impl ConfigError {
    pub(crate) fn new(field: &str, value: impl std::fmt::Display, allowed: &str) -> Self {
        Self {
            field: field.to_string(),
            value: value.to_string(),
            allowed: allowed.to_string(),
        }
    }
}

/// Largest agent count per team (indices travel as `u32`; far beyond any paper setting).
pub const MAX_AGENTS: usize = 1 << 20;
/// Largest number of observed entities of one kind per agent (bounds the observation size).
pub const MAX_OBSERVED: usize = 1024;

/// Field checks shared by the scenario configs; `scope` prefixes the field name.
pub(crate) struct Check<'a> {
    pub(crate) scope: &'a str,
}

impl Check<'_> {
    pub(crate) fn err(
        &self,
        field: &str,
        value: impl std::fmt::Display,
        allowed: &str,
    ) -> ConfigError {
        ConfigError::new(&format!("{}.{field}", self.scope), value, allowed)
    }
    pub(crate) fn positive(&self, field: &str, v: f32) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.err(field, v, "finite and > 0"))
        }
    }
    pub(crate) fn non_negative(&self, field: &str, v: f32) -> Result<(), ConfigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.err(field, v, "finite and >= 0"))
        }
    }
    pub(crate) fn count(
        &self,
        field: &str,
        v: usize,
        min: usize,
        max: usize,
    ) -> Result<(), ConfigError> {
        if (min..=max).contains(&v) {
            Ok(())
        } else {
            Err(self.err(field, v, &format!("an integer in [{min}, {max}]")))
        }
    }
    pub(crate) fn max_speed(&self, field: &str, v: Option<f32>) -> Result<(), ConfigError> {
        match v {
            Some(s) => self.positive(field, s),
            None => Ok(()),
        }
    }
}
