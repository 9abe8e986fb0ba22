//! The reference switch reaches every fused kernel: with it on, an ATOC actor's forward and
//! backward passes (dense layers, the bank of a group plan, a lone wave) run no fused kernel and
//! give the fused path's actions and gradients to float tolerance; with it off, each kernel runs.
//! One test in its own binary, because the switch is process-wide.

mod common;

use atoc_model::dispatch::{Kernel, fused_runs, set_reference_ops};
use atoc_model::{ActorNet, CommPlan, Critic, Group, cpu_device, tensor2, to_vec};
use burn::module::{Module, ModuleVisitor, Param};
use burn::tensor::{Gradients, Tensor};
use common::{rand_vec, rng, small_cfg};

struct Collect<'a> {
    grads: &'a Gradients,
    out: Vec<f32>,
}

impl ModuleVisitor for Collect<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let g = param.val().grad(self.grads).expect("a gradient");
        self.out.extend(to_vec(g));
    }
}

/// Actions and every actor weight's gradient of the mean Q, for overlapping groups (the bank)
/// and for each row as a group of its own (one wave of length 1).
fn pass(actor: &ActorNet, critic: &Critic, obs: &[f32], n: usize) -> Vec<Vec<f32>> {
    let dev = cpu_device().autodiff();
    let o = tensor2(obs, n, small_cfg().obs_dim, &dev);
    let groups = [
        Group::from_members(vec![0, 1, 2]),
        Group::from_members(vec![2, 3]),
        Group::from_members(vec![4, 0, 5]),
    ];
    let alone = actor.integrate_one_by_one(
        actor.thoughts(o.clone()),
        &[Group::from_members(vec![1, 4])],
    );
    let a = actor.act(o.clone(), &CommPlan::groups(&groups, n));
    let grads = critic.q(o, a.clone()).mean().neg().backward();
    let mut c = Collect {
        grads: &grads,
        out: vec![],
    };
    actor.visit(&mut c);
    vec![to_vec(a.inner()), c.out, to_vec(alone.inner())]
}

fn runs() -> Vec<u64> {
    Kernel::ALL.iter().map(|&k| fused_runs(k)).collect()
}

#[test]
fn the_reference_switch_turns_every_fused_kernel_off_and_gives_the_same_arithmetic() {
    let dev = cpu_device().autodiff();
    let cfg = small_cfg();
    let (actor, critic) = (ActorNet::new(&cfg, 3, &dev), Critic::new(&cfg, 4, &dev));
    let n = 6;
    let obs = rand_vec(&mut rng(5), n * cfg.obs_dim);

    set_reference_ops(true);
    let before = runs();
    let reference = pass(&actor, &critic, &obs, n);
    assert_eq!(
        runs(),
        before,
        "no fused kernel runs under the reference switch"
    );

    set_reference_ops(false);
    let fused = pass(&actor, &critic, &obs, n);
    let after = runs();
    for (k, (b, a)) in Kernel::ALL.iter().zip(before.iter().zip(&after)) {
        assert!(a > b, "{k:?} ran fused with the switch off");
    }
    for (what, (r, f)) in ["actions", "gradients", "lone wave"]
        .iter()
        .zip(reference.iter().zip(&fused))
    {
        assert_eq!(r.len(), f.len());
        let d = r
            .iter()
            .zip(f)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max);
        assert!(d < 1e-4, "{what}: reference and fused differ by {d}");
    }
}
