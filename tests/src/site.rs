//! A router site on loopback: the learner and actors as Zenoh clients of `atoc router` running
//! the repository's router configs (user/password + access control, TCP or TLS), as
//! deploy/README.md deploys them.
//!
//! A site is laid out in a temp dir the way the compose containers see /atoc:
//! `deploy/zenoh/*.json5` copied from the repository (only the router's listen port changed to a
//! free loopback one) and `deploy/secrets/` made by `deploy/make-credentials.sh`. The router and
//! the clients run with that directory as their working directory, so the relative paths in the
//! configs resolve exactly as they do in the containers.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use atoc_proto::zenoh::Session;
use atoc_proto::{Mode, SecretString, SessionOptions};

use crate::{Proc, Watch, atoc_bin, free_port, read, repo, runtime, small_config};

/// Which router config a site runs.
#[derive(Clone, Copy, PartialEq)]
pub enum Transport {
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

pub struct Site {
    tmp: tempfile::TempDir,
    transport: Transport,
    port: u16,
    /// The per-actor users `deploy/make-credentials.sh --actors` made (empty: the shared `actor`).
    actors: Vec<String>,
    /// The run's name.
    pub run: String,
}

impl Site {
    /// A site with the repository's router configs and the shared `actor` user (the compose demo).
    pub fn new(run: &str, transport: Transport) -> Site {
        Site::build(run, transport, &[])
    }

    /// A site with one user per actor in `actors` and the router config
    /// `deploy/make-credentials.sh --actors` generates for them.
    pub fn per_actor(run: &str, transport: Transport, actors: &[&str]) -> Site {
        assert!(!actors.is_empty(), "a per-actor site needs actors");
        Site::build(run, transport, actors)
    }

    fn build(run: &str, transport: Transport, actors: &[&str]) -> Site {
        let tmp = tempfile::tempdir().unwrap();
        let site = Site {
            tmp,
            transport,
            port: free_port(),
            actors: actors.iter().map(|a| a.to_string()).collect(),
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
        // The script beside the site's configs, as in the repository: --actors generates the
        // router configs from the site's copies (with their local port).
        let script = root.join("deploy/make-credentials.sh");
        std::fs::copy(repo().join("deploy/make-credentials.sh"), &script).unwrap();
        let mut args = vec![root.join("deploy/secrets").to_str().unwrap().to_string()];
        if !actors.is_empty() {
            args.extend(["--actors".to_string(), actors.join(",")]);
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        run_script(&script, &args);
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

    pub fn root(&self) -> &Path {
        self.tmp.path()
    }

    pub fn endpoint(&self) -> String {
        match self.transport {
            Transport::Tcp => format!("tcp/127.0.0.1:{}", self.port),
            // The name the demo certificate carries and the client config verifies.
            Transport::Tls => format!("tls/localhost:{}", self.port),
        }
    }

    pub fn password_file(&self, role: &str) -> PathBuf {
        self.root()
            .join("deploy/secrets")
            .join(format!("{role}.password"))
    }

    /// The password of `user`, as `deploy/make-credentials.sh` wrote it.
    pub fn password(&self, role: &str) -> String {
        read(&self.password_file(role)).trim().to_string()
    }

    /// The router config this site runs, relative to its root.
    fn router_config(&self) -> String {
        match (self.actors.is_empty(), self.transport) {
            (true, t) => format!("{}/router.json5", t.dir()),
            (false, Transport::Tcp) => "deploy/secrets/router.json5".into(),
            (false, Transport::Tls) => "deploy/secrets/router-tls.json5".into(),
        }
    }

    /// Starts `atoc router` on the site's router config and waits until it accepts connections.
    pub fn router(&self) -> Proc {
        let cfg = self.router_config();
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
    pub fn client(&self, name: &str, user: &str, password_file: &Path, args: &[&str]) -> Proc {
        self.client_env(name, user, password_file, args, &[])
    }

    /// [`Site::client`] with more environment (e.g. `RUST_LOG`).
    pub fn client_env(
        &self,
        name: &str,
        user: &str,
        password_file: &Path,
        args: &[&str],
        env: &[(&str, &str)],
    ) -> Proc {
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
        let mut env = env.to_vec();
        env.extend([("ATOC_ZENOH_USER", user), ("ATOC_ZENOH_PASSWORD_FILE", pw)]);
        spawn(name, self.root(), &all, &env)
    }

    pub fn learner(&self) -> Proc {
        self.client(
            "learner",
            "learner",
            &self.password_file("learner"),
            &["learner"],
        )
    }

    /// An `atoc actor` named `id`, logged in as `id` on a per-actor site, else as `actor`.
    pub fn actor(&self, id: &str) -> Proc {
        let user = if self.actors.is_empty() { "actor" } else { id };
        self.client(id, user, &self.password_file(user), &["actor", "--id", id])
    }

    /// Session options of an in-process client with these credentials.
    pub fn options(&self, user: Option<&str>, password: Option<&str>) -> SessionOptions {
        SessionOptions {
            mode: Mode::Client,
            connect: vec![self.endpoint()],
            user: user.map(Into::into),
            password: password.map(|p| SecretString::new(p.to_string())),
            ..SessionOptions::default()
        }
    }

    /// Opens an in-process client session (the test's own working directory is not the site's,
    /// so the TLS CA is given by absolute path).
    pub fn open(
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

    /// The test's view of the run through the router, with the read-only `monitor` credentials.
    pub fn monitor(&self) -> Watch {
        let rt = runtime();
        let session = self
            .open(&rt, Some("monitor"), Some(&self.password("monitor")))
            .expect("the monitor connects");
        Watch::subscribe(rt, session, &self.run)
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
    let mut cmd = Command::new(atoc_bin());
    cmd.args(args)
        .current_dir(cwd)
        .env_remove("ATOC_ZENOH_USER")
        .env_remove("ATOC_ZENOH_PASSWORD")
        .env_remove("ATOC_ZENOH_PASSWORD_FILE");
    for (k, v) in env {
        cmd.env(k, v);
    }
    Proc::spawn(name, cmd, cwd)
}
