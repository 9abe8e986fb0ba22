//! Training is bit-identical to a recorded run: the same seed and data give the same weights
//! after a fixed number of updates, pinned by a digest of every weight of every method. A change
//! that claims to leave the arithmetic alone (a refactor, a new dispatch) must leave it unchanged.
//!
//! gemm picks its micro-kernels by the host's vector unit, and different kernels round
//! differently, so the digest is recorded per kernel family. On a family without a recorded
//! digest the test prints the one it got (to be recorded) and checks only that two runs agree.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use atoc_learner::batch::split;
use atoc_learner::replay::JointStep;
use atoc_learner::{Hyper, TeamTrainer};
use atoc_model::{CriticKind, Group, LoneRule, Method, ModelConfig};

const N: usize = 8;
const OBS: usize = 6;
const UPDATES: usize = 12;

/// Recorded digests by kernel family: 06a8f6a (before the structure issue's refactor), release
/// build, AMD EPYC (AVX2), 2026-12-20.
const RECORDED: &[(&str, u64)] = &[("x86_64-avx2", 0xa305_a086_3da0_7add)];

fn cfg() -> ModelConfig {
    ModelConfig {
        obs_dim: OBS,
        act_dim: 2,
        thought_dim: 16,
        encoder_hidden: 32,
        policy_hidden: [32, 16],
        critic_hidden: [32, 16],
        attention_hidden: 8,
        lstm_hidden: 8,
        lone: LoneRule::Channel,
        critic: CriticKind::Local,
        critic_neighbours: 3,
        critic_only_dims: 0,
        channel_input: Default::default(),
    }
}

/// Joint steps with overlapping groups (the bank's waves) and agents in no group (the lone rule).
fn steps(rng: &mut StdRng, n: usize) -> Vec<JointStep> {
    (0..n)
        .map(|_| {
            let mut v =
                |k: usize| -> Box<[f32]> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
            let obs = v(N * OBS);
            let rewards: Box<[f32]> = (0..N).map(|i| obs[i * OBS] - obs[i * OBS + 1]).collect();
            JointStep {
                obs,
                actions: v(N * 2),
                rewards,
                next_obs: v(N * OBS),
                terminal: false,
                groups: vec![
                    Group {
                        initiator: 0,
                        members: vec![0, 1, 2],
                    },
                    Group {
                        initiator: 3,
                        members: vec![3, 2, 4, 5],
                    },
                ],
                neighbours: Box::new([]),
            }
        })
        .collect()
}

/// FNV-1a over the bits of every exported weight, in export order.
fn digest(t: &TeamTrainer, mut h: u64) -> u64 {
    for tensor in t.export() {
        for v in tensor.data {
            for b in v.to_bits().to_le_bytes() {
                h = (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
            }
        }
    }
    h
}

fn train_all() -> u64 {
    let dev = atoc_model::cpu_device();
    let mut h = 0xcbf2_9ce4_8422_2325;
    for method in Method::ALL {
        let mut rng = StdRng::seed_from_u64(5);
        // The recorded run predates the action penalty: this pins the arithmetic every committed
        // run trained with (the penalty has its own test in trainer.rs).
        let hyper = Hyper {
            action_reg: 0.0,
            ..Hyper::default()
        };
        let mut t = TeamTrainer::new("agents", method, cfg(), hyper, 9, &dev);
        for _ in 0..UPDATES {
            let sample = steps(&mut rng, 4);
            let refs: Vec<&JointStep> = sample.iter().collect();
            let batch = split(&refs, method, N, OBS, 2, 0);
            t.update(&batch);
        }
        h = digest(&t, h);
    }
    h
}

#[cfg(not(target_arch = "x86_64"))]
fn kernel_family() -> &'static str {
    "other"
}

#[cfg(target_arch = "x86_64")]
fn kernel_family() -> &'static str {
    if std::arch::is_x86_feature_detected!("avx512f") {
        "x86_64-avx512"
    } else if std::arch::is_x86_feature_detected!("avx2") {
        "x86_64-avx2"
    } else {
        "other"
    }
}

#[test]
fn training_gives_the_recorded_weights_bit_for_bit() {
    let (a, b) = (train_all(), train_all());
    assert_eq!(a, b, "two runs with the same seed and data differ");
    let family = kernel_family();
    match RECORDED.iter().find(|(f, _)| *f == family) {
        Some(&(_, want)) => assert_eq!(
            a, want,
            "weights after {UPDATES} updates differ from the recorded run on {family}: got {a:#018x}"
        ),
        None => println!("no digest recorded for {family}; this run's is {a:#018x}"),
    }
}
