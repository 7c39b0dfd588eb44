//! Bad input and failed solves give an error value carrying a safe stop command; nothing
//! panics, and the controller keeps working afterwards.

mod common;

use common::hunter;
use nalgebra::Vector2;
use serp_core::kinematics::{Control, Pose};
use serp_core::mpc::{Mpc, RefPoint, StepErrorKind, StepInput};
use serp_core::params::{ParamError, ParamId, PlannerParams};

fn reference(n: usize) -> Vec<RefPoint> {
    (0..n)
        .map(|h| RefPoint {
            pose: Pose::new(0.1 * (h + 1) as f64, 0.0, 0.0),
            v: 1.0,
        })
        .collect()
}

fn mpc() -> Mpc {
    Mpc::new(hunter(), PlannerParams::default()).unwrap()
}

const LAST: Control = Control { v: 0.8, steer: 0.2 };

fn input<'a>(reference: &'a [RefPoint], obstacles: &'a [Vector2<f64>]) -> StepInput<'a> {
    StepInput {
        pose: Pose::new(0.0, 0.0, 0.0),
        last_control: LAST,
        reference,
        obstacles,
    }
}

#[test]
fn bad_input_is_refused_with_a_stop_command() {
    let mut mpc = mpc();
    let r = reference(10);
    let wall: Vec<_> = (0..20).map(|i| Vector2::new(0.1 * i as f64, 1.0)).collect();
    let mut nan_pose = input(&r, &wall);
    nan_pose.pose.theta = f64::NAN;
    let e = mpc.step(&nan_pose).unwrap_err();
    assert_eq!(e.kind, StepErrorKind::NonFiniteInput("pose"));
    assert_eq!(
        e.stop,
        Control {
            v: 0.0,
            steer: LAST.steer
        }
    );

    let mut bad_points = wall.clone();
    bad_points[3].y = f64::INFINITY;
    let e = mpc.step(&input(&r, &bad_points)).unwrap_err();
    assert_eq!(e.kind, StepErrorKind::NonFiniteInput("obstacle point"));

    for given in [9, 31] {
        let wrong = reference(given);
        let e = mpc.step(&input(&wrong, &wall)).unwrap_err();
        assert_eq!(
            e.kind,
            StepErrorKind::ReferenceLength {
                given,
                expected: 10,
                most: 30
            }
        );
    }
    let longest = reference(30);
    assert!(
        mpc.step(&input(&longest, &wall)).is_ok(),
        "look-ahead accepted"
    );

    let crowd = vec![Vector2::new(3.0, 3.0); 257];
    let e = mpc.step(&input(&r, &crowd)).unwrap_err();
    assert_eq!(
        e.kind,
        StepErrorKind::TooManyPoints {
            given: 257,
            max: 256
        }
    );
    assert_eq!(e.stop.v, 0.0);

    let plan = mpc
        .step(&input(&r, &wall))
        .expect("good input after bad input");
    assert!(plan.control.v > 0.0);
}

#[test]
fn an_unconverged_solve_is_an_error_with_a_stop_command() {
    let mut mpc = mpc();
    mpc.set_param(ParamId::MaxIter, 5.0).unwrap();
    mpc.set_param(ParamId::Tolerance, 1e-10).unwrap();
    let r = reference(10);
    let wall: Vec<_> = (0..40)
        .map(|i| Vector2::new(0.05 * i as f64, 0.6))
        .collect();
    let e = mpc.step(&input(&r, &wall)).unwrap_err();
    assert!(
        matches!(e.kind, StepErrorKind::Solver { pass: 0, .. }),
        "{:?}",
        e.kind
    );
    assert_eq!(
        e.stop,
        Control {
            v: 0.0,
            steer: LAST.steer
        }
    );
    assert!(e.to_string().contains("QP solve failed"), "{e}");
    mpc.set_param(ParamId::MaxIter, 50.0).unwrap();
    mpc.set_param(ParamId::Tolerance, 1e-6).unwrap();
    assert!(mpc.step(&input(&r, &wall)).is_ok());
}

#[test]
fn parameters_are_checked_and_restart_scope_is_refused_live() {
    let mut mpc = mpc();
    assert!(matches!(
        mpc.set_param(ParamId::Horizon, 20.0),
        Err(ParamError::NeedsRestart {
            name: "MPC_HORIZON"
        })
    ));
    assert!(matches!(
        mpc.set_param(ParamId::Eta, -1.0),
        Err(ParamError::OutOfBounds { .. })
    ));
    assert_eq!(mpc.params().eta, PlannerParams::default().eta);
    mpc.set_param(ParamId::Eta, 3.0).unwrap();
    assert_eq!(mpc.params().eta, 3.0);
    assert!(
        mpc.resolve(&PlannerParams::default()).is_err(),
        "no tick solved yet"
    );
}

#[test]
fn a_diff_drive_stop_also_zeroes_the_yaw_rate() {
    let mut mpc = Mpc::new(common::diff_drive(), PlannerParams::default()).unwrap();
    let r = reference(10);
    let mut bad = input(&r, &[]);
    bad.pose.x = f64::NAN;
    assert_eq!(
        mpc.step(&bad).unwrap_err().stop,
        Control { v: 0.0, steer: 0.0 }
    );
}

#[test]
fn bad_robot_limits_are_refused_at_construction() {
    let mut robot = hunter();
    robot.max_steer = 2.0;
    assert!(Mpc::new(robot, PlannerParams::default()).is_err());
    let mut robot = hunter();
    robot.max_accel = f64::NAN;
    let err = Mpc::new(robot, PlannerParams::default()).err().unwrap();
    assert!(err.to_string().contains("max_accel"), "{err}");
}
