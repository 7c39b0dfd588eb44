//! A [`Base`] test double that records what it is told: the setpoint and the number of stop
//! frames. Shared by the daemon's unit and integration tests.

use serp_core::kinematics::Control;
use serp_hal::base::{Base, BaseError, Feedback, Health};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, Ordering};
use tokio::sync::watch;

/// Records commands; always `Ready`.
pub struct RecordingBase {
    setpoint: Mutex<Control>,
    stops: AtomicU32,
    health: watch::Sender<Health>,
    feedback: watch::Sender<Feedback>,
}

impl RecordingBase {
    /// A ready base at rest.
    pub fn new() -> Self {
        RecordingBase {
            setpoint: Mutex::new(Control::default()),
            stops: AtomicU32::new(0),
            health: watch::channel(Health::Ready).0,
            feedback: watch::channel(Feedback::default()).0,
        }
    }

    /// The last setpoint.
    pub fn setpoint(&self) -> Control {
        *self.setpoint.lock().unwrap()
    }

    /// Stop frames sent.
    pub fn stops(&self) -> u32 {
        self.stops.load(Ordering::SeqCst)
    }
}

impl Base for RecordingBase {
    fn command(&self, setpoint: Control) -> Result<(), BaseError> {
        *self.setpoint.lock().unwrap() = setpoint;
        Ok(())
    }
    async fn stop_now(&self) -> Result<(), BaseError> {
        *self.setpoint.lock().unwrap() = Control::default();
        self.stops.fetch_add(1, Ordering::SeqCst);
        Ok(())
    }
    fn feedback(&self) -> watch::Receiver<Feedback> {
        self.feedback.subscribe()
    }
    fn health(&self) -> watch::Receiver<Health> {
        self.health.subscribe()
    }
}
