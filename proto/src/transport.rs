//! Publishing, subscribing and querying messages over a Zenoh session.
//!
//! Experience and ΔQ are never dropped on purpose: publishers use
//! `CongestionControl::Block` (a full transmit queue makes `put` wait), and a [`MessageQueue`]
//! whose buffer is full makes the Zenoh receive callback wait, which stops reading the link,
//! which fills the sender's queue, which blocks the sender. Back-pressure thus runs end to end
//! instead of anything being discarded. Status messages and weights (latest-wins) use
//! `CongestionControl::Drop` so they never stall a rollout or the learner.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use zenoh::Session;
use zenoh::Wait;
use zenoh::key_expr::KeyExpr;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::query::Queryable;
use zenoh::sample::{Sample, SampleKind};

use crate::codec::{Message, decode_from, encode_checked};
use crate::error::ProtoError;
use crate::keys;

/// The latest encoded message a queryable answers with (`None`: nothing to serve yet).
pub type LatestBytes = Arc<Mutex<Option<Vec<u8>>>>;

/// A publisher for experience and ΔQ: reliable, `CongestionControl::Block`.
pub async fn reliable_publisher(
    session: &Session,
    key: &str,
) -> Result<Publisher<'static>, ProtoError> {
    declare_publisher(session, key, CongestionControl::Block).await
}

/// A publisher for status reports and weights (latest-wins state): `CongestionControl::Drop`,
/// never stalls the caller.
pub async fn status_publisher(
    session: &Session,
    key: &str,
) -> Result<Publisher<'static>, ProtoError> {
    declare_publisher(session, key, CongestionControl::Drop).await
}

/// A publisher for live-view frames: `CongestionControl::Drop` and low priority, so a slow
/// watcher never holds an actor back. Put on it only while [`watched`] says so.
pub async fn view_publisher(
    session: &Session,
    key: &str,
) -> Result<Publisher<'static>, ProtoError> {
    let key = parse_key(key)?;
    session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Drop)
        .priority(zenoh::qos::Priority::DataLow)
        .await
        .map_err(|e| ProtoError::zenoh(format!("declare publisher on {key}"), e))
}

/// Whether any subscriber matches `publisher` now. Zenoh knows the remote subscriptions locally
/// (they were declared to this session), so asking costs no traffic; a subscriber that closes
/// its session or loses its link is undeclared, and this turns false.
pub async fn watched(publisher: &Publisher<'_>) -> Result<bool, ProtoError> {
    publisher
        .matching_status()
        .await
        .map(|s| s.matching())
        .map_err(|e| ProtoError::zenoh(format!("matching status of {}", publisher.key_expr()), e))
}

async fn declare_publisher(
    session: &Session,
    key: &str,
    congestion: CongestionControl,
) -> Result<Publisher<'static>, ProtoError> {
    let key = parse_key(key)?;
    session
        .declare_publisher(key.clone())
        .congestion_control(congestion)
        .await
        .map_err(|e| ProtoError::zenoh(format!("declare publisher on {key}"), e))
}

/// Validates, encodes and puts `m`; returns the payload size in bytes.
pub async fn put_message<M: Message>(
    publisher: &Publisher<'_>,
    m: &M,
) -> Result<usize, ProtoError> {
    let bytes = encode_checked(m)?;
    let len = bytes.len();
    publisher.put(bytes).await.map_err(|e| {
        ProtoError::zenoh(format!("put {} on {}", M::NAME, publisher.key_expr()), e)
    })?;
    Ok(len)
}

/// Like [`put_message`] without a declared publisher (blocking congestion control).
pub async fn put_message_to<M: Message>(
    session: &Session,
    key: &str,
    m: &M,
) -> Result<usize, ProtoError> {
    let bytes = encode_checked(m)?;
    let len = bytes.len();
    session
        .put(parse_key(key)?, bytes)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| ProtoError::zenoh(format!("put {} on {key}", M::NAME), e))?;
    Ok(len)
}

