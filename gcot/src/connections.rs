//! The service's open connections: what each one is doing, when it must be closed, and
//! which one to close when the cap on open connections is reached.
//!
//! A connection is either *waiting* for a request's headers — since it was accepted
//! (then it has [`ConnectionLimits::header_timeout`]) or since its last reply (a keep-alive
//! connection, [`ConnectionLimits::idle_timeout`]) — or *busy* with a request, from its
//! complete headers to its reply. A waiting connection past its deadline is closed without
//! a reply. When [`Connections::admit`] finds the cap reached it closes the connection that
//! has waited longest (a slowloris client holding a socket with partial headers, or an idle
//! keep-alive one) to make room; busy connections are never closed to make room, so when
//! every connection is busy the newcomer waits until one is not.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use tokio::sync::Notify;
use tokio::time::Instant;

/// When connections must have sent their headers, and how many may be open.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ConnectionLimits {
    /// Time from accept to a new connection's complete first request headers.
    pub header_timeout: Duration,
    /// Time from a reply to the complete headers of the connection's next request.
    pub idle_timeout: Duration,
    /// Most connections open at once (at least 1).
    pub max_connections: usize,
}

/// What a connection is doing.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    /// Waiting for a request's headers since `since`; closed at `since + limit`.
    Waiting { since: Instant, limit: Duration },
    /// Serving a request: from its complete headers to its reply.
    Busy,
    /// To be closed (timed out or evicted): it never becomes busy again.
    Closing,
}

/// One open connection, shared by its task, its requests and the registry.
pub(crate) struct Connection {
    phase: Mutex<Phase>,
    /// Wakes the connection's task (its only waiter) when its phase changed.
    wake: Notify,
    idle_timeout: Duration,
    /// The registry's notice that a connection stopped being busy or closed.
    freed: Arc<Notify>,
}

impl Connection {
    /// When the connection must be closed unless a request's headers complete; `None`
    /// while it is busy, `Some(now or earlier)` once it is closing.
    pub(crate) fn deadline(&self) -> Option<Instant> {
        match *lock(&self.phase) {
            Phase::Waiting { since, limit } => Some(since + limit),
            Phase::Busy => None,
            Phase::Closing => Some(Instant::now()),
        }
    }

