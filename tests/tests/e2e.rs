//! A learner and local actors as real `atoc` processes over Zenoh on loopback.

use std::time::Duration;

use atoc_tests::{Run, Watch, metrics, serial};

const LONG: Duration = Duration::from_secs(240);

fn team_of(w: &Watch) -> String {
    w.weights_seen.first().map(|w| w.team.clone()).expect("weights seen")
}

#[test]
fn learner_and_two_actors_train_checkpoint_and_resume() {
    let _g = serial();
    let run = Run::new("e2e-main", "");
    let mut learner = run.learner(&[]);
    let a0 = run.actor("a0");
    let a1 = run.actor("a1");
    let mut w = Watch::new(&run);
    w.until(LONG, "updates from both actors' data, attention trained, two weight versions seen", &[&learner, &a0, &a1], |w| {
        w.last_learner.as_ref().is_some_and(|l| {
            l.updates >= 60
                && l.attention_updates >= 2
                && l.version >= 4
                && l.per_actor.get("a0").is_some_and(|c| c.batches >= 5)
                && l.per_actor.get("a1").is_some_and(|c| c.batches >= 5)
        }) && w.weights_seen.len() == 2
    });
    // Both actors then act with weights at least as new as those published by now (actors report
    // once a second while the learner may publish tens of versions a second, so "equal" is no test).
    let v0 = w.learner().version;
    w.until(LONG, "both actors to use weights published after training started", &[&learner, &a0, &a1], |w| {
        ["a0", "a1"].iter().all(|a| w.last_actor.get(*a).is_some_and(|s| s.version_in_use >= v0))
    });
    let l = w.learner().clone();
    // Nothing lost: every batch each actor sent so far is accounted for, in order.
    assert_eq!(l.seq_gaps, 0, "sequence gaps: {l:?}");
    for a in ["a0", "a1"] {
        let c = &l.per_actor[a];
        assert_eq!(c.last_seq + 1, c.batches, "{a}: batches {} but last seq {}", c.batches, c.last_seq);
    }
    assert!(l.rejected.values().all(|&n| n == 0), "nothing should be rejected: {:?}", l.rejected);
    // The attention unit learned from ΔQ: its parameters differ between the first and latest weights.
    let (first, last) = (&w.weights_seen[0], &w.weights_seen[1]);
    let att: Vec<_> = first.tensors.iter().filter(|t| t.name.contains("attention")).collect();
    assert!(!att.is_empty(), "no attention tensors in {:?}", first.tensors.iter().map(|t| &t.name).collect::<Vec<_>>());
    assert!(
        att.iter().any(|t| last.tensor(&t.name).is_some_and(|u| u.data != t.data)),
        "attention weights did not change between v{} and v{}",
        first.version,
        last.version
    );

    learner.signal(libc::SIGINT);
    assert!(learner.wait(Duration::from_secs(60)).success(), "{}", learner.log_tail());
    let ckpts = std::fs::read_dir(run.run_dir().join("checkpoints")).unwrap().count();
    assert!(ckpts >= 1, "a checkpoint must be left on shutdown");
    let state: serde_json::Value = {
        let dir = latest_checkpoint(&run);
        serde_json::from_slice(&std::fs::read(dir.join("state.json")).unwrap()).unwrap()
    };
    let saved_updates = state["updates"].as_u64().unwrap();
    assert!(saved_updates >= l.updates, "checkpoint holds {saved_updates} updates, status said {}", l.updates);
    let eps = metrics(&run.run_dir()).iter().filter(|m| m["kind"] == "episode").count();
    assert!(eps >= 2, "episode lines in metrics.jsonl: {eps}");

    // A resumed learner continues from the checkpoint's counters, and the actors come back to it.
    let resumed = run.learner(&["--resume"]);
    w.last_learner = None;
    w.until(LONG, "the resumed learner to pass its saved counters", &[&resumed, &a0, &a1], |w| {
        w.last_learner.as_ref().is_some_and(|l| l.updates >= saved_updates + 20 && l.version > state["version"].as_u64().unwrap())
    });
    let first_status_updates = w.learner().updates;
    assert!(first_status_updates >= saved_updates);
    drop((a0, a1, resumed));
    let _ = team_of(&w);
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
    w.until(LONG, "training on both actors", &[&learner, &a0, &a1], |w| {
        w.last_learner.as_ref().is_some_and(|l| l.updates >= 20 && l.per_actor.len() == 2)
    });
    a1.signal(libc::SIGKILL);
    a1.wait(Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(300));
    w.until(LONG, "a status after the kill", &[&learner], |_| true);
    let before = w.learner().clone();
    let a1_batches = before.per_actor["a1"].batches;
    w.until(LONG, "training to go on with a0 alone", &[&learner, &a0], |w| {
        let l = w.learner();
        l.updates >= before.updates + 40 && l.per_actor["a0"].batches > before.per_actor["a0"].batches + 5
    });
    assert_eq!(w.learner().per_actor["a1"].batches, a1_batches, "a killed actor sends nothing");
    let a1 = run.actor("a1");
    w.until(LONG, "the restarted a1 to deliver again", &[&learner, &a0, &a1], |w| {
        w.learner().per_actor["a1"].batches > a1_batches + 3
    });
}

#[test]
fn garbage_on_the_experience_key_is_rejected_and_training_goes_on() {
    let _g = serial();
    let run = Run::new("e2e-garbage", "");
    let learner = run.learner(&[]);
    let a0 = run.actor("a0");
    let mut w = Watch::new(&run);
    w.until(LONG, "training", &[&learner, &a0], |w| w.last_learner.as_ref().is_some_and(|l| l.updates >= 10) && !w.weights_seen.is_empty());
    let team = team_of(&w);
    w.put_raw(&atoc_proto::keys::experience(&run.name, &team, "mallory"), b"\x93\xa7garbage\xff".to_vec());
    let u = w.learner().updates;
    w.until(LONG, "the garbage to be counted and training to go on", &[&learner, &a0], |w| {
        let l = w.learner();
        l.rejected.values().sum::<u64>() >= 1 && l.updates >= u + 30
    });
    assert!(!w.learner().per_actor.contains_key("mallory"));
}

/// Updates per collected env step, measured between two status snapshots taken after warm-up.
fn measured_ratio(actors: usize) -> f64 {
    let run = Run::new(&format!("e2e-ratio-{actors}"), "updates_per_step = 0.5\nslack_steps = 40\n");
    let learner = run.learner(&[]);
    let procs: Vec<_> = (0..actors).map(|k| run.actor(&format!("a{k}"))).collect();
    let mut w = Watch::new(&run);
    let mut logs: Vec<&atoc_tests::Proc> = procs.iter().collect();
    logs.push(&learner);
    w.until(LONG, "training past warm-up", &logs, |w| w.last_learner.as_ref().is_some_and(|l| !l.warming_up && l.updates >= 50));
    let a = w.learner().clone();
    w.until(LONG, "1200 more env steps", &logs, |w| w.learner().env_steps >= a.env_steps + 1200);
    let b = w.learner().clone();
    (b.updates - a.updates) as f64 / (b.env_steps - a.env_steps) as f64
}

#[test]
fn update_to_step_ratio_holds_with_one_and_two_actors() {
    let _g = serial();
    for actors in [1, 2] {
        let r = measured_ratio(actors);
        assert!((r - 0.5).abs() <= 0.05, "{actors} actor(s): {r:.3} updates per env step, configured 0.5");
    }
}
