//! The compose demo as a user runs it: `docker compose` (or the v1 `docker-compose`) on the
//! repository's docker-compose.yml, with the images deploy/build-images.sh builds without an image
//! registry (the router is the real `zenohd` 1.10.2), fresh credentials from
//! deploy/make-credentials.sh, and the test's own `monitor` session from the host through the
//! router's port published on 127.0.0.1.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use atoc_proto::{Mode, SecretString, SessionOptions};

use crate::{Watch, atoc_bin, free_port, read, repo, runtime};

/// The router image deploy/build-images.sh builds (`ATOC_ROUTER_IMAGE` for compose).
pub const ROUTER_IMAGE: &str = "atoc-zenohd:1.10.2";

/// The compose command that answers here: `docker compose` (v2), else `docker-compose` (v1).
fn tool() -> Option<Vec<&'static str>> {
    let answers = |cmd: &[&str]| {
        Command::new(cmd[0])
            .args(&cmd[1..])
            .arg("version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    [vec!["docker", "compose"], vec!["docker-compose"]]
        .into_iter()
        .find(|c| answers(c))
}

/// Why the compose tests cannot run on this machine (no engine answers, no compose tool), or
/// `None` when they can.
pub fn unavailable() -> Option<String> {
    match Command::new("docker")
        .args(["info", "--format", "{{.ServerVersion}}"])
        .output()
    {
        Ok(o) if o.status.success() => {}
        Ok(o) => {
            return Some(format!(
                "no Docker engine answers `docker info`: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ));
        }
        Err(e) => return Some(format!("no `docker` command: {e}")),
    }
    match tool() {
        Some(_) => None,
        None => Some("neither `docker compose` nor `docker-compose` answers".into()),
    }
}

/// Builds the images once per test process: the base and zenohd when missing, and `atoc:latest`
/// afresh from this build's `atoc` binary (stripped: the test profile carries debug info).
pub fn build_images() {
    static DONE: OnceLock<()> = OnceLock::new();
    DONE.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let bin = tmp.path().join("atoc");
        let st = Command::new("strip")
            .arg("-o")
            .arg(&bin)
            .arg(atoc_bin())
            .status();
        if !st.is_ok_and(|s| s.success()) {
            std::fs::copy(atoc_bin(), &bin).unwrap();
        }
        let t = Instant::now();
        let out = Command::new(repo().join("deploy/build-images.sh"))
            .arg("--atoc")
            .arg(&bin)
            .arg("--rebuild")
            .current_dir(repo())
            .output()
            .unwrap();
        let stdout = succeeded(out, "deploy/build-images.sh");
        println!(
            "images built in {:.0} s:\n{stdout}",
            t.elapsed().as_secs_f64()
        );
    });
}

/// One compose project (its own containers, network and volume), taken down with its volume
/// when dropped.
pub struct Compose {
    project: String,
    files: Vec<PathBuf>,
    secrets: tempfile::TempDir,
    tls: bool,
    tool: Vec<&'static str>,
    /// The router's port on the host's loopback.
    pub port: u16,
    /// The run name of deploy/compose-run.toml.
    pub run: String,
}

impl Compose {
    /// A project named after `tag` with fresh credentials (and, with `tls`, demo certificates
    /// and the TLS override).
    pub fn new(tag: &str, tls: bool) -> Compose {
        let secrets = tempfile::tempdir().unwrap();
        script("deploy/make-credentials.sh", &[secrets.path()]);
        let mut files = vec![repo().join("docker-compose.yml")];
        if tls {
            let dir = secrets.path().join("tls");
            script(
                "deploy/zenoh/tls/make-certs.sh",
                &[Path::new("--dir"), &dir],
            );
            files.push(repo().join("deploy/docker-compose.tls.yml"));
        }
        Compose {
            project: format!("atoc-test-{tag}-{}", std::process::id()),
            files,
            secrets,
            tls,
            tool: tool().expect("a compose tool (check unavailable() first)"),
            port: free_port(),
            run: "compose".into(),
        }
    }

    fn command(&self) -> Command {
        let mut c = Command::new(self.tool[0]);
        c.args(&self.tool[1..]).args(["-p", &self.project]);
        for f in &self.files {
            c.arg("-f").arg(f);
        }
        c.current_dir(repo())
            .env("ATOC_SECRETS", self.secrets.path())
            .env("ATOC_ROUTER_IMAGE", ROUTER_IMAGE)
            .env("ATOC_ROUTER_PORT", self.port.to_string());
        c
    }

    /// `compose ARGS`, whatever its exit status.
    pub fn try_run(&self, args: &[&str]) -> Output {
        self.command().args(args).output().unwrap()
    }

    /// `compose ARGS`, which must succeed; its stdout.
    pub fn run(&self, args: &[&str]) -> String {
        succeeded(self.try_run(args), &format!("compose {args:?}"))
    }

    /// Router, learner and `actors` actors, detached, from the images already built.
    pub fn up(&self, actors: usize) {
        let scale = format!("actor={actors}");
        self.run(&["up", "-d", "--no-build", "--no-recreate", "--scale", &scale]);
    }

    /// The ids of `service`'s containers, running or not.
    pub fn containers(&self, service: &str) -> Vec<String> {
        self.run(&["ps", "-a", "-q", service])
            .lines()
            .map(|l| l.trim().to_string())
            .filter(|l| !l.is_empty())
            .collect()
    }

    /// The compose network the services share.
    pub fn network(&self) -> String {
        format!("{}_default", self.project)
    }

    /// The named volume holding the learner's run directory.
    pub fn runs_volume(&self) -> String {
        format!("{}_runs", self.project)
    }

    /// The last lines of every service's log, for a failure message.
    pub fn logs(&self) -> String {
        let out = self.try_run(&["logs", "--no-color", "--tail", "30"]);
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// The `atoc` user `user`'s password, as make-credentials wrote it.
    pub fn password(&self, user: &str) -> String {
        read(&self.secrets.path().join(format!("{user}.password")))
            .trim()
            .to_string()
    }

    /// An in-process Zenoh client of the router through the published port, as `user`; retried
    /// while the router starts.
    pub fn open(
        &self,
        rt: &tokio::runtime::Runtime,
        user: &str,
    ) -> Result<atoc_proto::zenoh::Session, String> {
        let endpoint = match self.tls {
            // The name the demo certificate carries.
            true => format!("tls/localhost:{}", self.port),
            false => format!("tcp/127.0.0.1:{}", self.port),
        };
        let opts = SessionOptions {
            mode: Mode::Client,
            connect: vec![endpoint],
            user: Some(user.into()),
            password: Some(SecretString::new(self.password(user))),
            ..SessionOptions::default()
        };
        let mut config = opts.to_config().map_err(|e| e.to_string())?;
        if self.tls {
            let ca = self.secrets.path().join("tls/ca.crt");
            config
                .insert_json5(
                    "transport/link/tls/root_ca_certificate",
                    &format!("{:?}", ca.to_str().unwrap()),
                )
                .unwrap();
        }
        let t = Instant::now();
        loop {
            match rt.block_on(async { atoc_proto::zenoh::open(config.clone()).await }) {
                Ok(s) => return Ok(s),
                Err(e) if t.elapsed() > Duration::from_secs(90) => return Err(e.to_string()),
                Err(_) => std::thread::sleep(Duration::from_secs(1)),
            }
        }
    }

    /// The test's read-only view of the run, as the `monitor` user.
    pub fn monitor(&self) -> Watch {
        let rt = runtime();
        let session = self
            .open(&rt, "monitor")
            .unwrap_or_else(|e| panic!("the monitor cannot connect: {e}\n{}", self.logs()));
        Watch::subscribe(rt, session, &self.run)
    }

    /// Polls `w` until `cond` holds; panics naming `what`, with the services' logs, after `limit`.
    pub fn until(
        &self,
        w: &mut Watch,
        limit: Duration,
        what: &str,
        cond: impl FnMut(&Watch) -> bool,
    ) {
        if !w.wait_for(limit, cond) {
            panic!(
                "timed out after {limit:?} waiting for: {what}\nlast learner status: {:?}\n{}",
                w.last_learner,
                self.logs()
            );
        }
    }

    /// A crash of the `atoc` process in `container` (SIGKILL from inside): what the restart
    /// policy answers, unlike `docker kill`, which Docker counts as the user stopping it.
    pub fn crash(&self, container: &str) {
        let kill = "for p in /proc/[0-9]*; do \
                    [ \"$(cat $p/comm 2>/dev/null)\" = atoc ] && kill -9 ${p#/proc/}; done; true";
        docker(&["exec", container, "sh", "-c", kill]);
    }
}

impl Drop for Compose {
    fn drop(&mut self) {
        let _ = self.try_run(&["down", "-v", "--remove-orphans", "-t", "5"]);
    }
}

/// The stdout of a command that must have succeeded (`what` names it in the panic, which shows
/// both of its outputs).
fn succeeded(out: Output, what: &str) -> String {
    assert!(
        out.status.success(),
        "{what} failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `docker ARGS`, which must succeed; its trimmed stdout.
pub fn docker(args: &[&str]) -> String {
    let out = Command::new("docker").args(args).output().unwrap();
    succeeded(out, &format!("docker {args:?}"))
        .trim()
        .to_string()
}

/// How often Docker has restarted `container`.
pub fn restarts(container: &str) -> u64 {
    docker(&["inspect", "-f", "{{.RestartCount}}", container])
        .parse()
        .unwrap()
}

/// A repository script with arguments, which must succeed.
fn script(path: &str, args: &[&Path]) {
    let out = Command::new(repo().join(path))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap();
    succeeded(out, path);
}
