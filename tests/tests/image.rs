//! The demo's image (deploy/README.md): the Dockerfile's stages, user and build context, and
//! what the entrypoint passes to `atoc`. Docker itself is not needed.

use std::process::Command;

use atoc_tests::{read, repo};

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
