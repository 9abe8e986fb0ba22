//! A learner and local actors as real `atoc` processes over Zenoh on loopback.

use std::time::Duration;

use atoc_tests::{LONG, Run, Signal, Watch, metrics, serial};

#[test]
fn learner_and_two_actors_train_checkpoint_and_resume() {
    let _g = serial();
    let run = Run::new("e2e-main", "");
    let mut learner = run.learner(&[]);
    let a0 = run.actor("a0");
    let a1 = run.actor("a1");
    let mut w = Watch::new(&run);
    w.until(
        LONG,
        "updates from both actors' data, two weight versions seen",
        &[&learner, &a0, &a1],
        |w| {
            w.last_learner.as_ref().is_some_and(|l| {
                l.updates >= 60
                    && l.version >= 4
                    && l.per_actor.get("a0").is_some_and(|c| c.batches >= 5)
                    && l.per_actor.get("a1").is_some_and(|c| c.batches >= 5)
            }) && w.weights_seen.len() == 2
        },
    );
    // An attention update that provably happened after the first weights seen were exported: a
    // status published after those weights, then one counting more attention updates, then
    // weights published after that status. (However late the watch joined.)
    let v_first = w.weights_seen[0].version;
    w.until(
        LONG,
        "a learner status published after the first weights seen",
        &[&learner, &a0, &a1],
        |w| w.learner().version >= v_first,
    );
    let att0 = w.learner().attention_updates;
    w.until(
        LONG,
        "an attention update after the first weights seen",
        &[&learner, &a0, &a1],
        |w| w.learner().attention_updates > att0,
    );
    let v_att = w.learner().version;
    w.until(
        LONG,
        "weights published after that attention update",
        &[&learner, &a0, &a1],
        |w| w.weights_seen.last().is_some_and(|x| x.version > v_att),
    );
    // Both actors then act with weights at least as new as those published by now (actors report
    // once a second while the learner may publish tens of versions a second, so "equal" is no test).
    let v0 = w.learner().version;
    w.until(
        LONG,
        "both actors to use weights published after training started",
        &[&learner, &a0, &a1],
        |w| {
            ["a0", "a1"]
                .iter()
                .all(|a| w.last_actor.get(*a).is_some_and(|s| s.version_in_use >= v0))
        },
    );
    let l = w.learner().clone();
    // Nothing lost: every batch each actor sent so far is accounted for, in order.
    assert_eq!(l.seq_gaps, 0, "sequence gaps: {l:?}");
    for a in ["a0", "a1"] {
        let c = &l.per_actor[a];
        assert_eq!(
            c.last_seq + 1,
            c.batches,
            "{a}: batches {} but last seq {}",
            c.batches,
            c.last_seq
        );
    }
    assert!(
        l.rejected.values().all(|&n| n == 0),
        "nothing should be rejected: {:?}",
        l.rejected
    );
    // The attention unit learned from ΔQ: its parameters differ between the first and latest weights.
    let (first, last) = (&w.weights_seen[0], &w.weights_seen[1]);
    let att: Vec<_> = first
        .tensors
        .iter()
        .filter(|t| t.name.contains("attention"))
        .collect();
    assert!(
        !att.is_empty(),
        "no attention tensors in {:?}",
        first.tensors.iter().map(|t| &t.name).collect::<Vec<_>>()
    );
    assert!(
        att.iter()
            .any(|t| last.tensor(&t.name).is_some_and(|u| u.data != t.data)),
        "attention weights did not change between v{} and v{}",
        first.version,
        last.version
    );

    learner.signal(Signal::SIGINT);
    assert!(
        learner.wait(Duration::from_secs(60)).success(),
        "{}",
        learner.log_tail()
    );
    let ckpts = std::fs::read_dir(run.run_dir().join("checkpoints"))
        .unwrap()
        .count();
    assert!(ckpts >= 1, "a checkpoint must be left on shutdown");
    let state: serde_json::Value = {
        let dir = latest_checkpoint(&run);
        serde_json::from_slice(&std::fs::read(dir.join("state.json")).unwrap()).unwrap()
    };
    let saved_updates = state["updates"].as_u64().unwrap();
    assert!(
        saved_updates >= l.updates,
        "checkpoint holds {saved_updates} updates, status said {}",
        l.updates
    );
    let eps = metrics(&run.run_dir())
        .iter()
        .filter(|m| m["kind"] == "episode")
        .count();
    assert!(eps >= 2, "episode lines in metrics.jsonl: {eps}");

    // A resumed learner continues from the checkpoint's counters, and the actors come back to it.
    let resumed = run.learner(&["--resume"]);
    w.last_learner = None;
    w.until(
        LONG,
        "the resumed learner to pass its saved counters",
        &[&resumed, &a0, &a1],
        |w| {
            w.last_learner.as_ref().is_some_and(|l| {
                l.updates >= saved_updates + 20 && l.version > state["version"].as_u64().unwrap()
            })
        },
    );
    let first_status_updates = w.learner().updates;
    assert!(first_status_updates >= saved_updates);
    drop((a0, a1, resumed));
    let _ = w.team();
}

