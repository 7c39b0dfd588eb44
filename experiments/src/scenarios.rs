//! The SIL scenarios: short Hunter courses (start at the origin heading +x, goal 6.5 m ahead
//! on a straight global path along y = 0) whose obstruction is local, so failures are for
//! the MPC's parameters to repair, not for the global planner.
//!
//! | name | world |
//! |---|---|
//! | `door` | 2.5 m corridor, a wall across at x = 3 m with a 1.1 m door whose centre is 0.2 m off the path |
//! | `box` | 2.5 m corridor, a 0.8 m long box from the lower wall to 0.5 m short of the path (13 cm from the Hunter's side), leaving 1.75 m above it |
//! | `room` | a 4 m wide room with five 0.4 m boxes scattered on both sides of the path, the nearest 13 cm from the Hunter's side |
//! | `door-open-N` | Table III: 2.5 m corridor, a centred 1.6 m door at x = 3 m, N ∈ {2, 4, 6} small boxes |
//! | `door-almost-closed-N` | the same with a 0.98 m door (11.75 cm each side of the 0.745 m wide Hunter) |

use serde::Serialize;
use serp_core::ase::FailureThresholds;
use serp_core::closed_loop::Scenario;
use serp_core::mpc::RobotModel;
use serp_core::vehicle::VehicleProfile;
use serp_core::world::World;

/// Goal distance along the path [m].
const COURSE: f64 = 6.5;

/// Half width of the corridors [m].
const HALF_WIDTH: f64 = 1.25;

/// x of the door walls [m] and their thickness [m].
const DOOR_X: f64 = 3.0;
const DOOR_DEPTH: f64 = 0.2;

/// Table III's open and almost-closed door widths [m].
pub const DOOR_OPEN: f64 = 1.6;
/// See [`DOOR_OPEN`].
pub const DOOR_ALMOST_CLOSED: f64 = 0.98;

/// Table III's extra obstacle counts.
pub const EXTRA_OBSTACLES: [usize; 3] = [2, 4, 6];

/// Centres of Table III's extra 0.3 m boxes [m]; the first N are used. Each leaves the
/// Hunter room to pass along the path's side.
const EXTRAS: [(f64, f64); 6] = [
    (1.4, 0.85),
    (4.8, -0.85),
    (1.6, -0.9),
    (5.2, 0.8),
    (0.9, 0.75),
    (5.6, -0.7),
];

/// Side of an extra box [m].
const EXTRA_SIDE: f64 = 0.3;

/// The failure thresholds of every scenario: the table's, but a stall is declared after
/// 2 s (the courses are short, and a stall is what ASE must see quickly) and a course not
/// finished within 15 s (over twice its driving time) times out.
pub fn thresholds() -> FailureThresholds {
    FailureThresholds {
        goal_time: 15.0,
        stall_time: 2.0,
        ..FailureThresholds::default()
    }
}

/// A named scenario.
#[derive(Clone, Debug)]
pub struct Named {
    /// Name (see the module doc).
    pub name: String,
    /// The course; its `params` are the table defaults.
    pub scenario: Scenario,
}

/// One of Table III's cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Door {
    /// [`DOOR_OPEN`].
    Open,
    /// [`DOOR_ALMOST_CLOSED`].
    AlmostClosed,
}

impl Door {
    /// Both, in table order.
    pub const ALL: [Door; 2] = [Door::Open, Door::AlmostClosed];

    /// The door's width [m].
    pub fn width(self) -> f64 {
        match self {
            Door::Open => DOOR_OPEN,
            Door::AlmostClosed => DOOR_ALMOST_CLOSED,
        }
    }

    /// Name as in the table.
    pub fn name(self) -> &'static str {
        match self {
            Door::Open => "door-open",
            Door::AlmostClosed => "door-almost-closed",
        }
    }
}

/// The Hunter 2 of the vehicle profiles.
fn hunter() -> RobotModel {
    VehicleProfile::hunter2()
        .robot_model()
        .expect("the built-in Hunter 2 profile is valid")
}

/// A corridor world along +x with walls at y = ±[`HALF_WIDTH`].
fn corridor() -> World {
    let mut w = World::default();
    w.wall((-1.0, -HALF_WIDTH), (COURSE + 1.5, -HALF_WIDTH));
    w.wall((-1.0, HALF_WIDTH), (COURSE + 1.5, HALF_WIDTH));
    w
}

/// A wall across the corridor at [`DOOR_X`] with a gap of `width` centred at `y`.
fn door_wall(w: &mut World, width: f64, y: f64) {
    let (lo, hi) = (y - width / 2.0, y + width / 2.0);
    w.rect((DOOR_X, -HALF_WIDTH), (DOOR_X + DOOR_DEPTH, lo));
    w.rect((DOOR_X, hi), (DOOR_X + DOOR_DEPTH, HALF_WIDTH));
}

/// The Hunter driving the straight course through `w`; the step cap lets the detector's
/// goal timeout fire first.
fn course(name: &str, w: &World) -> Named {
    let mut scenario = w.scenario(
        hunter(),
        &[(0.0, 0.0), (COURSE + 1.0, 0.0)],
        (0.0, 0.0, 0.0),
        (COURSE, 0.0, 0.0),
    );
    scenario.max_steps = (thresholds().goal_time / scenario.params.dt).ceil() as usize + 10;
    Named {
        name: name.into(),
        scenario,
    }
}

/// The door scenario of Table II.
pub fn door() -> Named {
    let mut w = corridor();
    door_wall(&mut w, 1.1, 0.2);
    course("door", &w)
}

/// The box scenario of Table II.
pub fn boxed() -> Named {
    let mut w = corridor();
    w.rect((2.5, -HALF_WIDTH), (3.3, -0.5));
    course("box", &w)
}

/// The cluttered room of Table II.
pub fn room() -> Named {
    let mut w = World::default();
    w.rect((-1.0, -2.0), (COURSE + 1.5, 2.0));
    for (x, y) in [
        (1.8, 0.75),
        (3.0, -0.75),
        (4.2, 0.7),
        (5.2, -0.75),
        (3.1, 1.5),
    ] {
        w.rect((x - 0.2, y - 0.2), (x + 0.2, y + 0.2));
    }
    course("room", &w)
}

/// Table II's scenarios, in table order.
pub fn table2() -> Vec<Named> {
    vec![door(), boxed(), room()]
}

/// Table III's door with `extras` of the extra boxes.
pub fn table3(door: Door, extras: usize) -> Named {
    let mut w = corridor();
    door_wall(&mut w, door.width(), 0.0);
    for &(x, y) in EXTRAS.iter().take(extras) {
        let h = EXTRA_SIDE / 2.0;
        w.rect((x - h, y - h), (x + h, y + h));
    }
    course(&format!("{}-{extras}", door.name()), &w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_scenario_caps_steps_after_the_goal_timeout() {
        let mut all = table2();
        all.extend(Door::ALL.map(|d| table3(d, 6)));
        for n in &all {
            let cap = n.scenario.max_steps as f64 * n.scenario.params.dt;
            assert!(cap > thresholds().goal_time, "{}", n.name);
            assert!(!n.scenario.obstacles.is_empty());
        }
        assert_eq!(table3(Door::Open, 4).name, "door-open-4");
    }
}
