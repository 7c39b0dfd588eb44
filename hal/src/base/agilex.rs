//! The AgileX base (Hunter, Scout) over a CAN transport, protocol v2.
//!
//! Start-up: send 0x421 `01` (CAN control) every `mode_request_period` until a 0x211 system
//! state confirms CAN mode, then release the brake (0x131 `00`); from then on a 0x111 motion
//! command goes out every `command_period` (20 ms, the base stops after 500 ms without one).
//! Every 0x211/0x221/0x311 is decoded into [`Feedback`]; health follows the base: a physical
//! E-stop (vehicle state 1), an exception (state 2), a control mode other than CAN (RC
//! takeover) or no feedback for `feedback_timeout` take it out of `Ready`, which zeroes the
//! setpoint; while not `Ready` the driver keeps sending zero motion commands.

use super::{Base, BaseError, Feedback, Health};
use crate::agilex::{
    self, Brake, ControlMode, ControlModeRequest, Frame8, Message, Motion, SystemState,
    VehicleState,
};
use crate::can::{CanFrame, CanId, CanTransport};
use serp_core::kinematics::Control;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio::time::{Instant, MissedTickBehavior, interval};

/// How the base steers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Steering {
    /// Car-like (Hunter): the planner's centre angle becomes the protocol's inner-wheel angle.
    Ackermann {
        /// Wheelbase [m].
        wheelbase: f64,
        /// Track (wheel separation) [m].
        track: f64,
        /// Largest inner-wheel angle the base accepts [rad].
        max_inner: f64,
    },
    /// Skid/diff-drive (Scout): the planner's yaw rate goes out as the angular speed.
    Diff,
}

/// Timing and geometry of the driver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgileXConfig {
    /// Steering geometry.
    pub steering: Steering,
    /// Period of the 0x111 motion command (20 ms in the protocol).
    pub command_period: Duration,
    /// Feedback older than this is lost feedback (default 100 ms).
    pub feedback_timeout: Duration,
    /// Give up start-up after this long.
    pub startup_timeout: Duration,
    /// Period of the 0x421 CAN-mode request during start-up.
    pub mode_request_period: Duration,
}

impl AgileXConfig {
    /// Hunter 2.0 geometry with the protocol's timing.
    pub fn hunter2() -> Self {
        AgileXConfig {
            steering: Steering::Ackermann {
                wheelbase: agilex::HUNTER2_WHEELBASE_M,
                track: agilex::HUNTER2_TRACK_M,
                max_inner: agilex::HUNTER_MAX_INNER_STEER_RAD,
            },
            command_period: Duration::from_millis(20),
            feedback_timeout: Duration::from_millis(100),
            startup_timeout: Duration::from_secs(3),
            mode_request_period: Duration::from_millis(100),
        }
    }
}

/// State shared by the driver's tasks and its handle.
struct Shared {
    config: AgileXConfig,
    setpoint: Mutex<Control>,
    last_feedback: Mutex<Option<Instant>>,
    /// Last decoded system state, for the health rule.
    system: Mutex<Option<SystemState>>,
    feedback: watch::Sender<Feedback>,
    health: watch::Sender<Health>,
}