/// Encodes `m` once, makes it what [`serve_latest`] answers, and puts it. The learner's weights path.
pub async fn put_and_store<M: Message>(
    publisher: &Publisher<'_>,
    latest: &LatestBytes,
    m: &M,
) -> Result<usize, ProtoError> {
    let bytes = encode_checked(m)?;
    let len = bytes.len();
    *latest.lock().unwrap_or_else(PoisonError::into_inner) = Some(bytes.clone());
    publisher.put(bytes).await.map_err(|e| {
        ProtoError::zenoh(format!("put {} on {}", M::NAME, publisher.key_expr()), e)
    })?;
    Ok(len)
}

/// How long a put may still take once a stop was asked for: ample for one that is merely slow,
/// short enough that a stop request is honoured while the link is congested or cut.
pub const STOP_GRACE: Duration = Duration::from_secs(2);

/// Validates, encodes and puts `m` (and makes it what `latest` serves, when given), unless a stop
/// is asked for while the put is blocked. Returns the payload size, or `None` when the put was
/// abandoned: it still waits in its thread, the caller goes on to stop.
///
/// Zenoh resolves a put synchronously, and with `CongestionControl::Block` it waits for queue
/// space, for minutes on a congested link ([`crate::BLOCK_WAIT_BEFORE_CLOSE_US`]); so the put runs
/// on a thread of its own while this one watches `stop`, giving it [`STOP_GRACE`] after a stop.
pub fn put_unless_stopped<M: Message>(
    publisher: &Arc<Publisher<'static>>,
    latest: Option<&LatestBytes>,
    m: &M,
    stop: &AtomicBool,
) -> Result<Option<usize>, ProtoError> {
    let bytes = encode_checked(m)?;
    let len = bytes.len();
    if let Some(latest) = latest {
        *latest.lock().unwrap_or_else(PoisonError::into_inner) = Some(bytes.clone());
    }
    let p = Arc::clone(publisher);
    let what = || format!("put {} on {}", M::NAME, publisher.key_expr());
    match unless_stopped(move || p.put(bytes).wait(), stop, STOP_GRACE) {
        Finished::Done(res) => res
            .map(|()| Some(len))
            .map_err(|e| ProtoError::zenoh(what(), e)),
        Finished::Abandoned => {
            tracing::warn!(
                key = %publisher.key_expr(),
                "stopping while a put of {} is blocked: it is abandoned",
                M::NAME
            );
            Ok(None)
        }
        Finished::Lost => Err(ProtoError::zenoh(
            what(),
            "the put thread ended without a result",
        )),
    }
}

/// Closes `session`, waiting at most `limit`: over a cut link Zenoh's close blocks its thread for
/// the transport's lease (10 s) before it gives up on the peer, and a process asked to stop should
/// not wait that long. The close goes on in its own thread; returns whether it finished in time.
pub fn close_within(session: &Session, limit: Duration) -> bool {
    let s = session.clone();
    matches!(
        unless_stopped(
            move || s.close().wait().is_ok(),
            &AtomicBool::new(true),
            limit
        ),
        Finished::Done(true)
    )
}

/// How a job run by [`unless_stopped`] ended.
#[derive(Debug, PartialEq)]
pub enum Finished<T> {
    Done(T),
    /// A stop was asked for and the job had not finished `grace` later: it was left running.
    Abandoned,
    /// The job's thread could not start or ended without a result (it panicked).
    Lost,
}

/// Runs `job` on a thread of its own and waits for it, unless `stop` is set and the job is still
/// running `grace` after this noticed: then it returns and leaves the job to finish or block on.
pub fn unless_stopped<T: Send + 'static>(
    job: impl FnOnce() -> T + Send + 'static,
    stop: &AtomicBool,
    grace: Duration,
) -> Finished<T> {
    let (tx, rx) = std::sync::mpsc::sync_channel(1);
    let started = std::thread::Builder::new()
        .name("put".into())
        .spawn(move || {
            // The receiver is gone only if the caller stopped waiting: nothing to report to.
            let _ = tx.send(job());
        });
    if started.is_err() {
        return Finished::Lost;
    }
    let mut stop_seen: Option<Instant> = None;
    loop {
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(res) => return Finished::Done(res),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return Finished::Lost,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
        if stop.load(Ordering::Relaxed) {
            let since = *stop_seen.get_or_insert_with(Instant::now);
            if since.elapsed() >= grace {
                return Finished::Abandoned;
            }
        }
    }
}

