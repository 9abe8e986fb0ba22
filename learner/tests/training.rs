//! The learner's update, attention training and checkpoints, on small networks.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use atoc_learner::batch::split;
use atoc_learner::checkpoint::{self, CheckpointState};
use atoc_learner::replay::JointStep;
use atoc_learner::{AttentionLabels, Hyper, TeamTrainer};
use atoc_model::{Group, Method, ModelConfig};

const N: usize = 6;
const OBS: usize = 5;

fn small_cfg() -> ModelConfig {
    ModelConfig {
        obs_dim: OBS,
        act_dim: 2,
        thought_dim: 8,
        encoder_hidden: 16,
        policy_hidden: [16, 8],
        critic_hidden: [16, 8],
        attention_hidden: 4,
        lstm_hidden: 4,
        lone: atoc_model::LoneRule::Channel,
        critic: atoc_model::CriticKind::Local,
        critic_neighbours: 3,
        critic_only_dims: 0,
        channel_input: Default::default(),
    }
}

fn steps(rng: &mut StdRng, n: usize) -> Vec<JointStep> {
    (0..n)
        .map(|_| {
            let mut v = |k: usize| {
                (0..k)
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect::<Vec<f32>>()
                    .into_boxed_slice()
            };
            let obs = v(N * OBS);
            // Reward depends on the observation, so the critic has something to fit.
            let rewards: Box<[f32]> = (0..N).map(|i| obs[i * OBS]).collect();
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
                        members: vec![3, 2, 4],
                    },
                ],
                // Two slots: the next two agents round the ring; the last agent sees one.
                neighbours: (0..N)
                    .flat_map(|i| [(i + 1) % N, if i + 1 == N { N } else { (i + 2) % N }])
                    .map(|j| j as u32)
                    .collect(),
            }
        })
        .collect()
}

fn trainer_with(method: Method, hyper: Hyper) -> TeamTrainer {
    let dev = atoc_model::cpu_device();
    TeamTrainer::new("agents", method, small_cfg(), hyper, 11, &dev)
}

fn trainer(method: Method) -> TeamTrainer {
    trainer_with(
        method,
        Hyper {
            tau: 0.05,
            ..Hyper::default()
        },
    )
}

#[test]
fn repeated_updates_fit_the_critic_for_every_method() {
    for method in [Method::Atoc, Method::Ddpg, Method::CommNet, Method::BiCNet] {
        let mut rng = StdRng::seed_from_u64(5);
        let data = steps(&mut rng, 16);
        let refs: Vec<&JointStep> = data.iter().collect();
        let batch = split(&refs, method, N, OBS, 2, 0);
        let mut t = trainer(method);
        let first = t.update(&batch);
        let mut last = first;
        for _ in 0..150 {
            last = t.update(&batch);
        }
        assert!(first.critic_loss.is_finite() && last.critic_loss.is_finite());
        assert!(
            last.critic_loss < 0.5 * first.critic_loss,
            "{method}: critic loss {} -> {} should fall on a fixed batch",
            first.critic_loss,
            last.critic_loss
        );
        let want_phases = if method == Method::Atoc { 2 } else { 1 };
        assert_eq!(last.phases, want_phases, "{method}");
    }
}

/// ATOC with the relative channel trains through the learner's update: the channel's offset
/// inputs receive gradient (their weights move) and the critic fits as with the paper's input.
#[test]
fn the_relative_channel_trains_through_the_update() {
    let cfg = ModelConfig {
        channel_input: atoc_model::ChannelInput::Relative,
        ..small_cfg()
    };
    let hyper = Hyper {
        tau: 0.05,
        ..Hyper::default()
    };
    let dev = atoc_model::cpu_device();
    let mut t = TeamTrainer::new("agents", Method::Atoc, cfg.clone(), hyper, 11, &dev);
    let data = steps(&mut StdRng::seed_from_u64(5), 16);
    let refs: Vec<&JointStep> = data.iter().collect();
    let batch = split(&refs, Method::Atoc, N, OBS, 2, 0);
    // w_ih is [2, thought + 2, 4H]: the offset rows are the last two of each direction.
    let offset_rows = |t: &TeamTrainer| {
        let w = atoc_model::to_vec(t.online().actor.channel.w_ih.val());
        let (d, g) = (cfg.thought_dim + 2, 4 * cfg.lstm_hidden);
        (0..2)
            .flat_map(|dir| w[(dir * d + d - 2) * g..(dir * d + d) * g].to_vec())
            .collect::<Vec<f32>>()
    };
    let before = offset_rows(&t);
    let first = t.update(&batch);
    let mut last = first;
    for _ in 0..150 {
        last = t.update(&batch);
    }
    assert_eq!(last.phases, 2);
    assert!(
        last.critic_loss < 0.5 * first.critic_loss,
        "{} -> {}",
        first.critic_loss,
        last.critic_loss
    );
    let moved = before
        .iter()
        .zip(offset_rows(&t))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(moved > 1e-4, "the offset weights did not move ({moved})");
}