fn latest_checkpoint(run: &Run) -> std::path::PathBuf {
    let mut v: Vec<_> = std::fs::read_dir(run.run_dir().join("checkpoints"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("state.json").is_file())
        .collect();
    v.sort();
    v.pop().expect("a complete checkpoint")
}

#[test]
fn a_killed_actor_does_not_stop_training_and_a_restarted_one_joins() {
    let _g = serial();
    let run = Run::new("e2e-kill", "");
    let learner = run.learner(&[]);
    let a0 = run.actor("a0");
    let mut a1 = run.actor("a1");
    let mut w = Watch::new(&run);
    w.until(
        LONG,
        "training on both actors",
        &[&learner, &a0, &a1],
        |w| {
            w.last_learner
                .as_ref()
                .is_some_and(|l| l.updates >= 20 && l.per_actor.len() == 2)
        },
    );
    a1.signal(Signal::SIGKILL);
    a1.wait(Duration::from_secs(10));
    // Batches a1 sent before it died may still sit in the learner's socket or queue. Let the
    // learner first take in a window of a0's later batches (it drains in arrival order), and only
    // then freeze a1's count: from there on it must not move while training goes on.
    let window = |w: &mut Watch, what: &str, logs: &[&atoc_tests::Proc]| {
        let (u, b0) = (w.learner().updates, w.learner().per_actor["a0"].batches);
        w.until(LONG, what, logs, |w| {
            let l = w.learner();
            l.updates >= u + 40 && l.per_actor["a0"].batches > b0 + 5
        });
    };
    window(
        &mut w,
        "training to go on with a0 alone (a1's last batches drain)",
        &[&learner, &a0],
    );
    let a1_batches = w.learner().per_actor["a1"].batches;
    window(&mut w, "more training with a0 alone", &[&learner, &a0]);
    assert_eq!(
        w.learner().per_actor["a1"].batches,
        a1_batches,
        "a killed actor sends nothing"
    );
    let a1 = run.actor("a1");
    w.until(
        LONG,
        "the restarted a1 to deliver again",
        &[&learner, &a0, &a1],
        |w| w.learner().per_actor["a1"].batches > a1_batches + 3,
    );
}

#[test]
fn garbage_on_the_experience_key_is_rejected_and_training_goes_on() {
    let _g = serial();
    let run = Run::new("e2e-garbage", "");
    let learner = run.learner(&[]);
    let a0 = run.actor("a0");
    let mut w = Watch::new(&run);
    w.until(LONG, "training", &[&learner, &a0], |w| {
        w.last_learner.as_ref().is_some_and(|l| l.updates >= 10) && !w.weights_seen.is_empty()
    });
    let team = w.team();
    w.put_raw(
        &atoc_proto::keys::experience(&run.name, &team, "mallory"),
        b"\x93\xa7garbage\xff".to_vec(),
    );
    let u = w.learner().updates;
    w.until(
        LONG,
        "the garbage to be counted and training to go on",
        &[&learner, &a0],
        |w| {
            let l = w.learner();
            l.rejected.values().sum::<u64>() >= 1 && l.updates >= u + 30
        },
    );
    assert!(!w.learner().per_actor.contains_key("mallory"));
}

const RATIO: f64 = 0.5;
const SLACK_STEPS: u64 = 40;
/// From `atoc_tests::small_config`: envs per actor and env steps per published batch.
const ENVS: u64 = 2;
const CHUNK_STEPS: u64 = 10;

/// How far the learner is behind the ratio, in updates: `RATIO × (steps − warm-up end) − updates`
/// (the warm-up end is what `allowed_steps` was computed from).
fn lag(l: &atoc_proto::LearnerStatus) -> f64 {
    let warmup_end =
        l.allowed_steps as f64 - (l.updates as f64 / RATIO).ceil() - SLACK_STEPS as f64;
    RATIO * (l.env_steps as f64 - warmup_end) - l.updates as f64
}

/// How far the steps the learner counted may run past what it allows: each actor's slack plus
/// what each holds unflushed (one chunk per env); times `RATIO`, the most the learner can lag.
fn max_lag(actors: u64) -> f64 {
    RATIO * (actors * SLACK_STEPS + actors * ENVS * CHUNK_STEPS) as f64 + 1.0
}

/// Lags at the start and the end of a window of at least 1200 env steps after warm-up, and the
/// updates and env steps done in it.
fn measured_window(actors: u64) -> (f64, f64, u64, u64) {
    let run = Run::new(
        &format!("e2e-ratio-{actors}"),
        &format!("updates_per_step = {RATIO}\nslack_steps = {SLACK_STEPS}\n"),
    );
    let learner = run.learner(&[]);
    let procs: Vec<_> = (0..actors).map(|k| run.actor(&format!("a{k}"))).collect();
    let mut w = Watch::new(&run);
    let mut logs: Vec<&atoc_tests::Proc> = procs.iter().collect();
    logs.push(&learner);
    // Warm-up is unlimited, so the learner starts behind by what was in flight when it ended;
    // the window opens once it has worked that backlog off (the limiter holds actors meanwhile).
    w.until(
        LONG,
        "training past warm-up, its backlog worked off",
        &logs,
        |w| {
            w.last_learner
                .as_ref()
                .is_some_and(|l| !l.warming_up && l.updates >= 50 && lag(l) <= max_lag(actors))
        },
    );
    let a = w.learner().clone();
    w.until(LONG, "1200 more env steps", &logs, |w| {
        w.learner().env_steps >= a.env_steps + 1200
    });
    let b = w.learner().clone();
    (
        lag(&a),
        lag(&b),
        b.updates - a.updates,
        b.env_steps - a.env_steps,
    )
}

/// The limiter's guarantee, whatever the load: the learner never runs ahead of the ratio (lag
/// ≥ −1, the update in progress) and falls behind it by at most `max_lag`; so over any window
/// `Δupdates − RATIO·Δsteps = lag_start − lag_end` stays within ±`max_lag`, on a learner-bound
/// machine as on an actor-bound one.
#[test]
fn update_to_step_ratio_holds_with_one_and_two_actors() {
    let _g = serial();
    for actors in [1u64, 2] {
        let (lag_a, lag_b, du, ds) = measured_window(actors);
        let bound = max_lag(actors);
        assert!(
            (-1.0..=bound).contains(&lag_b),
            "{actors} actor(s): the learner lags {lag_b} updates at the end (allowed -1..={bound})"
        );
        let off = du as f64 - RATIO * ds as f64;
        assert!(
            off.abs() <= bound,
            "{actors} actor(s): {du} updates in {ds} env steps ({:.3}/step), {off:+.0} from the configured {RATIO} \
             (bound ±{bound}; lag {lag_a} -> {lag_b})",
            du as f64 / ds as f64
        );
    }
}
