//! Where a trained critic points each agent on the test games: the cosine between `∂Q_i/∂a_i`
//! at the policy's own action and a reference direction, and the same cosine for the action
//! itself. The reference ([`Towards`]): in navigation the direction from agent i to its nearest
//! landmark, for the agents that observe landmarks and the blind ones (the relay variant) apart;
//! in pushball and predator–prey the direction of the scripted ceiling's action for that agent
//! (`atoc_world::scripted`: go behind the ball and push it to the centre; chase the nearest
//! prey), for the first team.
//!
//! The actor step follows `∂Q/∂a`, so a blind agent can only learn to head for a landmark it
//! cannot see if its critic's gradient points there: a grad cosine near 0 for the blind agents
//! where the sighted ones' is high says the critic is the bottleneck, not the channel; a high
//! grad cosine with a low action cosine says the credit is there and the policy has not (yet)
//! learned to follow it. The same reading holds against the scripted action: a critic whose
//! gradient has no component along what the ceiling does gives the actor nothing to learn the
//! task from. Agents within [`AT_LANDMARK`] of a landmark, and agents whose scripted action is
//! below [`MIN_SCRIPTED`] (a pusher easing off at the target), are left out (no direction to go).

use anyhow::Result;
use burn::tensor::Device;

use atoc_model::{tensor2, to_vec};
use atoc_world::{ScenarioConfig, VecWorld, scripted};

use crate::eval::{first_blind, test_rollout};
use crate::rollout::{Mode, TeamEnvStep, TeamPolicy, stacked_neighbourhood};
use crate::settings::ActorSettings;

/// The occupancy radius of navigation's "% occupied": an agent this near is at its landmark.
pub const AT_LANDMARK: f32 = 0.1;

/// An action component this close to the tanh's bound counts as saturated.
pub const SATURATED: f32 = 0.99;

/// A scripted action shorter than this (in `[-1, 1]^2` units) gives no reference direction.
pub const MIN_SCRIPTED: f32 = 1e-3;

/// What the aim is measured against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Towards {
    /// Navigation: the unit vector to the agent's nearest landmark.
    #[default]
    NearestLandmark,
    /// Other scenarios: the direction of the scripted ceiling's action.
    ScriptedAction,
}

impl Towards {
    pub fn of(scenario: &ScenarioConfig) -> Self {
        match scenario {
            // The compass's blind agents aim along the bearing, which the script follows.
            ScenarioConfig::Navigation(c) if !c.compass => Self::NearestLandmark,
            _ => Self::ScriptedAction,
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            Self::NearestLandmark => "the nearest landmark",
            Self::ScriptedAction => "the scripted action",
        }
    }
}

/// One class of agents' means over the agent-steps measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Aim {
    pub rows: usize,
    /// Mean cosine of `∂Q_i/∂a_i` with the direction to the nearest landmark (0: no aim).
    pub grad_cos: f64,
    /// Mean cosine of the action with that direction.
    pub action_cos: f64,
    /// Mean `‖∂Q_i/∂a_i‖`: how strongly the critic pulls at all.
    pub grad_norm: f64,
    /// Share of action components beyond [`SATURATED`] in magnitude: the actor's tanh passes
    /// almost none of the critic's gradient there (`1 − a²` < 0.02), so a saturated actor
    /// cannot follow a critic that points elsewhere.
    pub saturated: f64,
}

/// The sighted agents' aim and the blind agents' (empty without blind agents; outside
/// navigation every agent counts as sighted).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CriticAim {
    pub towards: Towards,
    pub sighted: Aim,
    pub blind: Aim,
}

/// [`CriticAim`] of the first team over the test games of [`crate::eval::play`]
/// (communication on). `dev` and the policies must be autodiff.
pub fn critic_aim(
    scenario: &ScenarioConfig,
    policies: Vec<TeamPolicy>,
    settings: ActorSettings,
    episodes: usize,
    seed: u64,
    dev: Device,
) -> Result<CriticAim> {
    let towards = Towards::of(scenario);
    let first_blind = first_blind(scenario);
    let mut r = test_rollout(
        scenario,
        policies,
        true,
        settings,
        episodes,
        seed,
        dev.clone(),
    )?;
    let mut sums = [AimSums::default(); 2];
    let mut done = 0;
    while done < episodes {
        let aims: Vec<Vec<Option<[f32; 2]>>> = (0..r.n_envs())
            .map(|env| reference_directions(towards, &r.world, env))
            .collect();
        let out = r.step(Mode::Eval)?;
        let steps: Vec<&TeamEnvStep> = out.steps.iter().filter(|s| s.team == 0).collect();
        let (grads, act_dim) = action_gradients(&r.policies[0], &steps, &dev);
        for (s, aim) in steps.iter().zip(&aims) {
            for (i, dir) in aim.iter().enumerate() {
                let Some(dir) = dir else { continue };
                let row = s.env * aim.len() + i;
                let g = &grads[row * act_dim..(row + 1) * act_dim];
                let a = &s.actions[i * act_dim..(i + 1) * act_dim];
                sums[usize::from(i >= first_blind)].add(g, a, dir);
            }
        }
        done += out.finished.len();
    }
    Ok(CriticAim {
        towards,
        sighted: sums[0].mean(),
        blind: sums[1].mean(),
    })
}

