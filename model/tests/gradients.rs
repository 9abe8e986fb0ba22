//! Gradients flow where the paper says: an initiator's action depends on a collaborator's
//! observation through μ_I, the channel and μ_II — and not at all without communication.

mod common;

use atoc_model::{ActorNet, CommPlan, Critic, Group, cpu_device, tensor2, to_vec};
use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::{Gradients, Tensor};
use common::{rand_vec, rng, small_cfg};

const N: usize = 4;

/// d(sum of initiator 0's action) / d(obs), `[N, obs_dim]`, by autodiff.
fn action_grad(actor: &ActorNet, obs: &[f32], plan: &CommPlan) -> Vec<f32> {
    let dev = cpu_device().autodiff();
    let cfg = small_cfg();
    let o = tensor2(obs, N, cfg.obs_dim, &dev).require_grad();
    let a = actor.act(o.clone(), plan);
    let loss = a.narrow(0, 0, 1).sum();
    let grads = loss.backward();
    to_vec(o.grad(&grads).expect("obs gradient"))
}

/// The same derivative by central differences on the plain-device copy of the actor, in f64.
fn action_grad_fd(actor: &ActorNet, obs: &[f32], plan: &CommPlan, row: usize) -> Vec<f64> {
    let dev = cpu_device();
    let cfg = small_cfg();
    let f = |o: &[f32]| -> f64 {
        let a = to_vec(actor.act(tensor2(o, N, cfg.obs_dim, &dev), plan));
        a[..cfg.act_dim].iter().map(|&v| v as f64).sum()
    };
    let eps = 1e-2f32;
    (0..cfg.obs_dim)
        .map(|k| {
            let i = row * cfg.obs_dim + k;
            let (mut up, mut down) = (obs.to_vec(), obs.to_vec());
            up[i] += eps;
            down[i] -= eps;
            (f(&up) - f(&down)) / (2.0 * eps as f64)
        })
        .collect()
}

#[test]
fn initiator_action_depends_on_collaborator_observation_as_finite_differences_say() {
    let cfg = small_cfg();
    let actor = ActorNet::new(&cfg, 1, &cpu_device().autodiff());
    let mut r = rng(21);
    let obs = rand_vec(&mut r, N * cfg.obs_dim);
    // Initiator 0 with collaborators 2 and 1; agent 3 is outside.
    let plan = CommPlan::groups(&[Group::from_members(vec![0, 2, 1])], N);
    let grad = action_grad(&actor, &obs, &plan);
    let plain = actor.valid();
    for row in [1, 2] {
        let g = &grad[row * cfg.obs_dim..(row + 1) * cfg.obs_dim];
        assert!(
            g.iter().any(|v| v.abs() > 1e-6),
            "collaborator {row}: zero gradient {g:?}"
        );
        let fd = action_grad_fd(&plain, &obs, &plan, row);
        for (k, (&a, &n)) in g.iter().zip(&fd).enumerate() {
            let tol = 2e-3 + 2e-2 * n.abs();
            assert!(
                (a as f64 - n).abs() < tol,
                "row {row} dim {k}: autodiff {a} vs fd {n}"
            );
        }
    }
    let outside = &grad[3 * cfg.obs_dim..];
    assert!(
        outside.iter().all(|&v| v == 0.0),
        "agent 3 is in no group: {outside:?}"
    );
}

#[test]
fn without_communication_the_gradient_is_exactly_zero() {
    let cfg = small_cfg();
    let actor = ActorNet::new(&cfg, 1, &cpu_device().autodiff());
    let mut r = rng(22);
    let obs = rand_vec(&mut r, N * cfg.obs_dim);
    for plan in [
        CommPlan::none(),
        CommPlan::groups(&[Group::from_members(vec![1, 2])], N),
    ] {
        let grad = action_grad(&actor, &obs, &plan);
        assert!(
            grad[..cfg.obs_dim].iter().any(|&v| v != 0.0),
            "own observation matters"
        );
        assert!(grad[cfg.obs_dim..].iter().all(|&v| v == 0.0), "{grad:?}");
    }
}

struct GradCheck<'a> {
    grads: &'a Gradients,
    path: Vec<String>,
    zero: Vec<String>,
    count: usize,
}

