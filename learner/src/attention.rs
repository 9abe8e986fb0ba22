//! The attention unit's side of learning: how an episode's ΔQ become labels, and what a batch
//! told the unit (its ΔQ spread, and the unit's AUC on the batch before it trained on it).

use serde::{Deserialize, Serialize};

/// How an episode's ΔQ become the attention unit's labels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum AttentionLabels {
    /// The paper's: ΔQ min-max normalised per episode to [0, 1]. Soft-label BCE then has its
    /// optimum at the mean label, so `p` hovers there and the 0.5 threshold means little.
    #[serde(rename = "minmax")]
    MinMax,
    /// `1[ΔQ > 0]`: `p` estimates P(communication helps | h), and 0.5 is the break-even point.
    #[default]
    #[serde(rename = "sign")]
    Sign,
}

impl AttentionLabels {
    pub fn labels(self, delta_q: &[f32]) -> Vec<f32> {
        match self {
            AttentionLabels::MinMax => min_max(delta_q),
            AttentionLabels::Sign => delta_q
                .iter()
                .map(|&d| if d > 0.0 { 1.0 } else { 0.0 })
                .collect(),
        }
    }
}

/// What one ΔQ batch (one actor-episode) told the attention unit, and how well it already knew.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttentionStats {
    pub samples: usize,
    pub dq_mean: f64,
    pub dq_std: f64,
    /// Share of samples with ΔQ > 0 (communication helped).
    pub dq_positive: f64,
    /// AUC of the attention's `p` for "ΔQ > 0" on this batch before training on it (0.5: no skill);
    /// `None` when the batch holds only one class.
    pub auc_before: Option<f64>,
    /// BCE loss of the first pass.
    pub loss: f64,
}

pub(crate) fn mean_std(v: &[f32]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
    let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Area under the ROC curve of `scores` for the `positive` class (Mann–Whitney, ties count half);
/// `None` when either class is empty.
pub fn auc(scores: &[f32], positive: &[bool]) -> Option<f64> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
    // Average ranks (1-based) over runs of equal scores.
    let mut rank = vec![0.0f64; scores.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && scores[order[j + 1]] == scores[order[i]] {
            j += 1;
        }
        let r = (i + j) as f64 / 2.0 + 1.0;
        order[i..=j].iter().for_each(|&k| rank[k] = r);
        i = j + 1;
    }
    let n_pos = positive.iter().filter(|&&p| p).count() as f64;
    let n_neg = positive.len() as f64 - n_pos;
    if n_pos == 0.0 || n_neg == 0.0 {
        return None;
    }
    let pos_ranks: f64 = rank
        .iter()
        .zip(positive)
        .filter(|&(_, &p)| p)
        .map(|(r, _)| r)
        .sum();
    Some((pos_ranks - n_pos * (n_pos + 1.0) / 2.0) / (n_pos * n_neg))
}

/// Min-max normalisation to [0, 1]; a constant input maps to 0.5 (no information either way).
pub fn min_max(v: &[f32]) -> Vec<f32> {
    let lo = v.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    if hi - lo <= f32::EPSILON * hi.abs().max(1.0) {
        return vec![0.5; v.len()];
    }
    v.iter().map(|x| (x - lo) / (hi - lo)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auc_ranks_and_ties() {
        assert_eq!(
            auc(&[0.1, 0.2, 0.8, 0.9], &[false, false, true, true]),
            Some(1.0)
        );
        assert_eq!(
            auc(&[0.9, 0.8, 0.2, 0.1], &[false, false, true, true]),
            Some(0.0)
        );
        assert_eq!(auc(&[0.5, 0.5], &[false, true]), Some(0.5));
        assert_eq!(
            auc(&[0.1, 0.4, 0.35, 0.8], &[false, false, true, true]),
            Some(0.75)
        );
        assert_eq!(auc(&[0.1, 0.2], &[true, true]), None);
    }

    #[test]
    fn sign_labels_are_one_where_communication_helped() {
        assert_eq!(
            AttentionLabels::Sign.labels(&[-0.2, 0.0, 0.3]),
            vec![0.0, 0.0, 1.0]
        );
        assert_eq!(
            AttentionLabels::MinMax.labels(&[-0.2, 0.0, 0.3]),
            min_max(&[-0.2, 0.0, 0.3])
        );
    }

    #[test]
    fn min_max_maps_to_unit_interval() {
        assert_eq!(min_max(&[2.0, 4.0, 3.0]), vec![0.0, 1.0, 0.5]);
        assert_eq!(min_max(&[1.0, 1.0]), vec![0.5, 0.5]);
    }
}
