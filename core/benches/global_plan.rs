//! Planning-time benchmark of the footprint-aware global planner
//! (`cargo bench -p serp-core --bench global_plan`).
//!
//! On a 30 × 20 m grid of 0.1 m cells (300 × 200), three maps: (a) a 2.8 m-wide straight
//! corridor crossed by a wall with a 1.1 m door, (b) a 2.8 m-wide L-shaped corridor with a
//! 1.1 m door on its second leg, (c) an open field with a 4.5 × 4.5 m patch of posts of
//! radius 0.075 m filling about 15 % of its cells (like the BARN benchmark's worlds; the
//! posts sit on a quasi-random R2 sequence), the start 1 m below the patch and the goal
//! 10 m ahead; (d) BARN world 0 (`experiments/data/barn/`, 0.15 m posts on a 30 × 30 grid),
//! from the benchmark's start to its goal. Each is planned for the Hunter 2.0 (Hybrid-A*) and a 0.508 × 0.430 m
//! diff-drive base (grid A*), RUNS times after WARMUP, each plan recomputing the distance
//! field. Prints median / p99 / max [ms] with the plan's figures, then one JSON line. No
//! criterion: a plain binary (`harness = false`).
//!
//! Then one epoch of ASE's global layer: the Hunter grown by the default 8 cm margin finds
//! no way through a 0.85 m door (0.905 m > 0.85 m); the margin is lowered down the
//! `MarginLadder` (each step a new profile and a plan) until a path is found. Timed from the
//! first failed plan to the path, RUNS times.

use core::f64::consts::FRAC_PI_2;
use nalgebra::Vector2;
use serde_json::json;
use serp_core::ase::MarginLadder;
use serp_core::closed_loop::Timing;
use serp_core::global_path::{Cell, OccupancyGrid};
use serp_core::hybrid_astar::{FootprintPlanner, Goal, HybridConfig, PathPoint, PathSummary};
use serp_core::kinematics::Pose;
use serp_core::params::ParamId;
use serp_core::vehicle::VehicleProfile;
use std::process::ExitCode;
use std::time::Instant;

#[path = "../tests/support/maps.rs"]
mod maps;
use maps::{Rect, small_diff};

const WARMUP: usize = 3;
const RUNS: usize = 30;
const RES: f64 = 0.1;
/// Grid size [cells].
const WIDTH: usize = 300;
const HEIGHT: usize = 200;
/// Radius of a post [m] and the fill aimed at in the patch.
const POST_RADIUS: f64 = 0.075;
const FILL: f64 = 0.15;
/// The BARN world planned (the first of the benchmark's test worlds), its grid side [cells]
/// and cell [m].
const BARN_WORLD: usize = 0;
const BARN_SIDE: usize = 30;
const BARN_CELL: f64 = 0.15;

/// One benchmark map.
struct Case {
    name: &'static str,
    grid: OccupancyGrid,
    start: Pose,
    goal: Goal,
}

/// Measured figures of one (map, robot) pair.
struct Measured {
    case: &'static str,
    robot: &'static str,
    plan: Timing,
    summary: PathSummary,
}

fn main() -> ExitCode {
    let cases = match cases() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("global_plan bench: {e}");
            return ExitCode::FAILURE;
        }
    };
    let robots = [
        ("hunter2", VehicleProfile::hunter2()),
        ("diff 0.51x0.43", small_diff()),
    ];
    let mut results = Vec::new();
    for case in &cases {
        for (robot, profile) in &robots {
            match run(case, profile) {
                Ok((plan, summary)) => results.push(Measured {
                    case: case.name,
                    robot,
                    plan,
                    summary,
                }),
                Err(e) => {
                    eprintln!("global_plan bench: {} / {robot}: {e}", case.name);
                    return ExitCode::FAILURE;
                }
            }
        }
    }
    print_table(&results);
    let epoch = match global_epoch() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("global_plan bench: global-layer epoch: {e}");
            return ExitCode::FAILURE;
        }
    };
    println!(
        "global-layer ASE epoch (Hunter, 0.85 m door, margin 0.08 m down to {:.3} m in {} \
         plans): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        epoch.margin, epoch.plans, epoch.time.median, epoch.time.p99, epoch.time.max
    );
    print_json(&results, &epoch);
    ExitCode::SUCCESS
}

/// One global-layer epoch's figures.
struct Epoch {
    time: Timing,
    /// Margin the path was found with [m].
    margin: f64,
    /// Plans made, the first failed one included.
    plans: usize,
}