impl ModuleVisitor for GradCheck<'_> {
    fn enter_module(&mut self, name: &str, _: &str) {
        self.path.push(name.into());
    }
    fn exit_module(&mut self, _: &str, _: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.count += 1;
        let norm = param
            .val()
            .grad(self.grads)
            .map(|g| g.abs().sum().into_scalar::<f32>());
        if !matches!(norm, Some(v) if v > 0.0) {
            self.zero.push(self.path.join("."));
        }
    }
}

#[test]
fn actor_loss_reaches_every_actor_parameter_through_the_channel() {
    let cfg = small_cfg();
    let dev = cpu_device().autodiff();
    let actor = ActorNet::new(&cfg, 1, &dev);
    let critic = Critic::new(&cfg, 2, &dev);
    let mut r = rng(23);
    let n = 12;
    let o = tensor2(&rand_vec(&mut r, n * cfg.obs_dim), n, cfg.obs_dim, &dev);
    let groups = [
        Group::from_members(vec![0, 1, 2]),
        Group::from_members(vec![3, 2, 4, 5]),
        Group::from_members(vec![6, 7]),
    ];
    let plan = CommPlan::groups(&groups, n);
    let loss = critic.q(o.clone(), actor.act(o, &plan)).mean().neg();
    let grads = loss.backward();
    let mut check = GradCheck {
        grads: &grads,
        path: vec![],
        zero: vec![],
        count: 0,
    };
    actor.visit(&mut check);
    assert!(check.count >= 9);
    assert!(check.zero.is_empty(), "no gradient for {:?}", check.zero);
}

#[test]
fn valid_copy_computes_the_same_actions() {
    let cfg = small_cfg();
    let actor = ActorNet::new(&cfg, 1, &cpu_device().autodiff());
    let plain = actor.valid();
    let mut r = rng(24);
    let obs = rand_vec(&mut r, N * cfg.obs_dim);
    let plan = CommPlan::groups(&[Group::from_members(vec![0, 2, 1])], N);
    let a = to_vec(actor.act(
        tensor2(&obs, N, cfg.obs_dim, &cpu_device().autodiff()),
        &plan,
    ));
    let b = to_vec(plain.act(tensor2(&obs, N, cfg.obs_dim, &cpu_device()), &plan));
    assert_eq!(a, b);
}

#[test]
fn attention_bce_matches_the_textbook_formula_and_trains_the_unit() {
    use atoc_model::Attention;
    let cfg = small_cfg();
    let dev = cpu_device().autodiff();
    let att = Attention::new(&cfg, 3, &dev);
    let mut r = rng(25);
    let n = 6;
    let h = tensor2(
        &rand_vec(&mut r, n * cfg.thought_dim),
        n,
        cfg.thought_dim,
        &dev,
    );
    let labels: Vec<f32> = vec![0.0, 0.2, 0.5, 0.7, 1.0, 0.9];
    let y = tensor2(&labels, n, 1, &dev);
    let loss = att.bce_loss(h.clone(), y);
    let p = to_vec(att.probs(h));
    let want: f64 = p
        .iter()
        .zip(&labels)
        .map(|(&p, &y)| -(y as f64 * (p as f64).ln() + (1.0 - y as f64) * (1.0 - p as f64).ln()))
        .sum::<f64>()
        / n as f64;
    let got = to_vec(loss.clone())[0] as f64;
    assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    let grads = loss.backward();
    assert!(att.l1.weight.val().grad(&grads).is_some());
}

