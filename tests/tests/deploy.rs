//! Deployment across machines: the learner and actors as Zenoh clients of `atoc router` running
//! the repository's router configs (user/password + access control, TCP and TLS), and the files
//! of the compose demo (docker-compose.yml, deploy/).
//!
//! Each router test lays out a site in a temp dir the way the compose containers see /atoc:
//! `deploy/zenoh/*.json5` copied from the repository (only the router's listen port changed to a
//! free loopback one) and `deploy/secrets/` made by `deploy/make-credentials.sh`. The router and
//! the clients run with that directory as their working directory, so the relative paths in the
//! configs resolve exactly as they do in the containers.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use atoc_proto::zenoh::Session;
use atoc_proto::{ActorStatus, LearnerStatus, MessageQueue, Mode, SessionOptions, Weights, keys};
use atoc_tests::{Proc, atoc_bin, free_port, serial, small_config};
use serde_yaml::Value;

const LONG: Duration = Duration::from_secs(240);
/// A version no learner of these tests reaches: marks weights forged with an actor's credentials.
const FORGED_VERSION: u64 = 999_999_999;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the repository")
        .to_path_buf()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

// ---------------------------------------------------------------------------------------------
// A router site on loopback
// ---------------------------------------------------------------------------------------------

/// Which router config a site runs.
#[derive(Clone, Copy, PartialEq)]
enum Transport {
    Tcp,
    Tls,
}

impl Transport {
    fn dir(self) -> &'static str {
        match self {
            Transport::Tcp => "deploy/zenoh",
            Transport::Tls => "deploy/zenoh/tls",
        }
    }
}

struct Site {
    tmp: tempfile::TempDir,
    transport: Transport,
    port: u16,
    run: String,
}

impl Site {
    fn new(run: &str, transport: Transport) -> Site {
        let tmp = tempfile::tempdir().unwrap();
        let site = Site {
            tmp,
            transport,
            port: free_port(),
            run: run.into(),
        };
        let root = site.root();
        std::fs::create_dir_all(root.join("deploy/zenoh/tls")).unwrap();
        for f in ["client.json5", "tls/client.json5"] {
            std::fs::copy(
                repo().join("deploy/zenoh").join(f),
                root.join("deploy/zenoh").join(f),
            )
            .unwrap();
        }
        // The repository's router config, byte for byte, except the listen port.
        for (dir, scheme) in [("deploy/zenoh", "tcp"), ("deploy/zenoh/tls", "tls")] {
            let text = read(&repo().join(dir).join("router.json5"));
            let listen = format!("\"{scheme}/0.0.0.0:7447\"");
            assert_eq!(
                text.matches(&listen).count(),
                1,
                "{dir}/router.json5 should listen on {listen} once"
            );
            let local = text.replace(&listen, &format!("\"{scheme}/127.0.0.1:{}\"", site.port));
            std::fs::write(root.join(dir).join("router.json5"), local).unwrap();
        }
        run_script(
            &repo().join("deploy/make-credentials.sh"),
            &[root.join("deploy/secrets").to_str().unwrap()],
        );
        if transport == Transport::Tls {
            let tls = root.join("deploy/secrets/tls");
            run_script(
                &repo().join("deploy/zenoh/tls/make-certs.sh"),
                &["--dir", tls.to_str().unwrap()],
            );
        }
        std::fs::write(
            root.join("config.toml"),
            small_config(run, &root.join("run"), ""),
        )
        .unwrap();
        site
    }

    fn root(&self) -> &Path {
        self.tmp.path()
    }

    fn endpoint(&self) -> String {
        match self.transport {
            Transport::Tcp => format!("tcp/127.0.0.1:{}", self.port),
            // The name the demo certificate carries and the client config verifies.
            Transport::Tls => format!("tls/localhost:{}", self.port),
        }
    }

    fn password_file(&self, role: &str) -> PathBuf {
        self.root()
            .join("deploy/secrets")
            .join(format!("{role}.password"))
    }

    fn password(&self, role: &str) -> String {
        read(&self.password_file(role)).trim().to_string()
    }

