//! The relative channel (`ChannelInput::Relative`): every receiver in a group runs the bi-LSTM
//! over the members' thoughts, each given with the member's position minus the receiver's.
//!
//! Why: in the paper's channel a member's message is the same whoever receives it, so a scout's
//! landmark offsets (in the scout's frame) reach a blind teammate only if the thoughts and the
//! LSTM learn to carry absolute positions and the receiver subtracts its own. The relay probe
//! found the bi-LSTM does not learn that even supervised (docs/results.md). With the offset as
//! an input the landmark's place in the receiver's frame is one addition away.
//!
//! The waves are those of the group plan (same schedule, same bank rows, the same one output per
//! member appended in member order), only each group of k members becomes k sequences of k
//! steps, one per receiver, and each receiver keeps its own position's output. The thoughts'
//! input projection is made once per bank row a wave reads and shared by every receiver; only
//! the offsets' two columns are projected per sequence, so the extra cost is the recurrence.
//! The arithmetic runs in burn ops (the fused bank op knows only the paper's input); positions
//! are data, never differentiated.

use std::sync::Arc;

use burn::tensor::{Device, Int, Tensor};

use super::{GroupPlan, Wave};
use crate::config::OWN_POSITION;
use crate::device::index_tensor;
use crate::nets::ActorNet;

/// One wave of per-receiver sequences, as index tensors (layout of `Channel::run_wave`).
#[derive(Debug, Clone)]
pub(crate) struct RelWave {
    /// The bank rows the wave reads, each once.
    rows: Tensor<1, Int>,
    /// For `[direction][step][sequence]`: the row of the projected `rows` (direction-major,
    /// `[2 * rows]`) feeding it.
    proj_at: Tensor<1, Int>,
    /// For the same positions: the member's row and the sequence's receiver's row (padding:
    /// row 0 twice, offset 0), whose positions' difference joins the input.
    member: Tensor<1, Int>,
    receiver: Tensor<1, Int>,
    /// Each receiver's own forward and backward state, in the wave's member order.
    fwd_out: Tensor<1, Int>,
    bwd_out: Tensor<1, Int>,
    steps: usize,
    sequences: usize,
}

pub(crate) type RelTensors = Arc<[RelWave]>;

/// The wave's per-receiver layout as plain indices.
#[derive(Debug, Default, PartialEq)]
struct RelIndices {
    /// Bank rows feeding `[direction][step][sequence]`.
    input: Vec<usize>,
    member: Vec<usize>,
    receiver: Vec<usize>,
    fwd_out: Vec<usize>,
    bwd_out: Vec<usize>,
    sequences: usize,
}

fn rel_indices(plan: &GroupPlan, w: &Wave) -> RelIndices {
    let groups: Vec<&[usize]> = w
        .group_ids
        .iter()
        .map(|&g| plan.groups[g].members.as_slice())
        .collect();
    let s_total: usize = groups.iter().map(|g| g.len()).sum();
    let block = w.steps * s_total;
    let mut r = RelIndices {
        input: vec![0; 2 * block],
        member: vec![0; 2 * block],
        receiver: vec![0; 2 * block],
        sequences: s_total,
        ..RelIndices::default()
    };
    let mut s = 0;
    for (gi, members) in groups.iter().enumerate() {
        let n = members.len();
        for (q, &recv) in members.iter().enumerate() {
            for (p, &m) in members.iter().enumerate() {
                let bank_row = w.input[p * w.groups + gi];
                for at in [p * s_total + s, block + (n - 1 - p) * s_total + s] {
                    r.input[at] = bank_row;
                    r.member[at] = m;
                    r.receiver[at] = recv;
                }
            }
            r.fwd_out.push(q * s_total + s);
            r.bwd_out.push(block + (n - 1 - q) * s_total + s);
            s += 1;
        }
    }
    r
}

impl GroupPlan {
    /// The relative channel's waves on `device`, built on first use there.
    fn relative_tensors(&self, device: &Device) -> RelTensors {
        self.relative.get_or_build(device, || {
            self.waves
                .iter()
                .map(|w| {
                    let r = rel_indices(self, w);
                    let t = |v: &[usize]| index_tensor(v, device);
                    let (rows, proj_at) = shared_projection(&r.input);
                    RelWave {
                        rows: t(&rows),
                        proj_at: t(&proj_at),
                        member: t(&r.member),
                        receiver: t(&r.receiver),
                        fwd_out: t(&r.fwd_out),
                        bwd_out: t(&r.bwd_out),
                        steps: w.steps,
                        sequences: r.sequences,
                    }
                })
                .collect()
        })
    }
}

/// The distinct bank rows of `input` (`[direction][step][sequence]`, the two directions' blocks of
/// equal size) and, per position, the row of their projection `[direction][row]` it reads.
fn shared_projection(input: &[usize]) -> (Vec<usize>, Vec<usize>) {
    let mut rows = input.to_vec();
    rows.sort_unstable();
    rows.dedup();
    let half = input.len() / 2;
    let at = input
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let direction = usize::from(k >= half);
            direction * rows.len() + rows.binary_search(r).expect("a row of the wave")
        })
        .collect();
    (rows, at)
}

