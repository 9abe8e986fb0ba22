//! `zenoh/weights_1mib_loopback`: one 1 MiB `Weights` put by one peer session until it has been
//! received, decoded and validated by another, over TCP on 127.0.0.1.

use std::time::{Duration, Instant};

use atoc_proto::{
    MessageQueue, NamedTensor, SessionOptions, Weights, keys, open_session, put_message,
    reliable_publisher, wait_for_subscribers,
};
use criterion::{Criterion, criterion_group, criterion_main};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn loopback(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let key = keys::weights("bench", "agents");
    let (publisher, queue, _sessions) = rt.block_on(async {
        let learner = open_session(&SessionOptions::peer_listen(&endpoint))
            .await
            .unwrap();
        let actor = open_session(&SessionOptions::peer_connect(&endpoint))
            .await
            .unwrap();
        let queue = MessageQueue::<Weights>::subscribe(&actor, &key, 4)
            .await
            .unwrap();
        let publisher = reliable_publisher(&learner, &key).await.unwrap();
        wait_for_subscribers(&publisher, Duration::from_secs(20))
            .await
            .unwrap();
        (publisher, queue, (learner, actor))
    });
    let n = (1 << 20) / 4;
    let data: Vec<f32> = (0..n).map(|i| (i as f32 * 0.001).cos()).collect();
    let w = Weights::new(
        1,
        "atoc",
        "agents",
        vec![NamedTensor {
            name: "w".into(),
            shape: vec![n as u32],
            data,
        }],
    );
    let mut group = c.benchmark_group("zenoh");
    group.bench_function("weights_1mib_loopback", |b| {
        b.iter_custom(|iters| {
            rt.block_on(async {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let start = Instant::now();
                    put_message(&publisher, &w).await.unwrap();
                    let got = queue.recv().await.unwrap();
                    total += start.elapsed();
                    assert_eq!(got.msg.version, 1);
                }
                total
            })
        })
    });
    group.finish();
}

criterion_group!(benches, loopback);
criterion_main!(benches);