    /// Waits until the connection's phase changes (or changed since the last wait) or
    /// its deadline passes, whichever is first.
    pub(crate) async fn changed_or_due(&self) {
        let deadline = self.deadline();
        let due = async {
            match deadline {
                Some(deadline) => tokio::time::sleep_until(deadline).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            () = self.wake.notified() => {}
            () = due => {}
        }
    }

    /// Whether the connection is to be closed at `now`: evicted, or waiting past its
    /// deadline (then it is marked closing, so no request can start on it any more).
    pub(crate) fn must_close(&self, now: Instant) -> bool {
        let mut phase = lock(&self.phase);
        let expired = match *phase {
            Phase::Waiting { since, limit } => since + limit <= now,
            Phase::Busy => false,
            Phase::Closing => true,
        };
        if expired {
            *phase = Phase::Closing;
        }
        expired
    }

    /// Marks the connection busy with a request until the returned guard is dropped (the
    /// request answered or abandoned); then it waits for the next one, for the idle
    /// timeout. A closing connection stays closing.
    pub(crate) fn start_request(self: &Arc<Self>) -> Busy {
        self.set(|phase| (*phase != Phase::Closing).then_some(Phase::Busy));
        Busy(Arc::clone(self))
    }

    /// Applies `change` to the phase when it gives a new one, then wakes the task and the
    /// accept loop.
    fn set(&self, change: impl FnOnce(&Phase) -> Option<Phase>) {
        let mut phase = lock(&self.phase);
        if let Some(new) = change(&phase) {
            *phase = new;
            drop(phase);
            self.wake.notify_one();
            self.freed.notify_one();
        }
    }

    /// Marks a waiting connection closing and wakes its task; whether it was waiting.
    fn evict(&self) -> bool {
        let mut phase = lock(&self.phase);
        if !matches!(*phase, Phase::Waiting { .. }) {
            return false;
        }
        *phase = Phase::Closing;
        drop(phase);
        self.wake.notify_one();
        true
    }

    /// Since when the connection has been waiting for headers, if it is.
    fn waiting_since(&self) -> Option<Instant> {
        match *lock(&self.phase) {
            Phase::Waiting { since, .. } => Some(since),
            Phase::Busy | Phase::Closing => None,
        }
    }
}

/// A request in progress on a connection; dropping it ends the request.
pub(crate) struct Busy(Arc<Connection>);

impl Drop for Busy {
    fn drop(&mut self) {
        let idle_timeout = self.0.idle_timeout;
        self.0.set(|phase| {
            (*phase == Phase::Busy).then(|| Phase::Waiting {
                since: Instant::now(),
                limit: idle_timeout,
            })
        });
    }
}

/// The open connections and their cap.
pub(crate) struct Connections {
    limits: ConnectionLimits,
    open: Mutex<Registry>,
    /// Notified when a connection stops being busy or closes (the accept loop waits on it
    /// when every connection is busy).
    freed: Arc<Notify>,
}

/// The open connections by id.
#[derive(Default)]
struct Registry {
    next_id: u64,
    by_id: HashMap<u64, Arc<Connection>>,
}

impl Registry {
    /// Closes the connection that has waited longest for headers; false when none is
    /// waiting.
    fn evict_longest_waiting(&mut self) -> bool {
        loop {
            let oldest = self
                .by_id
                .iter()
                .filter_map(|(&id, connection)| Some((id, connection.waiting_since()?)))
                .min_by_key(|&(_, since)| since);
            let Some((id, _)) = oldest else {
                return false;
            };
            // It may have started a request since: then it is busy now, and kept.
            if self
                .by_id
                .get(&id)
                .is_some_and(|connection| connection.evict())
            {
                self.by_id.remove(&id);
                return true;
            }
        }
    }
}

/// How a connection got its place.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Admission {
    /// There was room.
    Room,
    /// The connection that had waited longest for headers was closed to make room.
    Evicted,
}

impl Connections {
    /// No connections yet, under `limits`.
    pub(crate) fn new(limits: ConnectionLimits) -> Arc<Self> {
        Arc::new(Self {
            limits,
            open: Mutex::new(Registry::default()),
            freed: Arc::new(Notify::new()),
        })
    }

    /// A place for a newly accepted connection, waiting for its headers from now: at once
    /// when there is room or a waiting connection to evict, else once a connection stops
    /// being busy.
    pub(crate) async fn admit(self: &Arc<Self>) -> (Open, Admission) {
        loop {
            if let Some(admitted) = self.try_admit() {
                return admitted;
            }
            // A notice given since the check is kept by `Notify`, so none is missed.
            self.freed.notified().await;
        }
    }

    /// Connections open now.
    #[cfg(test)]
    fn count(&self) -> usize {
        lock(&self.open).by_id.len()
    }

    /// [`admit`](Self::admit) without waiting: `None` when every connection is busy.
    fn try_admit(self: &Arc<Self>) -> Option<(Open, Admission)> {
        let mut open = lock(&self.open);
        let mut admission = Admission::Room;
        if open.by_id.len() >= self.limits.max_connections.max(1) {
            if !open.evict_longest_waiting() {
                return None;
            }
            admission = Admission::Evicted;
        }
        let connection = Arc::new(Connection {
            phase: Mutex::new(Phase::Waiting {
                since: Instant::now(),
                limit: self.limits.header_timeout,
            }),
            wake: Notify::new(),
            idle_timeout: self.limits.idle_timeout,
            freed: Arc::clone(&self.freed),
        });
        let id = open.next_id;
        open.next_id += 1;
        open.by_id.insert(id, Arc::clone(&connection));
        let place = Open {
            connections: Arc::clone(self),
            id,
            connection,
        };
        Some((place, admission))
    }
}

