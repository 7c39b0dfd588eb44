//! Operator-visible events: every failure, kill, parameter change and navigation milestone
//! is logged, kept among the last [`RECENT`] for `serpd status`, and queued for the operator
//! link, which sends it as a STATUSTEXT.
//!
//! An event's text is kept whole up to [`TEXT_LEN`] bytes — the log, `serpd status` and the
//! demo's report show all of it; only the STATUSTEXT is cut to its 50 bytes
//! ([`Event::statustext`]). Texts are built without heap allocation, so the control loop may
//! emit from its tick.

use heapless::Deque;
use heapless::String as Text;
use serde::Serialize;
use std::fmt::{self, Write};
use std::sync::{Arc, Mutex};
use tokio::sync::mpsc;
use tracing::{error, info, warn};

/// Longest event text kept [bytes]; longer texts are cut at a character boundary.
pub const TEXT_LEN: usize = 256;
/// STATUSTEXT's text length [bytes].
pub const STATUSTEXT_LEN: usize = 50;
/// How many of the latest events `serpd status` shows.
pub const RECENT: usize = 16;

/// How urgent an event is (MAV_SEVERITY subset).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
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
    text: Text<TEXT_LEN>,
}

impl Event {
    /// The whole text (at most [`TEXT_LEN`] bytes).
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The text as a STATUSTEXT carries it: the first [`STATUSTEXT_LEN`] bytes or fewer,
    /// cut at a character boundary.
    pub fn statustext(&self) -> &str {
        let mut end = self.text.len().min(STATUSTEXT_LEN);
        while !self.text.is_char_boundary(end) {
            end -= 1;
        }
        &self.text[..end]
    }
}

/// An event as `serpd status` reports it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Reported {
    /// Urgency.
    pub severity: Severity,
    /// The whole text.
    pub text: String,
}

/// The sending side; cheap to clone (clones share the queue and the recent events).
#[derive(Clone, Debug)]
pub struct Events {
    tx: mpsc::Sender<Event>,
    recent: Arc<Mutex<Deque<Event, RECENT>>>,
}

impl Events {
    /// An event queue holding up to `capacity` unsent events; later ones are logged but
    /// dropped from the link when it is full (the log keeps them all).
    pub fn new(capacity: usize) -> (Self, mpsc::Receiver<Event>) {
        let (tx, rx) = mpsc::channel(capacity);
        let recent = Arc::new(Mutex::new(Deque::new()));
        (Events { tx, recent }, rx)
    }

    /// Logs, keeps and queues an event.
    pub fn emit(&self, severity: Severity, args: fmt::Arguments<'_>) {
        let mut text = Text::new();
        let _ = Cut(&mut text).write_fmt(args);
        match severity {
            Severity::Info | Severity::Notice => info!(target: "serpd::event", "{text}"),
            Severity::Warning => warn!(target: "serpd::event", "{text}"),
            Severity::Critical => error!(target: "serpd::event", "{text}"),
        }
        let event = Event { severity, text };
        {
            let mut recent = crate::state::lock(&self.recent);
            if recent.is_full() {
                recent.pop_front();
            }
            let _ = recent.push_back(event.clone());
        }
        let _ = self.tx.try_send(event);
    }

    /// The last [`RECENT`] events, oldest first, with their whole texts.
    pub fn recent(&self) -> Vec<Reported> {
        crate::state::lock(&self.recent)
            .iter()
            .map(|e| Reported {
                severity: e.severity,
                text: e.text().to_owned(),
            })
            .collect()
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
    fn the_text_is_kept_whole_and_the_statustext_cut_at_fifty_bytes_on_a_char_boundary() {
        let (events, mut rx) = Events::new(4);
        let long = format!("ASE exhausted at {}", "é".repeat(60));
        events.emit(Severity::Warning, format_args!("{long}"));
        let e = rx.try_recv().unwrap();
        assert_eq!((e.text(), e.severity), (long.as_str(), Severity::Warning));
        // "ASE exhausted at " is 17 bytes, then 2 bytes a character: 49 fit, 51 would not.
        assert_eq!(e.statustext().len(), 49);
        assert_eq!(e.statustext(), &long[..49]);
        events.emit(Severity::Info, format_args!("goal {:.1} {:.1}", 1.0, 2.5));
        let e = rx.try_recv().unwrap();
        assert_eq!((e.text(), e.statustext()), ("goal 1.0 2.5", "goal 1.0 2.5"));
        let ascii = "x".repeat(80);
        events.emit(Severity::Info, format_args!("{ascii}"));
        assert_eq!(rx.try_recv().unwrap().statustext(), &ascii[..50]);
        events.emit(Severity::Info, format_args!("{}", "y".repeat(300)));
        assert_eq!(rx.try_recv().unwrap().text(), "y".repeat(TEXT_LEN));
    }

    #[test]
    fn status_keeps_the_last_sixteen_events_whole() {
        let (events, _rx) = Events::new(1);
        for i in 0..20 {
            events.emit(
                Severity::Notice,
                format_args!("event {i}: {}", "z".repeat(60)),
            );
        }
        let recent = events.recent();
        assert_eq!(recent.len(), RECENT, "the queue was full, status was not");
        assert!(recent[0].text.starts_with("event 4: "), "{:?}", recent[0]);
        assert_eq!(recent[15].text, format!("event 19: {}", "z".repeat(60)));
        assert_eq!(recent[15].severity, Severity::Notice);
    }
}
