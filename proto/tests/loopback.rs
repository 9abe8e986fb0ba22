//! Real Zenoh sessions on loopback TCP, two or three in one process: nothing lost, nothing
//! altered, garbage counted and survived, latest value fetched with `get`.

mod common;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use atoc_proto::{
    ExperienceBatch, LatestBytes, MessageQueue, SessionOptions, Weights, alive_actors,
    declare_alive, fetch_latest, keys, open_session, put_and_store, put_message,
    reliable_publisher, serve_latest, wait_for_subscribers,
};
use common::*;
use tokio::time::timeout;

const RUN: &str = "loopback";
const TEAM: &str = "agents";
const PATIENCE: Duration = Duration::from_secs(20);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn thousand_batches_from_two_publishers_arrive_in_order() {
    let (learner, actors) = sessions(2).await;
    // A small queue makes the consumer the bottleneck: back-pressure must block, never drop.
    let queue = MessageQueue::<ExperienceBatch>::subscribe(&learner, &keys::experience_all(RUN), 8)
        .await
        .unwrap();
    let per_actor = 500u64;
    let mut senders = Vec::new();
    for (i, session) in actors.iter().enumerate() {
        let actor = format!("a{i}");
        let publisher = reliable_publisher(session, &keys::experience(RUN, TEAM, &actor))
            .await
            .unwrap();
        wait_for_subscribers(&publisher, PATIENCE).await.unwrap();
        senders.push(tokio::spawn(async move {
            for seq in 0..per_actor {
                put_message(&publisher, &experience(&actor, seq, 5, 4, 2, 2))
                    .await
                    .unwrap();
            }
        }));
    }
    let mut next_seq: BTreeMap<String, u64> = BTreeMap::new();
    for _ in 0..2 * per_actor {
        // Slow consumer for the first few messages so the queue fills up.
        if next_seq.values().sum::<u64>() < 20 {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let got = timeout(PATIENCE, queue.recv())
            .await
            .expect("a batch went missing")
            .unwrap();
        let expected = next_seq.entry(got.msg.actor.clone()).or_insert(0);
        assert_eq!(got.msg.seq, *expected, "seq gap from {}", got.msg.actor);
        assert_eq!(got.key, keys::experience(RUN, TEAM, &got.msg.actor));
        assert_eq!(got.msg, experience(&got.msg.actor, got.msg.seq, 5, 4, 2, 2));
        *expected += 1;
    }
    for s in senders {
        s.await.unwrap();
    }
    assert_eq!(
        next_seq,
        BTreeMap::from([("a0".into(), per_actor), ("a1".into(), per_actor)])
    );
    assert!(queue.rejected().is_empty(), "{:?}", queue.rejected());
    assert_eq!(queue.accepted(), 2 * per_actor);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn four_mib_weights_arrive_bit_identical() {
    let (learner, actors) = sessions(1).await;
    let key = keys::weights(RUN, TEAM);
    let queue = MessageQueue::<Weights>::subscribe(&actors[0], &keys::weights_all(RUN), 2)
        .await
        .unwrap();
    let publisher = reliable_publisher(&learner, &key).await.unwrap();
    wait_for_subscribers(&publisher, PATIENCE).await.unwrap();
    let mut sent = weights(5, 1 << 20);
    // Odd bit patterns must survive too: negative zero, subnormals, extremes.
    sent.tensors[0].data[..4].copy_from_slice(&[-0.0, f32::MIN_POSITIVE / 2.0, f32::MAX, f32::MIN]);
    sent.checksum = Weights::compute_checksum(&sent.tensors);
    let bytes = put_message(&publisher, &sent).await.unwrap();
    assert!(bytes > 4 << 20);
    let got = timeout(PATIENCE, queue.recv()).await.unwrap().unwrap().msg;
    assert_eq!(got.version, 5);
    assert_eq!(got.checksum, sent.checksum);
    for (a, b) in got.tensors.iter().zip(&sent.tensors) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.shape, b.shape);
        assert!(
            a.data
                .iter()
                .map(|x| x.to_bits())
                .eq(b.data.iter().map(|x| x.to_bits()))
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_is_counted_and_later_messages_still_arrive() {
    let (learner, actors) = sessions(1).await;
    let queue =
        MessageQueue::<ExperienceBatch>::subscribe(&learner, &keys::experience_all(RUN), 16)
            .await
            .unwrap();
    let key = keys::experience(RUN, TEAM, "a0");
    let publisher = reliable_publisher(&actors[0], &key).await.unwrap();
    wait_for_subscribers(&publisher, PATIENCE).await.unwrap();
    publisher
        .put(b"\xde\xad\xbe\xef garbage".to_vec())
        .await
        .unwrap();
    publisher
        .put(atoc_proto::encode(&experience("a1", 0, 3, 2, 2, 1)))
        .await
        .unwrap(); // wrong actor for key
    let mut nan = experience("a0", 0, 3, 2, 2, 1);
    nan.steps[0].obs.data[0] = f32::NAN;
    publisher.put(atoc_proto::encode(&nan)).await.unwrap();
    put_message(&publisher, &experience("a0", 1, 3, 2, 2, 1))
        .await
        .unwrap();
    let got = timeout(PATIENCE, queue.recv()).await.unwrap().unwrap();
    assert_eq!(got.msg.seq, 1);
    assert_eq!(
        queue.rejected(),
        BTreeMap::from([
            ("key".into(), 1),
            ("malformed".into(), 1),
            ("non_finite".into(), 1)
        ])
    );
    assert!(queue.try_recv().is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn latest_weights_are_fetched_with_get() {
    let (learner, actors) = sessions(1).await;
    let key = keys::weights(RUN, TEAM);
    let latest: LatestBytes = Arc::new(Mutex::new(None));
    let _queryable = serve_latest(&learner, &key, latest.clone()).await.unwrap();
    let publisher = reliable_publisher(&learner, &key).await.unwrap();
    // Nothing stored yet: the queryable stays silent and the actor gets None.
    assert_eq!(
        fetch_latest::<Weights>(&actors[0], &key, Duration::from_millis(300))
            .await
            .unwrap(),
        None
    );
    for version in 1..=3 {
        put_and_store(&publisher, &latest, &weights(version, 1000))
            .await
            .unwrap();
    }
    // Until the queryable's declaration reaches the actor, a get finds nobody and ends at once.
    let mut fetched = None;
    for _ in 0..100 {
        fetched = fetch_latest::<Weights>(&actors[0], &key, Duration::from_millis(500))
            .await
            .unwrap();
        if fetched.is_some() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(fetched, Some(weights(3, 1000)));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn liveliness_tokens_list_the_actors() {
    let (learner, actors) = sessions(2).await;
    let _t0 = declare_alive(&actors[0], RUN, "a0").await.unwrap();
    let t1 = declare_alive(&actors[1], RUN, "a1").await.unwrap();
    let wait_for = |want: Vec<&'static str>| {
        let learner = learner.clone();
        async move {
            for _ in 0..100 {
                let alive = alive_actors(&learner, RUN, Duration::from_millis(300))
                    .await
                    .unwrap();
                if alive == want {
                    return;
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            panic!("alive actors never became {want:?}");
        }
    };
    wait_for(vec!["a0", "a1"]).await;
    drop(t1);
    wait_for(vec!["a0"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn client_mode_without_router_fails_clearly() {
    let opts = SessionOptions::client(format!("tcp/127.0.0.1:{}", free_port()));
    let err = open_session(&opts).await.unwrap_err();
    assert_eq!(err.reason(), "zenoh");
    assert!(err.to_string().contains("Client"), "{err}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn latest_queue_keeps_the_newest_and_never_blocks() {
    let (learner, actors) = sessions(1).await;
    let queue = MessageQueue::<Weights>::subscribe_latest(&actors[0], &keys::weights_all(RUN), 2)
        .await
        .unwrap();
    let publisher = reliable_publisher(&learner, &keys::weights(RUN, TEAM))
        .await
        .unwrap();
    wait_for_subscribers(&publisher, PATIENCE).await.unwrap();
    for version in 1..=20 {
        put_message(&publisher, &weights(version, 1000))
            .await
            .unwrap();
    }
    // Wait until the last one has been delivered (PATIENCE only guards against a hang), then
    // only the newest two are left.
    timeout(PATIENCE, async {
        while queue.accepted() < 20 {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
    .unwrap_or_else(|_| panic!("delivered {} of 20", queue.accepted()));
    let versions: Vec<u64> = queue.drain(10).into_iter().map(|r| r.msg.version).collect();
    assert_eq!(versions, vec![19, 20]);
    assert_eq!(queue.superseded(), 18);
}
