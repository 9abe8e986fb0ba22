//! What `atoc router` lets in and what it lets each role put (deploy/README.md): wrong or missing
//! credentials are refused, an actor's credentials cannot speak for the learner while the
//! learner trains on, with per-actor users (`deploy/make-credentials.sh --actors`) an actor
//! cannot speak for another actor, and no password reaches a log. The site is laid out by
//! [`atoc_tests::site`].

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use atoc_proto::zenoh::Session;
use atoc_proto::zenoh::pubsub::Subscriber;
use atoc_proto::{Weights, keys};
use atoc_tests::site::{Site, Transport};
use atoc_tests::{LONG, Watch, read, runtime, serial};

/// A version no learner of these tests reaches: marks weights forged with an actor's credentials.
const FORGED_VERSION: u64 = 999_999_999;

fn put(rt: &tokio::runtime::Runtime, session: &Session, key: &str, bytes: Vec<u8>) {
    // A put the router drops still succeeds here: Zenoh gives the sender no feedback.
    rt.block_on(async { session.put(key, bytes).await.unwrap() });
}

/// Versions of every reply to a `get` on `key`.
fn query_versions(m: &Watch, key: &str) -> Vec<u64> {
    m.rt.block_on(async {
        let replies = m
            .session
            .get(key)
            .timeout(Duration::from_secs(2))
            .await
            .unwrap();
        let mut v = Vec::new();
        while let Ok(r) = replies.recv_async().await {
            if let Ok(s) = r.result() {
                v.push(
                    atoc_proto::decode::<Weights>(&s.payload().to_bytes())
                        .map(|w| w.version)
                        .unwrap_or(u64::MAX),
                );
            }
        }
        v
    })
}

#[test]
fn wrong_or_missing_credentials_cannot_connect() {
    let _g = serial();
    let site = Site::new("deploy-auth", Transport::Tcp);
    let router = site.router();
    let rt = runtime();
    let actor_pw = site.password("actor");
    assert!(
        site.open(&rt, Some("actor"), Some(&actor_pw)).is_ok(),
        "the right actor password must connect\n{}",
        router.log_tail()
    );
    for (who, user, pw) in [
        ("a wrong password", Some("actor"), Some("not-the-password")),
        (
            "the learner's user with the actor's password",
            Some("learner"),
            Some(actor_pw.as_str()),
        ),
        ("an unknown user", Some("mallory"), Some(actor_pw.as_str())),
        ("no credentials", None, None),
    ] {
        assert!(site.open(&rt, user, pw).is_err(), "{who} must not connect");
    }

    // The atoc process gives up with an error that names the endpoint, instead of hanging.
    let wrong = site.root().join("wrong.password");
    std::fs::write(&wrong, "not-the-password\n").unwrap();
    let mut actor = site.client("a-wrong", "actor", &wrong, &["actor", "--id", "a-wrong"]);
    let st = actor.wait(Duration::from_secs(90));
    assert!(
        !st.success(),
        "an actor with a wrong password must fail\n{}",
        actor.log_tail()
    );
    let log = read(&actor.log);
    assert!(
        log.contains("error:") && log.contains(&site.endpoint()),
        "the error should name the endpoint it could not join:\n{log}"
    );
}

