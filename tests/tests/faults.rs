//! Crashes and network faults, with real processes: `atoc train` restarting a SIGKILLed actor, a
//! learner SIGKILLed at random moments and resumed from its checkpoints (one of them damaged on
//! disk), a router restarted under a running site, and an actor's link cut in its own network
//! namespace. docs/reliability.md tabulates what each costs.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use atoc_proto::{LearnerStatus, SessionOptions};
use atoc_tests::netns::Netns;
use atoc_tests::site::{Site, Transport};
use atoc_tests::{LONG, Proc, Run, Signal, Watch, atoc_bin, free_port, read, runtime, serial};

/// The pids of the children of `parent` (Linux: /proc/<pid>/task/<pid>/children).
fn children(parent: u32) -> Vec<u32> {
    std::fs::read_to_string(format!("/proc/{parent}/task/{parent}/children"))
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .collect()
}

/// The pid of the `atoc actor --id <id>` child of `parent`, if one runs.
fn actor_pid(parent: u32, id: &str) -> Option<u32> {
    children(parent).into_iter().find(|pid| {
        let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        let args: Vec<&[u8]> = cmd.split(|&b| b == 0).collect();
        args.first().is_some_and(|a| a.ends_with(b"atoc"))
            && args
                .windows(2)
                .any(|w| w[0] == b"--id" && w[1] == id.as_bytes())
    })
}

fn kill(pid: u32, sig: Signal) {
    let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), sig);
}

fn batches(l: &LearnerStatus, actor: &str) -> u64 {
    l.per_actor.get(actor).map_or(0, |c| c.batches)
}

/// A pseudo-random duration in `0..max` (the clock's nanoseconds: the tests need spread, not
/// reproducibility; the chosen moment is printed).
fn random_moment(max: Duration) -> Duration {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    max.mul_f64(f64::from(nanos % 1000) / 1000.0)
}

#[test]
fn atoc_train_restarts_an_actor_killed_ten_times_and_the_learner_never_stops() {
    let _g = serial();
    let tmp = tempfile::tempdir().unwrap();
    let port = free_port();
    let run_dir = tmp.path().join("run");
    let mut cmd = Command::new(atoc_bin());
    cmd.args(["train", "--preset", "small", "--run", "faults-train"])
        .args(["--envs-per-actor", "1", "--no-progress"])
        .args(["--restart-backoff", "0.2", "--restart-backoff-max", "1"])
        .args(["--restart-reset-after", "5", "--port", &port.to_string()])
        .arg("--run-dir")
        .arg(&run_dir);
    let mut train = Proc::spawn("train", cmd, tmp.path());
    let rt = runtime();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let session = rt
        .block_on(atoc_proto::open_session(&SessionOptions::peer_connect(
            &endpoint,
        )))
        .unwrap();
    let mut w = Watch::subscribe(rt, session, "faults-train");
    w.until(LONG, "training on actor-0's data", &[&train], |w| {
        w.last_learner
            .as_ref()
            .is_some_and(|l| l.updates >= 10 && batches(l, "actor-0") >= 2)
    });
    let learner_pid = children(train.child.id())
        .into_iter()
        .find(|&p| actor_pid(train.child.id(), "actor-0") != Some(p) && is_learner(p))
        .expect("the learner process");
    for round in 1..=10 {
        let old = actor_pid(train.child.id(), "actor-0").expect("actor-0 runs");
        let (u, b) = (w.learner().updates, batches(w.learner(), "actor-0"));
        kill(old, Signal::SIGKILL);
        let t = Instant::now();
        let mut new = None;
        w.until(
            Duration::from_secs(30),
            &format!("round {round}: atoc train to start actor-0 again"),
            &[&train],
            |_| {
                new = actor_pid(train.child.id(), "actor-0").filter(|&p| p != old);
                new.is_some()
            },
        );
        let back = t.elapsed();
        // What the killed actor had sent is in the learner's socket already: a second for the
        // learner to take it in, then the count of the old instance is final.
        std::thread::sleep(Duration::from_secs(1));
        w.until(LONG, "a fresh status", &[&train], |_| true);
        let b = batches(w.learner(), "actor-0").max(b);
        w.until(
            Duration::from_secs(90),
            &format!("round {round}: the new actor-0 to deliver and updates to advance"),
            &[&train],
            |w| {
                let l = w.learner();
                batches(l, "actor-0") > b && l.updates > u
            },
        );
        eprintln!(
            "round {round}: actor-0 {old} -> {} in {back:?}, delivering after {:?}",
            new.unwrap(),
            t.elapsed()
        );
        assert!(
            train.child.try_wait().unwrap().is_none(),
            "atoc train exited"
        );
        assert!(
            children(train.child.id()).contains(&learner_pid),
            "the learner {learner_pid} is no longer running"
        );
    }
    let log = read(&train.log);
    assert_eq!(
        log.matches("actor-0 exited with signal: 9").count(),
        10,
        "each death logged with its exit status:\n{log}"
    );
    assert!(log.contains("actor-0 restarted (restart 10,"), "{log}");
    train.signal(Signal::SIGINT);
    assert!(
        train.wait(Duration::from_secs(120)).success(),
        "{}",
        train.log_tail()
    );
}

