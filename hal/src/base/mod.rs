//! The robot base behind one trait: whatever the bus (AgileX over CAN, ArduPilot over
//! MAVLink), the daemon sets a motion setpoint, can stop the base at once, and watches its
//! feedback and health.
//!
//! Safety contract of every driver: when health leaves [`Health::Ready`] (physical E-stop,
//! RC takeover, lost feedback, a fault) the driver zeroes its setpoint and refuses new
//! commands until health is `Ready` again; it never resumes motion by itself — the caller must
//! command again, which the daemon only does after an explicit arm.

pub mod agilex;
pub mod mavlink;

pub use self::mavlink::{MavlinkBase, MavlinkConfig, RoverSteering};
pub use agilex::{AgileXBase, AgileXConfig, Steering};

use serp_core::kinematics::Control;
use std::fmt;
use std::future::Future;
use tokio::sync::watch;

/// Why the base is not accepting motion commands (or that it is).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Health {
    /// Start-up sequence still running.
    Starting,
    /// Accepting commands.
    Ready,
    /// The physical emergency stop is pressed.
    EStop,
    /// The base left computer control (RC transmitter took over, or standby).
    RcTakeover,
    /// No feedback from the base within the configured timeout.
    FeedbackLost,
    /// The base reports an exception; carries its error bits.
    Fault(u16),
    /// The driver's link is gone (bus closed); terminal.
    Disconnected,
}

impl fmt::Display for Health {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Health::Starting => write!(f, "starting"),
            Health::Ready => write!(f, "ready"),
            Health::EStop => write!(f, "physical E-stop pressed"),
            Health::RcTakeover => write!(f, "RC takeover (base not under computer control)"),
            Health::FeedbackLost => write!(f, "base feedback lost"),
            Health::Fault(bits) => write!(f, "base fault, error bits {bits:#06x}"),
            Health::Disconnected => write!(f, "base link disconnected"),
        }
    }
}

/// The latest decoded state of the base.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Feedback {
    /// Measured forward speed [m/s].
    pub speed: f64,
    /// Measured steering: centre (bicycle) angle [rad] for car-like bases, yaw rate [rad/s]
    /// for diff-drive bases.
    pub steer: f64,
    /// Measured yaw rate [rad/s] where the base reports one.
    pub yaw_rate: f64,
    /// Wheel odometry: left and right travel since the base booted [m].
    pub odometry: [f64; 2],
    /// Battery voltage [V].
    pub battery_v: f64,
    /// Raw error bits as the base reports them.
    pub error_bits: u16,
    /// Feedback frames decoded so far.
    pub frames: u64,
}

/// A command the base could not take.
#[derive(Clone, Debug, PartialEq)]
pub enum BaseError {
    /// Not accepting commands in this state.
    NotReady(Health),
    /// A NaN or infinite setpoint.
    NonFinite,
    /// The start-up sequence did not complete in time; says what was last seen.
    StartupTimeout(String),
    /// The base refused a start-up command (e.g. arming); says which and its answer.
    Refused(String),
    /// The transport failed.
    Link(String),
}

impl fmt::Display for BaseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BaseError::NotReady(h) => write!(f, "base not ready: {h}"),
            BaseError::NonFinite => write!(f, "setpoint is not finite"),
            BaseError::StartupTimeout(what) => write!(f, "base start-up timed out: {what}"),
            BaseError::Refused(what) => write!(f, "base refused {what}"),
            BaseError::Link(e) => write!(f, "base link: {e}"),
        }
    }
}

impl std::error::Error for BaseError {}

/// A robot base.
pub trait Base: Send + Sync {
    /// Sets the motion setpoint (speed [m/s], steering as in [`Feedback::steer`]); the driver
    /// sends it at its command rate. Refused unless [`Health::Ready`].
    fn command(&self, setpoint: Control) -> Result<(), BaseError>;

    /// Zeroes the setpoint and puts a stop command on the bus now, not at the next period.
    fn stop_now(&self) -> impl Future<Output = Result<(), BaseError>> + Send;

    /// The latest feedback; `changed()` wakes on every decoded feedback frame.
    fn feedback(&self) -> watch::Receiver<Feedback>;

    /// The current health; `changed()` wakes on every transition.
    fn health(&self) -> watch::Receiver<Health>;
}

/// The check every driver's [`Base::command`] makes: a finite setpoint, accepted only while
/// the base is [`Health::Ready`].
pub(crate) fn accept(health: Health, setpoint: Control) -> Result<Control, BaseError> {
    if !(setpoint.v.is_finite() && setpoint.steer.is_finite()) {
        return Err(BaseError::NonFinite);
    }
    match health {
        Health::Ready => Ok(setpoint),
        other => Err(BaseError::NotReady(other)),
    }
}

/// Publishes a health transition to `next` (notifying watchers only on a change);
/// `Disconnected` is terminal. Drivers zero their setpoint before calling this when `next`
/// is not `Ready`.
pub(crate) fn publish(health: &watch::Sender<Health>, next: Health) {
    health.send_if_modified(|h| {
        let changed = *h != next && *h != Health::Disconnected;
        if changed {
            *h = next;
        }
        changed
    });
}

/// Either driver, chosen at run time from configuration. ([`Base`] returns `impl Future`, so
/// it cannot be a trait object; this enum is the dynamic choice.)
pub enum AnyBase {
    /// An AgileX base on a CAN transport.
    AgileX(AgileXBase<crate::can::AnyTransport>),
    /// An ArduPilot Rover over MAVLink.
    Mavlink(MavlinkBase),
}

impl Base for AnyBase {
    fn command(&self, setpoint: Control) -> Result<(), BaseError> {
        match self {
            AnyBase::AgileX(b) => b.command(setpoint),
            AnyBase::Mavlink(b) => b.command(setpoint),
        }
    }

    async fn stop_now(&self) -> Result<(), BaseError> {
        match self {
            AnyBase::AgileX(b) => b.stop_now().await,
            AnyBase::Mavlink(b) => b.stop_now().await,
        }
    }

    fn feedback(&self) -> watch::Receiver<Feedback> {
        match self {
            AnyBase::AgileX(b) => b.feedback(),
            AnyBase::Mavlink(b) => b.feedback(),
        }
    }

    fn health(&self) -> watch::Receiver<Health> {
        match self {
            AnyBase::AgileX(b) => b.health(),
            AnyBase::Mavlink(b) => b.health(),
        }
    }
}
