//! Session options become the Zenoh configuration they describe.

use atoc_proto::{Mode, PEER_DEFAULT_LISTEN, SecretString, SessionOptions};

fn get(config: &atoc_proto::zenoh::Config, key: &str) -> String {
    config.get_json(key).unwrap()
}

#[test]
fn defaults_are_peer_without_multicast() {
    let c = SessionOptions::peer_listen("tcp/127.0.0.1:7447")
        .to_config()
        .unwrap();
    assert_eq!(get(&c, "mode"), "\"peer\"");
    assert_eq!(get(&c, "scouting/multicast/enabled"), "false");
    assert_eq!(get(&c, "listen/endpoints"), "[\"tcp/127.0.0.1:7447\"]");
    assert_eq!(
        get(
            &c,
            "transport/link/tx/queue/congestion_control/block/wait_before_close"
        ),
        "300000000"
    );
}

#[test]
fn client_connects_to_the_router() {
    let c = SessionOptions::client("tcp/10.0.0.1:7447")
        .to_config()
        .unwrap();
    assert_eq!(get(&c, "mode"), "\"client\"");
    assert_eq!(get(&c, "connect/endpoints"), "[\"tcp/10.0.0.1:7447\"]");
}

#[test]
fn options_override_a_config_file() {
    let path = std::env::temp_dir().join(format!("atoc-proto-{}.json5", std::process::id()));
    std::fs::write(
        &path,
        r#"{ mode: "client", connect: { endpoints: ["tcp/file:7447"] }, scouting: { multicast: { enabled: true } } }"#,
    )
    .unwrap();
    let opts = SessionOptions {
        mode: Mode::Router,
        listen: vec!["tcp/0.0.0.0:7447".into()],
        config_file: Some(path.clone()),
        user: Some("learner".into()),
        password: Some(SecretString::new("pa\"ss".into())),
        ..SessionOptions::default()
    };
    let c = opts.to_config().unwrap();
    std::fs::remove_file(&path).unwrap();
    assert_eq!(get(&c, "mode"), "\"router\"");
    assert_eq!(get(&c, "scouting/multicast/enabled"), "false");
    // Not given in the options: the file's value stays.
    assert_eq!(get(&c, "connect/endpoints"), "[\"tcp/file:7447\"]");
    assert_eq!(get(&c, "transport/auth/usrpwd/user"), "\"learner\"");
    assert_eq!(get(&c, "transport/auth/usrpwd/password"), "\"pa\\\"ss\"");
}

#[test]
fn bad_settings_name_the_setting() {
    let half = SessionOptions {
        user: Some("u".into()),
        ..SessionOptions::default()
    };
    let err = half.to_config().unwrap_err();
    assert!(err.to_string().contains("user/password"), "{err}");
    let missing = SessionOptions {
        config_file: Some("/nonexistent/zenoh.json5".into()),
        ..SessionOptions::default()
    };
    let err = missing.to_config().unwrap_err();
    assert!(
        err.to_string().contains("/nonexistent/zenoh.json5"),
        "{err}"
    );
    let bad = SessionOptions::peer_connect("not an endpoint");
    assert_eq!(bad.to_config().unwrap_err().reason(), "config");
    assert_eq!("router".parse::<Mode>().unwrap(), Mode::Router);
    assert!(
        "server"
            .parse::<Mode>()
            .unwrap_err()
            .to_string()
            .contains("peer, client, router")
    );
}

#[test]
fn a_peer_listens_on_loopback_unless_told_otherwise() {
    // Zenoh's own default for a peer is tcp/[::]:0: every interface.
    let c = SessionOptions::peer_connect("tcp/127.0.0.1:7447")
        .to_config()
        .unwrap();
    assert_eq!(
        get(&c, "listen/endpoints"),
        format!("[\"{PEER_DEFAULT_LISTEN}\"]")
    );
    assert_eq!(PEER_DEFAULT_LISTEN, "tcp/127.0.0.1:0");
    // Asked for: the flag, or a config file's endpoints.
    let c = SessionOptions {
        listen: vec!["tcp/0.0.0.0:7448".into()],
        ..SessionOptions::default()
    }
    .to_config()
    .unwrap();
    assert_eq!(get(&c, "listen/endpoints"), "[\"tcp/0.0.0.0:7448\"]");
    let path = std::env::temp_dir().join(format!("atoc-listen-{}.json5", std::process::id()));
    std::fs::write(&path, r#"{ listen: { endpoints: ["tcp/0.0.0.0:7449"] } }"#).unwrap();
    let c = SessionOptions {
        config_file: Some(path.clone()),
        ..SessionOptions::default()
    }
    .to_config();
    std::fs::remove_file(&path).unwrap();
    assert_eq!(
        get(&c.unwrap(), "listen/endpoints"),
        "[\"tcp/0.0.0.0:7449\"]"
    );
    // A client listens nowhere by Zenoh's default; that stays so.
    let client = SessionOptions::client("tcp/10.0.0.1:7447")
        .to_config()
        .unwrap();
    assert!(!get(&client, "listen/endpoints").contains("127.0.0.1:0"));
}

#[test]
fn the_password_stays_out_of_debug_output_and_errors() {
    let secret = "s3cret-pa55word";
    let opts = SessionOptions {
        mode: Mode::Client,
        connect: vec!["tcp/10.0.0.1:7447".into()],
        user: Some("actor".into()),
        password: Some(SecretString::new(secret.into())),
        ..SessionOptions::default()
    };
    let shown = format!("{opts:?} {opts:#?} {}", opts.open_hint("actor"));
    assert!(!shown.contains(secret), "{shown}");
    assert!(shown.contains("REDACTED"), "{shown}");
    // The config it makes does carry it (Zenoh needs it), so the options are not empty.
    let c = opts.to_config().unwrap();
    assert_eq!(
        get(&c, "transport/auth/usrpwd/password"),
        format!("\"{secret}\"")
    );
    // A password without a user is refused without showing it.
    let half = SessionOptions { user: None, ..opts };
    let err = half.to_config().unwrap_err();
    let shown = format!("{err} {err:?}");
    assert!(shown.contains("user/password"), "{shown}");
    assert!(!shown.contains(secret), "{shown}");
}
