//! How much a trained policy uses what the channel brings: the measurements the communication
//! issue asks for, on given observations and the communication plan in force for them. Only the
//! rows that communicate (members of a group or segment of two or more) are measured:
//! - `swap`: ‖a(h, h̃) − a(h, h̃′)‖, h̃′ the integrated thought of a row of another group: how
//!   far μ_II's action moves when the message is another group's;
//! - `cut`: ‖a(h, h̃) − a(h, alone(h))‖: how far it moves without any message;
//! - `grad_h_tilde`, `grad_h`: ‖∂a/∂h̃‖_F and ‖∂a/∂h‖_F per row (estimated as ‖Jᵀu‖ with u
//!   of independent random signs, whose square has the Frobenius norm's square as its mean), on
//!   an autodiff device only;
//! - `spread_h_tilde`, `spread_h`: the mean squared distance of a group's members to their
//!   group's mean, of h̃ and of h (a channel that gives every member the same message has 0).

use burn::tensor::Tensor;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::device::{index_tensor, tensor2, to_vec};
use crate::nets::ActorNet;
use crate::plan::CommPlan;

/// The measurements of the module docs, as means over `rows` communicating rows.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelUse {
    pub rows: usize,
    pub swap: f64,
    pub cut: f64,
    /// `None` off an autodiff device.
    pub grad_h_tilde: Option<f64>,
    pub grad_h: Option<f64>,
    pub spread_h_tilde: f64,
    pub spread_h: f64,
}

impl ChannelUse {
    /// The measurements over both sets of rows (row-weighted means).
    pub fn merge(self, o: ChannelUse) -> ChannelUse {
        let n = (self.rows + o.rows).max(1) as f64;
        let (wa, wb) = (self.rows as f64 / n, o.rows as f64 / n);
        let mix = |a: f64, b: f64| a * wa + b * wb;
        let mix_opt = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => Some(mix(a, b)),
            (a, None) if o.rows == 0 => a,
            (None, b) if self.rows == 0 => b,
            _ => None,
        };
        ChannelUse {
            rows: self.rows + o.rows,
            swap: mix(self.swap, o.swap),
            cut: mix(self.cut, o.cut),
            grad_h_tilde: mix_opt(self.grad_h_tilde, o.grad_h_tilde),
            grad_h: mix_opt(self.grad_h, o.grad_h),
            spread_h_tilde: mix(self.spread_h_tilde, o.spread_h_tilde),
            spread_h: mix(self.spread_h, o.spread_h),
        }
    }
}

/// The member lists of `plan` with two or more rows (ATOC's groups, BiCNet's and CommNet's
/// segments), in processing order.
fn member_lists(plan: &CommPlan) -> Vec<Vec<usize>> {
    let lists: Vec<Vec<usize>> = match plan {
        CommPlan::None => Vec::new(),
        CommPlan::Groups(p) | CommPlan::Sequence(p) => {
            p.groups().iter().map(|g| g.members.clone()).collect()
        }
        CommPlan::Mean(p) => p.segments().iter().map(|s| s.clone().collect()).collect(),
    };
    lists.into_iter().filter(|m| m.len() >= 2).collect()
}