/// Times the global layer's epoch (module doc).
fn global_epoch() -> Result<Epoch, String> {
    let grid = map(
        &[Rect(1.0, 8.6, 29.0, 11.4)],
        &[Rect(15.0, 8.6, 15.2, 9.575), Rect(15.0, 10.425, 15.2, 11.4)],
    )?;
    let hunter = VehicleProfile::hunter2();
    let nominal = ParamId::PlanMargin.spec().default;
    let config = HybridConfig::for_profile(&hunter);
    let mut planner =
        FootprintPlanner::new(&grid, &hunter.grown(nominal), config).map_err(|e| e.to_string())?;
    let (start, goal) = (Pose::new(3.0, 10.0, 0.0), to(27.0, 10.0, Some(0.0)));
    let mut out: Vec<PathPoint> = Vec::with_capacity(8000);
    let mut times = Vec::with_capacity(RUNS);
    let (mut margin, mut plans) = (nominal, 0);
    for k in 0..WARMUP + RUNS {
        let began = Instant::now();
        planner
            .set_profile(&hunter.grown(nominal))
            .map_err(|e| e.to_string())?;
        if planner.plan(&grid, start, goal, &mut out).is_ok() {
            return Err("the nominal margin should find no way".into());
        }
        plans = 1;
        let mut found = None;
        for m in MarginLadder::below(nominal) {
            planner
                .set_profile(&hunter.grown(m))
                .map_err(|e| e.to_string())?;
            plans += 1;
            if planner.plan(&grid, start, goal, &mut out).is_ok() {
                found = Some(m);
                break;
            }
        }
        margin = found.ok_or("no margin down to the floor finds the door")?;
        if k >= WARMUP {
            times.push(began.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(Epoch {
        time: Timing::of(&mut times),
        margin,
        plans,
    })
}

/// Plans WARMUP + RUNS times and times the last RUNS.
fn run(case: &Case, profile: &VehicleProfile) -> Result<(Timing, PathSummary), String> {
    let config = HybridConfig::for_profile(profile);
    let mut planner =
        FootprintPlanner::new(&case.grid, profile, config).map_err(|e| e.to_string())?;
    let mut out: Vec<PathPoint> = Vec::with_capacity(8000);
    let mut times = Vec::with_capacity(RUNS);
    let mut last = None;
    for k in 0..WARMUP + RUNS {
        let began = Instant::now();
        let result = planner.plan(&case.grid, case.start, case.goal, &mut out);
        let elapsed = began.elapsed().as_secs_f64() * 1e3;
        let summary = result.map_err(|e| e.to_string())?;
        if k >= WARMUP {
            times.push(elapsed);
        }
        last = Some(summary);
    }
    let summary = last.ok_or("no runs")?;
    Ok((Timing::of(&mut times), summary))
}

/// A 30 × 20 m grid of 0.1 m cells (see `maps::map`).
fn map(free: &[Rect], walls: &[Rect]) -> Result<OccupancyGrid, String> {
    let (w, h) = (WIDTH as f64 * RES, HEIGHT as f64 * RES);
    maps::map(w, h, RES, free, walls).ok_or_else(|| "invalid map size".to_string())
}

fn cases() -> Result<Vec<Case>, String> {
    let door = map(
        &[Rect(1.0, 8.6, 29.0, 11.4)],
        &[Rect(15.0, 8.6, 15.2, 9.5), Rect(15.0, 10.6, 15.2, 11.4)],
    )?;
    let l_turn = map(
        &[Rect(1.0, 2.0, 20.0, 4.8), Rect(17.2, 2.0, 20.0, 19.0)],
        &[Rect(17.2, 11.0, 18.0, 11.2), Rect(19.1, 11.0, 20.0, 11.2)],
    )?;
    let mut posts = map(&[Rect(0.5, 0.5, 29.5, 19.5)], &[])?;
    add_posts(&mut posts, (12.75, 8.0), 4.5);
    // BARN's start and goal are 2 m below and 3.5 m above the grid, at its 18th column.
    let mut barn = map(&[Rect(0.5, 0.5, 29.5, 19.5)], &[])?;
    add_barn_world(&mut barn, BARN_WORLD, (12.825, 8.075))?;
    Ok(vec![
        Case {
            name: "corridor + 1.1 m door",
            grid: door,
            start: Pose::new(3.0, 10.0, 0.0),
            goal: to(27.0, 10.0, Some(0.0)),
        },
        Case {
            name: "L-turn + 1.1 m door",
            grid: l_turn,
            start: Pose::new(3.0, 3.4, 0.0),
            goal: to(18.6, 17.0, Some(FRAC_PI_2)),
        },
        Case {
            name: "posts 15 % (BARN-like)",
            grid: posts,
            start: Pose::new(15.0, 7.0, FRAC_PI_2),
            goal: to(15.0, 17.0, Some(FRAC_PI_2)),
        },
        Case {
            name: "BARN world 0",
            grid: barn,
            start: Pose::new(15.4, 6.0, FRAC_PI_2),
            goal: to(15.4, 16.0, None),
        },
    ])
}

fn to(x: f64, y: f64, heading: Option<f64>) -> Goal {
    Goal {
        position: Vector2::new(x, y),
        heading,
    }
}

/// Adds posts at the points of the R2 quasi-random sequence in the `side`-metre square at
/// `corner` until FILL of its cells are occupied (a cell is occupied when a post overlaps
/// it).
fn add_posts(grid: &mut OccupancyGrid, corner: (f64, f64), side: f64) {
    let (a1, a2) = (0.754_877_666_246_692_7, 0.569_840_290_998_053_2);
    let cells = (side / RES).round() as usize;
    let mut filled = 0;
    for i in 1.. {
        if filled as f64 >= FILL * (cells * cells) as f64 {
            break;
        }
        let (u, v) = ((i as f64 * a1).fract(), (i as f64 * a2).fract());
        filled += add_post(grid, Vector2::new(corner.0 + u * side, corner.1 + v * side));
    }
}

/// Marks the cells a post at `centre` [m] overlaps; returns how many were free before.
fn add_post(grid: &mut OccupancyGrid, centre: Vector2<f64>) -> usize {
    let reach = Vector2::repeat(POST_RADIUS + RES);
    let (Some(lo), Some(hi)) = (
        grid.world_to_cell(centre - reach),
        grid.world_to_cell(centre + reach),
    ) else {
        return 0;
    };
    let mut marked = 0;
    for y in lo.y..=hi.y {
        for x in lo.x..=hi.x {
            let cell = Cell { x, y };
            let c = grid.cell_to_world(cell);
            let near = (centre - c).abs() - Vector2::repeat(0.5 * RES);
            let touches = near.sup(&Vector2::zeros()).norm() <= POST_RADIUS;
            if touches && !grid.is_occupied(cell) {
                grid.mark_occupied(c);
                marked += 1;
            }
        }
    }
    marked
}

/// BARN world `world` (the benchmark's 30 × 30 grid of 0.15 m cells, a post of radius
/// 0.075 m on each occupied one) with the centre of its cell (0, 0) at `corner` [m].
fn add_barn_world(
    grid: &mut OccupancyGrid,
    world: usize,
    corner: (f64, f64),
) -> Result<(), String> {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../experiments/data/barn/grids_30x30.txt"
    );
    let text = std::fs::read_to_string(file).map_err(|e| format!("{file}: {e}"))?;
    let line = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .nth(world)
        .ok_or(format!("{file}: no world {world}"))?;
    if line.len() != BARN_SIDE * BARN_SIDE || line.bytes().any(|b| b != b'0' && b != b'1') {
        return Err(format!(
            "{file}: world {world} is not {BARN_SIDE}² cells of 0/1"
        ));
    }
    // Cell k = i·30 + j sits at (corner.x + 0.15·i, corner.y + 0.15·j).
    for (k, _) in line.bytes().enumerate().filter(|(_, b)| *b == b'1') {
        let (i, j) = ((k / BARN_SIDE) as f64, (k % BARN_SIDE) as f64);
        add_post(
            grid,
            Vector2::new(corner.0 + BARN_CELL * i, corner.1 + BARN_CELL * j),
        );
    }
    Ok(())
}

fn print_table(results: &[Measured]) {
    println!(
        "serp-core global planner benchmark: 300 x 200 cells of 0.1 m, {RUNS} plans after \
         {WARMUP} warm-up, times in ms"
    );
    println!(
        "{:<24} {:<15} {:>7} {:>7} {:>7} {:>9} {:>9} {:>8} {:>6} {:>9} {:>8}",
        "map",
        "robot",
        "p50",
        "p99",
        "max",
        "expanded",
        "nodes",
        "length",
        "cusps",
        "clear m",
        "shot"
    );
    for r in results {
        let s = &r.summary;
        println!(
            "{:<24} {:<15} {:>7.2} {:>7.2} {:>7.2} {:>9} {:>9} {:>8.2} {:>6} {:>9.3} {:>8}",
            r.case,
            r.robot,
            r.plan.median,
            r.plan.p99,
            r.plan.max,
            s.expanded,
            s.nodes,
            s.length,
            s.cusps,
            s.min_clearance,
            s.analytic
        );
    }
}

fn print_json(results: &[Measured], epoch: &Epoch) {
    let rows: Vec<_> = results
        .iter()
        .map(|r| {
            let s = &r.summary;
            json!({
                "map": r.case, "robot": r.robot, "runs": RUNS,
                "plan_ms": {"median": r.plan.median, "p99": r.plan.p99, "max": r.plan.max},
                "expanded": s.expanded, "nodes": s.nodes, "length_m": s.length,
                "cusps": s.cusps, "min_clearance_m": s.min_clearance, "analytic": s.analytic,
            })
        })
        .collect();
    let global = json!({
        "plan_ms": {"median": epoch.time.median, "p99": epoch.time.p99, "max": epoch.time.max},
        "margin_m": epoch.margin, "plans": epoch.plans,
    });
    println!(
        "{}",
        json!({ "bench": "global_plan", "cases": rows, "global_epoch": global })
    );
}
