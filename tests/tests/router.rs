//! Training through `atoc router`: a learner and actors as the compose services run them (Zenoh
//! clients with the repository's configs and credentials, see deploy/README.md), over TCP and
//! over TLS. The site is laid out by [`atoc_tests::site`].

use std::process::Command;
use std::time::Duration;

use atoc_proto::{LearnerStatus, keys};
use atoc_tests::site::{Site, Transport};
use atoc_tests::{LONG, runtime, serial};

#[test]
fn learner_and_two_actors_train_through_the_router() {
    let _g = serial();
    let site = Site::new("deploy-train", Transport::Tcp);
    let router = site.router();
    let learner = site.learner();
    let a0 = site.actor("a0");
    let a1 = site.actor("a1");
    let mut m = site.monitor();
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
    let mut m = site.monitor();
    m.until(LONG, "training over TLS", &[&router, &learner, &a0], |m| {
        m.last_learner.as_ref().is_some_and(|l| {
            l.updates >= 10 && l.per_actor.get("a0").is_some_and(|c| c.batches >= 2)
        }) && m
            .last_actor
            .get("a0")
            .is_some_and(|s| s.version_in_use >= 1)
    });
    // A client that does not trust the demo CA cannot connect.
    let rt = runtime();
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