/// The bank of thoughts after every wave of `plan` through `actor`'s relative channel: rows
/// `0..n` are `h`, then each wave's members' outputs in member order (as the paper's bank), with
/// `pos` (`[n, 2]`) the rows' own positions.
pub(crate) fn bank(actor: &ActorNet, h: Tensor<2>, pos: Tensor<2>, plan: &GroupPlan) -> Tensor<2> {
    let ch = &actor.channel;
    let w_ih = ch.w_ih.val();
    let [_, d_in, g4] = w_ih.dims();
    let d = d_in - OWN_POSITION.len();
    let (w_thought, w_offset) = (w_ih.clone().narrow(1, 0, d), w_ih.narrow(1, d, d_in - d));
    let bias = ch.bias.val().reshape([2, 1, g4]);
    let mut bank = h;
    for w in plan.relative_tensors(&bank.device()).iter() {
        let len = w.steps * w.sequences;
        let read = bank.clone().select(0, w.rows.clone());
        let n_read = read.dims()[0];
        // [2, rows, 4H]: every read row projected once per direction.
        let projected = read
            .unsqueeze::<3>()
            .repeat_dim(0, 2)
            .matmul(w_thought.clone())
            .reshape([2 * n_read, g4]);
        let offset =
            pos.clone().select(0, w.member.clone()) - pos.clone().select(0, w.receiver.clone());
        let proj = projected.select(0, w.proj_at.clone()).reshape([2, len, g4])
            + offset.reshape([2, len, d_in - d]).matmul(w_offset.clone())
            + bias.clone();
        let out = ch.run_projected(proj, w.steps, w.sequences);
        let fwd = out.clone().select(0, w.fwd_out.clone());
        let bwd = out.select(0, w.bwd_out.clone());
        bank = Tensor::cat(vec![bank, Tensor::cat(vec![fwd, bwd], 1)], 0);
    }
    bank
}

impl ActorNet {
    /// The reference semantics of the relative channel: one group at a time, in order; within a
    /// group every receiver runs the channel alone over the members' latest `h̃` with their
    /// offsets to it (`pos`: each row's position), and all of them read the group's inputs before
    /// any is replaced. Agents in no group by [`ActorNet::alone`]. For tests and for reading.
    pub fn integrate_relative_one_by_one(
        &self,
        h: Tensor<2>,
        pos: &[[f32; 2]],
        groups: &[crate::Group],
    ) -> Tensor<2> {
        let device = h.device();
        let mut rows = self.rows_before_groups(h, groups);
        for g in groups {
            let outs: Vec<Tensor<2>> = g
                .members
                .iter()
                .enumerate()
                .map(|(q, &recv)| {
                    let x = g
                        .members
                        .iter()
                        .map(|&m| {
                            let d = [pos[m][0] - pos[recv][0], pos[m][1] - pos[recv][1]];
                            let off = Tensor::<1>::from_floats(d, &device).reshape([1, 2]);
                            Tensor::cat(vec![rows[m].clone(), off], 1)
                        })
                        .collect();
                    self.channel.run_single(Tensor::cat(x, 0)).narrow(0, q, 1)
                })
                .collect();
            for (&m, out) in g.members.iter().zip(outs) {
                rows[m] = out;
            }
        }
        Tensor::cat(rows, 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Group;

    #[test]
    fn each_row_is_projected_once_per_direction() {
        let (rows, at) = shared_projection(&[5, 2, 5, 0, 2, 2, 0, 5]);
        assert_eq!(rows, vec![0, 2, 5]);
        assert_eq!(at, vec![2, 1, 2, 0, 3 + 1, 3 + 1, 3, 3 + 2]);
    }

    /// A group of two becomes two sequences of two steps; each receiver keeps its own position.
    #[test]
    fn a_pair_runs_once_per_receiver() {
        let plan = GroupPlan::new(&[Group::from_members(vec![2, 0])], 3).unwrap();
        let r = rel_indices(&plan, &plan.waves[0]);
        assert_eq!(r.sequences, 2);
        // Forward block [step][sequence], then backward (reversed).
        assert_eq!(r.input, vec![2, 2, 0, 0, 0, 0, 2, 2]);
        assert_eq!(r.member, vec![2, 2, 0, 0, 0, 0, 2, 2]);
        assert_eq!(r.receiver, vec![2, 0, 2, 0, 2, 0, 2, 0]);
        // Receiver 2 is step 0 of sequence 0; receiver 0 step 1 of sequence 1.
        assert_eq!(r.fwd_out, vec![0, 3]);
        assert_eq!(r.bwd_out, vec![4 + 2, 4 + 1]);
    }
}
