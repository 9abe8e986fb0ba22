//! Same seed, same trajectory (bit for bit); different seeds differ; envs are independent.

use atoc_world::{ScenarioConfig, VecStep, VecWorld};
use rand::{Rng, SeedableRng};

/// Runs `steps` steps with actions drawn from `action_seed` (some out of range, to be clipped)
/// and returns every observation and reward as raw bits.
fn trajectory(cfg: &ScenarioConfig, n_envs: usize, seed: u64, steps: usize) -> Vec<u32> {
    let mut v = VecWorld::new(cfg, n_envs, seed).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    let mut out = VecStep::default();
    let mut bits = Vec::new();
    for _ in 0..steps {
        let actions: Vec<Vec<f32>> = v
            .teams()
            .iter()
            .map(|t| {
                (0..n_envs * t.n_agents * 2)
                    .map(|_| rng.random_range(-1.5..1.5))
                    .collect()
            })
            .collect();
        v.step_into(&actions, &mut out).unwrap();
        for e in &out.envs {
            for team in 0..e.rewards.len() {
                bits.extend(e.rewards[team].iter().map(|x| x.to_bits()));
                bits.extend(e.next_obs[team].iter().map(|x| x.to_bits()));
            }
            if let Some(f) = &e.finished {
                bits.extend(f.metrics.iter().map(|m| m.1 as f32).map(f32::to_bits));
            }
        }
    }
    bits
}

fn all_scenarios() -> Vec<ScenarioConfig> {
    ScenarioConfig::NAMES
        .iter()
        .map(|n| ScenarioConfig::by_name(n).unwrap())
        .collect()
}

#[test]
fn same_seed_gives_a_bit_identical_trajectory_across_resets() {
    for cfg in all_scenarios() {
        let steps = cfg.episode_len() + 10;
        let a = trajectory(&cfg, 2, 42, steps);
        assert_eq!(a, trajectory(&cfg, 2, 42, steps), "{}", cfg.name());
        assert!(
            a.iter().all(|&b| f32::from_bits(b).is_finite()),
            "{}",
            cfg.name()
        );
    }
}

#[test]
fn different_seeds_give_different_worlds() {
    for cfg in all_scenarios() {
        assert_ne!(
            trajectory(&cfg, 1, 1, 3),
            trajectory(&cfg, 1, 2, 3),
            "{}",
            cfg.name()
        );
        let v = VecWorld::new(&cfg, 2, 1).unwrap();
        assert_ne!(v.obs(0, 0), v.obs(1, 0), "envs of one VecWorld must differ");
    }
}

#[test]
fn an_env_does_not_depend_on_how_many_run_beside_it() {
    let cfg = ScenarioConfig::navigation(20, 20);
    let mut one = VecWorld::new(&cfg, 1, 5).unwrap();
    let mut three = VecWorld::new(&cfg, 3, 5).unwrap();
    for t in 0..60 {
        let a: Vec<f32> = (0..40)
            .map(|i| ((i * 7 + t) % 11) as f32 / 5.0 - 1.0)
            .collect();
        let a3: Vec<f32> = a.iter().chain(&vec![0.0; 80]).copied().collect();
        one.step(&[a]).unwrap();
        three.step(&[a3]).unwrap();
        assert_eq!(one.obs(0, 0), three.obs(0, 0));
    }
}

#[test]
fn scale_settings_run_with_finite_observations() {
    for cfg in [
        ScenarioConfig::navigation(100, 100),
        ScenarioConfig::navigation(1000, 1000),
    ] {
        let mut v = VecWorld::new(&cfg, 1, 3).unwrap();
        let n = v.teams()[0].n_agents;
        for _ in 0..5 {
            let out = v.step(&[vec![0.7; n * 2]]).unwrap();
            assert!(out.envs[0].next_obs[0].iter().all(|x| x.is_finite()));
            assert!(out.envs[0].rewards[0].iter().all(|x| x.is_finite()));
        }
        assert!(v.fields(0, 0).iter().all(|f| f.len() == 3));
    }
}

#[test]
fn worlds_can_move_to_another_thread() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<VecWorld>();
    send_sync::<VecStep>();
}
