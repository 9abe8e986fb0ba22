//! The neighbours a `neighbours` critic sees (docs/architecture.md "Critic variants"): for each evaluated
//! row, up to K same-team agents from its observable field, nearest first, as rows of a bank of
//! observations or actions. Missing neighbours read a zero row and carry mask 0.

use burn::tensor::{Device, Int, Tensor, TensorData};

use crate::device::index_tensor;

/// Neighbour slots of `rows()` evaluated rows into a bank of `bank_rows` rows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Neighbourhood {
    k: usize,
    bank_rows: usize,
    /// `[rows × k]` bank rows; `bank_rows` marks an empty slot.
    index: Vec<usize>,
}

/// The neighbours' part of a critic input: `[B, K·obs]`, `[B, K·act]`, `[B, K]` (1 = present).
#[derive(Debug, Clone)]
pub struct NeighbourInput {
    pub obs: Tensor<2>,
    pub act: Tensor<2>,
    pub mask: Tensor<2>,
}

impl Neighbourhood {
    /// # Panics
    /// If `index` is not a whole number of `k` slots, `k` is 0, or a slot points past the bank.
    pub fn new(k: usize, bank_rows: usize, index: Vec<usize>) -> Self {
        assert!(
            k > 0 && index.len().is_multiple_of(k),
            "{} neighbour slots are not rows of k = {k}",
            index.len()
        );
        assert!(
            index.iter().all(|&i| i <= bank_rows),
            "a neighbour slot points past the bank's {bank_rows} rows"
        );
        Self {
            k,
            bank_rows,
            index,
        }
    }

    pub fn k(&self) -> usize {
        self.k
    }

    pub fn rows(&self) -> usize {
        self.index.len() / self.k
    }

    pub fn bank_rows(&self) -> usize {
        self.bank_rows
    }

    /// Slot `s` of row `r`: a bank row, or `None` for no neighbour.
    pub fn slot(&self, r: usize, s: usize) -> Option<usize> {
        let i = self.index[r * self.k + s];
        (i < self.bank_rows).then_some(i)
    }

    /// The same slots read from another bank: `map` turns (row, bank row) into a row of a bank
    /// of `bank_rows` rows (empty slots stay empty).
    pub fn remap(&self, bank_rows: usize, map: impl Fn(usize, usize) -> usize) -> Self {
        let index = (0..self.index.len())
            .map(|i| match self.slot(i / self.k, i % self.k) {
                Some(b) => map(i / self.k, b),
                None => bank_rows,
            })
            .collect();
        Self::new(self.k, bank_rows, index)
    }

    /// Each row's neighbours' rows of `bank` side by side, zeros for empty slots: `[rows, K·d]`.
    ///
    /// # Panics
    /// If `bank` does not have `bank_rows` rows.
    pub fn gather(&self, bank: Tensor<2>) -> Tensor<2> {
        let [n, d] = bank.dims();
        assert_eq!(
            n, self.bank_rows,
            "neighbour bank has {n} rows, the slots index {}",
            self.bank_rows
        );
        let device = bank.device();
        let padded = Tensor::cat(vec![bank, Tensor::zeros([1, d], &device)], 0);
        padded
            .select(0, index_tensor(&self.index, &device))
            .reshape([self.rows(), self.k * d])
    }

    /// 1 for present neighbours, 0 for empty slots, `[rows, K]`.
    pub fn mask(&self, device: &Device) -> Tensor<2> {
        let m: Vec<f32> = self
            .index
            .iter()
            .map(|&i| if i < self.bank_rows { 1.0 } else { 0.0 })
            .collect();
        Tensor::from_data(TensorData::new(m, [self.rows(), self.k]), device)
    }

    /// The critic input from banks of observations and actions (both `bank_rows` rows).
    pub fn input(&self, obs_bank: Tensor<2>, act_bank: Tensor<2>) -> NeighbourInput {
        let device = obs_bank.device();
        NeighbourInput {
            obs: self.gather(obs_bank),
            act: self.gather(act_bank),
            mask: self.mask(&device),
        }
    }
}

/// A permutation that puts rows of several blocks (concatenated in order) back into a global
/// order: `global_of[block][row]` names each row's global position. Returns the index for
/// `select` on the concatenated blocks.
///
/// # Panics
/// If the positions are not a permutation of `0..total`.
pub fn to_global_order(global_of: &[&[usize]], device: &Device) -> Tensor<1, Int> {
    let total: usize = global_of.iter().map(|b| b.len()).sum();
    let mut at = vec![usize::MAX; total];
    let mut offset = 0;
    for block in global_of {
        for (r, &g) in block.iter().enumerate() {
            assert!(
                g < total && at[g] == usize::MAX,
                "global row {g} repeated or past {total}"
            );
            at[g] = offset + r;
        }
        offset += block.len();
    }
    index_tensor(&at, device)
}
