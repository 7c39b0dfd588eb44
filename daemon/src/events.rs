//! Operator-visible events: every failure, kill, parameter change and navigation milestone
//! is logged and queued for the operator link, which sends it as a STATUSTEXT.
//!
//! Text is cut to STATUSTEXT's 50 characters and built without heap allocation, so the
//! control loop may emit from its tick.

use heapless::String as Text;
use std::fmt::{self, Write};
use tokio::sync::mpsc;
use tracing::{error, info, warn};

/// STATUSTEXT's text length [bytes].
pub const TEXT_LEN: usize = 50;

/// How urgent an event is (MAV_SEVERITY subset).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    /// Normal operation (goal accepted, reached).
    Info,
    /// Worth a look (parameter changed, hold).
    Notice,
    /// Something failed or was refused.
    Warning,
    /// Motion stopped for safety (kill, E-stop, lost feedback).
    Critical,
}

/// One event.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Urgency.
    pub severity: Severity,
    /// At most [`TEXT_LEN`] bytes, cut at a character boundary.
    pub text: Text<TEXT_LEN>,
}

/// The sending side; cheap to clone.
#[derive(Clone, Debug)]
pub struct Events {
    tx: mpsc::Sender<Event>,
}

impl Events {
    /// An event queue holding up to `capacity` unsent events; later ones are logged but
    /// dropped from the link when it is full (the log keeps them all).
    pub fn new(capacity: usize) -> (Self, mpsc::Receiver<Event>) {
        let (tx, rx) = mpsc::channel(capacity);
        (Events { tx }, rx)
    }

    /// Logs and queues an event.
    pub fn emit(&self, severity: Severity, args: fmt::Arguments<'_>) {
        let mut text = Text::new();
        let _ = Cut(&mut text).write_fmt(args);
        match severity {
            Severity::Info | Severity::Notice => info!(target: "serpd::event", "{text}"),
            Severity::Warning => warn!(target: "serpd::event", "{text}"),
            Severity::Critical => error!(target: "serpd::event", "{text}"),
        }
        let _ = self.tx.try_send(Event { severity, text });
    }
}

/// Writes into a fixed string, dropping what does not fit.
struct Cut<'a>(&'a mut Text<TEXT_LEN>);

impl Write for Cut<'_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        for ch in s.chars() {
            if self.0.push(ch).is_err() {
                break;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_text_is_cut_at_fifty_bytes_on_a_char_boundary() {
        let (events, mut rx) = Events::new(4);
        events.emit(Severity::Warning, format_args!("{}", "é".repeat(40)));
        let e = rx.try_recv().unwrap();
        assert_eq!((e.text.len(), e.severity), (50, Severity::Warning));
        events.emit(Severity::Info, format_args!("goal {:.1} {:.1}", 1.0, 2.5));
        assert_eq!(rx.try_recv().unwrap().text.as_str(), "goal 1.0 2.5");
    }
}