#[test]
fn actor_credentials_cannot_publish_weights_and_the_learner_trains_on() {
    let _g = serial();
    let site = Site::new("deploy-acl", Transport::Tcp);
    let router = site.router();
    let learner = site.learner();
    let a0 = site.actor("a0");
    let mut m = site.monitor();
    let logs = [&router, &learner, &a0];
    m.until(LONG, "training through the router", &logs, |m| {
        m.last_learner
            .as_ref()
            .is_some_and(|l| l.updates >= 10 && l.per_actor.contains_key("a0"))
            && m.last_actor.contains_key("a0")
            && !m.weights_seen.is_empty()
    });
    let team = m.team();
    let run = site.run.clone();
    let weights_key = keys::weights(&run, &team);

    // The monitor may only read: its garbage on an experience key never reaches the learner.
    put(
        &m.rt,
        &m.session,
        &keys::experience(&run, &team, "monitor"),
        b"\x93garbage".to_vec(),
    );
    // An actor's credentials cannot speak for the learner: forged weights, garbage, a forged
    // status, and a queryable that would answer weights queries.
    let rogue = site
        .open(&m.rt, Some("actor"), Some(&site.password("actor")))
        .expect("actor credentials connect");
    let forged = Weights::new(FORGED_VERSION, "atoc", team.clone(), Vec::new());
    put(&m.rt, &rogue, &weights_key, atoc_proto::encode(&forged));
    put(&m.rt, &rogue, &weights_key, b"\x93garbage".to_vec());
    put(
        &m.rt,
        &rogue,
        &keys::learner_status(&run),
        b"\x93garbage".to_vec(),
    );
    let latest = atoc_proto::LatestBytes::default();
    *latest.lock().unwrap() = Some(atoc_proto::encode(&forged));
    let _q =
        m.rt.block_on(atoc_proto::serve_latest(&rogue, &weights_key, latest))
            .expect("declaring is not refused locally");

    let u0 = m.learner().updates;
    let seen0 = m.weights_versions.len();
    m.until(
        LONG,
        "training to go on and new weights to arrive after the forgeries",
        &logs,
        |m| m.learner().updates >= u0 + 20 && m.weights_versions.len() >= seen0 + 2,
    );
    assert!(
        m.weights_versions.iter().all(|&v| v != FORGED_VERSION),
        "forged weights reached a subscriber"
    );
    assert!(
        m.weights_garbage().is_empty(),
        "garbage on the weights key reached a subscriber: {:?}",
        m.weights_garbage()
    );
    assert!(
        m.status_garbage().is_empty(),
        "garbage on the status key reached a subscriber: {:?}",
        m.status_garbage()
    );
    assert_eq!(
        m.rejected(),
        0,
        "the monitor's put reached the learner: {:?}",
        m.learner().rejected
    );
    let answers = query_versions(&m, &weights_key);
    assert!(
        !answers.is_empty(),
        "the learner's weights queryable should answer"
    );
    // The monitor's last status may be a few ms older than what the queryable answered.
    let newest = answers
        .iter()
        .copied()
        .filter(|&v| v != FORGED_VERSION)
        .max()
        .unwrap_or(0);
    m.until(
        LONG,
        "a learner status as new as the queried weights",
        &logs,
        |m| m.learner().version >= newest,
    );
    assert!(
        answers
            .iter()
            .all(|&v| v != FORGED_VERSION && v <= m.learner().version),
        "a forged reply got through: {answers:?}"
    );
    // a0 reports once a second and may be ahead of the monitor's last learner status: freeze its
    // version, then wait for the learner to be seen at it. A forged version never comes.
    let in_use = m
        .last_actor
        .get("a0")
        .expect("a0's status through the router")
        .version_in_use;
    m.until(
        LONG,
        "a learner status as new as the version a0 runs",
        &logs,
        |m| m.learner().version >= in_use,
    );
    assert_ne!(in_use, FORGED_VERSION, "a0 runs the forged version");

    // Control: the same rogue session does reach the learner where actors may put, so the
    // silence above is the router's access control, not a dead session.
    put(
        &m.rt,
        &rogue,
        &keys::experience(&run, &team, "mallory"),
        b"\x93garbage".to_vec(),
    );
    m.until(
        LONG,
        "the actor-credential garbage on an experience key to be counted",
        &logs,
        |m| m.rejected() >= 1,
    );
}

/// A key (`token KEY` for a liveliness token) and its payload.
type Sample = (String, Vec<u8>);

/// Every (key, payload) a subscriber on `atoc/<run>/**` and a liveliness subscriber on
/// `atoc/<run>/alive/*` of `m`'s session receive, as they arrive.
#[derive(Clone, Default)]
struct Spy {
    seen: Arc<Mutex<Vec<Sample>>>,
}

impl Spy {
    /// Keeps the subscribers alive for as long as the returned guards live.
    fn start(m: &Watch, run: &str) -> (Spy, Subscriber<()>, Subscriber<()>) {
        let spy = Spy::default();
        let (a, b) = (spy.clone(), spy.clone());
        let data =
            m.rt.block_on(async {
                m.session
                    .declare_subscriber(format!("atoc/{run}/**"))
                    .callback(move |s| {
                        let key = s.key_expr().as_str().to_string();
                        a.seen
                            .lock()
                            .unwrap()
                            .push((key, s.payload().to_bytes().to_vec()));
                    })
                    .await
            })
            .unwrap();
        let tokens =
            m.rt.block_on(async {
                m.session
                    .liveliness()
                    .declare_subscriber(keys::alive_all(run))
                    .history(true)
                    .callback(move |s| {
                        let key = format!("token {}", s.key_expr().as_str());
                        b.seen.lock().unwrap().push((key, Vec::new()));
                    })
                    .await
            })
            .unwrap();
        (spy, data, tokens)
    }

    fn has(&self, key: &str, payload: &[u8]) -> bool {
        self.seen
            .lock()
            .unwrap()
            .iter()
            .any(|(k, p)| k == key && p == payload)
    }

    fn has_token(&self, key: &str) -> bool {
        let t = format!("token {key}");
        self.seen.lock().unwrap().iter().any(|(k, _)| *k == t)
    }

