//! Can the actor's networks carry what a blind agent needs, on navigation's own states? Fresh
//! networks of the trained policy's sizes (μ_I, the channel, μ_II) are trained by Adam on the
//! states and groups that the trained policy's games visit, once through the method's channel
//! and once with the channel cut, and scored on held-out games by the cosine of their output
//! with each agent's direction to its nearest landmark, sighted and blind agents (the relay
//! variant) apart. Two teachers:
//! - **supervised**: the output is fitted to the unit direction itself (mean squared error);
//! - **the trained critic** (a local critic only): the actor step of the learner, `−Q(o, μ(o))`
//!   with the run's critic held fixed, i.e. the signal the policy trained on, without the
//!   critic moving under it; once from fresh networks and once from the trained actor itself.
//!
//! A blind agent's direction is in no observation of its own, only in its scouts' (landmark
//! offsets) together with where they are, so the probe separates the causes of blind agents
//! that do not learn: if the supervised channel probe points them at their landmarks and the
//! cut one does not, networks, observations and groups suffice; if the critic-taught one does
//! too, the critic's gradient suffices and what fails is the joint training (the budget, a
//! moving critic); if neither probe does, the architecture or the observation lacks what is
//! needed.

use anyhow::{Result, bail};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use atoc_model::{
    ActorNet, ChannelInput, CommPlan, Critic, CriticKind, Group, Method, tensor2, to_vec,
};
use atoc_world::{NavigationConfig, ScenarioConfig, VecWorld};

use crate::critic_aim::{cosine, nearest_landmark_directions};
use crate::eval::{shifted, test_rollout};
use crate::rollout::{Mode, TeamPolicy};
use crate::settings::ActorSettings;

/// How the probe trains: games whose states it learns from, Adam steps, joint steps per
/// minibatch, learning rate, the seed of the fresh networks and of the minibatches, and the
/// fresh networks' channel input (`None`: the policy's), to try a channel before training it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeBudget {
    pub train_games: usize,
    pub steps: usize,
    pub batch: usize,
    pub lr: f64,
    pub seed: u64,
    pub channel_input: Option<ChannelInput>,
}

impl Default for ProbeBudget {
    fn default() -> Self {
        ProbeBudget {
            train_games: 100,
            steps: 3000,
            batch: 16,
            lr: 1e-3,
            seed: 7,
            channel_input: None,
        }
    }
}

/// One class of agents' held-out mean cosine of the output with the direction to the nearest
/// landmark (1: always straight at it, 0: unrelated), over `rows` agent-steps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClassCos {
    pub rows: usize,
    pub cos: f64,
}

/// Cosines, sighted and blind agents apart.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Cosines {
    pub sighted: ClassCos,
    pub blind: ClassCos,
}

/// One probe's cosines on the games it was trained on and on the held-out ones: a probe good on
/// the first and poor on the second has memorised its games rather than learned the relay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    pub trained_on: Cosines,
    pub held_out: Cosines,
}

/// One teacher's probes: trained through the channel and with it cut.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Taught {
    pub channel: Fit,
    pub cut: Fit,
}

/// The probe's result: the trained policy's own actions on the held-out games (for scale), the
/// supervised probes and, for a local critic, the critic-taught ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelayProbe {
    pub policy: Cosines,
    pub supervised: Taught,
    pub critic: Option<Taught>,
    /// The trained actor itself, further taught by its critic held fixed (through its
    /// channel): does the policy follow its critic once the critic stops moving?
    pub critic_from_policy: Option<Fit>,
    /// Share of the held-out agent-steps in a group (0 for DDPG: then channel = cut).
    pub grouped: f64,
    /// Share of the held-out blind agent-steps (away from a landmark) whose nearest landmark a
    /// fellow member of one of its groups observes: how often one hop of a perfect channel
    /// could tell a blind agent where to go (the rest must be guessed or relayed further).
    pub blind_covered: f64,
}

/// One team-0 joint step of one game: what the agents observe, the groups the step acted
/// under (env-local rows), each agent's direction to its nearest landmark (`None` within
/// [`crate::critic_aim::AT_LANDMARK`] of one), and the actions the policy took.
struct Sample {
    obs: Vec<f32>,
    groups: Vec<Group>,
    dirs: Vec<Option<[f32; 2]>>,
    actions: Vec<f32>,
    /// Per agent: [`covered`] under the step's groups.
    covered: Vec<bool>,
}

