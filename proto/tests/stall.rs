//! A consumer that stalls for longer than Zenoh's default blocking-put limit loses nothing.
//! In a file of its own: the stall holds one of Zenoh's process-wide receive workers for
//! seconds, which would delay every other loopback test running beside it in one process.

mod common;

use std::sync::Arc;
use std::time::Duration;

use atoc_proto::{
    MessageQueue, Weights, keys, put_message, reliable_publisher, wait_for_subscribers,
};
use common::*;
use tokio::time::timeout;

const RUN: &str = "stall";
const TEAM: &str = "agents";
const PATIENCE: Duration = Duration::from_secs(20);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn consumer_stalled_past_five_seconds_loses_nothing() {
    // Zenoh's default would close the link after a blocking put waited 5 s; ours waits.
    let (learner, actors) = sessions(1).await;
    let queue = MessageQueue::<Weights>::subscribe(&learner, &keys::weights_all(RUN), 1)
        .await
        .unwrap();
    let publisher = reliable_publisher(&actors[0], &keys::weights(RUN, TEAM))
        .await
        .unwrap();
    wait_for_subscribers(&publisher, PATIENCE).await.unwrap();
    let total = 64u64; // 64 × 2 MiB: more than the queue, Zenoh's buffers and TCP's hold
    let sent = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let sent_by_sender = sent.clone();
    let sender = tokio::spawn(async move {
        for version in 1..=total {
            put_message(&publisher, &weights(version, 1 << 19))
                .await
                .unwrap();
            sent_by_sender.store(version, std::sync::atomic::Ordering::SeqCst);
        }
    });
    tokio::time::sleep(Duration::from_secs(6)).await;
    let sent_during_stall = sent.load(std::sync::atomic::Ordering::SeqCst);
    eprintln!("sent during the stall: {sent_during_stall} of {total}");
    assert!(
        sent_during_stall < total,
        "the sender should be held back by the stalled consumer"
    );
    for version in 1..=total {
        let got = timeout(PATIENCE, queue.recv())
            .await
            .expect("lost after the stall")
            .unwrap();
        assert_eq!(got.msg.version, version);
    }
    sender.await.unwrap();
}
