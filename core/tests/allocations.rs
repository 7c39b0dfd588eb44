//! Pins the heap allocations of one control tick: a counting global allocator observes
//! `Mpc::step`, `Sensitivity::gradient`, the motion guard's check and the per-tick helpers
//! over 100 ticks of a robot
//! driving along a walled corridor, after 5 warm-up ticks.

use nalgebra::Vector2;
use serp_core::closed_loop::Sensor;
use serp_core::footprint::Footprint;
use serp_core::guard::MotionGuard;
use serp_core::kinematics::{Control, Kinematics, Pose};
use serp_core::mpc::{Mpc, RefPoint, RobotModel, StepInput};
use serp_core::params::{ParamId, PlannerParams};
use serp_core::reference::PathTracker;
use serp_core::sensitivity::{LossWeights, Sensitivity};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::counted;

/// Heap allocations clarabel 0.11 makes in every `DefaultSolver::solve()`, however warm.
///
/// `solve()` (clarabel-0.11.1/src/solver/core/solver.rs) begins with
/// `self.info.reset(&mut timers)`, which calls `timers.reset_timer("solve")`: that clears the
/// `"solve"` timer's map of sub-timers, dropping the `"IP iteration"` timer together with its
/// own `HashMap` of sub-timers. The next `timeit!{timers => "IP iteration"; …}` re-creates
/// the timer with an empty map, and the first sub-timer started inside it (`"scale cones"`)
/// makes that `HashMap` allocate its table again; the three sub-timers of an iteration
/// (`"scale cones"`, `"kkt update"`, `"kkt solve"`) fit in that first table, and the
/// `"solve"` map itself keeps its capacity. So: one allocation per solve, of constant size.
/// Everything else clarabel needs is allocated when the solver is built.
const CLARABEL_ALLOCS_PER_SOLVE: usize = 1;

const WARMUP: usize = 5;
const TICKS: usize = 100;

/// A Hunter 2.0 following the centre line of a 2.5 m corridor with a box on either side.
struct Drive {
    robot: RobotModel,
    mpc: Mpc,
    tracker: PathTracker,
    sensor: Sensor,
    world: Vec<Vector2<f64>>,
    reference: Vec<RefPoint>,
    pose: Pose,
    control: Control,
}

/// Points every 5 cm from a to b.
fn wall(a: Vector2<f64>, b: Vector2<f64>, out: &mut Vec<Vector2<f64>>) {
    let n = ((b - a).norm() / 0.05).ceil() as usize;
    out.extend((0..=n).map(|i| a + (b - a) * (i as f64 / n as f64)));
}

impl Drive {
    /// The drive with `passes` QP solves per tick at most.
    fn new(passes: usize) -> Self {
        let robot = RobotModel {
            kinematics: Kinematics::Bicycle { wheelbase: 0.65 },
            footprint: Footprint::rectangle(0.98, 0.745, 0.165).expect("Hunter footprint"),
            max_speed: 1.5,
            max_steer: 0.461,
            max_accel: 1.0,
            max_steer_rate: 1.0,
        };
        let mut params = PlannerParams::default();
        params.set(ParamId::Eta, 1.0).expect("η = 1 is in bounds");
        params
            .set(ParamId::Passes, passes as f64)
            .expect("pass count is in bounds");
        let mpc = Mpc::new(robot.clone(), params).expect("MPC builds");
        let v = Vector2::new;
        let mut world = Vec::new();
        for y in [-1.25, 1.25] {
            wall(v(-1.0, y), v(30.0, y), &mut world);
        }
        wall(v(6.0, 0.75), v(7.0, 0.75), &mut world);
        wall(v(10.0, -0.75), v(11.0, -0.75), &mut world);
        let path = [v(0.0, 0.0), v(40.0, 0.0)];
        Drive {
            tracker: PathTracker::new(&path).expect("straight path"),
            sensor: Sensor::new(params.max_points, 10.0),
            reference: vec![RefPoint::default(); mpc.reference_capacity()],
            robot,
            mpc,
            world,
            pose: Pose::default(),
            control: Control::default(),
        }
    }