/// The measurements on `obs` (`[rows, obs_dim]`) under `plan`; `None` when no row communicates.
/// `seed` draws the projections of the gradient estimate.
pub fn channel_use(
    actor: &ActorNet,
    obs: Tensor<2>,
    plan: &CommPlan,
    seed: u64,
) -> Option<ChannelUse> {
    let lists = member_lists(plan);
    // Each communicating row's last list: its final h̃ comes from there.
    let rows_n = obs.dims()[0];
    let mut list_of = vec![usize::MAX; rows_n];
    for (k, m) in lists.iter().enumerate() {
        m.iter().for_each(|&r| list_of[r] = k);
    }
    let rows: Vec<usize> = (0..rows_n).filter(|&r| list_of[r] != usize::MAX).collect();
    if rows.is_empty() {
        return None;
    }
    let h = actor.thoughts(obs.clone()).detach();
    let h_tilde = actor.integrate_from(&obs, h.clone(), plan).detach();
    let a = to_vec(actor.policy(h.clone(), h_tilde.clone()));
    let act_dim = a.len() / rows_n;
    let distance = |b: &[f32]| mean_row_distance(&a, b, act_dim, &rows);
    let cut = distance(&to_vec(
        actor.policy(h.clone(), actor.alone(h.clone()).detach()),
    ));
    // Another group's message: the first member of the next list (cyclic); with one list there
    // is no other group, and the swap is the cut.
    let swap = if lists.len() >= 2 {
        let mut idx: Vec<usize> = (0..rows_n).collect();
        for &r in &rows {
            idx[r] = lists[(list_of[r] + 1) % lists.len()][0];
        }
        let idx = index_tensor(&idx, &h.device());
        distance(&to_vec(
            actor.policy(h.clone(), h_tilde.clone().select(0, idx)),
        ))
    } else {
        cut
    };
    let d = h.dims()[1];
    let (grad_h_tilde, grad_h) = match h.is_autodiff() {
        true => {
            let (gt, gh) = input_gradients(actor, h.clone(), h_tilde.clone(), act_dim, seed);
            (
                Some(mean_row_norm(&gt, d, &rows)),
                Some(mean_row_norm(&gh, d, &rows)),
            )
        }
        false => (None, None),
    };
    Some(ChannelUse {
        rows: rows.len(),
        swap,
        cut,
        grad_h_tilde,
        grad_h,
        spread_h_tilde: spread(&to_vec(h_tilde), d, &lists),
        spread_h: spread(&to_vec(h), d, &lists),
    })
}

/// `Jᵀu` of μ_II's action with respect to h̃ and to h, `u` random signs per row.
fn input_gradients(
    actor: &ActorNet,
    h: Tensor<2>,
    h_tilde: Tensor<2>,
    act_dim: usize,
    seed: u64,
) -> (Vec<f32>, Vec<f32>) {
    let (h, h_tilde) = (h.require_grad(), h_tilde.require_grad());
    let rows = h.dims()[0];
    let mut rng = StdRng::seed_from_u64(seed);
    let u: Vec<f32> = (0..rows * act_dim)
        .map(|_| if rng.random::<bool>() { 1.0 } else { -1.0 })
        .collect();
    let u = tensor2(&u, rows, act_dim, &h.device());
    let grads = (actor.policy(h.clone(), h_tilde.clone()) * u)
        .sum()
        .backward();
    let grad = |t: &Tensor<2>| t.grad(&grads).map(to_vec).expect("a leaf on the graph");
    (grad(&h_tilde), grad(&h))
}

/// Mean over `rows` of the Euclidean distance between rows of `a` and `b` (`d` wide).
fn mean_row_distance(a: &[f32], b: &[f32], d: usize, rows: &[usize]) -> f64 {
    let diff: Vec<f32> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    mean_row_norm(&diff, d, rows)
}

/// Mean over `rows` of the Euclidean norm of rows of `x` (`d` wide).
fn mean_row_norm(x: &[f32], d: usize, rows: &[usize]) -> f64 {
    let norm = |r: usize| {
        x[r * d..(r + 1) * d]
            .iter()
            .map(|&v| f64::from(v) * f64::from(v))
            .sum::<f64>()
            .sqrt()
    };
    rows.iter().map(|&r| norm(r)).sum::<f64>() / rows.len() as f64
}

/// Mean over `lists` of the members' mean squared distance to their list's mean (`x` `d` wide).
fn spread(x: &[f32], d: usize, lists: &[Vec<usize>]) -> f64 {
    let one = |m: &Vec<usize>| {
        let mut mean = vec![0.0f64; d];
        for &r in m {
            for (k, v) in x[r * d..(r + 1) * d].iter().enumerate() {
                mean[k] += f64::from(*v) / m.len() as f64;
            }
        }
        m.iter()
            .map(|&r| {
                x[r * d..(r + 1) * d]
                    .iter()
                    .zip(&mean)
                    .map(|(&v, mu)| (f64::from(v) - mu).powi(2))
                    .sum::<f64>()
            })
            .sum::<f64>()
            / m.len() as f64
    };
    lists.iter().map(one).sum::<f64>() / lists.len() as f64
}
