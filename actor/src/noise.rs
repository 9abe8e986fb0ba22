//! Ornstein-Uhlenbeck exploration noise, one independent process per action component:
//! `x ← x + θ(μ - x) + σ·N(0,1)` with `μ = 0`, reset to 0 at each episode start (as in DDPG).

use rand::Rng;
use rand_distr::StandardNormal;

#[derive(Debug, Clone)]
pub struct OuNoise {
    theta: f32,
    sigma: f32,
    state: Vec<f32>,
}

impl OuNoise {
    pub fn new(dim: usize, theta: f32, sigma: f32) -> Self {
        Self {
            theta,
            sigma,
            state: vec![0.0; dim],
        }
    }

    /// Resets the components in `range` (one env's agents) to the mean.
    pub fn reset(&mut self, range: std::ops::Range<usize>) {
        self.state[range].fill(0.0);
    }

    /// Advances every process one step and adds it to `actions` (same layout).
    pub fn perturb(&mut self, actions: &mut [f32], rng: &mut impl Rng) {
        for (x, a) in self.state.iter_mut().zip(actions.iter_mut()) {
            let n: f32 = rng.sample(StandardNormal);
            *x += -self.theta * *x + self.sigma * n;
            *a += *x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    #[test]
    fn stationary_variance_matches_the_ou_formula() {
        // Discrete OU: Var = σ² / (1 - (1-θ)²).
        let (theta, sigma) = (0.15f32, 0.2f32);
        let mut ou = OuNoise::new(4000, theta, sigma);
        let mut rng = StdRng::seed_from_u64(3);
        let mut buf = vec![0.0; 4000];
        for _ in 0..200 {
            buf.fill(0.0);
            ou.perturb(&mut buf, &mut rng);
        }
        let var = buf.iter().map(|x| x * x).sum::<f32>() / buf.len() as f32;
        let want = sigma * sigma / (1.0 - (1.0 - theta).powi(2));
        assert!((var - want).abs() / want < 0.1, "var {var} vs {want}");
        ou.reset(0..2000);
        buf.fill(0.0);
        let before: Vec<f32> = ou.state[..2000].to_vec();
        assert!(before.iter().all(|&x| x == 0.0));
    }

    #[test]
    fn noise_is_temporally_correlated() {
        let mut ou = OuNoise::new(1, 0.15, 0.2);
        let mut rng = StdRng::seed_from_u64(9);
        let xs: Vec<f32> = (0..5000)
            .map(|_| {
                let mut a = [0.0];
                ou.perturb(&mut a, &mut rng);
                a[0]
            })
            .collect();
        let mean = xs.iter().sum::<f32>() / xs.len() as f32;
        let cov = xs
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f32>();
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f32>();
        let rho = cov / var;
        assert!(
            (rho - 0.85).abs() < 0.05,
            "lag-1 autocorrelation {rho} should be 1-θ"
        );
    }
}
