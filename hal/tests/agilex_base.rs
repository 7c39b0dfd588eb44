//! The AgileX base driver against a minimal firmware stand-in on a loopback UDP CAN link:
//! start-up handshake, command encoding, E-stop, RC takeover and lost feedback. (The full
//! firmware emulation and the cross-process test live in serp-sim and tests/.)

use serp_core::kinematics::Control;
use serp_hal::agilex::{
    self, Brake, ControlMode, ControlModeRequest, Decivolts, ErrorBits, Message, Motion,
    SystemState, VehicleState,
};
use serp_hal::base::{AgileXBase, AgileXConfig, Base, BaseError, Health};
use serp_hal::can::{CanFrame, CanId, CanTransport, UdpTransport};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::time::{sleep, timeout};

/// What the stand-in firmware does and has seen.
#[derive(Default)]
struct Firmware {
    can_mode: bool,
    estop: bool,
    silent: bool,
    never_switch: bool,
    log: Vec<Message>,
}

type Shared = Arc<Mutex<Firmware>>;

fn frame(message: &Message) -> CanFrame {
    let f = agilex::encode(message);
    CanFrame::new(CanId::standard(f.id).unwrap(), f.payload()).unwrap()
}

fn system_state(fw: &Firmware) -> Message {
    Message::SystemState(SystemState {
        vehicle_state: if fw.estop {
            VehicleState::EStop
        } else {
            VehicleState::Normal
        },
        control_mode: if fw.can_mode {
            ControlMode::Can
        } else {
            ControlMode::Standby
        },
        battery: Decivolts::from_raw(252),
        errors: ErrorBits::NONE,
        count: 0,
    })
}

/// Receives host frames; answers 0x421 CAN by switching mode (unless told not to).
async fn firmware_rx(link: Arc<UdpTransport>, fw: Shared) {
    while let Ok(f) = link.recv().await {
        let CanId::Standard(id) = f.id() else {
            continue;
        };
        let Ok(m) = agilex::decode(id, f.data()) else {
            continue;
        };
        let mut fw = fw.lock().unwrap();
        if m == Message::ControlModeRequest(ControlModeRequest::Can) && !fw.never_switch {
            fw.can_mode = true;
        }
        fw.log.push(m);
    }
}

/// Sends 0x211 every 100 ms and 0x221 (echoing the last command) every 20 ms.
async fn firmware_tx(link: Arc<UdpTransport>, fw: Shared) {
    for tick in 0u64.. {
        let (silent, state, echo) = {
            let fw = fw.lock().unwrap();
            let echo = fw.log.iter().rev().find_map(|m| match m {
                Message::MotionCommand(c) => Some(*c),
                _ => None,
            });
            (fw.silent, system_state(&fw), echo.unwrap_or(Motion::ZERO))
        };
        if !silent {
            if tick % 5 == 0 {
                let _ = link.send(&frame(&state)).await;
            }
            let _ = link.send(&frame(&Message::MotionState(echo))).await;
        }
        sleep(Duration::from_millis(20)).await;
    }
}

async fn setup(configure: impl FnOnce(&mut Firmware)) -> (Arc<UdpTransport>, Shared) {
    let (host, base) = UdpTransport::loopback_pair().await.unwrap();
    let fw = Shared::default();
    configure(&mut fw.lock().unwrap());
    let base = Arc::new(base);
    tokio::spawn(firmware_rx(base.clone(), fw.clone()));
    tokio::spawn(firmware_tx(base, fw.clone()));
    (Arc::new(host), fw)
}

fn config() -> AgileXConfig {
    let mut c = AgileXConfig::hunter2();
    c.startup_timeout = Duration::from_secs(2);
    c
}

async fn wait_health(base: &impl Base, want: Health) {
    let mut h = base.health();
    timeout(Duration::from_secs(2), h.wait_for(|h| *h == want))
        .await
        .unwrap_or_else(|_| {
            panic!(
                "health never became {want:?}, is {:?}",
                *base.health().borrow()
            )
        })
        .unwrap();
}

fn last_command(fw: &Shared) -> Option<Motion> {
    fw.lock().unwrap().log.iter().rev().find_map(|m| match m {
        Message::MotionCommand(c) => Some(*c),
        _ => None,
    })
}