/// Validates and encodes `m` into `latest` without publishing (e.g. the learner status).
pub fn store_latest<M: Message>(latest: &LatestBytes, m: &M) -> Result<usize, ProtoError> {
    let bytes = encode_checked(m)?;
    let len = bytes.len();
    *latest.lock().unwrap_or_else(PoisonError::into_inner) = Some(bytes);
    Ok(len)
}

/// Waits until at least one subscriber matches `publisher`. Zenoh routes a put only to
/// subscribers it already knows of, so a put made before the learner's subscription has
/// propagated goes nowhere; actors call this before their first batch.
pub async fn wait_for_subscribers(
    publisher: &Publisher<'_>,
    timeout: Duration,
) -> Result<(), ProtoError> {
    let start = Instant::now();
    loop {
        let status = publisher.matching_status().await.map_err(|e| {
            ProtoError::zenoh(format!("matching status of {}", publisher.key_expr()), e)
        })?;
        if status.matching() {
            return Ok(());
        }
        if start.elapsed() >= timeout {
            return Err(ProtoError::Timeout {
                operation: format!("waiting for a subscriber on {}", publisher.key_expr()),
                millis: timeout.as_millis() as u64,
            });
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// A decoded, validated message and the key it arrived on.
#[derive(Debug, Clone, PartialEq)]
pub struct Received<M> {
    pub key: String,
    pub msg: M,
}

/// Payload bytes a [`MessageQueue`] holds at most (a message larger than that still gets in when
/// the queue is empty): the message count alone would let 256 messages of the protocol's
/// 256 MiB limit hold 64 GiB.
pub const QUEUE_BYTES: usize = 512 << 20;

#[derive(Default)]
struct QueueStats {
    accepted: AtomicU64,
    superseded: AtomicU64,
    /// Payload bytes of the messages queued now, and a wake-up for a callback waiting for room.
    bytes: Mutex<usize>,
    room: std::sync::Condvar,
    rejected: Mutex<BTreeMap<String, u64>>,
}

impl QueueStats {
    fn lock_bytes(&self) -> std::sync::MutexGuard<'_, usize> {
        self.bytes.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// A consumer took messages of `size` bytes in all out of the queue.
    fn release(&self, size: usize) {
        if size > 0 {
            *self.lock_bytes() -= size;
            self.room.notify_all();
        }
    }

    fn reject(&self, key: &str, err: &ProtoError) {
        let mut rejected = self.rejected.lock().unwrap_or_else(PoisonError::into_inner);
        let count = rejected.entry(err.reason().to_owned()).or_insert(0);
        *count += 1;
        // 1st, 2nd, 4th, 8th... of each reason: a flood of garbage cannot flood the log.
        if count.is_power_of_two() {
            tracing::warn!(
                key,
                reason = err.reason(),
                count = *count,
                "rejected message: {err}"
            );
        }
    }
}

/// A subscription that decodes and validates in Zenoh's receive callback and hands messages over
/// through a queue bounded in messages and in payload bytes ([`QUEUE_BYTES`]). What fails to
/// decode is dropped, counted by [`ProtoError::reason`] and logged. When the queue is full,
/// [`MessageQueue::subscribe`] blocks the callback (back-pressure, see the module docs) and
/// [`MessageQueue::subscribe_latest`] drops the oldest queued message.
pub struct MessageQueue<M> {
    // Declared before the subscriber so it drops first: dropping the receiver wakes a callback
    // blocked on a full queue before the subscriber is undeclared.
    rx: flume::Receiver<(Received<M>, usize)>,
    stats: Arc<QueueStats>,
    capacity: usize,
    _subscriber: Subscriber<()>,
}

/// What the receive callback does when the queue is full.
#[derive(Clone, Copy)]
enum WhenFull {
    Block,
    DropOldest,
}

impl<M: Message + Send + 'static> MessageQueue<M> {
    /// Subscribes to `key_expr` (wildcards allowed) with a queue of `capacity` messages (≥ 1);
    /// a full queue blocks Zenoh's receive callback, so nothing is dropped. For experience and ΔQ.
    ///
    /// The consumer must keep draining: while this queue is full, nothing else arriving on the
    /// same link (other keys, query replies) is read either.
    pub async fn subscribe(
        session: &Session,
        key_expr: &str,
        capacity: usize,
    ) -> Result<Self, ProtoError> {
        Self::declare(session, key_expr, capacity, WhenFull::Block).await
    }

    /// Like [`MessageQueue::subscribe`], but a full queue drops its oldest message (counted by
    /// [`MessageQueue::superseded`]) instead of blocking. For weights, where only the newest
    /// matters: an actor busy putting experience never stalls the learner's weights stream,
    /// which would otherwise be a back-pressure cycle.
    pub async fn subscribe_latest(
        session: &Session,
        key_expr: &str,
        capacity: usize,
    ) -> Result<Self, ProtoError> {
        Self::declare(session, key_expr, capacity, WhenFull::DropOldest).await
    }

    async fn declare(
        session: &Session,
        key_expr: &str,
        capacity: usize,
        when_full: WhenFull,
    ) -> Result<Self, ProtoError> {
        if capacity == 0 {
            return Err(ProtoError::Invalid {
                field: "capacity".into(),
                detail: "a message queue needs room for at least 1 message".into(),
            });
        }
        let (tx, rx) = flume::bounded(capacity);
        let stats = Arc::new(QueueStats::default());
        let sink = Sink {
            tx,
            oldest: matches!(when_full, WhenFull::DropOldest).then(|| rx.clone()),
            stats: stats.clone(),
        };
        let subscriber = session
            .declare_subscriber(parse_key(key_expr)?)
            .callback(move |sample: Sample| sink.deliver(sample))
            .await
            .map_err(|e| ProtoError::zenoh(format!("declare subscriber on {key_expr}"), e))?;
        Ok(MessageQueue {
            rx,
            stats,
            capacity,
            _subscriber: subscriber,
        })
    }
}

/// The callback's end of a [`MessageQueue`].
struct Sink<M> {
    tx: flume::Sender<(Received<M>, usize)>,
    /// Set for drop-oldest queues: lets the callback make room.
    oldest: Option<flume::Receiver<(Received<M>, usize)>>,
    stats: Arc<QueueStats>,
}

impl<M: Message> Sink<M> {
    fn deliver(&self, sample: Sample) {
        let key = sample.key_expr().as_str().to_owned();
        if sample.kind() == SampleKind::Delete {
            let err = ProtoError::Invalid {
                field: "sample".into(),
                detail: "delete, not a put".into(),
            };
            self.stats.reject(&key, &err);
            return;
        }
        let bytes = sample.payload().to_bytes();
        match decode_from::<M>(&key, &bytes) {
            Ok(msg) => {
                self.stats.accepted.fetch_add(1, Ordering::Relaxed);
                self.push(Received { key, msg }, bytes.len());
            }
            Err(err) => self.stats.reject(&key, &err),
        }
    }
}

impl<M> Sink<M> {
    fn push(&self, item: Received<M>, size: usize) {
        let Some(oldest) = &self.oldest else {
            self.wait_for_room(size);
            // Blocks while the queue is full; errors only when the queue was dropped.
            if self.tx.send((item, size)).is_err() {
                self.stats.release(size);
            }
            return;
        };
        self.drop_oldest_for(oldest, size);
        let mut item = (item, size);
        loop {
            match self.tx.try_send(item) {
                Ok(()) => return,
                Err(flume::TrySendError::Full(back)) => {
                    item = back;
                    if let Ok((_, s)) = oldest.try_recv() {
                        self.stats.release(s);
                        self.stats.superseded.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Err(flume::TrySendError::Disconnected(_)) => {
                    self.stats.release(size);
                    return;
                }
            }
        }
    }

    /// Blocks until `size` more payload bytes fit within [`QUEUE_BYTES`] (or the queue is empty,
    /// or its consumer is gone), then counts them in.
    fn wait_for_room(&self, size: usize) {
        let mut queued = self.stats.lock_bytes();
        while *queued > 0 && *queued + size > QUEUE_BYTES && !self.tx.is_disconnected() {
            queued = self
                .stats
                .room
                .wait_timeout(queued, Duration::from_millis(100))
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
        *queued += size;
    }

    /// Drops the oldest messages until `size` more bytes fit (drop-oldest queues), counts them in.
    fn drop_oldest_for(&self, oldest: &flume::Receiver<(Received<M>, usize)>, size: usize) {
        loop {
            let over = {
                let queued = self.stats.lock_bytes();
                *queued > 0 && *queued + size > QUEUE_BYTES
            };
            if !over {
                break;
            }
            match oldest.try_recv() {
                Ok((_, s)) => {
                    self.stats.release(s);
                    self.stats.superseded.fetch_add(1, Ordering::Relaxed);
                }
                Err(_) => break,
            }
        }
        *self.stats.lock_bytes() += size;
    }
}

impl<M> MessageQueue<M> {
    fn taken(&self, (item, size): (Received<M>, usize)) -> Received<M> {
        self.stats.release(size);
        item
    }

    /// The next message if one is waiting.
    pub fn try_recv(&self) -> Option<Received<M>> {
        self.rx.try_recv().ok().map(|i| self.taken(i))
    }

    /// Waits for the next message; `None` once the subscription has ended (session closed).
    pub async fn recv(&self) -> Option<Received<M>> {
        self.rx.recv_async().await.ok().map(|i| self.taken(i))
    }

    /// Up to `max` waiting messages, without waiting.
    pub fn drain(&self, max: usize) -> Vec<Received<M>> {
        let items: Vec<_> = self.rx.try_iter().take(max).collect();
        items.into_iter().map(|i| self.taken(i)).collect()
    }

    /// Payload bytes of the messages waiting.
    pub fn queued_bytes(&self) -> usize {
        *self.stats.lock_bytes()
    }

    /// Messages waiting in the queue.
    pub fn len(&self) -> usize {
        self.rx.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rx.is_empty()
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Messages that decoded and validated (including those still queued).
    pub fn accepted(&self) -> u64 {
        self.stats.accepted.load(Ordering::Relaxed)
    }

    /// Messages a drop-oldest queue discarded because a newer one arrived while it was full.
    pub fn superseded(&self) -> u64 {
        self.stats.superseded.load(Ordering::Relaxed)
    }

    /// Messages refused so far, by [`ProtoError::reason`].
    pub fn rejected(&self) -> BTreeMap<String, u64> {
        self.stats
            .rejected
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }
}

/// Asks the queryable(s) on `key` for their latest message. `Ok(None)`: nobody answered within
/// `timeout` (or none has anything yet). With several answers the first valid one wins; if all
/// answers were invalid, the last error is returned.
pub async fn fetch_latest<M: Message>(
    session: &Session,
    key: &str,
    timeout: Duration,
) -> Result<Option<M>, ProtoError> {
    let replies = session
        .get(parse_key(key)?)
        .timeout(timeout)
        .await
        .map_err(|e| ProtoError::zenoh(format!("get {key}"), e))?;
    let mut last_err = None;
    while let Ok(reply) = replies.recv_async().await {
        match reply.result() {
            Ok(sample) => {
                match decode_from::<M>(sample.key_expr().as_str(), &sample.payload().to_bytes()) {
                    Ok(m) => return Ok(Some(m)),
                    Err(e) => last_err = Some(e),
                }
            }
            Err(e) => {
                let detail = String::from_utf8_lossy(&e.payload().to_bytes()).into_owned();
                last_err = Some(ProtoError::Zenoh {
                    operation: format!("get {key}"),
                    detail,
                });
            }
        }
    }
    last_err.map_or(Ok(None), Err)
}

/// Declares a queryable on `key` that answers every query with the bytes in `latest` (no answer
/// while it is `None`). Keep the returned value alive for as long as it should answer.
pub async fn serve_latest(
    session: &Session,
    key: &str,
    latest: LatestBytes,
) -> Result<Queryable<()>, ProtoError> {
    let reply_key = parse_key(key)?;
    let cb_key = reply_key.clone();
    session
        .declare_queryable(reply_key)
        .callback(move |query| {
            let bytes = latest
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .clone();
            if let Some(bytes) = bytes
                && let Err(e) = query.reply(cb_key.clone(), bytes).wait()
            {
                tracing::warn!(key = %cb_key, "reply to query failed: {e}");
            }
        })
        .await
        .map_err(|e| ProtoError::zenoh(format!("declare queryable on {key}"), e))
}

/// Declares the actor's liveliness token `atoc/<run>/alive/<actor>`; it vanishes when dropped or
/// when the process dies.
pub async fn declare_alive(
    session: &Session,
    run: &str,
    actor: &str,
) -> Result<LivelinessToken, ProtoError> {
    let key = keys::checked(&[("run", run), ("actor", actor)], || {
        keys::alive(run, actor)
    })?;
    session
        .liveliness()
        .declare_token(parse_key(&key)?)
        .await
        .map_err(|e| ProtoError::zenoh(format!("declare liveliness token {key}"), e))
}

/// The actors of `run` whose liveliness tokens are visible now, sorted.
pub async fn alive_actors(
    session: &Session,
    run: &str,
    timeout: Duration,
) -> Result<Vec<String>, ProtoError> {
    let key = keys::alive_all(run);
    let replies = session
        .liveliness()
        .get(parse_key(&key)?)
        .timeout(timeout)
        .await
        .map_err(|e| ProtoError::zenoh(format!("liveliness get {key}"), e))?;
    let mut actors = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result()
            && let Some(actor) = sample.key_expr().as_str().rsplit('/').next()
        {
            actors.push(actor.to_owned());
        }
    }
    actors.sort();
    actors.dedup();
    Ok(actors)
}

fn parse_key(key: &str) -> Result<KeyExpr<'static>, ProtoError> {
    KeyExpr::new(key.to_owned()).map_err(|e| ProtoError::Key {
        key: key.to_owned(),
        detail: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sink(drop_oldest: bool) -> (Sink<u8>, flume::Receiver<(Received<u8>, usize)>) {
        let (tx, rx) = flume::bounded(8);
        let sink = Sink {
            tx,
            oldest: drop_oldest.then(|| rx.clone()),
            stats: Arc::new(QueueStats::default()),
        };
        (sink, rx)
    }

    fn item(n: u8) -> Received<u8> {
        Received {
            key: "k".into(),
            msg: n,
        }
    }

    #[test]
    fn queues_hold_at_most_their_byte_budget_blocking_or_dropping_the_oldest() {
        let big = QUEUE_BYTES / 2 + 1;
        // Drop-oldest: the second big message pushes the first out.
        let (s, rx) = sink(true);
        s.push(item(1), big);
        s.push(item(2), big);
        assert_eq!(s.stats.superseded.load(Ordering::Relaxed), 1);
        assert_eq!(*s.stats.lock_bytes(), big);
        assert_eq!(rx.try_recv().unwrap().0.msg, 2);
        // Blocking: the second big message waits until the consumer takes the first.
        let (s, rx) = sink(false);
        let s = Arc::new(s);
        s.push(item(1), big);
        let pusher = {
            let s = Arc::clone(&s);
            std::thread::spawn(move || s.push(item(2), big))
        };
        std::thread::sleep(Duration::from_millis(300));
        assert_eq!(rx.len(), 1, "the second push waits for room");
        let (first, size) = rx.recv().unwrap();
        s.stats.release(size);
        pusher.join().unwrap();
        assert_eq!((first.msg, rx.len()), (1, 1));
        // A message larger than the whole budget still gets into an empty queue.
        let (s, rx) = sink(false);
        s.push(item(3), QUEUE_BYTES * 2);
        assert_eq!(rx.len(), 1);
    }

    #[test]
    fn a_blocked_job_is_abandoned_one_grace_after_a_stop_and_a_quick_one_finishes() {
        let stop = Arc::new(AtomicBool::new(false));
        let (setter, flag) = (Arc::clone(&stop), Arc::clone(&stop));
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(300));
            setter.store(true, Ordering::Relaxed);
        });
        let t = Instant::now();
        // Blocks for good, as a put to a cut link does.
        let r = unless_stopped(
            || std::thread::sleep(Duration::from_secs(3600)),
            &flag,
            Duration::from_millis(200),
        );
        assert_eq!(r, Finished::Abandoned);
        let took = t.elapsed();
        assert!(
            (Duration::from_millis(500)..Duration::from_secs(5)).contains(&took),
            "stop at 0.3 s + grace 0.2 s, returned after {took:?}"
        );
        // Once stopped, a job that finishes within the grace still reports its result.
        let r = unless_stopped(|| 7, &flag, Duration::from_millis(200));
        assert_eq!(r, Finished::Done(7));
        assert_eq!(
            unless_stopped(|| panic!("job dies"), &AtomicBool::new(false), STOP_GRACE),
            Finished::<()>::Lost
        );
    }
}
