//! Who communicates on the test games: for the sighted agents and the blind ones (navigation's
//! relay and compass variants) apart, how often the attention makes them initiators, how often
//! they are in a group at all, and how often a blind agent's group holds a sighted agent, the
//! only kind that can tell it what it cannot see. A threshold that saves messages at no cost
//! should keep the groups that feed blind agents and drop the rest; these shares say whether it
//! does (docs/results.md, "When communication is needed").

use anyhow::Result;
use burn::tensor::Device;

use atoc_model::Group;
use atoc_world::ScenarioConfig;

use crate::eval::{first_blind, test_rollout};
use crate::rollout::{Mode, TeamPolicy};
use crate::settings::ActorSettings;

/// One class of agents' shares over the test games' agent-steps (first team).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RoleComm {
    /// Agent-steps counted.
    pub agent_steps: usize,
    /// Attention decisions counted (one per agent and grouping step).
    pub decisions: usize,
    /// Mean attention probability `p` at the grouping steps.
    pub mean_p: f64,
    /// Share of the decisions with `p >= threshold`: the agent initiates.
    pub initiates: f64,
    /// The same share at the episode's first grouping only (step 0), before anyone has moved:
    /// a blind agent already moving along the bearing carries it in its own velocity, so its
    /// later messages can add less.
    pub initiates_at_start: f64,
    /// Share of agent-steps spent in a group (as initiator or collaborator).
    pub grouped: f64,
    /// Share of agent-steps in a group with at least one sighted agent besides itself.
    pub with_sighted: f64,
    /// The same share at step 0, where a blind agent must first learn the bearing.
    pub with_sighted_at_start: f64,
}

/// The sighted agents' shares and the blind ones' (empty without blind agents; outside
/// navigation every agent counts as sighted).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CommRoles {
    pub threshold: f32,
    pub sighted: RoleComm,
    pub blind: RoleComm,
}

#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    steps: usize,
    decisions: usize,
    p: f64,
    initiates: usize,
    starts: usize,
    initiates_at_start: usize,
    grouped: usize,
    with_sighted: usize,
    start_steps: usize,
    with_sighted_at_start: usize,
}

impl Sums {
    /// One agent-step: its attention decision `(p, initiates)` at a grouping step, whether it
    /// is in a group, and whether one of its groups holds a sighted agent besides itself.
    fn add(&mut self, at_start: bool, decision: Option<(f32, bool)>, grouped: bool, fed: bool) {
        if let Some((p, initiates)) = decision {
            self.decisions += 1;
            self.p += f64::from(p);
            self.initiates += usize::from(initiates);
            if at_start {
                self.starts += 1;
                self.initiates_at_start += usize::from(initiates);
            }
        }
        self.steps += 1;
        self.grouped += usize::from(grouped);
        self.with_sighted += usize::from(fed);
        if at_start {
            self.start_steps += 1;
            self.with_sighted_at_start += usize::from(fed);
        }
    }

    fn mean(&self) -> RoleComm {
        let per = |x: f64, n: usize| if n == 0 { 0.0 } else { x / n as f64 };
        RoleComm {
            agent_steps: self.steps,
            decisions: self.decisions,
            mean_p: per(self.p, self.decisions),
            initiates: per(self.initiates as f64, self.decisions),
            initiates_at_start: per(self.initiates_at_start as f64, self.starts),
            grouped: per(self.grouped as f64, self.steps),
            with_sighted: per(self.with_sighted as f64, self.steps),
            with_sighted_at_start: per(self.with_sighted_at_start as f64, self.start_steps),
        }
    }
}

/// [`CommRoles`] of the first team over the test games of [`crate::eval::play`]
/// (communication on, `settings.threshold` deciding who initiates). Methods without attention
/// (DDPG, CommNet, BiCNet) have no decisions to count and report zeros.
pub fn comm_roles(
    scenario: &ScenarioConfig,
    policies: Vec<TeamPolicy>,
    settings: ActorSettings,
    episodes: usize,
    seed: u64,
    dev: Device,
) -> Result<CommRoles> {
    let first_blind = first_blind(scenario);
    let (threshold, period) = (settings.threshold, settings.comm_period);
    let mut r = test_rollout(scenario, policies, true, settings, episodes, seed, dev)?;
    let n = r.world.teams()[0].n_agents;
    let mut sums = [Sums::default(); 2];
    let mut done = 0;
    while done < episodes {
        let before: Vec<(usize, Vec<Group>)> = (0..r.n_envs())
            .map(|env| (r.step_in_episode(env), r.groups(0, env).to_vec()))
            .collect();
        let out = r.step(Mode::Eval)?;
        let finished: Vec<usize> = out.finished.iter().map(|e| e.env).collect();
        for (env, (t, groups_before)) in before.into_iter().enumerate() {
            let regrouped = t.is_multiple_of(period);
            // An env that finished has cleared its groups; if it did not regroup this step, the
            // groups held before are the ones the step used.
            let groups = if !finished.contains(&env) {
                r.groups(0, env).to_vec()
            } else if !regrouped {
                groups_before
            } else {
                continue;
            };
            let p = r.attention(0, env);
            let decides = regrouped && p.len() == n;
            for i in 0..n {
                let decision = decides.then(|| (p[i], p[i] >= threshold));
                let (grouped, fed) = membership(&groups, i, first_blind);
                sums[usize::from(i >= first_blind)].add(t == 0, decision, grouped, fed);
            }
        }
        done += out.finished.len();
    }
    Ok(CommRoles {
        threshold,
        sighted: sums[0].mean(),
        blind: sums[1].mean(),
    })
}

/// Whether agent `i` is in one of `groups`, and whether one of them holds a sighted agent
/// (index below `first_blind`) besides `i`.
fn membership(groups: &[Group], i: usize, first_blind: usize) -> (bool, bool) {
    let mine = groups.iter().filter(|g| g.members.contains(&i));
    mine.fold((false, false), |(_, fed), g| {
        (
            true,
            fed || g.members.iter().any(|&m| m != i && m < first_blind),
        )
    })
}
