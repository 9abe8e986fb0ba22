//! Where a trained critic points each agent, on navigation's test games: the cosine between
//! `∂Q_i/∂a_i` at the policy's own action and the direction from agent i to its nearest
//! landmark, and the same cosine for the action itself, for the agents that observe landmarks
//! and for the blind ones (the relay variant) apart.
//!
//! The actor step follows `∂Q/∂a`, so a blind agent can only learn to head for a landmark it
//! cannot see if its critic's gradient points there: a grad cosine near 0 for the blind agents
//! where the sighted ones' is high says the critic is the bottleneck, not the channel; a high
//! grad cosine with a low action cosine says the credit is there and the policy has not (yet)
//! learned to follow it. Agents within [`AT_LANDMARK`] of a landmark are left out (no
//! direction to go).

use anyhow::{Result, bail};
use burn::tensor::Device;

use atoc_model::{tensor2, to_vec};
use atoc_world::{ScenarioConfig, VecWorld};

use crate::eval::test_rollout;
use crate::rollout::{Mode, TeamEnvStep, TeamPolicy, stacked_neighbourhood};
use crate::settings::ActorSettings;

/// The occupancy radius of navigation's "% occupied": an agent this near is at its landmark.
pub const AT_LANDMARK: f32 = 0.1;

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
}

/// The sighted agents' aim and the blind agents' (empty without blind agents).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CriticAim {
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
    let first_blind = first_blind(scenario, "the critic's aim is measured towards landmarks")?;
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
            .map(|env| nearest_landmark_directions(&r.world, env))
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

/// The index of navigation's first blind agent (the agents from it on observe no landmark),
/// or an error saying that `what` needs navigation.
pub(crate) fn first_blind(scenario: &ScenarioConfig, what: &str) -> Result<usize> {
    let ScenarioConfig::Navigation(nav) = scenario else {
        bail!("{what}: it needs navigation, not {}", scenario.name());
    };
    Ok(nav.n_agents - nav.blind_agents)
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
}

impl AimSums {
    fn add(&mut self, grad: &[f32], action: &[f32], dir: &[f32; 2]) {
        self.rows += 1;
        self.grad_cos += cosine(grad, dir);
        self.action_cos += cosine(action, dir);
        self.grad_norm += norm(grad);
    }

    fn mean(self) -> Aim {
        let n = self.rows.max(1) as f64;
        Aim {
            rows: self.rows,
            grad_cos: self.grad_cos / n,
            action_cos: self.action_cos / n,
            grad_norm: self.grad_norm / n,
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
