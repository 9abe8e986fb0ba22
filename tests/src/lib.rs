//! Harness for the end-to-end tests: builds the `atoc` binary, starts learner and actor processes
//! with a small config on a free loopback port, and watches them through a Zenoh session of its own.
//! [`site`] lays out the deployment of deploy/README.md (a router with credentials and access
//! control) for the tests that run through a router; [`Watch`] serves both.

pub mod browser;
pub mod compose;
pub mod netns;
pub mod site;

pub use nix::sys::signal::Signal;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

use atoc_proto::{ActorStatus, LearnerStatus, MessageQueue, SessionOptions, Weights, keys};

/// Messages of each kind a [`Watch`] holds between polls.
const WATCH_QUEUE: usize = 1024;

/// How long a test waits for training to reach a stage before it fails.
pub const LONG: Duration = Duration::from_secs(240);

/// The e2e tests each start several processes; on 2 cores they run one at a time.
pub fn serial() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Path of the `atoc` binary, built (once per test process) in this test's own profile and target
/// dir; or `$ATOC_BIN` when set. The build names the whole workspace's bins and tests, as
/// `cargo test --workspace` does: `-p atoc-cli`, or bins alone, resolve other dependency features
/// (no dev-dependencies) and would compile burn and zenoh a second time.
pub fn atoc_bin() -> PathBuf {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        if let Some(bin) = std::env::var_os("ATOC_BIN") {
            let bin = PathBuf::from(bin);
            assert!(bin.is_file(), "ATOC_BIN = {} is not a file", bin.display());
            return bin;
        }
        let exe = std::env::current_exe().expect("test exe path");
        let profile_dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("target/<profile>/deps/<test>");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "-q", "--workspace", "--bins", "--tests"]);
        if profile_dir.file_name().is_some_and(|n| n == "release") {
            cmd.arg("--release");
        }
        let target_dir = profile_dir.parent().expect("target dir");
        cmd.env("CARGO_TARGET_DIR", target_dir);
        let st = cmd
            .status()
            .expect("running cargo build for the atoc binary");
        assert!(st.success(), "building the atoc binary failed");
        let bin = profile_dir.join("atoc");
        assert!(bin.is_file(), "{} missing after build", bin.display());
        bin
    })
    .clone()
}

/// The repository root (the tests' files check the repository's own deploy files).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the repository")
        .to_path_buf()
}

pub fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// The small runtime the tests' own Zenoh sessions run on.
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap()
}

pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A small navigation run that trains in seconds: 6 agents, tiny networks, short episodes.
pub fn small_config(run: &str, run_dir: &Path, extra: &str) -> String {
    format!(
        r#"run = "{run}"
run_dir = "{dir}"
method = "atoc"
seed = 3

[scenario]
scenario = "navigation"
n_agents = 6
n_landmarks = 6
episode_len = 20

[net]
thought_dim = 16
encoder_hidden = 32
policy_hidden = [32, 16]
critic_hidden = [32, 16]
attention_hidden = 8
lstm_hidden = 8

[actor]
envs = 2
comm_period = 5
chunk_steps = 10

[learner]
batch_rows = 48
replay_capacity = 2000
warmup_episodes = 2
publish_every_updates = 10
publish_every_s = 0.5
checkpoint_every_s = 2.0
metrics_every_s = 1.0
{extra}
"#,
        dir = run_dir.display()
    )
}

/// A started process that is killed when dropped (a failing test leaves nothing behind).
pub struct Proc {
    pub name: String,
    pub child: Child,
    pub log: PathBuf,
}

impl Proc {
    /// Starts `atoc <args>`, its output to `<log_dir>/<name>.log`.
    pub fn start(name: &str, args: &[&str], log_dir: &Path) -> Proc {
        let mut cmd = Command::new(atoc_bin());
        cmd.args(args);
        Proc::spawn(name, cmd, log_dir)
    }

    /// Starts `cmd` (an `atoc` command with whatever working directory and environment the
    /// caller gave it), its output to `<log_dir>/<name>.log`.
    pub fn spawn(name: &str, mut cmd: Command, log_dir: &Path) -> Proc {
        let log = log_dir.join(format!("{name}.log"));
        let out = std::fs::File::create(&log).unwrap();
        // The caller's RUST_LOG wins (a test may want debug logs); otherwise quiet Zenoh.
        if !cmd.get_envs().any(|(k, _)| k == "RUST_LOG") {
            cmd.env("RUST_LOG", "info,zenoh=warn");
        }
        let child = cmd
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        Proc {
            name: name.into(),
            child,
            log,
        }
    }

