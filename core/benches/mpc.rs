//! Tick-time benchmark of the MPC and of the loss gradient (`cargo bench -p serp-core`).
//!
//! A Hunter 2.0 drives along a 2.5 m corridor lined with clutter; each tick it is given
//! exactly N obstacle points (both walls and the clutter blobs within a 10 m window around it)
//! and the path tracker's reference, and is moved on the exact model with the planned
//! control, so every tick warm-starts from a realistic previous plan. After 50 warm-up ticks,
//! 2000 ticks are timed for each case (T = 10, N = 100) and (T = 20, N = 256): `Mpc::step`
//! (median / p99 / max) and `Sensitivity::gradient` at the same plan (median / p99), plus
//! clarabel's mean interior-point iterations per tick (`Plan::iterations`, all passes) and the
//! share of ticks that re-linearised (a second pass: these make the p99), and the motion
//! guard's check of each tick's command (median / p99, and how many it refused).
//! Prints a table and one JSON line. No criterion: a plain binary (`harness = false`).

use nalgebra::Vector2;
use serde_json::json;
use serp_core::closed_loop::Timing;
use serp_core::footprint::Footprint;
use serp_core::guard::MotionGuard;
use serp_core::kinematics::{Control, Kinematics, Pose};
use serp_core::mpc::{Mpc, RefPoint, RobotModel, StepInput};
use serp_core::params::{ParamId, PlannerParams};
use serp_core::reference::PathTracker;
use serp_core::sensitivity::{LossWeights, Sensitivity};
use std::process::ExitCode;
use std::time::Instant;

const WARMUP: usize = 50;
const TICKS: usize = 2000;
/// Cruise speed along the corridor [m/s].
const SPEED: f64 = 1.0;
/// Corridor half-width: the walls are at y = ±HALF_WIDTH [m].
const HALF_WIDTH: f64 = 1.25;
/// Obstacle window around the robot: from BEHIND metres behind to AHEAD metres ahead [m].
const BEHIND: f64 = 2.0;
const AHEAD: f64 = 8.0;
/// Clutter blobs in the window (one per metre).
const BLOBS: usize = 10;

/// One benchmark configuration.
struct Case {
    horizon: usize,
    points: usize,
    /// Obstacle points per horizon step K.
    per_step: usize,
}

impl Case {
    fn name(&self) -> String {
        format!("T={} N={} K={}", self.horizon, self.points, self.per_step)
    }
}

/// Measured figures of one case [ms unless stated].
struct Result {
    step: Timing,
    gradient: Timing,
    /// `MotionGuard::check` of the tick's command.
    guard: Timing,
    /// Commands the guard refused (none expected: the corridor leaves room).
    guard_stops: usize,
    failed_steps: usize,
    failed_gradients: usize,
    mean_iterations: f64,
    /// Share of ticks that solved more than one pass (re-linearised).
    multi_pass: f64,
    distance: f64,
}

fn main() -> ExitCode {
    let cases = [
        Case {
            horizon: 10,
            points: 100,
            per_step: 10,
        },
        Case {
            horizon: 20,
            points: 256,
            per_step: 10,
        },
        Case {
            horizon: 10,
            points: 100,
            per_step: 5,
        },
    ];
    let mut results = Vec::new();
    for case in &cases {
        match run(case) {
            Ok(r) => results.push(r),
            Err(e) => {
                eprintln!("mpc bench: {}: {e}", case.name());
                return ExitCode::FAILURE;
            }
        }
    }
    print_table(&cases, &results);
    print_json(&cases, &results);
    ExitCode::SUCCESS
}

fn hunter() -> std::result::Result<RobotModel, String> {
    Ok(RobotModel {
        kinematics: Kinematics::Bicycle { wheelbase: 0.65 },
        footprint: Footprint::rectangle(0.98, 0.745, 0.165).map_err(|e| e.to_string())?,
        max_speed: 1.5,
        max_steer: 0.461,
        max_accel: 1.0,
        max_steer_rate: 1.0,
    })
}