impl Shared {
    fn setpoint(&self) -> Control {
        *self.setpoint.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn set_setpoint(&self, c: Control) {
        *self.setpoint.lock().unwrap_or_else(PoisonError::into_inner) = c;
    }

    /// Moves health to `next`; leaving `Ready` zeroes the setpoint so that nothing resumes
    /// by itself when the base comes back.
    fn set_health(&self, next: Health) {
        if next != Health::Ready {
            self.set_setpoint(Control::default());
        }
        super::publish(&self.health, next);
    }

    fn health(&self) -> Health {
        *self.health.borrow()
    }
}

/// A running AgileX base driver. Dropping it stops its tasks (the base's own 500 ms
/// watchdog then stops the vehicle).
pub struct AgileXBase<T: CanTransport> {
    transport: Arc<T>,
    shared: Arc<Shared>,
    tasks: Vec<JoinHandle<()>>,
}

impl<T: CanTransport> Drop for AgileXBase<T> {
    fn drop(&mut self) {
        self.tasks.iter().for_each(JoinHandle::abort);
    }
}

impl<T: CanTransport> AgileXBase<T> {
    /// Runs the start-up sequence on `transport` and starts the command and feedback tasks.
    /// Fails if the base does not confirm CAN mode within `startup_timeout`.
    pub async fn start(transport: Arc<T>, config: AgileXConfig) -> Result<Self, BaseError> {
        let shared = Arc::new(Shared {
            config,
            setpoint: Mutex::new(Control::default()),
            last_feedback: Mutex::new(None),
            system: Mutex::new(None),
            feedback: watch::channel(Feedback::default()).0,
            health: watch::channel(Health::Starting).0,
        });
        let receiver = tokio::spawn(receive(transport.clone(), shared.clone()));
        let mut base = AgileXBase {
            transport,
            shared,
            tasks: vec![receiver],
        };
        base.request_can_mode().await?;
        base.send(&Message::Brake(Brake::Release)).await?;
        base.shared.set_health(health_of(base.system()));
        let sender = tokio::spawn(command_loop(base.transport.clone(), base.shared.clone()));
        base.tasks.push(sender);
        Ok(base)
    }

    /// Sends 0x421 CAN until a system state reports CAN mode.
    async fn request_can_mode(&self) -> Result<(), BaseError> {
        let mut health = self.shared.health.subscribe();
        let mut states = self.shared.feedback.subscribe();
        let deadline = Instant::now() + self.shared.config.startup_timeout;
        let mut tick = interval(self.shared.config.mode_request_period);
        loop {
            if self
                .system()
                .is_some_and(|s| s.control_mode == ControlMode::Can)
            {
                return Ok(());
            }
            if *health.borrow_and_update() == Health::Disconnected {
                return Err(BaseError::Link("transport closed during start-up".into()));
            }
            if Instant::now() >= deadline {
                return Err(BaseError::StartupTimeout(self.describe_last_state()));
            }
            self.send(&Message::ControlModeRequest(ControlModeRequest::Can))
                .await?;
            tokio::select! {
                _ = tick.tick() => {}
                _ = states.changed() => {}
            }
        }
    }

    fn system(&self) -> Option<SystemState> {
        *self
            .shared
            .system
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
    }

    fn describe_last_state(&self) -> String {
        match self.system() {
            None => "no 0x211 system state received".to_string(),
            Some(s) => format!(
                "base still reports control mode {:?}, vehicle state {:?}",
                s.control_mode, s.vehicle_state
            ),
        }
    }

    async fn send(&self, message: &Message) -> Result<(), BaseError> {
        send_message(&*self.transport, message).await
    }
}

impl<T: CanTransport> Base for AgileXBase<T> {
    fn command(&self, setpoint: Control) -> Result<(), BaseError> {
        let accepted = super::accept(self.shared.health(), setpoint)?;
        self.shared.set_setpoint(accepted);
        Ok(())
    }

    async fn stop_now(&self) -> Result<(), BaseError> {
        self.shared.set_setpoint(Control::default());
        self.send(&Message::MotionCommand(Motion::ZERO)).await
    }

    fn feedback(&self) -> watch::Receiver<Feedback> {
        self.shared.feedback.subscribe()
    }