    /// Waits up to 30 s for `cond`; false if it never held.
    fn wait(&self, mut cond: impl FnMut(&Spy) -> bool) -> bool {
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(30) {
            if cond(self) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        false
    }
}

#[test]
fn per_actor_credentials_put_only_under_their_own_name() {
    let _g = serial();
    let site = Site::per_actor("deploy-own", Transport::Tcp, &["actor-0", "actor-1"]);
    let router = site.router();
    let learner = site.learner();
    // A real actor under its own user: the generated rules let it do all an actor does.
    let a0 = site.actor("actor-0");
    let mut m = site.monitor();
    let logs = [&router, &learner, &a0];
    m.until(
        LONG,
        "actor-0 training through the per-actor router",
        &logs,
        |m| {
            m.last_learner
                .as_ref()
                .is_some_and(|l| l.updates >= 10 && l.per_actor.contains_key("actor-0"))
                && m.last_actor.contains_key("actor-0")
                && !m.weights_seen.is_empty()
        },
    );
    let team = m.team();
    let run = site.run.clone();
    assert!(
        site.open(&m.rt, Some("actor"), Some(&site.password("actor-0")))
            .is_err(),
        "a per-actor site has no shared `actor` user"
    );

    let (spy, _data, _tokens) = Spy::start(&m, &run);
    let rogue = site
        .open(&m.rt, Some("actor-0"), Some(&site.password("actor-0")))
        .expect("actor-0's credentials connect");
    let forged = b"forged-by-actor-0".to_vec();
    for key in [
        keys::experience(&run, &team, "actor-1"),
        keys::dq(&run, &team, "actor-1"),
        keys::actor_status(&run, "actor-1"),
    ] {
        put(&m.rt, &rogue, &key, forged.clone());
    }
    // Wildcards cover actor-1's keys too; the router must not let them through either (if
    // this Zenoh refuses such a put locally, nothing is sent, which is as good).
    for key in [format!("atoc/{run}/exp/{team}/*"), format!("atoc/{run}/**")] {
        let _ =
            m.rt.block_on(async { rogue.put(key, forged.clone()).await });
    }
    let _forged_token =
        m.rt.block_on(async {
            rogue
                .liveliness()
                .declare_token(keys::alive(&run, "actor-1"))
                .await
        })
        .expect("declaring is not refused locally");
    // Control: the same session may put under its own name, and what it put before arrived
    // before this (one session, one link, in order).
    let own = keys::experience(&run, &team, "actor-0");
    put(&m.rt, &rogue, &own, b"own-by-actor-0".to_vec());
    assert!(
        spy.wait(|s| s.has(&own, b"own-by-actor-0")),
        "actor-0's put under its own name never arrived\n{}",
        router.log_tail()
    );
    std::thread::sleep(Duration::from_secs(1)); // token declarations travel on their own priority
    let leaked: Vec<String> = spy
        .seen
        .lock()
        .unwrap()
        .iter()
        .filter(|(k, p)| *p == forged || k.contains("actor-1"))
        .map(|(k, _)| k.clone())
        .collect();
    assert!(
        leaked.is_empty(),
        "actor-0's credentials spoke for actor-1: {leaked:?}"
    );

    // actor-1's own credentials do reach those keys: the silence above was the ACL.
    let a1 = site
        .open(&m.rt, Some("actor-1"), Some(&site.password("actor-1")))
        .expect("actor-1's credentials connect");
    let mine = keys::experience(&run, &team, "actor-1");
    put(&m.rt, &a1, &mine, b"own-by-actor-1".to_vec());
    let _token =
        m.rt.block_on(async {
            a1.liveliness()
                .declare_token(keys::alive(&run, "actor-1"))
                .await
        })
        .unwrap();
    let alive = keys::alive(&run, "actor-1");
    assert!(
        spy.wait(|s| s.has(&mine, b"own-by-actor-1") && s.has_token(&alive)),
        "actor-1's own put and token never arrived\n{}",
        router.log_tail()
    );
}

#[test]
fn passwords_never_reach_logs_or_errors() {
    let _g = serial();
    let site = Site::new("deploy-quiet", Transport::Tcp);
    let router = site.router();
    // Zenoh's debug logs include its whole config when a session opens: asked for here.
    let debug = [("RUST_LOG", "debug")];
    let args = ["actor", "--id", "a-quiet"];
    let mut actor = site.client_env(
        "a-quiet",
        "actor",
        &site.password_file("actor"),
        &args,
        &debug,
    );
    let mut m = site.monitor();
    m.until(
        LONG,
        "the actor's status through the router",
        &[&router, &actor],
        |m| m.last_actor.contains_key("a-quiet"),
    );
    actor.signal(atoc_tests::Signal::SIGINT);
    actor.wait(Duration::from_secs(60));

    let wrong = site.root().join("wrong.password");
    std::fs::write(&wrong, "wrong-password-for-the-log-test\n").unwrap();
    let args = ["actor", "--id", "a-wrong"];
    let mut refused = site.client_env("a-wrong", "actor", &wrong, &args, &debug);
    assert!(!refused.wait(Duration::from_secs(90)).success());

    for (p, secret) in [
        (&actor, site.password("actor")),
        (&refused, "wrong-password-for-the-log-test".to_string()),
    ] {
        let log = read(&p.log);
        assert!(
            log.contains("DEBUG") && log.contains("zenoh"),
            "{}: the test needs Zenoh's debug logs\n{}",
            p.name,
            p.log_tail()
        );
        assert!(
            !log.contains(&secret),
            "{}'s log shows its password",
            p.name
        );
    }
}