#[tokio::test]
async fn start_up_switches_to_can_releases_the_brake_then_commands() {
    let (link, fw) = setup(|_| {}).await;
    let base = AgileXBase::start(link, config()).await.unwrap();
    wait_health(&base, Health::Ready).await;
    sleep(Duration::from_millis(100)).await;
    let log = fw.lock().unwrap().log.clone();
    let first = |want: fn(&Message) -> bool| log.iter().position(want).unwrap();
    let mode = first(|m| matches!(m, Message::ControlModeRequest(ControlModeRequest::Can)));
    let brake = first(|m| *m == Message::Brake(Brake::Release));
    let motion = first(|m| matches!(m, Message::MotionCommand(_)));
    assert!(mode < brake && brake < motion, "order: {log:?}");
    let commands = log
        .iter()
        .filter(|m| matches!(m, Message::MotionCommand(_)))
        .count();
    assert!(
        commands >= 3,
        "motion commands flow at the command rate: {commands}"
    );
}

#[tokio::test]
async fn setpoints_are_encoded_with_the_inner_wheel_angle() {
    let (link, fw) = setup(|_| {}).await;
    let base = AgileXBase::start(link, config()).await.unwrap();
    wait_health(&base, Health::Ready).await;
    base.command(Control { v: 0.5, steer: 0.2 }).unwrap();
    sleep(Duration::from_millis(100)).await;
    let c = last_command(&fw).unwrap();
    assert_eq!(c.linear.to_f64(), 0.5);
    let inner = agilex::inner_from_centre(0.2, 0.65, 0.605);
    assert!((c.steering.to_f64() - inner).abs() <= 1e-3, "{c:?}");
    assert!(inner > 0.2, "the inner wheel turns more than the centre");
    let mut fb = base.feedback();
    fb.wait_for(|f| (f.speed - 0.5).abs() < 1e-9).await.unwrap();
    assert!(
        (fb.borrow().steer - 0.2).abs() < 2e-3,
        "centre angle back from the echo"
    );
    assert!(
        base.command(Control {
            v: f64::NAN,
            steer: 0.0
        })
        .is_err()
    );
}

#[tokio::test]
async fn e_stop_zeroes_and_refuses_commands_until_commanded_again() {
    let (link, fw) = setup(|_| {}).await;
    let base = AgileXBase::start(link, config()).await.unwrap();
    wait_health(&base, Health::Ready).await;
    base.command(Control { v: 1.0, steer: 0.0 }).unwrap();
    sleep(Duration::from_millis(60)).await;
    fw.lock().unwrap().estop = true;
    wait_health(&base, Health::EStop).await;
    assert_eq!(
        base.command(Control { v: 1.0, steer: 0.0 }),
        Err(BaseError::NotReady(Health::EStop))
    );
    sleep(Duration::from_millis(60)).await;
    assert_eq!(
        last_command(&fw).unwrap(),
        Motion::ZERO,
        "zero while E-stopped"
    );
    fw.lock().unwrap().estop = false;
    wait_health(&base, Health::Ready).await;
    sleep(Duration::from_millis(60)).await;
    assert_eq!(
        last_command(&fw).unwrap(),
        Motion::ZERO,
        "no resume by itself"
    );
}

#[tokio::test]
async fn rc_takeover_and_lost_feedback_are_health_events() {
    let (link, fw) = setup(|_| {}).await;
    let base = AgileXBase::start(link, config()).await.unwrap();
    wait_health(&base, Health::Ready).await;
    fw.lock().unwrap().can_mode = false;
    wait_health(&base, Health::RcTakeover).await;
    fw.lock().unwrap().can_mode = true;
    wait_health(&base, Health::Ready).await;
    fw.lock().unwrap().silent = true;
    wait_health(&base, Health::FeedbackLost).await;
    base.stop_now().await.unwrap();
}

#[tokio::test]
async fn start_up_times_out_naming_what_the_base_reported() {
    let (link, _fw) = setup(|fw| fw.never_switch = true).await;
    let mut c = config();
    c.startup_timeout = Duration::from_millis(500);
    let err = AgileXBase::start(link, c).await.err().unwrap();
    assert!(
        matches!(&err, BaseError::StartupTimeout(why) if why.contains("Standby")),
        "{err}"
    );
}
