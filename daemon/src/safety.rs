//! The arming state and the kill latch, and the one place that writes motion to the base.
//!
//! - Motion reaches the base only through [`Safety::command`], which holds the latch's lock
//!   while it checks and commands: a kill cannot slip between the check and the write.
//! - [`Safety::kill`] latches, zeroes the driver's setpoint under the same lock, then puts a
//!   stop frame on the bus at once (the caller's task, not the next control tick).
//! - A latched kill clears only on [`Safety::arm`], an explicit arm; flight termination
//!   ([`Safety::terminate`]) never clears until the daemon restarts. Arming never resumes a
//!   goal: the navigator drops its goal on every kill, so motion needs a new goal too.

use serp_core::kinematics::Control;
use serp_hal::base::{Base, BaseError, Health};
use std::fmt;
use std::sync::{Mutex, MutexGuard, PoisonError};

/// Why the robot was stopped and latched.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// Not armed since start-up.
    NotArmed,
    /// The operator disarmed (MAV_CMD_COMPONENT_ARM_DISARM param1 = 0).
    OperatorKill,
    /// The base left `Ready`: physical E-stop, RC takeover, lost feedback, a fault.
    Base(Health),
    /// MAV_CMD_DO_FLIGHTTERMINATION: latched until restart.
    Terminated,
    /// The daemon is shutting down.
    Shutdown,
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopReason::NotArmed => write!(f, "not armed"),
            StopReason::OperatorKill => write!(f, "operator kill"),
            StopReason::Base(h) => write!(f, "{h}"),
            StopReason::Terminated => write!(f, "flight termination"),
            StopReason::Shutdown => write!(f, "shutdown"),
        }
    }
}

/// The arming state as the rest of the daemon sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arming {
    /// Motion allowed.
    Armed,
    /// Stopped and latched; carries why.
    Latched(StopReason),
}

impl Arming {
    /// Whether motion is allowed.
    pub fn is_armed(self) -> bool {
        self == Arming::Armed
    }
}

/// Why an arm request was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArmRefused {
    /// Flight termination latches until restart.
    Terminated,
    /// The base is not accepting commands.
    BaseNotReady(Health),
}

impl fmt::Display for ArmRefused {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ArmRefused::Terminated => write!(f, "terminated: restart serpd to arm"),
            ArmRefused::BaseNotReady(h) => write!(f, "base not ready ({h})"),
        }
    }
}

/// Why [`Safety::command`] did not command motion.
#[derive(Clone, Debug, PartialEq)]
pub enum Gated {
    /// The latch is set.
    Latched(StopReason),
    /// The driver refused.
    Base(BaseError),
}

/// The arming state and kill latch shared by the control loop, the operator link and the
/// base watcher.
#[derive(Debug)]
pub struct Safety {
    state: Mutex<Arming>,
}

impl Safety {
    /// Starts armed when `armed` (simulator only), else latched as [`StopReason::NotArmed`].
    pub fn new(armed: bool) -> Self {
        let state = if armed {
            Arming::Armed
        } else {
            Arming::Latched(StopReason::NotArmed)
        };
        Safety {
            state: Mutex::new(state),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Arming> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The current state.
    pub fn arming(&self) -> Arming {
        *self.lock()
    }

    /// Commands `setpoint` if armed; the check and the write happen under one lock.
    pub fn command<B: Base>(&self, base: &B, setpoint: Control) -> Result<(), Gated> {
        let state = self.lock();
        match *state {
            Arming::Armed => base.command(setpoint).map_err(Gated::Base),
            Arming::Latched(why) => Err(Gated::Latched(why)),
        }
    }

    /// Latches `reason` and stops the base now. A repeated kill stops again and keeps the
    /// first reason (termination always wins). Returns whether this call set the latch.
    pub async fn kill<B: Base>(
        &self,
        base: &B,
        reason: StopReason,
    ) -> (bool, Result<(), BaseError>) {
        let newly = self.latch(base, reason);
        (newly, base.stop_now().await)
    }

    /// Latches and zeroes the setpoint under the lock; the stop frame follows in `kill`.
    fn latch<B: Base>(&self, base: &B, reason: StopReason) -> bool {
        let mut state = self.lock();
        // The driver refuses commands when it is not Ready; it has zeroed its setpoint then.
        let _ = base.command(Control::default());
        match *state {
            Arming::Armed => {
                *state = Arming::Latched(reason);
                true
            }
            Arming::Latched(_) if reason == StopReason::Terminated => {
                *state = Arming::Latched(reason);
                false
            }
            Arming::Latched(_) => false,
        }
    }

    /// Latches until restart and stops the base now.
    pub async fn terminate<B: Base>(&self, base: &B) -> Result<(), BaseError> {
        self.kill(base, StopReason::Terminated).await.1
    }

    /// Clears the latch on an explicit arm, if the base is ready and nothing terminated.
    /// Arming an armed robot is accepted and changes nothing.
    pub fn arm(&self, base_health: Health) -> Result<(), ArmRefused> {
        let mut state = self.lock();
        match *state {
            Arming::Latched(StopReason::Terminated) => Err(ArmRefused::Terminated),
            _ if base_health != Health::Ready => Err(ArmRefused::BaseNotReady(base_health)),
            _ => {
                *state = Arming::Armed;
                Ok(())
            }
        }
    }
}

#[cfg(test)]
#[path = "../tests/support/recording_base.rs"]
mod recording_base;

#[cfg(test)]
mod tests {
    use super::recording_base::RecordingBase as Recorder;
    use super::*;

    const GO: Control = Control { v: 1.0, steer: 0.1 };

    #[tokio::test]
    async fn a_kill_latches_stops_at_once_and_only_an_arm_clears_it() {
        let base = Recorder::new();
        let safety = Safety::new(true);
        safety.command(&base, GO).unwrap();
        assert_eq!(base.setpoint(), GO);
        let (newly, sent) = safety.kill(&base, StopReason::OperatorKill).await;
        assert!(newly && sent.is_ok());
        assert_eq!((base.setpoint(), base.stops()), (Control::default(), 1));
        assert_eq!(
            safety.command(&base, GO),
            Err(Gated::Latched(StopReason::OperatorKill))
        );
        assert_eq!(base.setpoint(), Control::default(), "nothing got through");
        let (newly, _) = safety.kill(&base, StopReason::Base(Health::EStop)).await;
        assert!(
            !newly,
            "a repeated kill stops again but keeps the first reason"
        );
        assert_eq!(base.stops(), 2);
        assert_eq!(safety.arming(), Arming::Latched(StopReason::OperatorKill));
        assert_eq!(
            safety.arm(Health::EStop),
            Err(ArmRefused::BaseNotReady(Health::EStop))
        );
        safety.arm(Health::Ready).unwrap();
        assert_eq!(
            base.setpoint(),
            Control::default(),
            "arming commands nothing"
        );
        safety.command(&base, GO).unwrap();
    }

    #[tokio::test]
    async fn termination_never_clears_and_start_up_is_latched() {
        let base = Recorder::new();
        let safety = Safety::new(false);
        assert_eq!(safety.arming(), Arming::Latched(StopReason::NotArmed));
        assert!(safety.command(&base, GO).is_err());
        safety.arm(Health::Ready).unwrap();
        safety.terminate(&base).await.unwrap();
        assert_eq!(safety.arm(Health::Ready), Err(ArmRefused::Terminated));
        safety
            .kill(&base, StopReason::OperatorKill)
            .await
            .1
            .unwrap();
        assert_eq!(safety.arming(), Arming::Latched(StopReason::Terminated));
    }
}