fn feature_batch(rng: &mut StdRng, k: usize) -> (Vec<f32>, Vec<f32>) {
    let helped: Vec<bool> = (0..k).map(|_| rng.random::<bool>()).collect();
    let thoughts = (0..k * 8)
        .map(|i| {
            if i % 8 == 0 {
                f32::from(u8::from(helped[i / 8]))
            } else {
                rng.random_range(0.0..0.5)
            }
        })
        .collect();
    let dq = helped
        .iter()
        .map(|&h| {
            if h {
                rng.random_range(0.1..3.0)
            } else {
                rng.random_range(-3.0..-0.1)
            }
        })
        .collect();
    (thoughts, dq)
}

#[test]
fn sign_labels_teach_the_attention_to_separate_helped_from_not() {
    let mut t = trainer_with(
        Method::Atoc,
        Hyper {
            lr_attention: 1e-2,
            ..Hyper::default()
        },
    );
    let mut rng = StdRng::seed_from_u64(2);
    let (th, dq) = feature_batch(&mut rng, 32);
    let first = t.train_attention(&th, &dq).unwrap();
    assert_eq!(first.samples, 32);
    assert!((0.0..=1.0).contains(&first.dq_positive));
    for _ in 0..150 {
        let (th, dq) = feature_batch(&mut rng, 32);
        t.train_attention(&th, &dq).unwrap();
    }
    // A fresh episode: its AUC is measured before the unit trains on it.
    let (th, dq) = feature_batch(&mut rng, 64);
    let after = t.train_attention(&th, &dq).unwrap();
    assert!(
        after.auc_before.unwrap() > 0.9,
        "AUC {:?} (first batch {:?})",
        after.auc_before,
        first.auc_before
    );
    assert!(
        after.loss < first.loss * 0.5,
        "BCE {} -> {}",
        first.loss,
        after.loss
    );
    // 0.5 is the break-even point: helped thoughts above it, the others below.
    let p = atoc_model::to_vec(t.online().attention.probs(atoc_model::tensor2(
        &th,
        64,
        8,
        &atoc_model::cpu_device(),
    )));
    let wrong = (0..64).filter(|&i| (p[i] >= 0.5) != (dq[i] > 0.0)).count();
    assert!(wrong <= 3, "{wrong} of 64 on the wrong side of 0.5");
    assert!(
        t.train_attention(&th[..8], &dq).is_none(),
        "mismatched sizes are refused"
    );
}

#[test]
fn minmax_labels_keep_the_papers_relative_targets() {
    // Communication helped every initiator, some more than others: the paper's per-episode
    // min-max labels still call the least-helped one 0, so p falls below 0.5 for it.
    let mut t = trainer_with(
        Method::Atoc,
        Hyper {
            lr_attention: 1e-2,
            attention_labels: AttentionLabels::MinMax,
            ..Hyper::default()
        },
    );
    let k = 32;
    let thoughts: Vec<f32> = (0..k * 8)
        .map(|i| if i % 8 == 0 { (i / 8 % 2) as f32 } else { 0.05 })
        .collect();
    let dq: Vec<f32> = (0..k).map(|i| if i % 2 == 1 { 3.0 } else { 1.0 }).collect();
    let first = t.train_attention(&thoughts, &dq).unwrap();
    assert_eq!(first.dq_positive, 1.0);
    assert_eq!(first.auc_before, None, "one class only");
    let mut last = first;
    for _ in 0..300 {
        last = t.train_attention(&thoughts, &dq).unwrap();
    }
    assert!(
        last.loss < first.loss * 0.5,
        "BCE {} -> {}",
        first.loss,
        last.loss
    );
    let p = atoc_model::to_vec(t.online().attention.probs(atoc_model::tensor2(
        &thoughts,
        k,
        8,
        &atoc_model::cpu_device(),
    )));
    assert!(
        p[1] > 0.8 && p[0] < 0.2,
        "p(helped more) {} p(helped less) {}",
        p[1],
        p[0]
    );
}

#[test]
fn a_checkpoint_restores_networks_targets_and_optimisers_exactly() {
    let mut rng = StdRng::seed_from_u64(8);
    let data = steps(&mut rng, 8);
    let refs: Vec<&JointStep> = data.iter().collect();
    let batch = split(&refs, Method::Atoc, N, OBS, 2, 0);
    let mut a = trainer(Method::Atoc);
    for _ in 0..5 {
        a.update(&batch);
    }
    let dir = tempfile::tempdir().unwrap();
    let state = CheckpointState {
        updates: 5,
        version: 2,
        env_steps: 40,
        episodes: 3,
        warmup_end: Some(10),
        method: "atoc".into(),
        teams: vec!["agents".into()],
        config: serde_json::json!({"run": "t"}),
    };
    let path = checkpoint::write(dir.path(), &state, std::slice::from_ref(&a)).unwrap();
    assert!(path.join("agents.safetensors").is_file());

    let mut b = [trainer(Method::Atoc)];
    b[0].update(&batch); // diverge first, so a load that does nothing would show
    let got = checkpoint::load(&checkpoint::latest(dir.path()).unwrap(), &mut b).unwrap();
    assert_eq!(got, state);
    assert_eq!(
        a.export(),
        b[0].export(),
        "online weights restored bit-exactly"
    );
    // Same optimiser state and targets: the next update is identical too.
    let (sa, sb) = (a.update(&batch), b[0].update(&batch));
    assert_eq!(sa.critic_loss, sb.critic_loss);
    assert_eq!(a.export(), b[0].export());
}

