//! Puts and closes that a stop request may abandon: Zenoh blocks its caller on a congested or cut
//! link, and a process asked to stop must still stop.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, PoisonError};
use std::time::{Duration, Instant};

use zenoh::Session;
use zenoh::Wait;
use zenoh::pubsub::Publisher;

use super::LatestBytes;
use crate::codec::{Message, encode_checked};
use crate::error::ProtoError;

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
enum Finished<T> {
    Done(T),
    /// A stop was asked for and the job had not finished `grace` later: it was left running.
    Abandoned,
    /// The job's thread could not start or ended without a result (it panicked).
    Lost,
}

/// Runs `job` on a thread of its own and waits for it, unless `stop` is set and the job is still
/// running `grace` after this noticed: then it returns and leaves the job to finish or block on.
fn unless_stopped<T: Send + 'static>(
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

#[cfg(test)]
mod tests {
    use super::*;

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
