//! The live view: a low-rate frame of one env of one actor (bodies, attention, groups), put only
//! while something subscribes to it (`atoc watch`), so a run that nobody watches pays nothing.

use serde::{Deserialize, Serialize};

use crate::array::F32Array;
use crate::codec::Message;
use crate::error::ProtoError;
use crate::experience::{Group, validate_group_list};
use crate::keys::last_segment_is;
use crate::limits::{MAX_AGENTS, MAX_VIEW_COORD, MAX_VIEW_TEAMS};
use crate::validate::{check_finite_f64, check_len, check_range, check_schema, validate_name};

/// One team's agents in a [`ViewFrame`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ViewTeam {
    pub name: String,
    /// Radius of every agent of the team.
    pub radius: f64,
    /// `[n, 2]`: `x, y` per agent.
    pub positions: F32Array,
    /// `[n]`: each agent's attention probability `p` at the last grouping, in `[0, 1]`; `[0]`
    /// when the method has no attention unit.
    pub attention: F32Array,
    /// The groups in force, in channel order (the same rules as in an `ExperienceBatch`).
    pub groups: Vec<Group>,
}

/// One frame of one env of one actor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewFrame {
    pub schema: u16,
    pub actor: String,
    /// Drawn at random when the actor process starts: a watcher tells a restarted actor (new
    /// incarnation, `seq` from 0 again) from a stale or replayed frame (same incarnation, `seq`
    /// not above the last one seen).
    pub incarnation: u64,
    /// +1 per frame of this incarnation, from 0.
    pub seq: u64,
    /// `navigation`, `pushball`, `predator_prey`.
    pub scenario: String,
    pub env: u32,
    pub episode: u64,
    /// Step inside the episode.
    pub step: u32,
    pub policy_version: u64,
    /// Half-width of the arena: the world spawns in `[-arena, arena]^2`.
    pub arena: f64,
    pub teams: Vec<ViewTeam>,
    /// `[L, 3]`: `x, y, radius` per landmark (`L` may be 0).
    pub landmarks: F32Array,
    /// `[B, 3]` with `B` 0 or 1: the ball of pushball (`x, y, radius`); its target is the origin.
    pub ball: F32Array,
}

impl Message for ViewFrame {
    const NAME: &'static str = "ViewFrame";

    fn schema(&self) -> u16 {
        self.schema
    }

    fn validate(&self) -> Result<(), ProtoError> {
        check_schema(Self::NAME, self.schema)?;
        validate_name("actor", &self.actor)?;
        validate_name("scenario", &self.scenario)?;
        check_extent("arena", self.arena)?;
        check_len(|| "teams.len".into(), self.teams.len(), 1, MAX_VIEW_TEAMS)?;
        for (t, team) in self.teams.iter().enumerate() {
            validate_team(t, team)?;
        }
        check_discs("landmarks", &self.landmarks, MAX_AGENTS.into())?;
        check_discs("ball", &self.ball, 1)
    }

    fn check_key(&self, key: &str) -> Result<(), ProtoError> {
        last_segment_is(key, "actor", &self.actor)
    }

    fn size_hint(&self) -> usize {
        let agents: usize = self.teams.iter().map(|t| t.attention.data.len() * 3).sum();
        512 + 4 * (agents + self.landmarks.data.len())
    }
}

fn validate_team(t: usize, team: &ViewTeam) -> Result<(), ProtoError> {
    let at = |what: &str| format!("teams[{t}].{what}");
    validate_name("team", &team.name)?;
    check_extent(&at("radius"), team.radius)?;
    let n = team.positions.shape.first().copied().unwrap_or(0);
    check_range(|| at("positions.shape[0]"), n.into(), 1, MAX_AGENTS.into())?;
    team.positions.check(|| at("positions"), &[n.into(), 2])?;
    check_coords(&at("positions"), &team.positions.data)?;
    let expected = if team.attention.shape == [0] {
        0
    } else {
        u64::from(n)
    };
    team.attention.check(|| at("attention"), &[expected])?;
    if let Some((i, p)) = team
        .attention
        .data
        .iter()
        .enumerate()
        .find(|(_, p)| !(0.0..=1.0).contains(*p))
    {
        return Err(ProtoError::Invalid {
            field: format!("{}[{i}]", at("attention")),
            detail: format!("{p} is not a probability in [0, 1]"),
        });
    }
    validate_group_list(&team.groups, n, &|| at("groups"))
}

/// `[k, 3]` rows of `x, y, radius`, `k <= max`.
fn check_discs(field: &str, discs: &F32Array, max: u64) -> Result<(), ProtoError> {
    let k = discs.shape.first().copied().unwrap_or(0);
    check_range(|| format!("{field}.shape[0]"), k.into(), 0, max)?;
    discs.check(|| field.to_owned(), &[k.into(), 3])?;
    check_coords(field, &discs.data)?;
    for (i, row) in discs.data.chunks_exact(3).enumerate() {
        check_extent(&format!("{field}[{i}].radius"), f64::from(row[2]))?;
    }
    Ok(())
}

fn check_coords(field: &str, data: &[f32]) -> Result<(), ProtoError> {
    match data.iter().position(|v| v.abs() > MAX_VIEW_COORD as f32) {
        None => Ok(()),
        Some(i) => Err(ProtoError::Invalid {
            field: format!("{field}[{i}]"),
            detail: format!(
                "{} is outside ±{MAX_VIEW_COORD} (no world is that large)",
                data[i]
            ),
        }),
    }
}

/// A size (arena half-width, radius): finite, `> 0`, at most `MAX_VIEW_COORD`.
fn check_extent(field: &str, value: f64) -> Result<(), ProtoError> {
    check_finite_f64(|| field.to_owned(), value)?;
    if value > 0.0 && value <= MAX_VIEW_COORD {
        Ok(())
    } else {
        Err(ProtoError::Invalid {
            field: field.to_owned(),
            detail: format!("{value} is outside (0, {MAX_VIEW_COORD}]"),
        })
    }
}