#[test]
fn checkpoints_are_pruned_and_a_corrupt_one_is_a_clear_error() {
    let t = trainer(Method::Ddpg);
    let dir = tempfile::tempdir().unwrap();
    for u in 1..=5 {
        let state = state_at(u, "ddpg", serde_json::Value::Null);
        checkpoint::write(dir.path(), &state, std::slice::from_ref(&t)).unwrap();
    }
    let all = checkpoint::list(dir.path());
    assert_eq!(all.len(), checkpoint::KEEP);
    let newest = checkpoint::latest(dir.path()).unwrap();
    assert!(newest.ends_with("ckpt-000000000005"));
    // A half-written temp dir (a crash mid-write) is never taken for a checkpoint.
    std::fs::create_dir(dir.path().join(".ckpt-000000000006.tmp-1")).unwrap();
    assert_eq!(checkpoint::latest(dir.path()).unwrap(), newest);

    std::fs::write(newest.join("agents.critic.bpk"), b"not a burn record").unwrap();
    let err = checkpoint::load(&newest, &mut [trainer(Method::Ddpg)]).unwrap_err();
    let msg = format!("{err:#}");
    assert!(msg.contains("corrupt") && msg.contains("critic"), "{msg}");
    std::fs::write(newest.join("state.json"), b"{").unwrap();
    let msg = format!(
        "{:#}",
        checkpoint::load(&newest, &mut [trainer(Method::Ddpg)]).unwrap_err()
    );
    assert!(msg.contains("state.json"), "{msg}");
}

fn state_at(updates: u64, method: &str, config: serde_json::Value) -> CheckpointState {
    CheckpointState {
        updates,
        version: updates,
        env_steps: 10 * updates,
        episodes: updates,
        warmup_end: Some(1),
        method: method.into(),
        teams: vec!["agents".into()],
        config,
    }
}

#[test]
fn resume_falls_back_past_truncated_checkpoints_and_refuses_another_run() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = serde_json::json!({"scenario": {"n_agents": 6}, "net": {"thought_dim": 8}});
    let t = trainer(Method::Atoc);
    for u in 1..=3 {
        checkpoint::write(
            dir.path(),
            &state_at(u, "atoc", cfg.clone()),
            std::slice::from_ref(&t),
        )
        .unwrap();
    }
    let all = checkpoint::list(dir.path());
    std::fs::write(all[2].join("agents.actor.bpk"), b"").unwrap(); // emptied on disk
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(all[1].join("agents.critic.bpk"))
        .unwrap();
    f.set_len(10).unwrap(); // truncated
    let mut into = [trainer(Method::Atoc)];
    let (used, state) = checkpoint::resume(dir.path(), &mut into, "atoc", &cfg).unwrap();
    assert_eq!(used, all[0]);
    assert_eq!(state.updates, 1);
    assert_eq!(into[0].export(), t.export());

    let other = serde_json::json!({"scenario": {"n_agents": 100}, "net": {"thought_dim": 8}});
    let msg = format!(
        "{:#}",
        checkpoint::resume(dir.path(), &mut into, "atoc", &other).unwrap_err()
    );
    assert!(
        msg.contains("\"n_agents\":6") && msg.contains("\"n_agents\":100"),
        "names both: {msg}"
    );
    let msg = format!(
        "{:#}",
        checkpoint::resume(dir.path(), &mut into, "ddpg", &cfg).unwrap_err()
    );
    assert!(msg.contains("method atoc") && msg.contains("ddpg"), "{msg}");
}

#[test]
fn rewriting_a_checkpoint_of_the_same_update_count_keeps_one_in_place() {
    let dir = tempfile::tempdir().unwrap();
    let t = trainer(Method::Ddpg);
    let s = state_at(4, "ddpg", serde_json::Value::Null);
    let first = checkpoint::write(dir.path(), &s, std::slice::from_ref(&t)).unwrap();
    let again = checkpoint::write(dir.path(), &s, std::slice::from_ref(&t)).unwrap();
    assert_eq!(first, again);
    assert_eq!(checkpoint::list(dir.path()), vec![again]);
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(
        leftovers.is_empty(),
        "no temp or set-aside directory is left behind"
    );
}