/// Runs the probe on navigation: trains on `budget.train_games` games of the seed after the
/// test games' block, scores on `episodes` test games of `seed` (those of `atoc eval`).
/// `dev` must be autodiff; `policies` is called once per set of games.
pub fn relay_probe(
    scenario: &ScenarioConfig,
    policies: &dyn Fn() -> Result<Vec<TeamPolicy>>,
    settings: ActorSettings,
    episodes: usize,
    seed: u64,
    budget: ProbeBudget,
    dev: Device,
) -> Result<RelayProbe> {
    let ScenarioConfig::Navigation(nav) = scenario else {
        bail!(
            "the relay probe learns directions to landmarks: it needs navigation, not {}",
            scenario.name()
        );
    };
    if nav.compass {
        bail!(
            "the relay probe learns directions to landmarks, and the compass's blind agents follow \
             a bearing instead: use --critic-aim, which measures them against it"
        );
    }
    // The agents from this index on observe no landmark.
    let first_blind = nav.n_agents - nav.blind_agents;
    let (template, method, critic, trained) = {
        let mut p = policies()?;
        let first = p.swap_remove(0);
        // Held fixed: only the probe's actor is trained.
        let critic = first.nets.critic.no_grad();
        let mut cfg = first.cfg;
        cfg.channel_input = budget.channel_input.unwrap_or(cfg.channel_input);
        (cfg, first.method, critic, first.nets.actor)
    };
    anyhow::ensure!(
        template.act_dim == 2,
        "the relay probe fits 2-d directions, the first team acts in {} dimensions",
        template.act_dim
    );
    anyhow::ensure!(
        budget.batch >= 1 && budget.train_games >= 1,
        "the probe needs games and a batch"
    );
    let gather = |games, seed| {
        let policies = policies()?;
        collect(scenario, nav, policies, settings.clone(), games, seed, &dev)
    };
    let train = gather(budget.train_games, seed + episodes as u64)?;
    let test = gather(episodes, seed)?;
    let probe_from = |start: ActorNet, teacher: Teacher, cut: bool| -> Fit {
        let actor = fit(start, &train, teacher, method, cut, budget, &dev);
        let score = |samples: &[Sample]| {
            let outputs = outputs(&actor, samples, method, cut, template.obs_dim, &dev);
            cosines(samples, |k| &outputs[k], first_blind)
        };
        Fit {
            trained_on: score(&train),
            held_out: score(&test),
        }
    };
    let probe = |teacher: Teacher, cut: bool| {
        probe_from(ActorNet::new(&template, budget.seed, &dev), teacher, cut)
    };
    let taught = |teacher: Teacher| Taught {
        channel: probe(teacher, false),
        cut: probe(teacher, true),
    };
    let local = template.critic == CriticKind::Local;
    Ok(RelayProbe {
        policy: cosines(&test, |k| &test[k].actions, first_blind),
        supervised: taught(Teacher::Directions),
        critic: local.then(|| taught(Teacher::Critic(&critic))),
        critic_from_policy: local.then(|| probe_from(trained, Teacher::Critic(&critic), false)),
        grouped: grouped_share(&test),
        blind_covered: covered_share(&test, first_blind),
    })
}

/// Every team-0 joint step of `games` test games of `seed` (navigation `nav`), played by
/// `policies`.
fn collect(
    scenario: &ScenarioConfig,
    nav: &NavigationConfig,
    policies: Vec<TeamPolicy>,
    settings: ActorSettings,
    games: usize,
    seed: u64,
    dev: &Device,
) -> Result<Vec<Sample>> {
    let mut r = test_rollout(scenario, policies, true, settings, games, seed, dev.clone())?;
    let (mut samples, mut done) = (Vec::new(), 0);
    while done < games {
        let dirs: Vec<_> = (0..games)
            .map(|env| nearest_landmark_directions(&r.world, env))
            .collect();
        let seen: Vec<Sightings> = (0..games)
            .map(|env| Sightings::of(&r.world, env, nav))
            .collect();
        let out = r.step(Mode::Eval)?;
        for s in out.steps.into_iter().filter(|s| s.team == 0) {
            samples.push(Sample {
                dirs: dirs[s.env].clone(),
                covered: seen[s.env].covered(&s.groups),
                obs: s.obs,
                groups: s.groups,
                actions: s.actions,
            });
        }
        done += out.finished.len();
    }
    Ok(samples)
}

/// What a probe's networks are trained to do.
#[derive(Clone, Copy)]
enum Teacher<'a> {
    /// Output the unit direction to the nearest landmark (squared error, agents that have one).
    Directions,
    /// Maximise this local critic's `Q(o, μ(o))`, the critic held fixed.
    Critic(&'a Critic),
}