    pub fn signal(&self, sig: Signal) {
        // The process may have exited already; the tests check what happened next anyway.
        let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(self.child.id() as i32), sig);
    }

    /// Waits for exit; panics with the log tail if it takes longer than `limit`.
    pub fn wait(&mut self, limit: Duration) -> std::process::ExitStatus {
        let t = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                return st;
            }
            assert!(
                t.elapsed() < limit,
                "{} did not exit within {limit:?}\n{}",
                self.name,
                self.log_tail()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn log_tail(&self) -> String {
        let s = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = s.lines().collect();
        lines[lines.len().saturating_sub(30)..].join("\n")
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One run directory and its config file.
pub struct Run {
    pub name: String,
    pub dir: tempfile::TempDir,
    pub config: PathBuf,
    pub endpoint: String,
}

impl Run {
    pub fn new(name: &str, extra: &str) -> Run {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("config.toml");
        std::fs::write(&config, small_config(name, &dir.path().join("run"), extra)).unwrap();
        Run {
            name: name.into(),
            endpoint: format!("tcp/127.0.0.1:{}", free_port()),
            config,
            dir,
        }
    }

    pub fn run_dir(&self) -> PathBuf {
        self.dir.path().join("run")
    }

    pub fn learner(&self, extra: &[&str]) -> Proc {
        let c = self.config.to_str().unwrap();
        let mut args = vec!["learner", "--config", c, "--listen", &self.endpoint];
        args.extend_from_slice(extra);
        Proc::start("learner", &args, self.dir.path())
    }

    pub fn actor(&self, id: &str) -> Proc {
        let c = self.config.to_str().unwrap();
        Proc::start(
            id,
            &[
                "actor",
                "--config",
                c,
                "--id",
                id,
                "--connect",
                &self.endpoint,
            ],
            self.dir.path(),
        )
    }
}

/// The test's own view of the run over Zenoh: as a peer of a [`Run`] ([`Watch::new`]), or
/// through a router with the read-only `monitor` credentials ([`site::Site::monitor`]).
pub struct Watch {
    pub rt: tokio::runtime::Runtime,
    pub session: atoc_proto::zenoh::Session,
    learner: MessageQueue<LearnerStatus>,
    actors: MessageQueue<ActorStatus>,
    weights: MessageQueue<Weights>,
    pub last_learner: Option<LearnerStatus>,
    pub last_actor: std::collections::BTreeMap<String, ActorStatus>,
    /// The first and the latest weights seen.
    pub weights_seen: Vec<Weights>,
    /// The version of every weights message seen, in order.
    pub weights_versions: Vec<u64>,
}

impl Watch {
    /// Joins `run` as a Zenoh peer.
    pub fn new(run: &Run) -> Watch {
        let rt = runtime();
        let session = rt
            .block_on(atoc_proto::open_session(&SessionOptions::peer_connect(
                &run.endpoint,
            )))
            .unwrap();
        Watch::subscribe(rt, session, &run.name)
    }

    /// Watches run `run` through `session`, which runs on `rt`.
    pub fn subscribe(
        rt: tokio::runtime::Runtime,
        session: atoc_proto::zenoh::Session,
        run: &str,
    ) -> Watch {
        // Drop-oldest queues, deep enough that a test polling every few seconds misses nothing:
        // a blocking queue left undrained (while a test floods, or waits on a query) would stop
        // this session reading its links, and so the replies it waits for.
        fn queue<M: atoc_proto::Message + Send + 'static>(
            rt: &tokio::runtime::Runtime,
            session: &atoc_proto::zenoh::Session,
            key: String,
        ) -> MessageQueue<M> {
            rt.block_on(MessageQueue::subscribe_latest(session, &key, WATCH_QUEUE))
                .unwrap()
        }
        let learner = queue(&rt, &session, keys::learner_status(run));
        let actors = queue(&rt, &session, keys::actor_status_all(run));
        let weights = queue(&rt, &session, keys::weights_all(run));
        Watch {
            rt,
            session,
            learner,
            actors,
            weights,
            last_learner: None,
            last_actor: Default::default(),
            weights_seen: Vec::new(),
            weights_versions: Vec::new(),
        }
    }

    fn poll(&mut self) {
        if let Some(s) = self.learner.drain(WATCH_QUEUE).pop() {
            self.last_learner = Some(s.msg);
        }
        for a in self.actors.drain(WATCH_QUEUE) {
            self.last_actor.insert(a.msg.actor.clone(), a.msg);
        }
        for w in self.weights.drain(WATCH_QUEUE) {
            self.weights_versions.push(w.msg.version);
            // Keep the first and the latest only: enough to compare, little memory.
            if self.weights_seen.len() == 2 {
                self.weights_seen.pop();
            }
            self.weights_seen.push(w.msg);
        }
    }

    /// Polls until `cond` holds; panics with `what` and the learner log after `limit`.
    pub fn until(
        &mut self,
        limit: Duration,
        what: &str,
        logs: &[&Proc],
        cond: impl FnMut(&Watch) -> bool,
    ) {
        if self.wait_for(limit, cond) {
            return;
        }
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

    /// Polls until `cond` holds (true) or `limit` passes (false).
    pub fn wait_for(&mut self, limit: Duration, mut cond: impl FnMut(&Watch) -> bool) -> bool {
        let t = Instant::now();
        loop {
            self.poll();
            if cond(self) {
                return true;
            }
            if t.elapsed() > limit {
                return false;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn learner(&self) -> &LearnerStatus {
        self.last_learner.as_ref().expect("a learner status")
    }

    /// Messages the learner has rejected, as its last status counts them.
    pub fn rejected(&self) -> u64 {
        self.learner().rejected.values().sum()
    }

    /// The team of the first weights seen.
    pub fn team(&self) -> String {
        self.weights_seen
            .first()
            .map(|w| w.team.clone())
            .expect("weights seen")
    }

    /// What reached this watch on the weights keys and failed to decode, by reason.
    pub fn weights_garbage(&self) -> std::collections::BTreeMap<String, u64> {
        self.weights.rejected()
    }

    /// What reached this watch on the learner status key and failed to decode, by reason.
    pub fn status_garbage(&self) -> std::collections::BTreeMap<String, u64> {
        self.learner.rejected()
    }

    /// Puts raw bytes on a key as a misbehaving client would.
    pub fn put_raw(&self, key: &str, bytes: Vec<u8>) {
        self.rt
            .block_on(async { self.session.put(key, bytes).await.unwrap() });
    }
}

/// Reads `<run>/metrics.jsonl` as JSON values.
pub fn metrics(run_dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run_dir.join("metrics.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}