/// Table defaults except the horizon and the points per step.
fn params(case: &Case) -> std::result::Result<PlannerParams, String> {
    let mut p = PlannerParams::default();
    p.set(ParamId::Horizon, case.horizon as f64)
        .and_then(|()| p.set(ParamId::PointsPerStep, case.per_step as f64))
        .map_err(|e| e.to_string())?;
    Ok(p)
}

/// Drives WARMUP + TICKS ticks and times the last TICKS.
fn run(case: &Case) -> std::result::Result<Result, String> {
    let robot = hunter()?;
    let params = params(case)?;
    let (dt, decel) = (params.dt, 0.5 * robot.max_accel);
    let mut mpc = Mpc::new(robot.clone(), params).map_err(|e| e.to_string())?;
    let mut sensitivity = Sensitivity::new(&mpc);
    let path = [Vector2::new(-5.0, 0.0), Vector2::new(1000.0, 0.0)];
    let mut tracker = PathTracker::new(&path).map_err(|e| e.to_string())?;
    let goal = Pose::new(1000.0, 0.0, 0.0);
    let mut reference = vec![RefPoint::default(); mpc.reference_capacity()];
    let mut obstacles = Vec::with_capacity(case.points);
    let (mut step_ms, mut gradient_ms, mut guard_ms) = (Vec::new(), Vec::new(), Vec::new());
    let mut guard = MotionGuard::new(&robot, dt, case.points);
    let mut guard_stops = 0;
    let (mut failed_steps, mut failed_gradients, mut iterations) = (0, 0, 0u64);
    let mut two_pass = 0;
    let mut pose = Pose::new(0.0, 0.0, 0.0);
    let mut control = Control::default();
    let start_x = pose.x;
    for tick in 0..WARMUP + TICKS {
        let timed = tick >= WARMUP;
        tracker.reference(pose, SPEED, decel, dt, &mut reference);
        corridor_points(pose.x, case.points, &mut obstacles);
        let input = StepInput {
            pose,
            last_control: control,
            reference: &reference,
            obstacles: &obstacles,
        };
        let began = Instant::now();
        let result = mpc
            .step(&input)
            .map(|plan| (plan.control, plan.iterations, plan.passes));
        let elapsed = ms(began);
        match result {
            Ok((u, iters, two)) => {
                control = u;
                if timed {
                    step_ms.push(elapsed);
                    iterations += u64::from(iters);
                    two_pass += usize::from(two > 1);
                    let began = Instant::now();
                    let g = sensitivity.gradient(&mpc, &LossWeights::default(), goal);
                    gradient_ms.push(ms(began));
                    let began = Instant::now();
                    let checked = guard.check(pose, input.last_control, u, &obstacles);
                    guard_ms.push(ms(began));
                    guard_stops += usize::from(checked.is_err());
                    failed_gradients += usize::from(g.is_err());
                }
            }
            Err(e) => {
                control = e.stop;
                failed_steps += usize::from(timed);
            }
        }
        pose = robot.kinematics.step(pose, control, dt);
    }
    let solved = step_ms.len().max(1) as f64;
    Ok(Result {
        step: Timing::of(&mut step_ms),
        gradient: Timing::of(&mut gradient_ms),
        guard: Timing::of(&mut guard_ms),
        guard_stops,
        failed_steps,
        failed_gradients,
        mean_iterations: iterations as f64 / solved,
        multi_pass: two_pass as f64 / solved,
        distance: pose.x - start_x,
    })
}

fn ms(began: Instant) -> f64 {
    began.elapsed().as_secs_f64() * 1e3
}

/// Exactly `n` obstacle points around a robot at x: BLOBS clutter blobs (about 2/5 of the
/// points) near alternating walls, the rest spread evenly along both walls.
fn corridor_points(x: f64, n: usize, out: &mut Vec<Vector2<f64>>) {
    out.clear();
    let per_blob = (2 * n / 5) / BLOBS;
    let first_cell = (x - BEHIND).floor() as i64;
    for cell in first_cell..first_cell + BLOBS as i64 {
        blob(cell, per_blob, out);
    }
    let wall_points = n - out.len();
    let left = wall_points.div_ceil(2);
    wall(x, HALF_WIDTH, left, out);
    wall(x, -HALF_WIDTH, wall_points - left, out);
    debug_assert_eq!(out.len(), n);
}

