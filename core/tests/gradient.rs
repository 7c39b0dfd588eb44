//! The analytic ASE-loss gradient (KKT implicit differentiation) against central finite
//! differences of the same final QP, re-solved by `Mpc::resolve` at perturbed parameters.

mod common;

use common::*;
use nalgebra::Vector2;
use serp_core::closed_loop::Sensor;
use serp_core::kinematics::{Control, Pose};
use serp_core::mpc::{Mpc, RefPoint, RobotModel, StepInput};
use serp_core::params::{ParamId, PlannerParams};
use serp_core::reference::PathTracker;
use serp_core::sensitivity::{self, LossWeights, Sensitivity};

struct Case {
    name: &'static str,
    robot: RobotModel,
    world: World,
    path: Vec<(f64, f64)>,
    pose: Pose,
    last: Control,
    goal: Pose,
    params: PlannerParams,
}

fn tight(mut p: PlannerParams) -> PlannerParams {
    p.tolerance = 1e-10;
    p.max_iter = 200;
    p
}

fn corridor() -> World {
    let mut w = World::default();
    w.wall((-1.0, -1.25), (12.0, -1.25));
    w.wall((-1.0, 1.25), (12.0, 1.25));
    w
}

fn cases() -> Vec<Case> {
    let mut boxed = corridor();
    boxed.rect((2.2, -0.3), (2.8, 0.4));
    let mut gap = World::default();
    gap.wall((3.0, -3.0), (3.0, -0.65));
    gap.wall((3.0, 0.65), (3.0, 3.0));
    let mut far = World::default();
    far.wall((-1.0, 2.0), (12.0, 2.0));
    far.rect((3.0, 1.1), (3.5, 1.4));
    let mut low_dmax = tight(PlannerParams::default());
    low_dmax.d_max = 0.6;
    let mut near_eta = tight(PlannerParams::default());
    near_eta.eta = 2.0;
    let mut weak_eta = tight(PlannerParams::default());
    weak_eta.eta = 0.01;
    let post = World {
        points: vec![Vector2::new(2.6, 0.485)],
    };
    vec![
        Case {
            // A thin post 0.1125 m from the footprint's side on the reference (clear of d_min,
            // so no detour), the robot starting 3 cm nearer it: the clearance constraint holds
            // it d_min = 0.1 m from the post (one point binds, σ = 0) while it converges.
            name: "held at d_min beside a post",
            robot: hunter(),
            world: post,
            path: vec![(0.0, 0.0), (10.0, 0.0)],
            pose: Pose::new(2.0, 0.03, 0.0),
            last: Control { v: 1.0, steer: 0.0 },
            goal: Pose::new(10.0, 0.0, 0.0),
            params: weak_eta,
        },
        Case {
            name: "open field, clearance capped by d_max",
            robot: hunter(),
            world: far,
            path: vec![(0.0, 0.0), (10.0, 0.0)],
            pose: Pose::new(2.0, 0.1, 0.05),
            last: Control { v: 1.0, steer: 0.0 },
            goal: Pose::new(10.0, 0.0, 0.0),
            params: low_dmax,
        },
        Case {
            name: "open corridor, cruising",
            robot: hunter(),
            world: corridor(),
            path: vec![(0.0, 0.0), (10.0, 0.0)],
            pose: Pose::new(1.0, 0.2, 0.1),
            last: Control {
                v: 0.8,
                steer: 0.05,
            },
            goal: Pose::new(10.0, 0.0, 0.0),
            params: tight(PlannerParams::default()),
        },
        Case {
            name: "0.3 m from the wall",
            robot: hunter(),
            world: corridor(),
            path: vec![(0.0, 0.0), (10.0, 0.0)],
            pose: Pose::new(2.0, 0.57, -0.05),
            last: Control {
                v: 1.0,
                steer: -0.1,
            },
            goal: Pose::new(10.0, 0.0, 0.0),
            params: near_eta,
        },
        Case {
            name: "box ahead in the corridor",
            robot: hunter(),
            world: boxed,
            path: vec![(0.0, 0.0), (1.5, -0.7), (4.0, -0.7), (10.0, 0.0)],
            pose: Pose::new(0.6, -0.2, -0.3),
            last: Control { v: 0.9, steer: 0.0 },
            goal: Pose::new(10.0, 0.0, 0.0),
            params: tight(PlannerParams::default()),
        },
        Case {
            name: "diff-drive entering a gap",
            robot: diff_drive(),
            world: gap,
            path: vec![(0.0, 0.3), (6.0, 0.0)],
            pose: Pose::new(2.0, 0.25, 0.2),
            last: Control { v: 0.7, steer: 0.3 },
            goal: Pose::new(6.0, 0.0, 0.0),
            params: tight(PlannerParams::default()),
        },
    ]
}

