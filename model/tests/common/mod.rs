#![allow(dead_code)]
//! Shared test helpers.

use atoc_model::{ModelConfig, to_vec};
use burn::tensor::Tensor;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// A config small enough for finite differences and fast tests.
pub fn small_cfg() -> ModelConfig {
    ModelConfig {
        obs_dim: 5,
        act_dim: 2,
        thought_dim: 8,
        encoder_hidden: 12,
        policy_hidden: [10, 6],
        critic_hidden: [12, 8],
        attention_hidden: 6,
        lstm_hidden: 4,
        lone: atoc_model::LoneRule::Channel,
        critic: atoc_model::CriticKind::Local,
        critic_neighbours: 3,
        critic_only_dims: 0,
        channel_input: Default::default(),
    }
}

pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

pub fn rand_vec(rng: &mut StdRng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

pub fn max_abs_diff(a: Tensor<2>, b: Tensor<2>) -> f32 {
    let (a, b) = (to_vec(a), to_vec(b));
    assert_eq!(a.len(), b.len(), "compared tensors differ in size");
    a.iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}