/// `count` points evenly along the wall at height y within the window around x.
fn wall(x: f64, y: f64, count: usize, out: &mut Vec<Vector2<f64>>) {
    let step = (BEHIND + AHEAD) / count.max(1) as f64;
    // Anchored to the world (not the robot) so the points do not slide with the robot.
    let first = ((x - BEHIND) / step).floor() * step;
    out.extend((0..count).map(|i| Vector2::new(first + i as f64 * step, y)));
}

/// A round clutter blob of radius 0.1 m in the metre-long cell `cell`, against one wall,
/// leaving the middle 1.5 m of the corridor free (the robot is 0.745 m wide).
fn blob(cell: i64, count: usize, out: &mut Vec<Vector2<f64>>) {
    let h = splitmix(cell as u64);
    let along = cell as f64 + 0.2 + 0.6 * unit(h);
    let side = if h & 1 == 0 { 1.0 } else { -1.0 };
    let across = side * (0.85 + 0.25 * unit(h >> 20));
    out.extend((0..count).map(|i| {
        let a = std::f64::consts::TAU * i as f64 / count as f64;
        Vector2::new(along + 0.1 * a.cos(), across + 0.1 * a.sin())
    }));
}

/// A well-mixed hash of a cell index (deterministic "random" clutter).
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The top 24 bits of `h` as a number in [0, 1).
fn unit(h: u64) -> f64 {
    ((h >> 40) as f64) / (1u64 << 24) as f64
}

fn print_table(cases: &[Case], results: &[Result]) {
    println!(
        "serp-core MPC tick benchmark: Hunter 2.0 in a cluttered corridor, \
         {TICKS} ticks after {WARMUP} warm-up, times in ms"
    );
    println!(
        "{:<18} {:>7} {:>7} {:>7} {:>10} {:>8} {:>8} {:>8} {:>11} {:>8} {:>8} {:>9} {:>7} {:>9}",
        "case",
        "step",
        "p99",
        "max",
        "iter/tick",
        "2-pass %",
        "failed",
        "grad",
        "grad p99",
        "failed",
        "guard",
        "guard p99",
        "braked",
        "driven m"
    );
    for (c, r) in cases.iter().zip(results) {
        println!(
            "{:<18} {:>7.3} {:>7.3} {:>7.3} {:>10.1} {:>8.0} {:>8} {:>8.3} {:>11.3} {:>8} {:>8.3} {:>9.3} {:>7} {:>9.1}",
            c.name(),
            r.step.median,
            r.step.p99,
            r.step.max,
            r.mean_iterations,
            100.0 * r.multi_pass,
            r.failed_steps,
            r.gradient.median,
            r.gradient.p99,
            r.failed_gradients,
            r.guard.median,
            r.guard.p99,
            r.guard_stops,
            r.distance
        );
    }
}

fn print_json(cases: &[Case], results: &[Result]) {
    let rows: Vec<_> = cases
        .iter()
        .zip(results)
        .map(|(c, r)| {
            json!({
                "horizon": c.horizon, "points": c.points, "points_per_step": c.per_step, "ticks": TICKS,
                "step_ms": {"median": r.step.median, "p99": r.step.p99, "max": r.step.max},
                "gradient_ms": {"median": r.gradient.median, "p99": r.gradient.p99},
                "guard_ms": {"median": r.guard.median, "p99": r.guard.p99},
                "guard_stops": r.guard_stops,
                "mean_iterations": r.mean_iterations,
                "multi_pass_share": r.multi_pass,
                "failed_steps": r.failed_steps, "failed_gradients": r.failed_gradients,
                "distance_m": r.distance,
            })
        })
        .collect();
    println!("{}", json!({ "bench": "mpc", "cases": rows }));
}