    /// Sensing and reference for the current pose; returns their allocation count.
    fn prepare(&mut self) -> usize {
        let (dt, decel) = (self.mpc.params().dt, 0.5 * self.robot.max_accel);
        let (tracker, reference, pose) = (&mut self.tracker, &mut self.reference, self.pose);
        let ((), a) = counted(|| tracker.reference(pose, 1.0, decel, dt, reference));
        let (_, b) = counted(|| self.sensor.sense(pose, &self.world).len());
        a + b
    }

    /// One MPC tick from the current pose; returns its allocation count and QP solve count.
    fn step(&mut self) -> (usize, usize) {
        let obstacles = self.sensor.sense(self.pose, &self.world);
        let input = StepInput {
            pose: self.pose,
            last_control: self.control,
            reference: &self.reference,
            obstacles,
        };
        let mpc = &mut self.mpc;
        let (result, allocations) = counted(|| {
            mpc.step(&input)
                .map(|plan| (plan.control, plan.passes as usize))
        });
        let (control, solves) =
            result.unwrap_or_else(|e| panic!("tick at {:?} failed: {e}", self.pose));
        self.control = control;
        (allocations, solves)
    }

    fn advance(&mut self) {
        let dt = self.mpc.params().dt;
        self.pose = self.robot.kinematics.step(self.pose, self.control, dt);
    }
}

/// (allocations, QP solves) of each of TICKS ticks after WARMUP, with at most `passes`
/// solves per tick.
fn step_allocations(passes: usize) -> Vec<(usize, usize)> {
    let mut drive = Drive::new(passes);
    for _ in 0..WARMUP {
        drive.prepare();
        drive.step();
        drive.advance();
    }
    let start_x = drive.pose.x;
    let mut per_tick = Vec::with_capacity(TICKS);
    for _ in 0..TICKS {
        assert_eq!(drive.prepare(), 0, "reference/sensing allocated");
        per_tick.push(drive.step());
        drive.advance();
    }
    assert!(
        drive.pose.x - start_x > 5.0,
        "the robot did not move: {:?}",
        drive.pose
    );
    per_tick
}

#[test]
fn mpc_step_allocates_only_clarabels_constant_allocation_per_solve() {
    // A tick makes between one and `relin_passes` solves (later passes are skipped once the
    // solution has converged); each solve costs clarabel's one allocation and nothing else.
    for relin_passes in [1, 2, 3] {
        let per_tick = step_allocations(relin_passes);
        for (tick, &(allocations, solves)) in per_tick.iter().enumerate() {
            assert!(
                (1..=relin_passes).contains(&solves),
                "tick {tick}: {solves} solves"
            );
            assert_eq!(
                allocations,
                solves * CLARABEL_ALLOCS_PER_SOLVE,
                "tick {tick} ({relin_passes} passes at most): {per_tick:?}"
            );
        }
        if relin_passes > 1 {
            assert!(
                per_tick.iter().any(|&(_, solves)| solves > 1),
                "no tick re-linearised with {relin_passes} passes allowed"
            );
        }
    }
}

#[test]
fn loss_gradient_allocates_nothing() {
    let mut drive = Drive::new(2);
    let mut sensitivity = Sensitivity::new(&drive.mpc);
    let goal = Pose::new(40.0, 0.0, 0.0);
    for tick in 0..WARMUP + TICKS {
        drive.prepare();
        drive.step();
        let (mpc, s) = (&drive.mpc, &mut sensitivity);
        let (result, allocations) = counted(|| s.gradient(mpc, &LossWeights::default(), goal));
        let g = result.unwrap_or_else(|e| panic!("gradient at tick {tick}: {e}"));
        assert!(g.loss.is_finite(), "tick {tick}: {g:?}");
        if tick >= WARMUP {
            assert_eq!(allocations, 0, "gradient allocated at tick {tick}");
        }
        drive.advance();
    }
}

#[test]
fn the_motion_guard_check_allocates_nothing() {
    let mut drive = Drive::new(2);
    let mut guard = MotionGuard::new(&drive.robot, 0.02, drive.world.len());
    for tick in 0..WARMUP + TICKS {
        drive.prepare();
        let last = drive.control;
        drive.step();
        let (pose, command, world) = (drive.pose, drive.control, &drive.world);
        let (checked, allocations) = counted(|| guard.check(pose, last, command, world));
        assert!(
            checked.is_ok(),
            "tick {tick}: the corridor leaves room: {checked:?}"
        );
        assert_eq!(allocations, 0, "guard allocated at tick {tick}");
        drive.advance();
    }
}
