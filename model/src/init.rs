//! Seeded parameter initialisation. The weights a constructor builds depend on its seed alone,
//! never on burn's device-wide RNG: that RNG is shared by every thread of the process, so two
//! networks built "from the same seed" while another thread also builds one would differ
//! (the cause of a flaky evaluation test). Every draw here comes from a local `StdRng`.

use burn::module::Param;
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// The seed of team `team`'s networks in a run seeded by `run_seed` (teams of one run must not
/// start from the same weights; learner, actors and evaluation all derive it here).
pub fn team_seed(run_seed: u64, team: usize) -> u64 {
    run_seed ^ (team as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
}

/// A stream of seeded uniform draws that builds parameters in the order it is asked for them.
pub struct ParamInit {
    rng: StdRng,
}

impl ParamInit {
    pub fn new(seed: u64) -> Self {
        Self {
            rng: StdRng::seed_from_u64(seed),
        }
    }

    /// A trainable parameter of the given shape, every element uniform in `[-bound, bound)`.
    pub fn uniform<const D: usize>(
        &mut self,
        shape: [usize; D],
        bound: f32,
        device: &Device,
    ) -> Param<Tensor<D>> {
        let n = shape.iter().product();
        let values: Vec<f32> = (0..n)
            .map(|_| self.rng.random_range(-bound..bound))
            .collect();
        Param::from_tensor(Tensor::from_data(TensorData::new(values, shape), device))
    }

    /// A dense layer with burn's (and PyTorch's) default initialisation: weight `[d_in, d_out]`
    /// and bias uniform in `±1/√d_in`.
    pub fn linear(&mut self, d_in: usize, d_out: usize, device: &Device) -> Linear {
        let bound = 1.0 / (d_in as f32).sqrt();
        Linear {
            weight: self.uniform([d_in, d_out], bound, device),
            bias: Some(self.uniform([d_out], bound, device)),
        }
    }
}