    fn health(&self) -> watch::Receiver<Health> {
        self.shared.health.subscribe()
    }
}

/// The health a system state implies.
fn health_of(state: Option<SystemState>) -> Health {
    match state {
        None => Health::FeedbackLost,
        Some(s) => match s.vehicle_state {
            VehicleState::EStop => Health::EStop,
            VehicleState::Normal if s.control_mode == ControlMode::Can => Health::Ready,
            VehicleState::Normal => Health::RcTakeover,
            VehicleState::Exception | VehicleState::Unknown(_) => Health::Fault(s.errors.bits()),
        },
    }
}

async fn send_message<T: CanTransport>(transport: &T, message: &Message) -> Result<(), BaseError> {
    let frame = to_can(&agilex::encode(message))?;
    transport
        .send(&frame)
        .await
        .map_err(|e| BaseError::Link(e.to_string()))
}

fn to_can(f: &Frame8) -> Result<CanFrame, BaseError> {
    CanId::standard(f.id)
        .and_then(|id| CanFrame::new(id, f.payload()))
        .map_err(|e| BaseError::Link(format!("cannot build frame {:#05x}: {e}", f.id)))
}

/// The planner's setpoint as the protocol's motion command.
fn motion_of(setpoint: Control, steering: Steering) -> Motion {
    let (angular, inner) = match steering {
        Steering::Ackermann {
            wheelbase,
            track,
            max_inner,
        } => {
            let inner = agilex::inner_from_centre(setpoint.steer, wheelbase, track);
            (0.0, inner.clamp(-max_inner, max_inner))
        }
        Steering::Diff => (setpoint.steer, 0.0),
    };
    Motion::new(setpoint.v, angular, 0.0, inner).unwrap_or(Motion::ZERO)
}

/// Every `command_period`: check feedback age, then send the setpoint (zero unless Ready).
async fn command_loop<T: CanTransport>(transport: Arc<T>, shared: Arc<Shared>) {
    let mut tick = interval(shared.config.command_period);
    tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let age = shared
            .last_feedback
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .map(|t| t.elapsed());
        if age.is_none_or(|a| a > shared.config.feedback_timeout) {
            shared.set_health(Health::FeedbackLost);
        }
        let setpoint = match shared.health() {
            Health::Ready => shared.setpoint(),
            Health::Disconnected => return,
            _ => Control::default(),
        };
        let motion = motion_of(setpoint, shared.config.steering);
        let sent = send_message(&*transport, &Message::MotionCommand(motion)).await;
        if sent.is_err() {
            shared.set_health(Health::Disconnected);
            return;
        }
    }
}

/// Decodes every frame from the base into feedback and health.
async fn receive<T: CanTransport>(transport: Arc<T>, shared: Arc<Shared>) {
    loop {
        let Ok(frame) = transport.recv().await else {
            shared.set_health(Health::Disconnected);
            return;
        };
        let CanId::Standard(id) = frame.id() else {
            continue;
        };
        if let Ok(message) = agilex::decode(id, frame.data()) {
            apply(&shared, message);
        }
    }
}

/// Folds one decoded frame into the shared feedback and health.
fn apply(shared: &Shared, message: Message) {
    let steering = shared.config.steering;
    match message {
        Message::SystemState(s) => {
            *shared.system.lock().unwrap_or_else(PoisonError::into_inner) = Some(s);
            shared.feedback.send_modify(|f| {
                f.battery_v = s.battery.volts();
                f.error_bits = s.errors.bits();
                f.frames += 1;
            });
            if shared.health() != Health::Starting {
                shared.set_health(health_of(Some(s)));
            }
        }
        Message::MotionState(m) => shared.feedback.send_modify(|f| {
            f.speed = m.linear.to_f64();
            f.yaw_rate = m.angular.to_f64();
            f.steer = match steering {
                Steering::Ackermann {
                    wheelbase, track, ..
                } => agilex::centre_from_inner(m.steering.to_f64(), wheelbase, track),
                Steering::Diff => m.angular.to_f64(),
            };
            f.frames += 1;
        }),
        Message::Odometry(o) => shared.feedback.send_modify(|f| {
            f.odometry = [f64::from(o.left_mm) / 1e3, f64::from(o.right_mm) / 1e3];
            f.frames += 1;
        }),
        // Host-to-base frames (ours, or another host's) carry no feedback.
        _ => return,
    }
    *shared
        .last_feedback
        .lock()
        .unwrap_or_else(PoisonError::into_inner) = Some(Instant::now());
}
