//! The daemon's events as the demo sees them: a tracing layer taps them off the log
//! ([`init_logging`]), and the report keeps them as [`EventRecord`]s.

use serde::Serialize;
use std::fmt::{self, Write as _};
use std::io::{self, IsTerminal};
use tokio::sync::mpsc;
use tracing::Level;
use tracing::field::{Field, Visit};
use tracing_subscriber::filter::{EnvFilter, Targets};
use tracing_subscriber::layer::{Context, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{Layer, Registry};

/// The tracing target of daemon events ([`crate::events`]).
const EVENT_TARGET: &str = "serpd::event";
/// Events queued between the daemon's tasks and the demo.
const EVENT_QUEUE: usize = 256;

/// The daemon's events as the demo receives them from the log ([`init_logging`]).
pub struct EventTap(pub(super) mpsc::Receiver<Logged>);

/// One daemon event taken from the log.
#[derive(Debug)]
pub(super) struct Logged {
    level: Level,
    text: String,
}

/// A tracing layer that hands the daemon's events to the demo (dropped when it lags).
struct Tap(mpsc::Sender<Logged>);

impl<S: tracing::Subscriber> Layer<S> for Tap {
    fn on_event(&self, event: &tracing::Event<'_>, _: Context<'_, S>) {
        let mut message = Message(String::new());
        event.record(&mut message);
        let _ = self.0.try_send(Logged {
            level: *event.metadata().level(),
            text: message.0,
        });
    }
}

/// Collects an event's `message` field.
struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        }
    }
}

/// Installs the demo's log subscriber: tracing on stderr as for `serpd run` (`RUST_LOG`,
/// default `info`; JSON lines if `json`), plus a tap that hands every daemon event to the
/// demo, whatever `RUST_LOG` says.
pub fn init_logging(json: bool) -> EventTap {
    let (tx, rx) = mpsc::channel(EVENT_QUEUE);
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let stderr = tracing_subscriber::fmt::layer().with_writer(io::stderr);
    let logs: Box<dyn Layer<Registry> + Send + Sync> = if json {
        stderr.json().boxed()
    } else {
        stderr.with_ansi(io::stderr().is_terminal()).boxed()
    };
    let events = Targets::new().with_target(EVENT_TARGET, Level::INFO);
    let _ = tracing_subscriber::registry()
        .with(logs.with_filter(filter))
        .with(Tap(tx).with_filter(events))
        .try_init();
    EventTap(rx)
}

/// The report's name of an event's severity (the log level it was written at).
fn severity(level: Level) -> &'static str {
    match level {
        Level::ERROR => "critical",
        Level::WARN => "warning",
        _ => "info",
    }
}

/// A daemon event in the report.
#[derive(Clone, Debug, Serialize)]
pub(super) struct EventRecord {
    /// Sim time when the demo saw it [s].
    t: f64,
    severity: &'static str,
    text: String,
}

impl EventRecord {
    /// `logged`, seen at sim time `t` [s].
    pub(super) fn new(t: f64, logged: Logged) -> EventRecord {
        EventRecord {
            t,
            severity: severity(logged.level),
            text: logged.text,
        }
    }
}

impl fmt::Display for EventRecord {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "t={:6.1} s  event [{}] {}",
            self.t, self.severity, self.text
        )
    }
}
