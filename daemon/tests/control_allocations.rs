//! The whole control tick allocates nothing of its own: perception copy, pose estimate, path
//! reference, MPC, safety gate and status, over 100 ticks of a robot driving a walled
//! corridor with a fresh scan every 5th tick. The only allocations are clarabel's one per QP
//! solve (pinned in core/tests/allocations.rs), so the count must equal the solves made. An
//! event the tick emits allocates nothing either.

#[path = "../../core/tests/support/counting_alloc.rs"]
mod counting_alloc;
#[path = "support/recording_base.rs"]
mod recording_base;

use counting_alloc::counted;
use recording_base::RecordingBase;
use serp_core::ase::OfflineAdvisor;
use serp_core::hybrid_astar::{Direction, PathPoint};
use serp_core::kinematics::Pose;
use serp_core::params::PlannerParams;
use serp_core::reference::SegmentTracker;
use serp_core::vehicle::VehicleProfile;
use serpd::config::{ControlConfig, PerceptionConfig};
use serpd::control::ControlLoop;
use serpd::events::{Events, Severity};
use serpd::recovery::AseParts;
use serpd::state::{Goal, NavKind, Shared};
use std::sync::Arc;
use tokio::time::{Duration, Instant};

/// Wall points of a 2.4 m corridor along +x, in the robot frame of `pose`.
fn scan(pose: Pose, out: &mut Vec<[f32; 2]>) {
    out.clear();
    let (s, c) = pose.theta.sin_cos();
    for i in 0..200 {
        let x = pose.x - 2.0 + 0.05 * f64::from(i);
        for y in [-1.2, 1.2] {
            let (dx, dy) = (x - pose.x, y - pose.y);
            out.push([(c * dx + s * dy) as f32, (-s * dx + c * dy) as f32]);
        }
    }
}

#[tokio::test(flavor = "current_thread", start_paused = true)]
async fn a_control_tick_allocates_only_clarabels_one_per_solve() {
    let vehicle = VehicleProfile::hunter2();
    let (events, _rx) = Events::new(64);
    let shared = Arc::new(Shared::new(
        "t".into(),
        0,
        PlannerParams::default(),
        true,
        events,
    ));
    let base = Arc::new(RecordingBase::new());
    let perception = PerceptionConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        source: Some("127.0.0.1:0".parse().unwrap()),
        stale_after: 0.5,
        range: 8.0,
    };
    let mut control = ControlLoop::new(
        shared.clone(),
        base.clone(),
        vehicle.robot_model().unwrap(),
        ControlConfig::default(),
        perception,
        AseParts {
            advisor: Box::new(OfflineAdvisor),
            memory: None,
        },
    )
    .unwrap();
    let goal = Goal {
        x: 20.0,
        y: 0.0,
        yaw: None,
    };
    let mut now = Instant::now();
    let mut pose = Pose::new(0.0, 0.0, 0.0);
    let mut points = Vec::with_capacity(1024);
    let (mut allocations, mut measured) = (0, 0);
    for tick in 0..120u32 {
        if tick == 1 {
            // A goal is taken once the robot is localised (the first scan came at tick 0).
            shared.request(NavKind::Goal(goal));
            let path = [0.0, 20.0].map(|x| PathPoint {
                pose: Pose::new(x, 0.0, 0.0),
                direction: Direction::Forward,
            });
            let tracker = SegmentTracker::new(&path).unwrap();
            let mut slot = shared.path.lock();
            (slot.version, slot.seq, slot.path) = (1, 1, Some(tracker));
        }
        if tick % 5 == 0 {
            scan(pose, &mut points);
            let mut feed = shared.feed.lock();
            feed.perception.seq = tick;
            feed.perception.pose = Some(pose);
            std::mem::swap(&mut feed.perception.points, &mut points);
            feed.received = Some(now);
        }
        let solves_before = shared.status().qp_solves;
        let ((), n) = counted(|| control.tick(now));
        if tick >= 20 {
            allocations += n;
            measured += (shared.status().qp_solves - solves_before) as usize;
        }
        let u = base.setpoint();
        pose = vehicle.kinematics.step(pose, u, 0.02);
        now += Duration::from_millis(20);
        tokio::time::advance(Duration::from_millis(20)).await;
    }
    assert!(pose.x > 0.5, "the robot drove: {pose:?}");
    assert!(
        measured >= 100,
        "every measured tick solved: {measured} solves"
    );
    assert_eq!(
        allocations, measured,
        "one clarabel allocation per solve, nothing else"
    );
    assert_eq!(base.stops(), 0, "no stop frame while driving normally");
}

/// An event the tick emits (a failure with a long text, as ASE's and the base's are) keeps
/// its whole text, goes into the recent list (wrapping) and onto the link's queue without a
/// heap allocation.
#[test]
fn emitting_an_event_allocates_nothing() {
    let (events, mut rx) = Events::new(64);
    let long = "the door at 4.3 m is 0.98 m wide: ".repeat(8);
    for i in 0..20 {
        let ((), n) = counted(|| {
            events.emit(
                Severity::Warning,
                format_args!("ASE {i}: {long} q{:.2}", 1.13),
            )
        });
        assert_eq!(n, 0, "event {i}");
    }
    let first = rx.try_recv().unwrap();
    assert_eq!(
        first.text().len(),
        serpd::events::TEXT_LEN,
        "kept whole, up to TEXT_LEN"
    );
}