/// A connection's place among the open ones; dropping it (when the connection closes)
/// frees the place.
pub(crate) struct Open {
    connections: Arc<Connections>,
    id: u64,
    connection: Arc<Connection>,
}

impl Open {
    /// The connection's shared state.
    pub(crate) fn connection(&self) -> &Arc<Connection> {
        &self.connection
    }
}

impl Drop for Open {
    fn drop(&mut self) {
        lock(&self.connections.open).by_id.remove(&self.id);
        self.connections.freed.notify_one();
    }
}

/// Locks `mutex`, also after a panic elsewhere (every critical section here leaves the
/// state whole).
fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(PoisonError::into_inner)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn connections(max_connections: usize) -> Arc<Connections> {
        Connections::new(ConnectionLimits {
            header_timeout: Duration::from_secs(5),
            idle_timeout: Duration::from_secs(10),
            max_connections,
        })
    }

    #[tokio::test]
    async fn the_longest_waiting_connection_makes_room_and_busy_ones_never_do() {
        let open = connections(3);
        let (first, _) = open.admit().await;
        tokio::time::sleep(Duration::from_millis(2)).await;
        let (second, _) = open.admit().await;
        tokio::time::sleep(Duration::from_millis(2)).await;
        let (third, _) = open.admit().await;
        let _busy = first.connection().start_request();

        let (_fourth, admission) = open.admit().await;
        assert_eq!(admission, Admission::Evicted);
        assert_eq!(open.count(), 3);
        let now = Instant::now();
        assert!(
            second.connection().must_close(now),
            "the oldest waiting one goes"
        );
        assert!(!first.connection().must_close(now), "busy, older, but kept");
        assert!(!third.connection().must_close(now));
        // An evicted connection cannot start a request any more.
        let _late = second.connection().start_request();
        assert!(
            second
                .connection()
                .deadline()
                .is_some_and(|at| at <= Instant::now())
        );
    }

    /// Asserts `connection`'s deadline is `limit` after a moment between `before` and now.
    fn assert_deadline(connection: &Connection, before: Instant, limit: Duration) -> Instant {
        let deadline = connection.deadline().unwrap();
        assert!(before + limit <= deadline && deadline <= Instant::now() + limit);
        deadline
    }

    #[tokio::test]
    async fn deadlines_follow_the_header_and_idle_timeouts() {
        let open = connections(8);
        let accepted = Instant::now();
        let (place, _) = open.admit().await;
        let connection = place.connection();
        let header_deadline = assert_deadline(connection, accepted, Duration::from_secs(5));
        let busy = connection.start_request();
        assert_eq!(connection.deadline(), None);
        let long_after = header_deadline + Duration::from_secs(60);
        assert!(!connection.must_close(long_after), "busy: no deadline");
        let replied = Instant::now();
        drop(busy);
        let idle_deadline = assert_deadline(connection, replied, Duration::from_secs(10));
        assert!(!connection.must_close(idle_deadline - Duration::from_millis(1)));
        assert!(connection.must_close(idle_deadline));
        drop(place);
        assert_eq!(open.count(), 0);
    }

    #[tokio::test]
    async fn when_every_connection_is_busy_the_newcomer_waits_for_one() {
        let open = connections(1);
        let (place, _) = open.admit().await;
        let busy = place.connection().start_request();
        let waiting = tokio::spawn({
            let open = Arc::clone(&open);
            async move { open.admit().await.1 }
        });
        tokio::task::yield_now().await;
        assert!(
            !waiting.is_finished(),
            "admitted while every connection was busy"
        );
        drop(busy);
        assert_eq!(waiting.await.unwrap(), Admission::Evicted);
    }
}