    /// Starts `atoc router` on the site's router config and waits until it accepts connections.
    fn router(&self) -> Proc {
        let cfg = format!("{}/router.json5", self.transport.dir());
        let mut router = spawn("router", self.root(), &["router", "--config", &cfg], &[]);
        let t = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", self.port)).is_err() {
            if let Some(st) = router.child.try_wait().unwrap() {
                panic!(
                    "the router exited ({st}) before listening\n{}",
                    router.log_tail()
                );
            }
            assert!(
                t.elapsed() < Duration::from_secs(60),
                "the router did not listen within 60 s\n{}",
                router.log_tail()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        router
    }

    /// An `atoc learner|actor` process as the compose services run it: client mode, the repo's
    /// client config, credentials from the environment and a password file.
    fn client(&self, name: &str, user: &str, password_file: &Path, args: &[&str]) -> Proc {
        let zcfg = format!("{}/client.json5", self.transport.dir());
        let endpoint = self.endpoint();
        let mut all: Vec<&str> = args.to_vec();
        all.extend([
            "--config",
            "config.toml",
            "--mode",
            "client",
            "--zenoh-config",
            &zcfg,
            "--connect",
            &endpoint,
        ]);
        let pw = password_file.to_str().unwrap();
        spawn(
            name,
            self.root(),
            &all,
            &[("ATOC_ZENOH_USER", user), ("ATOC_ZENOH_PASSWORD_FILE", pw)],
        )
    }

    fn learner(&self) -> Proc {
        self.client(
            "learner",
            "learner",
            &self.password_file("learner"),
            &["learner"],
        )
    }

    fn actor(&self, id: &str) -> Proc {
        self.client(
            id,
            "actor",
            &self.password_file("actor"),
            &["actor", "--id", id],
        )
    }

    /// Session options of an in-process client with these credentials.
    fn options(&self, user: Option<&str>, password: Option<&str>) -> SessionOptions {
        SessionOptions {
            mode: Mode::Client,
            connect: vec![self.endpoint()],
            user: user.map(Into::into),
            password: password.map(Into::into),
            ..SessionOptions::default()
        }
    }

    /// Opens an in-process client session (the test's own working directory is not the site's,
    /// so the TLS CA is given by absolute path).
    fn open(
        &self,
        rt: &tokio::runtime::Runtime,
        user: Option<&str>,
        password: Option<&str>,
    ) -> Result<Session, String> {
        let mut config = self
            .options(user, password)
            .to_config()
            .map_err(|e| e.to_string())?;
        if self.transport == Transport::Tls {
            let ca = self.root().join("deploy/secrets/tls/ca.crt");
            config
                .insert_json5(
                    "transport/link/tls/root_ca_certificate",
                    &format!("{:?}", ca.to_str().unwrap()),
                )
                .unwrap();
        }
        rt.block_on(async { atoc_proto::zenoh::open(config).await })
            .map_err(|e| e.to_string())
    }
}

fn run_script(script: &Path, args: &[&str]) {
    let out = Command::new("bash")
        .arg(script)
        .args(args)
        .output()
        .expect("running bash");
    assert!(
        out.status.success(),
        "{} {args:?} failed: {}\n{}",
        script.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Like `Proc::start`, in `cwd` and with `env` (and none of the caller's Zenoh credentials).
fn spawn(name: &str, cwd: &Path, args: &[&str], env: &[(&str, &str)]) -> Proc {
    let log = cwd.join(format!("{name}.log"));
    let out = File::create(&log).unwrap();
    let mut cmd = Command::new(atoc_bin());
    cmd.args(args)
        .current_dir(cwd)
        .env("RUST_LOG", "info,zenoh=warn")
        .env_remove("ATOC_ZENOH_USER")
        .env_remove("ATOC_ZENOH_PASSWORD")
        .env_remove("ATOC_ZENOH_PASSWORD_FILE")
        .stdin(Stdio::null())
        .stdout(out.try_clone().unwrap())
        .stderr(out);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let child = cmd
        .spawn()
        .unwrap_or_else(|e| panic!("starting {name}: {e}"));
    Proc {
        name: name.into(),
        child,
        log,
    }
}

/// The test's view of a run through the router, with the read-only `monitor` credentials.
struct Monitor {
    rt: tokio::runtime::Runtime,
    session: Session,
    learner: MessageQueue<LearnerStatus>,
    actors: MessageQueue<ActorStatus>,
    weights: MessageQueue<Weights>,
    last_learner: Option<LearnerStatus>,
    last_actor: BTreeMap<String, ActorStatus>,
    /// Every weights message seen: (version, team).
    weights_seen: Vec<(u64, String)>,
}

impl Monitor {
    fn new(site: &Site) -> Monitor {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let session = site
            .open(&rt, Some("monitor"), Some(&site.password("monitor")))
            .expect("the monitor connects");
        let run = &site.run;
        let learner = rt
            .block_on(MessageQueue::subscribe(
                &session,
                &keys::learner_status(run),
                256,
            ))
            .unwrap();
        let actors = rt
            .block_on(MessageQueue::subscribe(
                &session,
                &keys::actor_status_all(run),
                256,
            ))
            .unwrap();
        let weights = rt
            .block_on(MessageQueue::subscribe(
                &session,
                &keys::weights_all(run),
                64,
            ))
            .unwrap();
        Monitor {
            rt,
            session,
            learner,
            actors,
            weights,
            last_learner: None,
            last_actor: BTreeMap::new(),
            weights_seen: Vec::new(),
        }
    }

    fn poll(&mut self) {
        if let Some(s) = self.learner.drain(256).pop() {
            self.last_learner = Some(s.msg);
        }
        for a in self.actors.drain(256) {
            self.last_actor.insert(a.msg.actor.clone(), a.msg);
        }
        for w in self.weights.drain(64) {
            self.weights_seen.push((w.msg.version, w.msg.team));
        }
    }

    fn until(
        &mut self,
        limit: Duration,
        what: &str,
        logs: &[&Proc],
        mut cond: impl FnMut(&Monitor) -> bool,
    ) {
        let t = Instant::now();
        loop {
            self.poll();
            if cond(self) {
                return;
            }
            if t.elapsed() > limit {
                let tails: Vec<String> = logs
                    .iter()
                    .map(|p| format!("--- {} ---\n{}", p.name, p.log_tail()))
                    .collect();
                panic!(
                    "timed out after {limit:?} waiting for: {what}\nlast learner status: {:?}\n{}",
                    self.last_learner,
                    tails.join("\n")
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn learner(&self) -> &LearnerStatus {
        self.last_learner.as_ref().expect("a learner status")
    }

    fn rejected(&self) -> u64 {
        self.learner().rejected.values().sum()
    }

    fn team(&self) -> String {
        self.weights_seen
            .first()
            .map(|(_, t)| t.clone())
            .expect("weights seen")
    }
}

fn put(rt: &tokio::runtime::Runtime, session: &Session, key: &str, bytes: Vec<u8>) {
    // A put the router drops still succeeds here: Zenoh gives the sender no feedback.
    rt.block_on(async { session.put(key, bytes).await.unwrap() });
}

/// Versions of every reply to a `get` on `key`.
fn query_versions(m: &Monitor, key: &str) -> Vec<u64> {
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

// ---------------------------------------------------------------------------------------------
// Through a real router
// ---------------------------------------------------------------------------------------------

#[test]
fn learner_and_two_actors_train_through_the_router() {
    let _g = serial();
    let site = Site::new("deploy-train", Transport::Tcp);
    let router = site.router();
    let learner = site.learner();
    let a0 = site.actor("a0");
    let a1 = site.actor("a1");
    let mut m = Monitor::new(&site);
    let logs = [&router, &learner, &a0, &a1];
    m.until(
        LONG,
        "experience from both actors through the router, weights back to both",
        &logs,
        |m| {
            let (Some(l), Some(s0), Some(s1)) = (
                &m.last_learner,
                m.last_actor.get("a0"),
                m.last_actor.get("a1"),
            ) else {
                return false;
            };
            l.updates >= 40
                && l.version >= 3
                && ["a0", "a1"]
                    .iter()
                    .all(|a| l.per_actor.get(*a).is_some_and(|c| c.batches >= 3))
                && s0.version_in_use >= 2
                && s1.version_in_use >= 2
                && !m.weights_seen.is_empty()
        },
    );
    let l = m.learner();
    assert!(
        l.rejected.values().all(|&n| n == 0),
        "nothing should be rejected: {:?}",
        l.rejected
    );
    assert_eq!(l.seq_gaps, 0, "sequence gaps through the router: {l:?}");
    // The status query (a queryable on the learner) answers through the router too.
    let status: Option<LearnerStatus> =
        m.rt.block_on(atoc_proto::fetch_latest(
            &m.session,
            &keys::learner_status(&site.run),
            Duration::from_secs(5),
        ))
        .unwrap();
    assert!(
        status.is_some_and(|s| s.updates >= 40),
        "the learner status query got no answer through the router"
    );
}

#[test]
fn wrong_or_missing_credentials_cannot_connect() {
    let _g = serial();
    let site = Site::new("deploy-auth", Transport::Tcp);
    let router = site.router();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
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
    let mut m = Monitor::new(&site);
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
    let seen0 = m.weights_seen.len();
    m.until(
        LONG,
        "training to go on and new weights to arrive after the forgeries",
        &logs,
        |m| m.learner().updates >= u0 + 20 && m.weights_seen.len() >= seen0 + 2,
    );
    assert!(
        m.weights_seen.iter().all(|(v, _)| *v != FORGED_VERSION),
        "forged weights reached a subscriber"
    );
    assert!(
        m.weights.rejected().is_empty(),
        "garbage on the weights key reached a subscriber: {:?}",
        m.weights.rejected()
    );
    assert!(
        m.learner.rejected().is_empty(),
        "garbage on the status key reached a subscriber: {:?}",
        m.learner.rejected()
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

#[test]
fn learner_and_actor_train_through_the_tls_router() {
    if Command::new("openssl").arg("version").output().is_err() {
        eprintln!("skipped: openssl (needed by deploy/zenoh/tls/make-certs.sh) is not installed");
        return;
    }
    let _g = serial();
    let site = Site::new("deploy-tls", Transport::Tls);
    let router = site.router();
    let learner = site.learner();
    let a0 = site.actor("a0");
    let mut m = Monitor::new(&site);
    m.until(LONG, "training over TLS", &[&router, &learner, &a0], |m| {
        m.last_learner.as_ref().is_some_and(|l| {
            l.updates >= 10 && l.per_actor.get("a0").is_some_and(|c| c.batches >= 2)
        }) && m
            .last_actor
            .get("a0")
            .is_some_and(|s| s.version_in_use >= 1)
    });
    // A client that does not trust the demo CA cannot connect.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let plain = site
        .options(Some("monitor"), Some(&site.password("monitor")))
        .to_config()
        .unwrap();
    assert!(
        rt.block_on(async { atoc_proto::zenoh::open(plain).await })
            .is_err(),
        "a client without the CA must not connect"
    );
}

// ---------------------------------------------------------------------------------------------
// The files of the compose demo
// ---------------------------------------------------------------------------------------------

fn zenoh_config(path: &Path) -> atoc_proto::zenoh::Config {
    atoc_proto::zenoh::Config::from_file(path)
        .unwrap_or_else(|e| panic!("{} is not a Zenoh config: {e}", path.display()))
}

fn json(config: &atoc_proto::zenoh::Config, key: &str) -> serde_json::Value {
    let s = config
        .get_json(key)
        .unwrap_or_else(|e| panic!("{key}: {e}"));
    serde_json::from_str(&s).unwrap()
}

fn atoc(args: &[&str]) -> std::process::Output {
    let out = Command::new(atoc_bin())
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "atoc {args:?} failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn router_and_client_configs_parse_and_agree() {
    let r = repo();
    let tcp = r.join("deploy/zenoh/router.json5");
    let tls = r.join("deploy/zenoh/tls/router.json5");
    for f in [&tcp, &tls] {
        atoc(&["router", "--check", "--config", f.to_str().unwrap()]);
        let c = zenoh_config(f);
        assert_eq!(json(&c, "mode"), "router", "{}", f.display());
        assert_eq!(
            json(&c, "scouting/multicast/enabled"),
            false,
            "{}: multicast scouting must be off",
            f.display()
        );
        assert_eq!(json(&c, "access_control/enabled"), true);
        assert_eq!(json(&c, "access_control/default_permission"), "deny");
    }
    let (a, b) = (zenoh_config(&tcp), zenoh_config(&tls));
    for key in ["access_control", "transport/auth"] {
        assert_eq!(
            json(&a, key),
            json(&b, key),
            "{key} differs between the TCP and TLS router configs"
        );
    }
    // The ACL names exactly the roles deploy/make-credentials.sh makes, and the demo files agree.
    let users: Vec<String> = json(&a, "access_control/subjects")
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|s| {
            s["usernames"]
                .as_array()
                .unwrap()
                .iter()
                .map(|u| u.as_str().unwrap().to_string())
        })
        .collect();
    assert_eq!(users, ["learner", "actor", "monitor"]);
    let demo = r.join("deploy/demo-credentials");
    let dict = read(&demo.join("users.txt"));
    for u in &users {
        let pw = read(&demo.join(format!("{u}.password")));
        assert!(
            dict.lines().any(|l| l == format!("{u}:{}", pw.trim())),
            "demo users.txt lacks {u}'s password"
        );
        assert!(
            pw.contains("DEMO-ONLY"),
            "demo passwords must say what they are"
        );
    }
    for f in ["deploy/zenoh/client.json5", "deploy/zenoh/tls/client.json5"] {
        let c = zenoh_config(&r.join(f));
        assert_eq!(json(&c, "mode"), "client", "{f}");
        assert_eq!(
            json(&c, "scouting/multicast/enabled"),
            false,
            "{f}: multicast scouting must be off"
        );
        let eps = json(&c, "connect/endpoints");
        assert!(
            eps.as_array().is_some_and(|e| !e.is_empty()),
            "{f}: connect endpoints must be explicit"
        );
        assert!(
            json(&c, "transport/auth/usrpwd/password").is_null(),
            "{f}: no credentials in config files"
        );
    }
}

/// The compose file with YAML merge keys (`<<: *atoc`) applied.
fn compose(path: &Path) -> Value {
    let mut v: Value = serde_yaml::from_str(&read(path))
        .unwrap_or_else(|e| panic!("{} does not parse: {e}", path.display()));
    v.apply_merge().unwrap();
    v
}

fn strings(v: &Value) -> Vec<String> {
    v.as_sequence()
        .map(|s| {
            s.iter()
                .map(|x| x.as_str().expect("a string").to_string())
                .collect()
        })
        .unwrap_or_default()
}

/// What a service sees at container path `p`: the host file of the longest bind mount or secret
/// that covers it.
fn host_path(file_dir: &Path, svc: &Value, top: &Value, p: &str) -> Option<PathBuf> {
    let mut best: Option<(usize, PathBuf)> = None;
    for m in strings(&svc["volumes"]) {
        let parts: Vec<&str> = m.split(':').collect();
        let (src, dst) = (parts[0], parts[1]);
        if src.starts_with('.')
            && (p == dst || p.starts_with(&format!("{dst}/")))
            && best.as_ref().is_none_or(|b| dst.len() > b.0)
        {
            let rest = p[dst.len()..].trim_start_matches('/');
            let host = file_dir.join(src);
            best = Some((
                dst.len(),
                if rest.is_empty() {
                    host
                } else {
                    host.join(rest)
                },
            ));
        }
    }
    for s in svc["secrets"].as_sequence().into_iter().flatten() {
        let (name, target) = match s {
            Value::String(n) => (n.clone(), format!("/run/secrets/{n}")),
            m => (
                m["source"].as_str().unwrap().to_string(),
                m["target"].as_str().unwrap().to_string(),
            ),
        };
        if target == p {
            let file = top["secrets"][name.as_str()]["file"]
                .as_str()
                .unwrap_or_else(|| panic!("secret {name} is not declared"));
            let file = file.replace("${ATOC_SECRETS:-./deploy/secrets}", "./deploy/secrets");
            return Some(repo().join(file));
        }
    }
    best.map(|b| b.1)
}

fn container_path(svc: &Value, p: &str) -> String {
    if p.starts_with('/') {
        return p.into();
    }
    // The atoc image's WORKDIR, or the service's working_dir.
    format!("{}/{p}", svc["working_dir"].as_str().unwrap_or("/atoc"))
}

fn flag<'a>(cmd: &'a [String], name: &str) -> Option<&'a str> {
    cmd.iter()
        .position(|a| a == name)
        .map(|i| cmd[i + 1].as_str())
}

/// Every atoc service of `file`: its command is a valid invocation with the files it names
/// present and valid; returns the services it checked.
fn check_atoc_services(file: &Path, top: &Value, tls: bool) -> Vec<String> {
    let dir = repo();
    let mut checked = Vec::new();
    for (name, svc) in top["services"].as_mapping().unwrap() {
        let name = name.as_str().unwrap();
        if name == "router" {
            continue;
        }
        let cmd = strings(&svc["command"]);
        assert!(
            ["learner", "actor"].contains(&cmd[0].as_str()),
            "{name}: unexpected command {cmd:?}"
        );
        assert_eq!(
            flag(&cmd, "--mode"),
            Some("client"),
            "{name}: must run as a Zenoh client"
        );
        assert!(
            !cmd.iter().any(|a| a == "--multicast"),
            "{name}: multicast scouting must stay off"
        );
        let mut host_cmd = cmd.clone();
        for f in ["--config", "--zenoh-config"] {
            let p = flag(&cmd, f)
                .unwrap_or_else(|| panic!("{name}: {f} missing in {}", file.display()));
            let host = host_path(&dir, svc, top, &container_path(svc, p))
                .or_else(|| svc.get("volumes").is_none().then(|| dir.join(p)))
                .unwrap_or_else(|| panic!("{name}: {p} is not mounted"));
            assert!(
                host.is_file(),
                "{name}: {} (for {p}) does not exist",
                host.display()
            );
            let i = cmd.iter().position(|a| a == f).unwrap();
            host_cmd[i + 1] = host.to_str().unwrap().into();
        }
        let zc = zenoh_config(Path::new(flag(&host_cmd, "--zenoh-config").unwrap()));
        let eps = json(&zc, "connect/endpoints");
        let scheme = if tls { "tls" } else { "tcp" };
        assert_eq!(
            eps,
            serde_json::json!([format!("{scheme}/router:7447")]),
            "{name}: connects to the router service"
        );
        if tls {
            let ca = json(&zc, "transport/link/tls/root_ca_certificate");
            let target = container_path(svc, ca.as_str().unwrap());
            let mounted = svc["secrets"]
                .as_sequence()
                .into_iter()
                .flatten()
                .any(|s| s["target"].as_str() == Some(target.as_str()));
            assert!(mounted, "{name}: the CA {target} is not mounted");
        }
        atoc(&[
            "print-config",
            "--config",
            flag(&host_cmd, "--config").unwrap(),
        ]);
        let mut help = host_cmd.clone();
        help.push("--help".into());
        let args: Vec<&str> = help.iter().map(String::as_str).collect();
        atoc(&args);
        checked.push(name.to_string());
    }
    checked
}

#[test]
fn compose_file_services_are_valid_and_safe() {
    let r = repo();
    let top = compose(&r.join("docker-compose.yml"));
    let services = top["services"].as_mapping().expect("services");
    let names: Vec<&str> = services.keys().map(|k| k.as_str().unwrap()).collect();
    assert_eq!(names, ["router", "learner", "actor"]);

    // The router: the official image at the zenoh version atoc builds against, our config.
    let cargo = read(&r.join("Cargo.toml"));
    let zenoh_line = cargo
        .lines()
        .find(|l| l.starts_with("zenoh = "))
        .expect("zenoh in Cargo.toml");
    let version = zenoh_line
        .split("version = \"=")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .expect("pinned zenoh version");
    let router = &top["services"]["router"];
    assert_eq!(
        router["image"].as_str(),
        Some(format!("eclipse/zenoh:{version}").as_str())
    );
    let rcmd = strings(&router["command"]);
    assert_eq!(rcmd[0], "-c", "zenohd takes its config with -c");
    let rcfg = host_path(&r, router, &top, &rcmd[1]).expect("router config mounted");
    atoc(&["router", "--check", "--config", rcfg.to_str().unwrap()]);
    let zc = zenoh_config(&rcfg);
    let dict = container_path(
        router,
        json(&zc, "transport/auth/usrpwd/dictionary_file")
            .as_str()
            .unwrap(),
    );
    let dict_host = host_path(&r, router, &top, &dict)
        .unwrap_or_else(|| panic!("the router's {dict} is not mounted"));
    assert!(
        dict_host.ends_with("deploy/secrets/users.txt"),
        "users dictionary from {}",
        dict_host.display()
    );
    let listen = json(&zc, "listen/endpoints");
    assert_eq!(listen, serde_json::json!(["tcp/0.0.0.0:7447"]));
    assert_eq!(strings(&router["ports"]), ["7447:7447"]);

    assert_eq!(
        check_atoc_services(&r.join("docker-compose.yml"), &top, false),
        ["learner", "actor"]
    );

    // Credentials come from secrets through the environment; nothing secret is in the file.
    let acl = json(&zc, "access_control/subjects").to_string();
    for (svc, user) in [("learner", "learner"), ("actor", "actor")] {
        let s = &top["services"][svc];
        let env = &s["environment"];
        assert_eq!(env["ATOC_ZENOH_USER"].as_str(), Some(user), "{svc}");
        assert!(
            acl.contains(&format!("\"{user}\"")),
            "{user} is not an ACL subject"
        );
        assert!(
            env.get("ATOC_ZENOH_PASSWORD").is_none(),
            "{svc}: no passwords in the compose file"
        );
        let pw = env["ATOC_ZENOH_PASSWORD_FILE"]
            .as_str()
            .expect("password file");
        let secret = pw.strip_prefix("/run/secrets/").expect("a compose secret");
        assert!(
            strings(&s["secrets"]).iter().any(|x| x == secret),
            "{svc}: secret {secret} not given to the service"
        );
        let file = top["secrets"][secret]["file"].as_str().unwrap();
        assert!(
            file.starts_with("${ATOC_SECRETS:-./deploy/secrets}/"),
            "{svc}: secret {file} outside deploy/secrets"
        );
        assert!(
            s["restart"].as_str().is_some(),
            "{svc}: needs a restart policy"
        );
        assert!(
            s.get("container_name").is_none(),
            "{svc}: container_name prevents scaling"
        );
    }
    let learner = &top["services"]["learner"];
    assert!(
        strings(&learner["volumes"])
            .iter()
            .any(|v| v == "runs:/atoc/runs"),
        "learner: run directory volume"
    );
    assert!(
        top["volumes"].get("runs").is_some(),
        "the runs volume is declared"
    );
    let run_toml = read(&r.join("deploy/compose-run.toml"));
    let auto = learner["environment"]["ATOC_AUTO_RESUME"].as_str().unwrap();
    assert!(
        run_toml.contains(&format!("run_dir = \"{auto}\"")),
        "ATOC_AUTO_RESUME={auto} must be the run's run_dir"
    );
    let actor = &top["services"]["actor"];
    assert!(
        actor["deploy"]["replicas"].as_u64().is_some_and(|n| n >= 2),
        "actor: deploy.replicas"
    );
    assert!(
        actor.get("ports").is_none(),
        "actor: published ports would prevent --scale"
    );
    assert!(
        flag(&strings(&actor["command"]), "--id").is_none(),
        "replicas name themselves (docker-entrypoint.sh)"
    );

    // The TLS override: router on TLS with its certificate mounted, clients trusting the CA.
    let tls = compose(&r.join("deploy/docker-compose.tls.yml"));
    let trouter = &tls["services"]["router"];
    let tcfg_path = strings(&trouter["command"])[1].clone();
    let tcfg = host_path(&r, router, &top, &tcfg_path)
        .expect("TLS router config mounted by the base file");
    atoc(&["router", "--check", "--config", tcfg.to_str().unwrap()]);
    let tz = zenoh_config(&tcfg);
    for key in [
        "transport/link/tls/listen_certificate",
        "transport/link/tls/listen_private_key",
    ] {
        let p = container_path(router, json(&tz, key).as_str().unwrap());
        let host = host_path(&r, trouter, &tls, &p)
            .unwrap_or_else(|| panic!("TLS router: {p} not mounted"));
        assert!(
            host.starts_with(r.join("deploy/secrets/tls")),
            "{key} from {}",
            host.display()
        );
    }
    // Services of the override inherit the base file's volumes.
    let mut tls_merged = tls.clone();
    for svc in ["learner", "actor"] {
        tls_merged["services"][svc]["volumes"] = top["services"][svc]["volumes"].clone();
    }
    assert_eq!(
        check_atoc_services(&r.join("deploy/docker-compose.tls.yml"), &tls_merged, true),
        ["learner", "actor"]
    );
}

#[test]
fn dockerfile_builds_in_rust_and_runs_slim_as_non_root() {
    let r = repo();
    let d = read(&r.join("deploy/Dockerfile"));
    let froms: Vec<&str> = d.lines().filter(|l| l.starts_with("FROM ")).collect();
    assert_eq!(froms.len(), 2, "multi-stage: {froms:?}");
    assert!(
        froms[0].starts_with("FROM rust:1.95-") && froms[0].ends_with(" AS build"),
        "{}",
        froms[0]
    );
    assert!(
        froms[1].starts_with("FROM debian:") && froms[1].ends_with("-slim"),
        "{}",
        froms[1]
    );
    let user = d
        .lines()
        .rfind(|l| l.starts_with("USER "))
        .expect("a USER line");
    assert!(!user.contains("root") && user != "USER 0", "runs as {user}");
    assert!(d.contains("ENTRYPOINT [\"atoc-entrypoint\"]"));
    for l in d
        .lines()
        .filter(|l| l.starts_with("COPY ") && !l.contains("--from"))
    {
        let src = l.split_whitespace().nth(1).unwrap();
        assert!(src == "." || r.join(src).exists(), "{l}: {src} missing");
    }
    let ignore = read(&r.join("deploy/Dockerfile.dockerignore"));
    for p in ["deploy/secrets", "deploy/demo-credentials", "target"] {
        assert!(
            ignore.lines().any(|l| l == p),
            "the build context must exclude {p}"
        );
    }
}

#[test]
fn entrypoint_names_actor_replicas_and_resumes_a_learner() {
    let tmp = tempfile::tempdir().unwrap();
    // A stand-in `atoc` that prints the arguments the entrypoint gives it.
    let bin = tmp.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    std::fs::write(bin.join("atoc"), "#!/bin/sh\nprintf '%s\\n' \"$@\"\n").unwrap();
    Command::new("chmod")
        .arg("+x")
        .arg(bin.join("atoc"))
        .status()
        .unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let entry = |args: &[&str], env: &[(&str, &str)]| -> Vec<String> {
        let mut c = Command::new("sh");
        c.arg(repo().join("deploy/docker-entrypoint.sh"))
            .args(args)
            .env("PATH", &path)
            .env_remove("ATOC_ACTOR_ID")
            .env_remove("ATOC_AUTO_RESUME");
        for (k, v) in env {
            c.env(k, v);
        }
        let out = c.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(String::from)
            .collect()
    };
    assert_eq!(
        entry(
            &["actor", "--config", "c.toml"],
            &[("HOSTNAME", "3f2a9c01b7de")]
        ),
        ["actor", "--id", "actor-3f2a9c01b7de", "--config", "c.toml"]
    );
    assert_eq!(
        entry(&["actor", "--id", "mine"], &[("HOSTNAME", "x")]),
        ["actor", "--id", "mine"]
    );
    assert_eq!(
        entry(
            &["actor"],
            &[("HOSTNAME", "h.example.org"), ("ATOC_ACTOR_ID", "gpu 1")]
        ),
        ["actor", "--id", "gpu-1"]
    );
    assert_eq!(
        entry(&["actor"], &[("HOSTNAME", "node.example.org")]),
        ["actor", "--id", "actor-node-example-org"]
    );
    let run = tmp.path().join("run");
    let auto = run.to_str().unwrap();
    assert_eq!(
        entry(
            &["learner", "--config", "c.toml"],
            &[("ATOC_AUTO_RESUME", auto)]
        ),
        ["learner", "--config", "c.toml"]
    );
    std::fs::create_dir_all(run.join("checkpoints/000100")).unwrap();
    std::fs::write(run.join("checkpoints/000100/state.json"), "{}").unwrap();
    assert_eq!(
        entry(
            &["learner", "--config", "c.toml"],
            &[("ATOC_AUTO_RESUME", auto)]
        ),
        ["learner", "--config", "c.toml", "--resume"]
    );
    assert_eq!(
        entry(&["learner", "--resume"], &[("ATOC_AUTO_RESUME", auto)]),
        ["learner", "--resume"]
    );
    assert_eq!(
        entry(&["router", "--config", "r.json5"], &[]),
        ["router", "--config", "r.json5"]
    );
}