/// Adam on the teacher's loss, `budget.steps` minibatches of `budget.batch` joint steps.
fn fit(
    mut actor: ActorNet,
    train: &[Sample],
    teacher: Teacher,
    method: Method,
    cut: bool,
    budget: ProbeBudget,
    dev: &Device,
) -> ActorNet {
    let mut opt = AdamConfig::new().init();
    let mut rng = StdRng::seed_from_u64(budget.seed);
    let obs_dim = train[0].obs.len() / train[0].dirs.len();
    for _ in 0..budget.steps {
        let batch: Vec<&Sample> = (0..budget.batch)
            .map(|_| &train[rng.random_range(0..train.len())])
            .collect();
        let out = act(&actor, &batch, method, cut, obs_dim, dev);
        let loss = match teacher {
            Teacher::Directions => {
                let (target, mask) = targets(&batch, dev);
                let err = (out - target).powf_scalar(2.0) * mask.clone();
                err.sum() / mask.sum().clamp_min(1.0)
            }
            Teacher::Critic(critic) => {
                let obs: Vec<f32> = batch.iter().flat_map(|s| s.obs.iter().copied()).collect();
                let rows = out.dims()[0];
                critic
                    .q(tensor2(&obs, rows, obs_dim, dev), out)
                    .mean()
                    .neg()
            }
        };
        let grads = GradientsParams::from_grads(loss.backward(), &actor);
        actor = opt.step(budget.lr, actor, grads);
    }
    actor
}

/// The outputs for the stacked joint steps, through their groups (or none when `cut`).
fn act(
    actor: &ActorNet,
    batch: &[&Sample],
    method: Method,
    cut: bool,
    obs_dim: usize,
    dev: &Device,
) -> Tensor<2> {
    let n = batch[0].dirs.len();
    let rows = batch.len() * n;
    let obs: Vec<f32> = batch.iter().flat_map(|s| s.obs.iter().copied()).collect();
    let plan = if cut {
        CommPlan::none()
    } else {
        let groups: Vec<Group> = batch
            .iter()
            .enumerate()
            .flat_map(|(k, s)| s.groups.iter().map(move |g| shifted(g, k * n)))
            .collect();
        let segments = (0..batch.len()).map(|k| k * n..(k + 1) * n).collect();
        CommPlan::for_method(method, &groups, segments, rows)
    };
    actor.act(tensor2(&obs, rows, obs_dim, dev), &plan)
}

/// The outputs for every sample, `[n_agents × 2]` each, in stacks of 64 joint steps.
fn outputs(
    actor: &ActorNet,
    samples: &[Sample],
    method: Method,
    cut: bool,
    obs_dim: usize,
    dev: &Device,
) -> Vec<Vec<f32>> {
    let per_sample = 2 * samples.first().map_or(0, |s| s.dirs.len());
    samples
        .chunks(64)
        .flat_map(|chunk| {
            let refs: Vec<&Sample> = chunk.iter().collect();
            let out = to_vec(act(actor, &refs, method, cut, obs_dim, dev));
            out.chunks(per_sample)
                .map(<[f32]>::to_vec)
                .collect::<Vec<_>>()
        })
        .collect()
}

/// `[rows, 2]` unit directions (zeros where none) and the `[rows, 2]` mask of rows that have one.
fn targets(batch: &[&Sample], dev: &Device) -> (Tensor<2>, Tensor<2>) {
    let dirs: Vec<Option<[f32; 2]>> = batch.iter().flat_map(|s| s.dirs.clone()).collect();
    let target: Vec<f32> = dirs.iter().flat_map(|d| d.unwrap_or([0.0; 2])).collect();
    let mask: Vec<f32> = dirs
        .iter()
        .flat_map(|d| [f32::from(u8::from(d.is_some())); 2])
        .collect();
    let rows = dirs.len();
    (tensor2(&target, rows, 2, dev), tensor2(&mask, rows, 2, dev))
}

/// Mean cosine of each sample's outputs (`out(k)`, `[n_agents × 2]`) with the directions.
fn cosines<'a>(
    samples: &[Sample],
    out: impl Fn(usize) -> &'a [f32],
    first_blind: usize,
) -> Cosines {
    let mut sums = [(0usize, 0.0f64); 2];
    for (k, s) in samples.iter().enumerate() {
        let a = out(k);
        for (i, dir) in s.dirs.iter().enumerate() {
            let Some(dir) = dir else { continue };
            let class = &mut sums[usize::from(i >= first_blind)];
            class.0 += 1;
            class.1 += cosine(&a[2 * i..2 * i + 2], dir);
        }
    }
    let mean = |(rows, sum): (usize, f64)| ClassCos {
        rows,
        cos: sum / rows.max(1) as f64,
    };
    Cosines {
        sighted: mean(sums[0]),
        blind: mean(sums[1]),
    }
}

/// Which landmarks each agent of one env observes, and which is nearest to it.
pub struct Sightings {
    /// Per agent, the landmark indices in its observation (none for a blind agent).
    pub seen: Vec<Vec<usize>>,
    /// Per agent, the index of its nearest landmark.
    pub nearest: Vec<usize>,
}

