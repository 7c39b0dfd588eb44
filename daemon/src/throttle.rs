//! At most a few reports a second per cause: a flood of refused messages must not become a
//! flood of STATUSTEXTs and log lines. What is held back is counted and told with the next
//! report of that cause ("… (+1234 more)").

use std::time::{Duration, Instant};

/// Reports let through per cause in one window.
pub const PER_WINDOW: u32 = 2;
/// The window.
pub const WINDOW: Duration = Duration::from_secs(1);

/// One cause's window.
#[derive(Clone, Copy, Debug)]
struct Entry {
    cause: &'static str,
    started: Instant,
    sent: u32,
    held: u64,
}

/// Per-cause rate limiting of reports; causes are static names, so the table stays small.
#[derive(Debug, Default)]
pub struct Throttle {
    entries: Vec<Entry>,
}

impl Throttle {
    /// An empty throttle.
    pub fn new() -> Self {
        Throttle::default()
    }

    /// Whether a report of `cause` may go out at `now`: `Some(held)` with the number held back
    /// since the last one that went out, or `None` to hold this one back (it is counted).
    pub fn admit(&mut self, cause: &'static str, now: Instant) -> Option<u64> {
        let i = match self.entries.iter().position(|e| e.cause == cause) {
            Some(i) => i,
            None => {
                self.entries.push(Entry {
                    cause,
                    started: now,
                    sent: 0,
                    held: 0,
                });
                self.entries.len() - 1
            }
        };
        let entry = &mut self.entries[i];
        if now.saturating_duration_since(entry.started) >= WINDOW {
            entry.started = now;
            entry.sent = 0;
        }
        if entry.sent >= PER_WINDOW {
            entry.held += 1;
            return None;
        }
        entry.sent += 1;
        Some(std::mem::take(&mut entry.held))
    }
}

/// " (+N more)" for N held-back reports, else nothing.
pub fn more(held: u64) -> String {
    if held == 0 {
        String::new()
    } else {
        format!(" (+{held} more)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_becomes_a_few_reports_a_second_that_count_the_rest() {
        let mut throttle = Throttle::new();
        let t0 = Instant::now();
        let mut out = Vec::new();
        for i in 0..10_000u64 {
            let now = t0 + Duration::from_micros(i * 300); // 3 s of a 3.3 kHz flood
            if let Some(held) = throttle.admit("unsigned", now) {
                out.push(held);
            }
        }
        assert_eq!(out.len(), 6, "2 per second over 3 s: {out:?}");
        assert_eq!(out[..2], [0, 0]);
        assert!(
            out[2] > 3000 && out[4] > 3000,
            "the first report of a window counts what the last one held: {out:?}"
        );
        assert_eq!(
            throttle.admit("other cause", t0),
            Some(0),
            "causes are separate"
        );
        assert_eq!(more(0), "");
        assert_eq!(more(12), " (+12 more)");
    }
}
