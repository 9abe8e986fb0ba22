//! The compose demo run for real (deploy/README.md): containers with their own addresses on a
//! compose network, the official router (`zenohd` 1.10.2, built from crates.io by
//! deploy/build-images.sh), the generated credentials and ACL, and faults across containers.
//! Each stage prints what it cost. Skipped, with the reason printed, where no Docker engine or
//! compose tool answers; `.ci/run` makes sure one does on the project's machines.

use std::time::{Duration, Instant};

use atoc_proto::{LearnerStatus, Weights, keys};
use atoc_tests::compose::{Compose, build_images, docker, restarts, unavailable};
use atoc_tests::{Watch, serial};

/// From deploy/compose-run.toml and the learner's defaults: updates per env step, each actor's
/// slack, envs per actor, env steps per published chunk.
const RATIO: f64 = 0.5;
const SLACK_STEPS: f64 = 200.0;
const ENVS: f64 = 4.0;
const CHUNK_STEPS: f64 = 25.0;

/// A stage of a container's life: its start (image, network, a Zenoh session) and warm-up.
const STAGE: Duration = Duration::from_secs(300);

fn skip() -> bool {
    match unavailable() {
        Some(why) => {
            println!("skipped: {why}");
            true
        }
        None => false,
    }
}

/// Prints how long a stage took.
fn stage(name: &str, t: Instant) {
    println!("stage {name}: {:.1} s", t.elapsed().as_secs_f64());
}

/// Env steps the learner has counted from actor `id` (0 if none).
fn steps_of(l: &LearnerStatus, id: &str) -> u64 {
    l.per_actor.get(id).map_or(0, |c| c.steps)
}

/// The actor id the entrypoint gives a container: `actor-<its host name>`, the short id.
fn actor_id(container: &str) -> String {
    format!("actor-{}", &container[..12])
}

/// How far the learner is behind the samples-per-insert ratio, in updates (as tests/e2e.rs).
fn lag(l: &LearnerStatus) -> f64 {
    let warmup_end = l.allowed_steps as f64 - (l.updates as f64 / RATIO).ceil() - SLACK_STEPS;
    RATIO * (l.env_steps as f64 - warmup_end) - l.updates as f64
}

/// The most the learner may lag with `actors` actors: each one's slack and unflushed chunks.
fn max_lag(actors: f64) -> f64 {
    RATIO * (actors * SLACK_STEPS + actors * ENVS * CHUNK_STEPS) + 1.0
}

/// Every actor in `containers` delivers: its env steps grow by `by` beyond `before`.
fn all_deliver(c: &Compose, w: &mut Watch, containers: &[String], by: u64, what: &str) {
    let before: Vec<u64> = containers
        .iter()
        .map(|k| steps_of(w.learner(), &actor_id(k)))
        .collect();
    c.until(w, STAGE, what, |w| {
        let l = w.learner();
        containers
            .iter()
            .zip(&before)
            .all(|(k, b)| steps_of(l, &actor_id(k)) >= b + by)
    });
}

