//! Loud about missing perception: while the perception feed is silent — nothing accepted
//! for longer than `perception.stale_after`, or nothing yet since the start — a Warning
//! event (log, `serpd status`, STATUSTEXT) every [`WARN_PERIOD`], saying that goals are
//! refused meanwhile; when it comes back, one Notice. The control loop stops the robot on
//! stale perception by itself; this is what tells the operator why nothing moves.

use crate::events::Severity;
use crate::state::Shared;
use std::sync::Arc;
use std::time::Duration;
use tokio::time::{Instant, MissedTickBehavior, interval};

/// How often a silent feed is reported.
pub const WARN_PERIOD: Duration = Duration::from_secs(5);
/// How often the feed is looked at.
const CHECK_PERIOD: Duration = Duration::from_millis(250);

/// What to tell about the feed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Notice {
    /// Silent for `for_s` [s]; `ever` is false if nothing came since the start.
    Silent {
        /// Time since the last accepted datagram (or the start) [s].
        for_s: f64,
        /// Whether any datagram was ever accepted.
        ever: bool,
    },
    /// Datagrams come again after `silent_s` [s] of silence.
    Back {
        /// From the datagram before the silence to the first after it [s].
        silent_s: f64,
    },
}

/// The watch's state between looks.
#[derive(Clone, Copy, Debug)]
pub struct SilenceWatch {
    stale_after: Duration,
    started: Instant,
    /// When the last warning went out, while silent.
    warned_at: Option<Instant>,
    /// The last datagram before the silence (or the start).
    silent_from: Instant,
}

impl SilenceWatch {
    /// A watch started at `started`, calling the feed silent after `stale_after`.
    pub fn new(stale_after: Duration, started: Instant) -> Self {
        SilenceWatch {
            stale_after,
            started,
            warned_at: None,
            silent_from: started,
        }
    }

    /// Looks at the feed at `now`, its last datagram accepted at `last` (`None`: none yet);
    /// returns what to tell, if anything.
    pub fn look(&mut self, last: Option<Instant>, now: Instant) -> Option<Notice> {
        let since = last.unwrap_or(self.started);
        let quiet = now.saturating_duration_since(since);
        if quiet > self.stale_after {
            if self.warned_at.is_none() {
                self.silent_from = since;
            }
            let due = self
                .warned_at
                .is_none_or(|at| now.saturating_duration_since(at) >= WARN_PERIOD);
            if !due {
                return None;
            }
            self.warned_at = Some(now);
            return Some(Notice::Silent {
                for_s: quiet.as_secs_f64(),
                ever: last.is_some(),
            });
        }
        self.warned_at.take()?;
        let silent_s = since
            .saturating_duration_since(self.silent_from)
            .as_secs_f64();
        Some(Notice::Back { silent_s })
    }
}

/// Watches `shared`'s perception feed for good (see the module doc).
pub async fn run(shared: Arc<Shared>, stale_after: Duration) {
    let mut watch = SilenceWatch::new(stale_after, Instant::now());
    let mut looks = interval(CHECK_PERIOD);
    looks.set_missed_tick_behavior(MissedTickBehavior::Skip);
    loop {
        looks.tick().await;
        let last = shared.feed.lock().received;
        match watch.look(last, Instant::now()) {
            None => {}
            Some(Notice::Silent { for_s, ever: true }) => shared.events.emit(
                Severity::Warning,
                format_args!("no perception for {for_s:.0} s: goals refused"),
            ),
            Some(Notice::Silent { ever: false, .. }) => shared.events.emit(
                Severity::Warning,
                format_args!("no perception yet: goals refused"),
            ),
            Some(Notice::Back { silent_s }) => shared.events.emit(
                Severity::Notice,
                format_args!("perception back after {silent_s:.1} s"),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_silent_feed_is_told_every_period_and_its_return_once() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let mut w = SilenceWatch::new(Duration::from_millis(500), t0);
        assert_eq!(
            w.look(None, at(250)),
            None,
            "within stale_after of the start"
        );
        assert_eq!(
            w.look(None, at(750)),
            Some(Notice::Silent {
                for_s: 0.75,
                ever: false
            })
        );
        assert_eq!(w.look(None, at(3000)), None, "not again within the period");
        let again = w.look(None, at(5750));
        assert_eq!(
            again,
            Some(Notice::Silent {
                for_s: 5.75,
                ever: false
            })
        );
        assert_eq!(
            w.look(Some(at(6000)), at(6100)),
            Some(Notice::Back { silent_s: 6.0 })
        );
        assert_eq!(w.look(Some(at(6200)), at(6300)), None, "back is told once");
        // Fresh datagrams, then they stop: told at once, with the time since the last.
        assert_eq!(w.look(Some(at(6200)), at(6600)), None);
        assert_eq!(
            w.look(Some(at(6200)), at(7000)),
            Some(Notice::Silent {
                for_s: 0.8,
                ever: true
            })
        );
        assert_eq!(
            w.look(Some(at(9000)), at(9100)),
            Some(Notice::Back { silent_s: 2.8 })
        );
    }
}
