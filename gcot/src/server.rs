//! The service's accept loop and connection tasks: HTTP/1 from hyper, with the deadlines,
//! the cap and the evictions of [`connections`](crate::connections), so hostile or
//! broken clients cannot starve valid ones.
//!
//! Each accepted connection gets a place from [`Connections::admit`] (evicting the
//! connection that has waited longest for headers when the cap is reached) and a task that
//! serves it with hyper until it ends, its deadline passes, it is evicted or the service
//! shuts down. An accept error — typically EMFILE/ENFILE, no file descriptor left — never
//! ends the service: the loop backs off [`ACCEPT_BACKOFF`] and accepts again, and logs at
//! most one line a second, with the count.

use std::convert::Infallible;
use std::fmt::Display;
use std::future::Future;
use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::body::Body;
use axum::http::Request;
use axum::response::Response;
use hyper::body::Incoming;
use hyper::server::conn::http1;
use hyper::service::Service;
use hyper_util::rt::TokioIo;
use hyper_util::service::TowerToHyperService;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::task::JoinSet;
use tokio::time::Instant;

use crate::connections::{Admission, Connection, ConnectionLimits, Connections, Open};

/// The pause after an accept error that is not about one connection (no file descriptor
/// or memory left), so the loop does not spin while the cause lasts.
pub(crate) const ACCEPT_BACKOFF: Duration = Duration::from_millis(100);

/// Least time between two log lines about the same kind of event (accept errors,
/// evictions).
const LOG_EVERY: Duration = Duration::from_secs(1);

/// Serves `app` on `listener` under `limits` until `shutdown` completes; then stops
/// accepting, lets busy connections finish their request, closes the others and returns
/// once every connection is closed.
pub(crate) async fn run(
    listener: TcpListener,
    app: Router,
    limits: ConnectionLimits,
    shutdown: impl Future<Output = ()>,
) {
    let connections = Connections::new(limits);
    let (closing, closed) = watch::channel(());
    let mut tasks = JoinSet::new();
    let mut accept_errors = Tally::new("accept failed; backing off");
    let mut evictions = Tally::new(
        "connection cap reached: closed the connections that had waited longest for headers",
    );
    tokio::pin!(shutdown);
    loop {
        // A finished connection may free the descriptor an accept was short of: the
        // accept (and its back-off) starts again at once.
        let stream = tokio::select! {
            () = &mut shutdown => break,
            Some(_) = tasks.join_next() => continue,
            stream = accept(&listener, &mut accept_errors) => stream,
        };
        let (place, admission) = tokio::select! {
            () = &mut shutdown => break,
            admitted = connections.admit() => admitted,
        };
        if admission == Admission::Evicted {
            evictions.count(&format_args!("{} connections open", limits.max_connections));
        }
        tasks.spawn(serve_connection(stream, place, app.clone(), closed.clone()));
    }
    drop(listener);
    drop(closing);
    while tasks.join_next().await.is_some() {}
}

/// The next accepted connection. Accept errors are counted in `errors`, and unless one
/// concerns only the connection being accepted, followed by [`ACCEPT_BACKOFF`].
async fn accept(listener: &TcpListener, errors: &mut Tally) -> TcpStream {
    loop {
        match listener.accept().await {
            Ok((stream, _)) => return stream,
            Err(error) if concerns_one_connection(&error) => {
                tracing::debug!(%error, "a connection went away before it was accepted");
            }
            Err(error) => {
                errors.count(&error);
                tokio::time::sleep(ACCEPT_BACKOFF).await;
            }
        }
    }
}

/// Whether an accept error concerns only the connection being accepted (it went away
/// before it was accepted), so the next accept may go ahead at once.
fn concerns_one_connection(error: &io::Error) -> bool {
    matches!(
        error.kind(),
        io::ErrorKind::ConnectionAborted
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::ConnectionRefused
            | io::ErrorKind::Interrupted
    )
}

/// Serves one connection with hyper until it ends, must close (deadline passed, evicted)
/// or — once `closing` ends — is done with its request.
async fn serve_connection(
    stream: TcpStream,
    place: Open,
    app: Router,
    mut closing: watch::Receiver<()>,
) {
    let connection = Arc::clone(place.connection());
    let mut http = http1::Builder::new();
    // The connection's deadlines are kept here, not by hyper: its header timer also runs
    // while a keep-alive connection is idle, and could not tell the two timeouts apart.
    http.header_read_timeout(None);
    let app = Tracked {
        app: TowerToHyperService::new(app),
        connection: Arc::clone(&connection),
    };
    let served = http.serve_connection(TokioIo::new(stream), app);
    tokio::pin!(served);
    let mut shutting_down = false;
    loop {
        tokio::select! {
            result = served.as_mut() => {
                if let Err(error) = result {
                    tracing::debug!(%error, "connection ended with an error");
                }
                break;
            }
            () = connection.changed_or_due() => {
                if connection.must_close(Instant::now()) {
                    tracing::debug!("connection closed: evicted, or no request headers in time");
                    break;
                }
            }
            _ = closing.changed(), if !shutting_down => {
                served.as_mut().graceful_shutdown();
                shutting_down = true;
            }
        }
    }
    drop(place);
}

/// The app as hyper's service on one connection, marking the connection busy from each
/// request's headers to its reply.
struct Tracked {
    app: TowerToHyperService<Router>,
    connection: Arc<Connection>,
}

impl Service<Request<Incoming>> for Tracked {
    type Response = Response;
    type Error = Infallible;
    type Future = Pin<Box<dyn Future<Output = Result<Response, Infallible>> + Send>>;

    fn call(&self, request: Request<Incoming>) -> Self::Future {
        let busy = self.connection.start_request();
        let reply = self.app.call(request.map(Body::new));
        Box::pin(async move {
            let reply = reply.await;
            drop(busy);
            reply
        })
    }
}

/// Events of one kind, logged at most once every [`LOG_EVERY`] with how many there were.
struct Tally {
    what: &'static str,
    unlogged: u64,
    logged_at: Option<Instant>,
}

impl Tally {
    fn new(what: &'static str) -> Self {
        Self {
            what,
            unlogged: 0,
            logged_at: None,
        }
    }

    /// Counts one event, and logs the count with `detail` (the latest event's) when the
    /// last line is [`LOG_EVERY`] old.
    fn count(&mut self, detail: &dyn Display) {
        self.unlogged += 1;
        if self.logged_at.is_some_and(|at| at.elapsed() < LOG_EVERY) {
            return;
        }
        tracing::warn!(count = self.unlogged, detail = %detail, "{}", self.what);
        self.unlogged = 0;
        self.logged_at = Some(Instant::now());
    }
}