fn is_learner(pid: u32) -> bool {
    let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
    cmd.split(|&b| b == 0).nth(1) == Some(b"learner")
}

/// Complete checkpoints, oldest first, with their update counts (not the learner's hidden
/// `.ckpt-*.tmp-*` work directories: one killed mid-write may hold a whole `state.json`).
fn checkpoints(run: &Run) -> Vec<(PathBuf, u64)> {
    let root = run.run_dir().join("checkpoints");
    let mut v: Vec<(PathBuf, u64)> = std::fs::read_dir(&root)
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .collect::<Vec<PathBuf>>()
        })
        .unwrap_or_default()
        .into_iter()
        .filter_map(|p: PathBuf| {
            if !p.file_name()?.to_str()?.starts_with("ckpt-") {
                return None;
            }
            let s: serde_json::Value =
                serde_json::from_slice(&std::fs::read(p.join("state.json")).ok()?).ok()?;
            Some((p, s["updates"].as_u64()?))
        })
        .collect();
    v.sort_by_key(|(_, u)| *u);
    v
}

/// Damages every file of checkpoint `dir`: `empty` leaves them 0 bytes long, else half of each.
fn damage(dir: &Path, empty: bool) {
    for f in std::fs::read_dir(dir).unwrap() {
        let p = f.unwrap().path();
        let len = std::fs::metadata(&p).unwrap().len();
        let file = std::fs::OpenOptions::new().write(true).open(&p).unwrap();
        file.set_len(if empty { 0 } else { len / 2 }).unwrap();
    }
}