/// `∂Q_i/∂a_i` of every row of the stacked steps (in env order), and the action width.
fn action_gradients(
    policy: &TeamPolicy,
    steps: &[&TeamEnvStep],
    dev: &Device,
) -> (Vec<f32>, usize) {
    let (od, ad) = (policy.cfg.obs_dim, policy.cfg.act_dim);
    let obs: Vec<f32> = steps.iter().flat_map(|s| s.obs.iter().copied()).collect();
    let act: Vec<f32> = steps
        .iter()
        .flat_map(|s| s.actions.iter().copied())
        .collect();
    let rows = obs.len() / od;
    let (obs, act) = (tensor2(&obs, rows, od, dev), tensor2(&act, rows, ad, dev));
    let k = policy.cfg.critic_slots();
    let nb = (k > 0).then(|| {
        let slots: Vec<Vec<u32>> = steps.iter().map(|s| s.neighbours.clone()).collect();
        stacked_neighbourhood(&slots, rows / steps.len(), k).input(obs.clone(), act.clone())
    });
    (to_vec(policy.nets.critic.action_gradient(obs, act, nb)), ad)
}

/// Per agent of the first team in `env`, the unit vector `towards` its reference, or `None`
/// where it has none.
pub fn reference_directions(
    towards: Towards,
    world: &VecWorld,
    env: usize,
) -> Vec<Option<[f32; 2]>> {
    match towards {
        Towards::NearestLandmark => nearest_landmark_directions(world, env),
        Towards::ScriptedAction => scripted_directions(world, env),
    }
}

/// Per agent of the first team in `env`, the unit vector of its scripted action, or `None`
/// below [`MIN_SCRIPTED`].
pub fn scripted_directions(world: &VecWorld, env: usize) -> Vec<Option<[f32; 2]>> {
    scripted::env_actions(world.env(env))[0]
        .chunks_exact(2)
        .map(|a| {
            let n = a[0].hypot(a[1]);
            (n >= MIN_SCRIPTED).then(|| [a[0] / n, a[1] / n])
        })
        .collect()
}

/// Per agent of the first team in `env`, the unit vector to its nearest landmark, or `None`
/// within [`AT_LANDMARK`] of one.
pub fn nearest_landmark_directions(world: &VecWorld, env: usize) -> Vec<Option<[f32; 2]>> {
    let w = world.env(env);
    let landmarks = w.landmark_positions();
    w.agent_positions(0)
        .iter()
        .map(|p| {
            let to = landmarks
                .iter()
                .map(|l| l - p)
                .min_by(|a, b| a.norm().total_cmp(&b.norm()))?;
            (to.norm() > AT_LANDMARK).then(|| {
                let u = to / to.norm();
                [u.x, u.y]
            })
        })
        .collect()
}

#[derive(Debug, Clone, Copy, Default)]
struct AimSums {
    rows: usize,
    grad_cos: f64,
    action_cos: f64,
    grad_norm: f64,
    saturated: f64,
}

impl AimSums {
    fn add(&mut self, grad: &[f32], action: &[f32], dir: &[f32; 2]) {
        self.rows += 1;
        self.grad_cos += cosine(grad, dir);
        self.action_cos += cosine(action, dir);
        self.grad_norm += norm(grad);
        let beyond = action.iter().filter(|a| a.abs() > SATURATED).count();
        self.saturated += beyond as f64 / action.len().max(1) as f64;
    }

    fn mean(self) -> Aim {
        let n = self.rows.max(1) as f64;
        Aim {
            rows: self.rows,
            grad_cos: self.grad_cos / n,
            action_cos: self.action_cos / n,
            grad_norm: self.grad_norm / n,
            saturated: self.saturated / n,
        }
    }
}

fn norm(x: &[f32]) -> f64 {
    x.iter().map(|&v| f64::from(v).powi(2)).sum::<f64>().sqrt()
}

/// The cosine of `x` with the unit vector `dir`; 0 for a zero `x` (it points nowhere).
pub fn cosine(x: &[f32], dir: &[f32; 2]) -> f64 {
    let n = norm(x);
    if n == 0.0 {
        return 0.0;
    }
    let dot: f64 = x
        .iter()
        .zip(dir)
        .map(|(&a, &b)| f64::from(a) * f64::from(b))
        .sum();
    dot / n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_counts_components_at_the_tanh_bound() {
        let mut s = AimSums::default();
        s.add(&[1.0, 0.0], &[0.995, -0.5], &[1.0, 0.0]);
        s.add(&[0.0, 2.0], &[-1.0, -0.999], &[0.0, 1.0]);
        s.add(&[1.0, 1.0], &[0.98, 0.0], &[1.0, 0.0]);
        let m = s.mean();
        assert_eq!(m.rows, 3);
        assert!((m.saturated - 1.5 / 3.0).abs() < 1e-12, "{m:?}");
        assert!((m.grad_norm - (1.0 + 2.0 + 2f64.sqrt()) / 3.0).abs() < 1e-6);
    }
}
