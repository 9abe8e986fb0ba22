//! The files of the compose demo (deploy/README.md): the Zenoh router and client configs and the
//! demo credentials, docker-compose.yml and its TLS override (the image's Dockerfile and
//! entrypoint: `image.rs`). Docker itself is not needed.

use std::path::{Path, PathBuf};
use std::process::Command;

use atoc_tests::{atoc_bin, read, repo};
use serde_yaml::Value;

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

/// `s` as compose reads it with no variable set: every `${NAME:-default}` becomes `default`.
fn with_env_defaults(s: &str) -> String {
    let mut out = String::new();
    let mut rest = s;
    while let Some(start) = rest.find("${") {
        out.push_str(&rest[..start]);
        let end = rest[start..].find('}').expect("unclosed ${") + start;
        let inner = &rest[start + 2..end];
        let (_, default) = inner.split_once(":-").unwrap_or((inner, ""));
        out.push_str(default);
        rest = &rest[end + 1..];
    }
    out + rest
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
    // The official image unless ATOC_ROUTER_IMAGE names the one deploy/build-images.sh builds.
    let image = router["image"].as_str().expect("router image");
    assert_eq!(
        image,
        "${ATOC_ROUTER_IMAGE:-eclipse/zenoh:{version}}".replace("{version}", version)
    );
    assert_eq!(with_env_defaults(image), format!("eclipse/zenoh:{version}"));
    let script = read(&r.join("deploy/build-images.sh"));
    assert!(
        script.contains(&format!("ZENOH_VERSION={version}")),
        "deploy/build-images.sh builds zenohd {version}"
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
    // Published on loopback unless the operator names another address.
    let ports = strings(&router["ports"]);
    assert_eq!(
        ports,
        ["${ATOC_ROUTER_BIND:-127.0.0.1}:${ATOC_ROUTER_PORT:-7447}:7447"]
    );
    assert_eq!(with_env_defaults(&ports[0]), "127.0.0.1:7447:7447");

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