#[test]
fn a_learner_killed_three_times_resumes_and_the_same_actors_train_on() {
    let _g = serial();
    // checkpoint_every_s = 2 (small_config): a kill loses at most the updates of ~2 s.
    let run = Run::new("faults-learner", "");
    let mut learner = run.learner(&[]);
    let a0 = run.actor("a0");
    let a1 = run.actor("a1");
    let mut w = Watch::new(&run);
    let mut resumed_at = 0;
    for round in 1..=3 {
        w.until(
            LONG,
            &format!("round {round}: 30 updates on both actors, a checkpoint of this learner"),
            &[&learner, &a0, &a1],
            |w| {
                w.last_learner.as_ref().is_some_and(|l| {
                    l.updates >= resumed_at + 30 && batches(l, "a0") >= 3 && batches(l, "a1") >= 3
                }) && checkpoints(&run).last().is_some_and(|c| c.1 > resumed_at)
            },
        );
        std::thread::sleep(random_moment(Duration::from_secs(3)));
        w.until(LONG, "a fresh status", &[&learner], |_| true);
        let before = w.learner().clone();
        learner.signal(Signal::SIGKILL);
        learner.wait(Duration::from_secs(10));
        let saved = checkpoints(&run);
        let (newest, newest_updates) = saved.last().cloned().expect("a checkpoint");
        // Round 2 truncates the newest checkpoint, round 3 empties it: --resume must fall back.
        let expect = if round == 1 {
            newest_updates
        } else {
            damage(&newest, round == 3);
            saved[saved.len() - 2].1
        };
        learner = run.learner(&["--resume"]);
        w.last_learner = None;
        w.until(
            Duration::from_secs(120),
            &format!("round {round}: the resumed learner's first status"),
            &[&learner, &a0, &a1],
            |w| w.last_learner.is_some(),
        );
        let first = w.learner().clone();
        resumed_at = first.updates;
        assert!(
            first.updates >= expect,
            "round {round}: resumed at {} updates, the checkpoint held {expect}",
            first.updates
        );
        let lost = before.updates.saturating_sub(expect);
        // One checkpoint interval (2 s) of updates at the rate seen before the kill, plus the
        // update in progress; a fallback past a damaged checkpoint costs one interval more.
        let intervals = if round == 1 { 1.0 } else { 2.0 };
        let bound = (before.updates_per_s * 2.0 * intervals * 1.5).ceil() as u64 + 10;
        eprintln!(
            "round {round}: killed at {} updates, resumed from {expect}: {lost} lost (bound {bound})",
            before.updates
        );
        assert!(
            lost <= bound,
            "round {round}: {lost} updates lost, bound {bound}"
        );
        if round > 1 {
            // The log reaches the file a little after the first status does: poll for it.
            let said = |l: &Proc| read(&l.log).contains("resuming from the older checkpoint");
            let t0 = Instant::now();
            while !said(&learner) && t0.elapsed() < Duration::from_secs(20) {
                std::thread::sleep(Duration::from_millis(200));
            }
            assert!(
                said(&learner),
                "round {round}: the fallback is said\n{}",
                learner.log_tail()
            );
        }
        // No actor waits forever: both deliver again to the new learner within a minute.
        let (b0, b1) = (batches(&first, "a0"), batches(&first, "a1"));
        w.until(
            Duration::from_secs(60),
            &format!("round {round}: both actors delivering to the resumed learner"),
            &[&learner, &a0, &a1],
            |w| {
                let l = w.learner();
                batches(l, "a0") >= b0 + 3
                    && batches(l, "a1") >= b1 + 3
                    && l.updates > first.updates
            },
        );
    }
}

#[test]
fn a_router_restarted_mid_run_is_rejoined_by_both_sides_within_30_s() {
    let _g = serial();
    let site = Site::new("faults-router", Transport::Tcp);
    let mut router = site.router();
    let learner = site.learner();
    let a0 = site.actor("a0");
    let mut m = site.monitor();
    m.until(
        LONG,
        "training through the router",
        &[&router, &learner, &a0],
        |m| {
            m.last_learner
                .as_ref()
                .is_some_and(|l| l.updates >= 30 && batches(l, "a0") >= 3)
        },
    );
    let before = m.learner().clone();
    router.signal(Signal::SIGKILL);
    router.wait(Duration::from_secs(10));
    std::thread::sleep(Duration::from_secs(2));
    let router = site.router();
    let t = Instant::now();
    m.until(
        Duration::from_secs(30),
        "updates and a0's batches advancing again through the new router",
        &[&router, &learner, &a0],
        |m| {
            let l = m.learner();
            l.updates >= before.updates + 10 && batches(l, "a0") > batches(&before, "a0") + 2
        },
    );
    eprintln!(
        "training advanced again {:?} after the router came back",
        t.elapsed()
    );
}

/// A network namespace and a run whose learner listens on the host side of its veth; `None`
/// (the test says SKIPPED and returns) where namespaces cannot be made.
fn netns_run(name: &str, extra: &str) -> Option<(Netns, Run)> {
    let ns = match Netns::create() {
        Ok(ns) => ns,
        Err(e) => {
            eprintln!("SKIPPED: cannot make a network namespace here ({e}); this test did not run");
            return None;
        }
    };
    let mut run = Run::new(name, extra);
    run.endpoint = format!("tcp/{}:{}", ns.host_ip, free_port());
    Some((ns, run))
}