impl Sightings {
    /// As navigation's observation picks them: the `obs_landmarks` nearest within the view
    /// radius, none for the blind agents.
    pub fn of(world: &VecWorld, env: usize, nav: &NavigationConfig) -> Self {
        let w = world.env(env);
        let (landmarks, agents) = (w.landmark_positions(), w.agent_positions(0));
        let radius = nav.view_radius.unwrap_or(f32::INFINITY);
        let first_blind = nav.n_agents - nav.blind_agents;
        let mut seen = Vec::with_capacity(agents.len());
        let mut nearest = Vec::with_capacity(agents.len());
        for (i, p) in agents.iter().enumerate() {
            let mut by_distance: Vec<(f32, usize)> = landmarks
                .iter()
                .enumerate()
                .map(|(j, l)| ((l - p).norm(), j))
                .collect();
            by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
            nearest.push(by_distance.first().map_or(usize::MAX, |e| e.1));
            let k = if i >= first_blind {
                0
            } else {
                nav.obs_landmarks
            };
            seen.push(
                by_distance
                    .iter()
                    .take(k)
                    .take_while(|e| e.0 <= radius)
                    .map(|e| e.1)
                    .collect(),
            );
        }
        Self { seen, nearest }
    }

    /// Per agent: whether another member of a group it is in observes its nearest landmark.
    pub fn covered(&self, groups: &[Group]) -> Vec<bool> {
        let mut out = vec![false; self.nearest.len()];
        for g in groups {
            for &i in &g.members {
                out[i] |= g
                    .members
                    .iter()
                    .any(|&m| m != i && self.seen[m].contains(&self.nearest[i]));
            }
        }
        out
    }
}

/// Share of the blind agent-steps with a direction to go that are [`Sightings::covered`].
fn covered_share(samples: &[Sample], first_blind: usize) -> f64 {
    let (mut covered, mut total) = (0usize, 0usize);
    for s in samples {
        for (i, dir) in s.dirs.iter().enumerate().skip(first_blind) {
            if dir.is_some() {
                total += 1;
                covered += usize::from(s.covered[i]);
            }
        }
    }
    covered as f64 / total.max(1) as f64
}

/// Share of the samples' agent-steps that are in some group.
fn grouped_share(samples: &[Sample]) -> f64 {
    let (mut grouped, mut total) = (0usize, 0usize);
    for s in samples {
        let mut member = vec![false; s.dirs.len()];
        s.groups
            .iter()
            .flat_map(|g| &g.members)
            .for_each(|&m| member[m] = true);
        grouped += member.iter().filter(|&&m| m).count();
        total += member.len();
    }
    grouped as f64 / total.max(1) as f64
}

#[cfg(test)]
mod tests {
    use atoc_world::Entity;

    use super::*;

    /// Agents 0 and 1 see (2 landmarks each), agents 2 and 3 are blind. Agent 2's nearest
    /// landmark is one agent 0 sees; agent 3's is seen by nobody.
    #[test]
    fn a_blind_agent_is_covered_when_a_fellow_member_sees_its_nearest_landmark() {
        let mut s = ScenarioConfig::navigation(4, 4);
        let ScenarioConfig::Navigation(nav) = &mut s else {
            unreachable!()
        };
        (nav.blind_agents, nav.obs_landmarks) = (2, 2);
        let nav = nav.clone();
        let mut w = VecWorld::new(&s, 1, 3).unwrap();
        let at = |w: &mut VecWorld, e: Entity, p: [f32; 2]| {
            w.env_mut(0).place(e, p, [0.0, 0.0]).unwrap();
        };
        let lm = [[-0.8, -0.8], [-0.6, -0.8], [0.8, 0.8], [0.6, 0.9]];
        for (j, p) in lm.into_iter().enumerate() {
            at(&mut w, Entity::Landmark(j), p);
        }
        let agents = [[-0.75, -0.6], [0.0, 0.0], [-0.5, -0.5], [0.7, 0.6]];
        for (i, p) in agents.into_iter().enumerate() {
            at(&mut w, Entity::Agent { team: 0, index: i }, p);
        }
        let seen = Sightings::of(&w, 0, &nav);
        assert_eq!(seen.seen[0], vec![0, 1]);
        assert!(seen.seen[2].is_empty() && seen.seen[3].is_empty(), "blind");
        assert_eq!((seen.nearest[2], seen.nearest[3]), (1, 2));
        let g = |m: Vec<usize>| Group::from_members(m);
        // Agent 0 (sees landmarks 0 and 1) with 2 and 3: only 2's nearest is among them.
        assert_eq!(
            seen.covered(&[g(vec![0, 2, 3])]),
            vec![false, false, true, false]
        );
        // Without a group nobody is covered; an agent never covers itself.
        assert_eq!(seen.covered(&[]), vec![false; 4]);
        assert_eq!(seen.covered(&[g(vec![0])]), vec![false; 4]);
    }
}
