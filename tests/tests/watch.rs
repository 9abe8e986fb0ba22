//! `atoc watch` against a live learner and actor on loopback, looked at in headless Chromium;
//! and the view frames an actor puts only while someone watches.

use std::time::{Duration, Instant};

use atoc_proto::{ViewFrame, keys};
use atoc_tests::browser::{Browser, http_get};
use atoc_tests::{LONG, Proc, Run, Watch, free_port, repo, serial};
use serde_json::Value;

/// Agents in the harness's small navigation config.
const AGENTS: u64 = 6;

#[test]
fn watch_page_draws_the_live_run_and_frames_stop_when_the_watcher_goes() {
    let _g = serial();
    let run = Run::new("e2e-watch", "");
    let learner = run.learner(&[]);
    let a0 = run.actor("a0");
    let mut w = Watch::new(&run);
    let logs = [&learner, &a0];

    // Nobody watches: episodes finish, statuses flow, and not one frame is made.
    w.until(LONG, "a0 to finish 4 episodes", &logs, |w| {
        w.last_actor.get("a0").is_some_and(|s| s.episodes >= 4)
    });
    assert_eq!(
        w.last_actor["a0"].view_frames, 0,
        "an actor nobody watches put view frames"
    );

    let port = free_port();
    let http = format!("127.0.0.1:{port}");
    let watch = Proc::start(
        "watch",
        &[
            "watch",
            "--run",
            &run.name,
            "--connect",
            &run.endpoint,
            "--http",
            &http,
        ],
        run.dir.path(),
    );
    let logs = [&learner, &a0, &watch];
    // The page is opened only once the server answers: Chromium would otherwise show its own
    // error page, whose URL is not the one asked for.
    let t0 = Instant::now();
    while http_get(port, "/state").is_err() {
        assert!(
            t0.elapsed() < LONG,
            "atoc watch did not serve {http} within {LONG:?}; logs: {:?}",
            logs.iter().map(|l| l.log_tail()).collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let mut page = Browser::open(&format!("http://{http}/"), 1240, 1000).unwrap();
    let drawn = page.eval_until("JSON.stringify(window.atocWatch)", LONG, |v| {
        let s = state(v);
        s["agentsDrawn"] == AGENTS
            && s["frames"].as_u64() >= Some(5)
            && s["curvePoints"].as_u64() >= Some(4)
            // Episode curves from the actors' reports, loss curves from the learner's status.
            && ["return", "comm_rate", "critic_loss"].iter().all(|c| has_curve(&s, c))
    });
    let drawn = state(&drawn.unwrap_or_else(|last| {
        panic!(
            "the page never drew the run; its last state: {last}\n{}",
            tails(&logs)
        )
    }));
    assert!(has_curve(&drawn, "return"), "no return curve: {drawn}");
    let shot = match std::env::var_os("ATOC_WRITE_SCREENSHOT") {
        Some(_) => repo().join("docs/img/watch.png"),
        None => run.dir.path().join("watch.png"),
    };
    page.screenshot(&shot).unwrap();
    let png = std::fs::read(&shot).unwrap();
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 20_000,
        "the screenshot is not a picture of a page: {} bytes",
        png.len()
    );
    w.until(LONG, "a0 to count the frames it put", &logs, |w| {
        w.last_actor["a0"].view_frames >= 5
    });

    // A garbage payload and a replayed frame on the view key: both refused and counted.
    let live = live_state(port);
    let frame = &live["frame"];
    let incarnation = frame["incarnation"].as_u64().unwrap();
    w.put_raw(&keys::view(&run.name, "a0"), b"not msgpack".to_vec());
    w.put_raw(
        &keys::view(&run.name, "a0"),
        atoc_proto::encode(&replayed(incarnation)),
    );
    let t = Instant::now();
    loop {
        let refused = &live_state(port)["refused"];
        if refused["malformed"].as_u64() >= Some(1) && refused["stale"].as_u64() >= Some(1) {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "bad frames not counted: {refused}\n{}",
            tails(&logs)
        );
        std::thread::sleep(Duration::from_millis(100));
    }

    // The watcher dies without a goodbye: the frame count stops growing within a few seconds.
    drop(page);
    drop(watch);
    let gone = Instant::now();
    let (mut count, mut since) = (u64::MAX, Instant::now());
    w.until(
        Duration::from_secs(10),
        "a0's view frame count to stay put for 3 s after the watcher was killed",
        &[&learner, &a0],
        |w| {
            let now = w.last_actor["a0"].view_frames;
            if now != count {
                (count, since) = (now, Instant::now());
            }
            since.elapsed() >= Duration::from_secs(3)
        },
    );
    let steps = w.last_actor["a0"].steps;
    w.until(LONG, "a0 to keep stepping", &[&learner, &a0], |w| {
        w.last_actor["a0"].steps > steps
    });
    assert_eq!(
        w.last_actor["a0"].view_frames, count,
        "frames again with nobody watching"
    );
    eprintln!(
        "frames stopped within {:?} of the watcher's death",
        since.duration_since(gone)
    );
}

fn has_curve(state: &Value, name: &str) -> bool {
    state["curves"]
        .as_array()
        .is_some_and(|c| c.iter().any(|c| c == name))
}

/// `window.atocWatch`, which the page keeps.
fn state(v: &Value) -> Value {
    v.as_str()
        .and_then(|s| serde_json::from_str(s).ok())
        .unwrap_or(Value::Null)
}

fn live_state(port: u16) -> Value {
    let body = http_get(port, "/state").unwrap();
    serde_json::from_str::<Value>(&body).unwrap()["live"].clone()
}

/// A well-formed frame of a0's incarnation with `seq` 0, long since passed.
fn replayed(incarnation: u64) -> ViewFrame {
    ViewFrame {
        schema: atoc_proto::SCHEMA,
        actor: "a0".into(),
        incarnation,
        seq: 0,
        scenario: "navigation".into(),
        env: 0,
        episode: 0,
        step: 0,
        policy_version: 0,
        arena: 1.0,
        teams: vec![atoc_proto::ViewTeam {
            name: "agents".into(),
            radius: 0.05,
            positions: atoc_proto::F32Array::zeros(vec![1, 2]),
            attention: atoc_proto::F32Array::vector(vec![]),
            groups: vec![],
        }],
        landmarks: atoc_proto::F32Array::zeros(vec![0, 3]),
        ball: atoc_proto::F32Array::zeros(vec![0, 3]),
    }
}

fn tails(procs: &[&Proc]) -> String {
    procs
        .iter()
        .map(|p| format!("--- {} ---\n{}", p.name, p.log_tail()))
        .collect::<Vec<_>>()
        .join("\n")
}
