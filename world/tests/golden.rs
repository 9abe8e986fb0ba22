//! Today's observations, observable fields and rewards, pinned by a digest recorded before
//! `view_radius` existed: a change that leaves the default view alone must leave these bits alone.
//!
//! The digests were recorded on x86_64 Linux; the physics uses `ln`/`exp`, whose last bit may
//! differ on another libm, so a mismatch on another platform is not by itself a regression.

use atoc_world::{NavigationConfig, PredatorPreyConfig, ScenarioConfig, VecStep, VecWorld};
use rand::{Rng, SeedableRng};

/// FNV-1a, 64 bit, over 32-bit words.
struct Fnv(u64);

impl Fnv {
    fn word(&mut self, w: u32) {
        for b in w.to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

/// Digest of every observation, field (index and distance) and reward of `steps` steps of
/// two envs under seeded random actions (some out of range, to be clipped), resets included.
fn digest(cfg: &ScenarioConfig, steps: usize) -> u64 {
    let n_envs = 2;
    let mut v = VecWorld::new(cfg, n_envs, 7).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut out = VecStep::default();
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    let record = |v: &VecWorld, h: &mut Fnv| {
        for env in 0..n_envs {
            for team in 0..v.teams().len() {
                v.obs(env, team).iter().for_each(|x| h.word(x.to_bits()));
                for field in v.fields(env, team) {
                    h.word(field.len() as u32);
                    for n in field {
                        h.word(n.index as u32);
                        h.word(n.dist.to_bits());
                    }
                }
                let r = &v.env(env).rewards()[team];
                r.iter().for_each(|x| h.word(x.to_bits()));
            }
        }
    };
    record(&v, &mut h);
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
        record(&v, &mut h);
    }
    h.0
}

fn cases() -> Vec<(&'static str, ScenarioConfig, u64)> {
    vec![
        (
            "navigation default",
            ScenarioConfig::by_name("navigation").unwrap(),
            0x6ee6_cf15_1c86_96da,
        ),
        (
            "navigation, more slots than entities",
            ScenarioConfig::Navigation(NavigationConfig {
                n_agents: 3,
                n_landmarks: 2,
                episode_len: 20,
                ..NavigationConfig::default()
            }),
            0xb135_062d_e619_3b88,
        ),
        (
            "predator_prey default",
            ScenarioConfig::by_name("predator_prey").unwrap(),
            0xf15d_aaa7_ceb2_09f5,
        ),
        (
            "predator_prey small",
            ScenarioConfig::PredatorPrey(PredatorPreyConfig {
                n_predators: 4,
                n_prey: 2,
                n_landmarks: 3,
                episode_len: 20,
                ..PredatorPreyConfig::default()
            }),
            0x49fe_55de_912c_e6b5,
        ),
        (
            "pushball default",
            ScenarioConfig::by_name("pushball").unwrap(),
            0x49b2_41d2_6229_23f2,
        ),
    ]
}

#[test]
fn default_view_gives_the_recorded_observations_bit_for_bit() {
    let mut bad = Vec::new();
    for (name, cfg, want) in cases() {
        let got = digest(&cfg, cfg.episode_len() + 5);
        if got != want {
            bad.push(format!("{name}: got {got:#018x}, recorded {want:#018x}"));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}