#[test]
fn compose_demo_trains_survives_faults_across_containers_and_keeps_its_checkpoint() {
    if skip() {
        return;
    }
    let _g = serial();
    let t = Instant::now();
    build_images();
    stage("images", t);

    let c = Compose::new("demo", false);
    let t = Instant::now();
    c.up(2);
    let mut w = c.monitor();
    c.until(&mut w, STAGE, "router + learner + 2 actors training", |w| {
        w.last_learner
            .as_ref()
            .is_some_and(|l| l.updates >= 20 && l.per_actor.len() == 2 && l.episodes >= 8)
    });
    stage("up (router, learner, 2 actors) to 20 updates", t);

    // Scale out: the new actors deliver and the limiter holds the ratio for four.
    let t = Instant::now();
    c.up(4);
    let actors = c.containers("actor");
    assert_eq!(actors.len(), 4, "{actors:?}");
    all_deliver(&c, &mut w, &actors, 1, "every one of 4 actors delivering");
    let a = w.learner().clone();
    c.until(&mut w, STAGE, "600 more env steps with 4 actors", |w| {
        w.learner().env_steps >= a.env_steps + 600
    });
    let b = w.learner().clone();
    let bound = max_lag(4.0);
    assert!(
        (-1.0..=bound).contains(&lag(&b)),
        "the learner lags {} updates with 4 actors (allowed -1..={bound})",
        lag(&b)
    );
    let off = (b.updates - a.updates) as f64 - RATIO * (b.env_steps - a.env_steps) as f64;
    assert!(
        off.abs() <= bound,
        "{off:+.0} updates off the ratio over the window"
    );
    stage("scale to 4 actors, limiter window", t);

    // An actor's process crashes: the restart policy brings the container back, it delivers.
    let t = Instant::now();
    let victim = &actors[0];
    let r0 = restarts(victim);
    c.crash(victim);
    all_deliver(
        &c,
        &mut w,
        std::slice::from_ref(victim),
        50,
        "the crashed actor delivering again",
    );
    assert!(
        restarts(victim) > r0,
        "the restart policy restarted {victim}"
    );
    stage("actor crash (SIGKILL inside) -> restarted, delivers", t);

    // `docker kill` is a stop by the user: Docker does not restart it; `up` does.
    let t = Instant::now();
    let killed = &actors[1];
    docker(&["kill", killed]);
    std::thread::sleep(Duration::from_secs(3));
    let state = docker(&["inspect", "-f", "{{.State.Status}}", killed]);
    assert_eq!(
        state, "exited",
        "Docker restarts no container a user killed"
    );
    c.up(4);
    all_deliver(
        &c,
        &mut w,
        std::slice::from_ref(killed),
        50,
        "the killed actor, started again by up",
    );
    stage("docker kill actor -> up -> delivers", t);

    // The router restarts: the learner and every actor rejoin. The monitor is opened afresh,
    // so that what is measured is the services' rejoining, not the test's own session's.
    let t = Instant::now();
    let u = w.learner().updates;
    c.run(&["restart", "-t", "2", "router"]);
    drop(w);
    let mut w = c.monitor();
    c.until(&mut w, STAGE, "training after the router restart", |w| {
        w.last_learner.as_ref().is_some_and(|l| l.updates >= u + 20)
    });
    all_deliver(
        &c,
        &mut w,
        &actors,
        50,
        "every actor delivering after the router restart",
    );
    stage("router restart -> all rejoin", t);

    // An actor cut off the network for 10 s: the learner trains on, the actor comes back.
    let t = Instant::now();
    let cut = &actors[2];
    docker(&["network", "disconnect", &c.network(), cut]);
    let u = w.learner().updates;
    let cut_at = Instant::now();
    let went_on = w.wait_for(Duration::from_secs(10), |w| w.learner().updates >= u + 10);
    std::thread::sleep(Duration::from_secs(10).saturating_sub(cut_at.elapsed()));
    docker(&["network", "connect", &c.network(), cut]);
    assert!(
        went_on,
        "the learner stopped while one actor was cut off\n{}",
        c.logs()
    );
    all_deliver(
        &c,
        &mut w,
        std::slice::from_ref(cut),
        50,
        "the cut-off actor delivering again",
    );
    stage("actor disconnected 10 s -> delivers again", t);

    // The learner crashes after a checkpoint: it restarts, resumes from it, the actors train on.
    let t = Instant::now();
    let learner = c.containers("learner").remove(0);
    let ckpt_updates = newest_checkpoint_updates(&c, &learner);
    let r0 = restarts(&learner);
    c.crash(&learner);
    let resumed = |c: &Compose| {
        let log = String::from_utf8_lossy(&c.try_run(&["logs", "--no-color", "learner"]).stdout)
            .into_owned();
        log.lines().any(|l| l.contains("resumed"))
    };
    let t0 = Instant::now();
    while !(restarts(&learner) > r0 && resumed(&c)) {
        assert!(
            t0.elapsed() < STAGE,
            "the learner did not restart and resume\n{}",
            c.logs()
        );
        std::thread::sleep(Duration::from_secs(1));
    }
    println!("the learner resumed from a checkpoint of {ckpt_updates} or more updates");
    let (u, e) = (w.learner().updates, w.learner().episodes);
    c.until(
        &mut w,
        STAGE,
        "training on after the learner's restart",
        |w| {
            let l = w.learner();
            l.updates >= u + 20 && l.episodes > e
        },
    );
    stage("learner crash -> restart -> resume", t);

    // The router's ACL: no credentials, no session; an actor's credentials cannot publish weights.
    let t = Instant::now();
    let out = std::process::Command::new("docker")
        .args(["run", "--rm", "--network", &c.network()])
        .args([
            "atoc:latest",
            "actor",
            "--id",
            "intruder",
            "--mode",
            "client",
        ])
        .args(["--zenoh-config", "deploy/zenoh/client.json5"])
        .output()
        .unwrap();
    assert!(
        !out.status.success(),
        "a container without credentials got in"
    );
    let team = w
        .wait_for(STAGE, |w| !w.weights_seen.is_empty())
        .then(|| w.team())
        .expect("weights seen");
    let rogue = c.open(&w.rt, "actor").expect("actor credentials connect");
    let forged = Weights::new(999_999_999, "atoc", team.clone(), Vec::new());
    w.rt.block_on(async {
        rogue
            .put(keys::weights(&c.run, &team), atoc_proto::encode(&forged))
            .await
            .unwrap()
    });
    let seen = w.weights_versions.len();
    c.until(&mut w, STAGE, "new weights after the forgery", |w| {
        w.weights_versions.len() >= seen + 2
    });
    assert!(
        w.weights_versions.iter().all(|&v| v != 999_999_999),
        "forged weights got through"
    );
    assert!(!w.learner().per_actor.contains_key("intruder"));
    stage("ACL: no credentials refused, forged weights dropped", t);

    // Down: the learner's checkpoint stays in the volume, and loads.
    let t = Instant::now();
    drop(w);
    c.run(&["down", "-t", "60"]);
    let volume = format!("{}:/atoc/runs", c.runs_volume());
    let eval = docker(&[
        "run",
        "--rm",
        "-v",
        &volume,
        "atoc:latest",
        "eval",
        "--checkpoint",
        "runs/compose",
        "--episodes",
        "2",
    ]);
    assert!(eval.contains("occupied_pct"), "{eval}");
    stage("down -> the checkpoint in the volume evaluates", t);
}