/// The actor `cut`, inside the namespace, connected to the run's learner.
fn cut_actor(ns: &Netns, run: &Run, extra: &[&str]) -> Proc {
    let c = run.config.to_str().unwrap();
    let mut cmd = Command::new("ip");
    cmd.args(["netns", "exec", &ns.name]).arg(atoc_bin()).args([
        "actor",
        "--config",
        c,
        "--id",
        "cut",
        "--connect",
        &run.endpoint,
    ]);
    cmd.args(extra);
    Proc::spawn("cut", cmd, run.dir.path())
}

#[test]
fn an_actor_whose_link_is_cut_for_10_s_delivers_again_and_training_goes_on() {
    let _g = serial();
    let Some((ns, run)) = netns_run("faults-cut", "") else {
        return;
    };
    let learner = run.learner(&[]);
    let a0 = run.actor("a0");
    let cut = cut_actor(&ns, &run, &[]);
    let mut w = Watch::new(&run);
    let logs = [&learner, &a0, &cut];
    w.until(LONG, "training on both actors", &logs, |w| {
        w.last_learner
            .as_ref()
            .is_some_and(|l| l.updates >= 30 && batches(l, "cut") >= 3 && batches(l, "a0") >= 3)
    });
    ns.set_link(false);
    let t = Instant::now();
    let u = w.learner().updates;
    w.until(
        Duration::from_secs(30),
        "training with a0 during the cut",
        &logs,
        |w| w.learner().updates > u + 10,
    );
    std::thread::sleep(Duration::from_secs(10).saturating_sub(t.elapsed()));
    let during = batches(w.learner(), "cut");
    ns.set_link(true);
    let t = Instant::now();
    w.until(
        Duration::from_secs(60),
        "the cut actor to deliver again after the link came back",
        &logs,
        |w| batches(w.learner(), "cut") >= during + 3,
    );
    eprintln!(
        "the cut actor delivered again {:?} after the link came back",
        t.elapsed()
    );
    stop_during_a_cut(&ns, cut, false);
}

/// An actor that does not wait on the learner (a huge slack, a long learner timeout) goes on
/// putting into a cut link until a put blocks; asked to stop then, it abandons the put.
#[test]
fn a_stop_is_honoured_while_a_put_to_a_cut_link_is_blocked() {
    let _g = serial();
    let Some((ns, run)) = netns_run("faults-blocked-put", "slack_steps = 100000000") else {
        return;
    };
    let learner = run.learner(&[]);
    let cut = cut_actor(&ns, &run, &["--learner-timeout", "600"]);
    let mut w = Watch::new(&run);
    w.until(LONG, "training on the actor", &[&learner, &cut], |w| {
        w.last_learner
            .as_ref()
            .is_some_and(|l| l.updates >= 10 && batches(l, "cut") >= 3)
    });
    stop_during_a_cut(&ns, cut, true);
}

/// Cuts the link and asks the actor to stop 3 s into the cut: its last puts (the partial chunks it
/// flushes on the way out, or a batch it was sending) cannot go anywhere, and the stop must still
/// be honoured within `STOP_GRACE` for a blocked put, again for the flush, and again for closing
/// the session. `must_block`: the actor was putting when cut, so a put must have been abandoned.
fn stop_during_a_cut(ns: &Netns, mut cut: Proc, must_block: bool) {
    ns.set_link(false);
    std::thread::sleep(Duration::from_secs(3));
    let t = Instant::now();
    cut.signal(Signal::SIGTERM);
    let status = cut.wait(atoc_proto::STOP_GRACE * 3 + Duration::from_secs(3));
    let log = read(&cut.log);
    let abandoned = log.contains("is blocked: it is abandoned");
    assert!(
        abandoned || !must_block,
        "no put was abandoned; the actor's log:\n{}",
        cut.log_tail()
    );
    eprintln!(
        "stop during a cut: the actor exited ({status}) {:?} after SIGTERM; a blocked put was {}",
        t.elapsed(),
        if abandoned {
            "abandoned"
        } else {
            "not seen (the actor was waiting, not putting)"
        }
    );
    ns.set_link(true);
}