/// `Critic::action_gradient` is ∂Q_i/∂a_i at each row's own action, with the neighbours' actions
/// held where they are even when a neighbour's row is in the same batch (central differences on
/// one row's own action slot only).
#[test]
fn action_gradient_is_each_rows_own_dq_da_with_neighbours_held() {
    use atoc_model::{CriticKind, Neighbourhood};
    let cfg = atoc_model::ModelConfig {
        critic: CriticKind::Neighbours,
        critic_neighbours: 2,
        ..small_cfg()
    };
    let dev = cpu_device().autodiff();
    let critic = Critic::new(&cfg, 4, &dev);
    let plain = critic.valid();
    let mut r = rng(26);
    let n = 3;
    let obs = rand_vec(&mut r, n * cfg.obs_dim);
    let act = rand_vec(&mut r, n * cfg.act_dim);
    // Row 0 sees rows 1 and 2, row 1 sees row 0, row 2 sees nobody.
    let nbh = Neighbourhood::new(2, n, vec![1, 2, 0, n, n, n]);
    let input = |o: &[f32], a: &[f32], d: &burn::tensor::Device| {
        let (o, a) = (tensor2(o, n, cfg.obs_dim, d), tensor2(a, n, cfg.act_dim, d));
        (o.clone(), a.clone(), nbh.input(o, a))
    };
    let (o, a, nb) = input(&obs, &act, &dev);
    let grad = to_vec(critic.action_gradient(o, a, Some(nb)));
    let plain_dev = cpu_device();
    // Q of `row` with only its own action slot moved; the neighbour bank keeps `act`.
    let q_row = |row: usize, own: &[f32]| -> f64 {
        let (o, _, nb) = input(&obs, &act, &plain_dev);
        let a = tensor2(own, n, cfg.act_dim, &plain_dev);
        f64::from(to_vec(plain.q_with(o, a, Some(nb)))[row])
    };
    let eps = 1e-2f32;
    for row in 0..n {
        for k in 0..cfg.act_dim {
            let i = row * cfg.act_dim + k;
            let (mut up, mut down) = (act.clone(), act.clone());
            up[i] += eps;
            down[i] -= eps;
            let fd = (q_row(row, &up) - q_row(row, &down)) / (2.0 * f64::from(eps));
            let tol = 2e-3 + 2e-2 * fd.abs();
            assert!(
                (f64::from(grad[i]) - fd).abs() < tol,
                "row {row} dim {k}: action_gradient {} vs fd {fd}",
                grad[i]
            );
        }
    }
    assert!(
        grad.iter().any(|v| v.abs() > 1e-6),
        "a zero gradient: {grad:?}"
    );
}

/// The critic-only tail of an observation (a privileged block for centralised training) never
/// reaches the actor: the same actions whatever it holds, and a zero gradient into it, through
/// the channel too; the critic reads it.
#[test]
fn the_actor_never_reads_the_critic_only_tail_and_the_critic_does() {
    let cfg = atoc_model::ModelConfig {
        critic_only_dims: 2,
        ..small_cfg()
    };
    let dev = cpu_device().autodiff();
    let (actor, critic) = (ActorNet::new(&cfg, 1, &dev), Critic::new(&cfg, 2, &dev));
    let mut r = rng(27);
    let obs = rand_vec(&mut r, N * cfg.obs_dim);
    let mut other = obs.clone();
    for row in 0..N {
        other[row * cfg.obs_dim + 3] += 0.5;
        other[row * cfg.obs_dim + 4] -= 0.7;
    }
    let plan = CommPlan::groups(&[Group::from_members(vec![0, 2, 1])], N);
    let t = |o: &[f32]| tensor2(o, N, cfg.obs_dim, &dev);
    assert_eq!(
        to_vec(actor.act(t(&obs), &plan)),
        to_vec(actor.act(t(&other), &plan))
    );
    let o = t(&obs).require_grad();
    let grads = actor.act(o.clone(), &plan).sum().backward();
    let g = to_vec(o.grad(&grads).expect("obs gradient"));
    for row in 0..N {
        let at = row * cfg.obs_dim;
        assert_eq!(&g[at + 3..at + 5], &[0.0, 0.0], "row {row}: {g:?}");
    }
    assert!(
        g[..3].iter().any(|&v| v != 0.0),
        "the observed part matters"
    );
    let a = tensor2(&rand_vec(&mut r, N * cfg.act_dim), N, cfg.act_dim, &dev);
    assert_ne!(
        to_vec(critic.q(t(&obs), a.clone())),
        to_vec(critic.q(t(&other), a))
    );
    let bad = atoc_model::ModelConfig {
        critic_only_dims: 5,
        ..small_cfg()
    };
    assert_eq!(bad.validate().unwrap_err().field, "critic_only_dims");
}