fn solve_once(case: &Case) -> Mpc {
    let mut mpc = Mpc::new(case.robot.clone(), case.params).unwrap();
    let path: Vec<_> = case.path.iter().map(|p| Vector2::new(p.0, p.1)).collect();
    let mut tracker = PathTracker::new(&path).unwrap();
    let mut reference = vec![RefPoint::default(); case.params.horizon];
    tracker.reference(case.pose, 1.0, 0.5, case.params.dt, &mut reference);
    let mut sensor = Sensor::new(case.params.max_points, 10.0);
    let seen = sensor.sense(case.pose, &case.world.points).to_vec();
    let input = StepInput {
        pose: case.pose,
        last_control: case.last,
        reference: &reference,
        obstacles: &seen,
    };
    mpc.step(&input).unwrap();
    mpc
}

fn finite_difference(mpc: &mut Mpc, id: ParamId, goal: Pose) -> f64 {
    let base = *mpc.params();
    let value = base.get(id);
    let h = 1e-4 * value.abs().max(0.1);
    let mut loss_at = |v: f64| {
        let mut p = base;
        p.set(id, v).unwrap();
        mpc.resolve(&p).unwrap();
        sensitivity::loss(mpc, &LossWeights::default(), goal).unwrap()
    };
    let fd = (loss_at(value + h) - loss_at(value - h)) / (2.0 * h);
    mpc.resolve(&base).unwrap();
    fd
}

#[test]
fn analytic_gradient_matches_central_differences() {
    let (mut active_dmax, mut active_dmin, mut smooth) = (0, 0, 0);
    for case in cases() {
        let mut mpc = solve_once(&case);
        let mut sens = Sensitivity::new(&mpc);
        let lg = sens
            .gradient(&mpc, &LossWeights::default(), case.goal)
            .unwrap();
        let direct = sensitivity::loss(&mpc, &LossWeights::default(), case.goal).unwrap();
        assert!((lg.loss - direct).abs() < 1e-12);
        eprintln!("{}: {} kinks", case.name, sens.kinks());
        if sens.kinks() > 0 {
            // Not differentiable there: the check below would compare two different
            // one-sided limits. The cases are built to avoid it; count what is checked.
            continue;
        }
        smooth += 1;
        let analytic = [
            (ParamId::QS, lg.grad.q_s),
            (ParamId::PV, lg.grad.p_v),
            (ParamId::Eta, lg.grad.eta),
            (ParamId::DMax, lg.grad.d_max),
            (ParamId::DMin, lg.grad.d_min),
        ];
        for (id, g) in analytic {
            let fd = finite_difference(&mut mpc, id, case.goal);
            let err = (g - fd).abs();
            eprintln!("{}: {:?} analytic {g:.8e} fd {fd:.8e}", case.name, id);
            assert!(
                err <= 1e-3 * fd.abs() || err <= 1e-6,
                "{}: d/d{:?} analytic {g} vs finite difference {fd}",
                case.name,
                id
            );
        }
        active_dmax += (lg.grad.d_max != 0.0) as usize;
        active_dmin += (lg.grad.d_min.abs() > 1e-6) as usize;
    }
    assert!(smooth >= 5, "only {smooth} cases at a smooth point");
    assert!(active_dmax >= 1, "no case exercises the d_max bound");
    assert!(active_dmin >= 1, "no case exercises the d_min constraint");
}

#[test]
fn gradient_needs_a_solved_tick() {
    let case = &cases()[0];
    let mpc = Mpc::new(case.robot.clone(), case.params).unwrap();
    let mut sens = Sensitivity::new(&mpc);
    assert!(
        sens.gradient(&mpc, &LossWeights::default(), case.goal)
            .is_err()
    );
}