/// The update count of the newest checkpoint in `learner`'s run directory, waiting for one.
fn newest_checkpoint_updates(c: &Compose, learner: &str) -> u64 {
    let t = Instant::now();
    loop {
        let out = std::process::Command::new("docker")
            .args(["exec", learner, "sh", "-c"])
            .arg("cat \"$(ls -d runs/compose/checkpoints/ckpt-*/ | sort | tail -1)state.json\"")
            .output()
            .unwrap();
        if out.status.success()
            && let Ok(v) = serde_json::from_slice::<serde_json::Value>(&out.stdout)
            && let Some(u) = v["updates"].as_u64()
        {
            return u;
        }
        assert!(
            t.elapsed() < STAGE,
            "no checkpoint in the learner's volume\n{}",
            c.logs()
        );
        std::thread::sleep(Duration::from_secs(2));
    }
}

/// The TLS override: the same demo with the router on TLS and the demo certificates.
#[test]
fn compose_demo_trains_over_tls() {
    if skip() {
        return;
    }
    let _g = serial();
    build_images();
    let t = Instant::now();
    let c = Compose::new("tls", true);
    c.up(2);
    let mut w = c.monitor();
    c.until(&mut w, STAGE, "training over TLS", |w| {
        w.last_learner
            .as_ref()
            .is_some_and(|l| l.updates >= 20 && l.per_actor.len() == 2)
    });
    stage("TLS: up to 20 updates", t);
}
