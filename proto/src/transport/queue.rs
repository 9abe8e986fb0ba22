//! Subscriptions that decode and validate in Zenoh's receive callback and hand messages over
//! through a queue bounded in messages and bytes.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use zenoh::Session;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};

use super::parse_key;
use crate::codec::{Message, decode_from};
use crate::error::ProtoError;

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
        if crate::worth_logging(*count) {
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
}
