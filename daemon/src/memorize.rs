//! `serpd memory memorize`: fills the parameter memory (the paper's retrieval of P⁽⁰⁾) from a
//! simulated drive, so that the robot's first failure in a scene like a memorized one
//! retries at once with what worked there.
//!
//! The drive is the in-process SIL closed loop of a serp-sim scenario ([`crate::course`]):
//! the config's robot, P⁽⁰⁾ (`[mpc]`) and failure thresholds (`[mpc.ase]`), much faster than
//! real time.
//!
//! 1. Drive the global path from the scenario's start to the goal, the failure detector on.
//! 2. At a failure, caption the scene as the daemon does at one ([`ParamMemory::scene`] of
//!    the lidar scan at the failing tick's pose, the robot's width and its speed), with the
//!    configured captioner (`[ase] captions`; a VLM blocks here, which is fine offline).
//! 3. Sweep the [`Grid`] of (q_s, p_v, η) around the P in force: each candidate drives from
//!    the failing pose, at rest (where the daemon's retry starts after its stop), along the
//!    global path from there to the local goal [`LEG`] m on — as far as a caption looks — or
//!    to the goal if nearer. It is verified if it arrives without a failure within
//!    [`LEG_TIME_FACTOR`] times the leg's cruise time (and the config's `goal_time`).
//!    Candidates run on `available_parallelism()` scoped threads.
//! 4. Remember the grid's choice (robust, then fast; see [`grid`]) for the caption: source
//!    `"memorize"`, `Verified { epochs: 0 }` (no ASE epoch was needed), loss weights
//!    (1, 1, 1, 1). If no candidate verified, the P in force is remembered as
//!    `Failed { epochs: 0 }` — never recalled, a record for the operator that nothing in the
//!    grid gets through there — and the drive ends.
//! 5. Drive on from the failing pose with the chosen P (the daemon keeps a verified P too):
//!    back to 1, until the goal is reached or [`MAX_FAILURES`] failures were swept.
//!
//! An entry with the caption, P and source of one already in the store is not written again,
//! so memorizing the same course twice adds nothing.

pub mod grid;

use crate::config::Config;
use crate::course::{Course, truncate};
use crate::param_memory::{ParamMemory, Record, footprint_width, now_unix_s, params_text};
use crate::state::Goal;
use grid::{Choice, Grid, Trial};
use nalgebra::Vector2;
use serp_core::ase::episode::{self, Attempt};
use serp_core::ase::{Failure, FailureDetector, FailureKind, FailureThresholds, Tunables};
use serp_core::kinematics::Pose;
use serp_core::params::PlannerParams;
use serp_core::sensitivity::LossWeights;
use serp_memory::Outcome;
use std::fmt;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Length of a candidate's leg [m]: the range a scene caption covers
/// (`SceneDescriber::range`).
pub const LEG: f64 = 4.0;
/// A leg not driven within this many times its cruise time is a failure (the goal timeout).
pub const LEG_TIME_FACTOR: f64 = 3.0;
/// The drive gives up after sweeping this many failures.
pub const MAX_FAILURES: usize = 10;
/// The source of memorized entries.
pub const SOURCE: &str = "memorize";
/// Ticks of history a failure's context keeps.
const HISTORY_TICKS: usize = 50;

/// What one failure of the drive led to.
#[derive(Clone, Debug, PartialEq)]
pub struct FailureReport {
    /// 1 for the drive's first failure.
    pub number: usize,
    /// Which test fired.
    pub kind: FailureKind,
    /// Where (the failing tick's pose) [m, m, rad].
    pub pose: Pose,
    /// The scene's caption there.
    pub caption: String,
    /// The P that failed, the grid's centre.
    pub in_force: Tunables,
    /// Candidates driven.
    pub runs: usize,
    /// Candidates verified.
    pub verified: usize,
    /// Candidates that could not be driven, and the first one's reason.
    pub errors: (usize, Option<String>),
    /// The chosen candidate; `None`: none verified.
    pub chosen: Option<Choice>,
    /// Whether its entry was written (false: the store had it already).
    pub written: bool,
    /// Wall time of the sweep [s].
    pub wall_s: f64,
}

/// How the drive ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum End {
    /// At the goal.
    Reached,
    /// At a failure no candidate got past.
    NothingVerified,
    /// After [`MAX_FAILURES`] sweeps.
    Limit,
}

/// What a memorize run did.
#[derive(Clone, Debug, PartialEq)]
pub struct Memorized {
    /// Every failure, in drive order.
    pub failures: Vec<FailureReport>,
    /// How the drive ended.
    pub end: End,
    /// Closed-loop drives: the route's and the candidates'.
    pub runs: usize,
    /// Wall time [s].
    pub wall_s: f64,
}

impl Memorized {
    /// Entries written.
    pub fn written(&self) -> usize {
        self.failures.iter().filter(|f| f.written).count()
    }
}

/// A candidate's drive: from a failing pose at rest along the global path to the local goal.
pub struct Leg {
    start: Pose,
    path: Vec<Vector2<f64>>,
    /// The P in force, with the leg's goal timeout.
    params: PlannerParams,
}

impl Leg {
    /// The leg on `course` from `start` towards `goal` (see the module doc), with the other
    /// parameters of `params`.
    pub fn new(
        course: &mut Course,
        start: Pose,
        goal: Goal,
        params: &PlannerParams,
    ) -> Result<Leg, String> {
        let route = course.route(xy(start), Vector2::new(goal.x, goal.y))?;
        let path = truncate(&route, LEG);
        let mut params = *params;
        let limit = LEG_TIME_FACTOR * course.cruise_time(&path);
        params.ase.goal_time = params.ase.goal_time.min(limit);
        Ok(Leg {
            start,
            path,
            params,
        })
    }

    /// Drives the leg with `p`.
    pub fn run(&self, course: &Course, p: Tunables) -> Result<Attempt, String> {
        let params = p.apply(&self.params).map_err(|e| e.to_string())?;
        drive(course, self.start, &self.path, params)
    }
}

/// Memorizes `course` from its start to `goal` for `config`'s robot, with `points` grid values
/// per axis, into `memory`; `progress` gets every failure's report as it is done. Errors:
/// no global path, a drive that cannot run, the store.
pub fn memorize(
    config: &Config,
    course: &mut Course,
    goal: Goal,
    points: usize,
    memory: &ParamMemory,
    progress: &mut dyn FnMut(&FailureReport),
) -> Result<Memorized, String> {
    let began = Instant::now();
    let (mut params, mut from) = (config.mpc, course.start);
    let mut done = Memorized {
        failures: Vec::new(),
        end: End::Limit,
        runs: 0,
        wall_s: 0.0,
    };
    while done.failures.len() < MAX_FAILURES {
        let route = course.route(xy(from), Vector2::new(goal.x, goal.y))?;
        done.runs += 1;
        let Some(failure) = drive(course, from, &route, params)?.failure else {
            done.end = End::Reached;
            break;
        };
        let sweep = Sweep {
            course: &mut *course,
            memory,
            goal,
            points,
        };
        let report = sweep.run(&failure, &params, done.failures.len() + 1)?;
        progress(&report);
        done.runs += report.runs;
        let chosen = report.chosen;
        done.failures.push(report);
        let Some(choice) = chosen else {
            done.end = End::NothingVerified;
            break;
        };
        params = choice.params.apply(&params).map_err(|e| e.to_string())?;
        from = failure.context.tick.pose;
    }
    done.wall_s = began.elapsed().as_secs_f64();
    Ok(done)
}

/// One failure's sweep.
struct Sweep<'a> {
    course: &'a mut Course,
    memory: &'a ParamMemory,
    goal: Goal,
    points: usize,
}

impl Sweep<'_> {
    /// Captions the scene of `failure` under `params`, sweeps, remembers the outcome.
    fn run(
        self,
        failure: &Failure,
        params: &PlannerParams,
        number: usize,
    ) -> Result<FailureReport, String> {
        let began = Instant::now();
        let tick = failure.context.tick;
        let width = footprint_width(&self.course.robot().footprint);
        let world = self.course.scan(tick.pose);
        let scene = self.memory.scene(tick.pose, &world, width, tick.speed)?;
        let in_force = Tunables::of(params);
        let grid = Grid::around(in_force, self.points);
        let leg = Leg::new(self.course, tick.pose, self.goal, params)?;
        let course: &Course = self.course;
        let results = parallel(&grid.candidates(), |p| leg.run(course, *p));
        let trials: Vec<Trial> = results.iter().map(trial).collect();
        let chosen = grid.choose(&trials);
        let written = self.memory.add(&scene, record(chosen.as_ref(), in_force))?;
        let mut errors = results.iter().filter_map(|r| r.as_ref().err());
        Ok(FailureReport {
            number,
            kind: failure.kind,
            pose: tick.pose,
            caption: scene.caption,
            in_force,
            runs: trials.len(),
            verified: trials.iter().filter(|t| t.verified).count(),
            errors: (errors.clone().count(), errors.next().cloned()),
            chosen,
            written,
            wall_s: began.elapsed().as_secs_f64(),
        })
    }
}

/// What is remembered of a sweep: the chosen P as verified, else the P in force as failed.
fn record(chosen: Option<&Choice>, in_force: Tunables) -> Record {
    let (params, outcome) = match chosen {
        Some(c) => (c.params, Outcome::Verified { epochs: 0 }),
        None => (in_force, Outcome::Failed { epochs: 0 }),
    };
    Record {
        params,
        weights: LossWeights::default(),
        outcome,
        source: SOURCE.into(),
        time_unix_s: now_unix_s(),
    }
}

/// How a candidate's drive counts for the choice; one that could not be driven failed.
fn trial(result: &Result<Attempt, String>) -> Trial {
    match result {
        Ok(a) => Trial {
            verified: a.verified(),
            time: a.motion.time,
            clearance: a.summary.min_clearance,
        },
        Err(_) => Trial {
            verified: false,
            time: 0.0,
            clearance: 0.0,
        },
    }
}

/// A drive on `course` from `start` (at rest) along `path` with `params`, watched by a
/// failure detector with `params.ase`'s thresholds; it stops at the first failure.
fn drive(
    course: &Course,
    start: Pose,
    path: &[Vector2<f64>],
    params: PlannerParams,
) -> Result<Attempt, String> {
    let thresholds = FailureThresholds::from(&params.ase);
    let mut detector = FailureDetector::new(thresholds, HISTORY_TICKS)
        .map_err(|e| format!("failure thresholds: {e}"))?;
    let scenario = course.drive(start, path, params);
    episode::attempt(&scenario, &mut detector).map_err(|e| e.to_string())
}

/// `f` of every item on `available_parallelism()` scoped threads, in item order.
fn parallel<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let next = AtomicUsize::new(0);
    let work = || {
        let mut done = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(item) = items.get(i) else {
                return done;
            };
            done.push((i, f(item)));
        }
    };
    let mut results: Vec<(usize, R)> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads.min(items.len()))
            .map(|_| s.spawn(work))
            .collect();
        workers
            .into_iter()
            .flat_map(|w| {
                w.join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
            })
            .collect()
    });
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}

fn xy(pose: Pose) -> Vector2<f64> {
    Vector2::new(pose.x, pose.y)
}

impl fmt::Display for FailureReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = self.pose;
        write!(
            f,
            "failure {}: {} at ({:.2}, {:.2}) m with {}; {} runs, {} verified in {:.1} s",
            self.number,
            self.kind.name(),
            p.x,
            p.y,
            params_text(&self.in_force),
            self.runs,
            self.verified,
            self.wall_s
        )?;
        if let (n @ 1.., Some(first)) = &self.errors {
            write!(f, " ({n} could not be driven: {first})")?;
        }
        let kept = if self.written {
            "remembered"
        } else {
            "already remembered"
        };
        match &self.chosen {
            Some(c) => write!(
                f,
                " → {} ({}/{} neighbours verified, {:.1} s to the local goal), {kept}",
                params_text(&c.params),
                c.neighbours_verified,
                c.neighbours,
                c.time
            )?,
            None => write!(f, " → none verified; the P in force {kept} as failed")?,
        }
        write!(f, "\n  scene: {}", self.caption)
    }
}

impl fmt::Display for Memorized {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let end = match self.end {
            End::Reached => "goal reached",
            End::NothingVerified => "stopped where no candidate got through",
            End::Limit => "stopped at the failure limit",
        };
        let written = self.written();
        write!(
            f,
            "memorize: {end}; failures {}, entries written {written}, already remembered {}, \
             runs {} in {:.1} s",
            self.failures.len(),
            self.failures.len() - written,
            self.runs,
            self.wall_s
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::SIM_CONFIG;
    use serp_memory::{RecallConfig, Store};
    use serp_sim::scenario::Scenario;

    /// The demo corridor's first 9 m: 2.4 m wide, its box at x = 6 m.
    const SHORT_CORRIDOR: &str = r#"
        name = "short corridor"
        [robot]
        profile = "hunter2"
        start = [1.0, 0.0, 0.0]
        [lidar]
        rays = 360
        fov = 6.2832
        range_max = 10.0
        noise = 0.01
        rate = 10.0
        mount_x = 0.3
        seed = 7
        [[wall]]
        from = [0.0, -1.2]
        to = [9.0, -1.2]
        [[wall]]
        from = [0.0, 1.2]
        to = [9.0, 1.2]
        [[wall]]
        from = [0.0, -1.2]
        to = [0.0, 1.2]
        [[wall]]
        from = [9.0, -1.2]
        to = [9.0, 1.2]
        [[box]]
        centre = [6.0, 0.6]
        size = [0.6, 0.8]
        yaw = 0.3
    "#;

    const GOAL: Goal = Goal {
        x: 8.3,
        y: 0.0,
        yaw: None,
    };

    /// A fresh store and the short corridor for `config/sim.toml` with `mpc` in its `[mpc]`
    /// table and a 2.5 s stall window.
    struct Fixture {
        _dir: tempfile::TempDir,
        path: std::path::PathBuf,
        config: Config,
        course: Course,
        memory: ParamMemory,
    }

    impl Fixture {
        fn new(mpc: &str) -> Fixture {
            let text = format!("{SIM_CONFIG}\n[mpc]\n{mpc}\n[mpc.ase]\nstall_time = 2.5\n");
            let config = Config::parse(&text, "test config").unwrap();
            let scenario = Scenario::from_toml(SHORT_CORRIDOR, "short.toml").unwrap();
            let course = Course::new(&scenario, "short.toml", &config, GOAL).unwrap();
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("params.mem");
            let memory = ParamMemory::open(&path, &config.robot_id).unwrap();
            Fixture {
                _dir: dir,
                path,
                config,
                course,
                memory,
            }
        }

        /// Memorizes with `points` values per axis; prints the progress.
        fn run(&mut self, points: usize) -> Memorized {
            let mut lines = Vec::new();
            let (config, memory) = (&self.config, &self.memory);
            let done = memorize(config, &mut self.course, GOAL, points, memory, &mut |r| {
                lines.push(r.to_string())
            })
            .unwrap();
            assert_eq!(lines.len(), done.failures.len());
            println!("{}\n{done}", lines.join("\n"));
            done
        }

        /// The store's entries, once the memory is closed.
        fn entries(self) -> Vec<serp_memory::Entry> {
            drop(self.memory);
            Store::open(&self.path).unwrap().entries().to_vec()
        }
    }

    #[test]
    fn neupan_weights_stalling_before_the_box_are_memorized_and_recalled_there() {
        let mut fx = Fixture::new("eta = 10.0\nd_max = 1.0");
        let done = fx.run(3);
        assert_eq!(done.end, End::Reached, "{done}");
        let first = &done.failures[0];
        assert_eq!(first.kind, FailureKind::Stationary);
        assert!(
            first.pose.x < 5.5,
            "stalled before the box at x = 6: {first}"
        );
        let chosen = first.chosen.expect("a candidate verified");
        assert!(first.written && chosen.params.eta < 10.0, "{first}");
        assert_eq!(
            done.runs,
            done.failures.len() * 27 + done.failures.len() + 1
        );

        // The remembered P gets through from that failure when driven again.
        let (course, p0) = (&mut fx.course, fx.config.mpc);
        let leg = Leg::new(course, first.pose, GOAL, &p0).unwrap();
        assert!(leg.run(course, chosen.params).unwrap().verified());

        // The daemon's path: the same failure again, its scene captioned, the memory asked.
        let route = course.route(xy(course.start), Vector2::new(GOAL.x, GOAL.y));
        let again = drive(course, course.start, &route.unwrap(), p0).unwrap();
        let tick = again.failure.unwrap().context.tick;
        let width = footprint_width(&course.robot().footprint);
        let scene = fx
            .memory
            .scene(tick.pose, &course.scan(tick.pose), width, tick.speed);
        let recalled = fx.memory.recall(&scene.unwrap()).expect("recalled");
        assert_eq!(recalled.params, chosen.params);
        assert!(recalled.similarity >= RecallConfig::default().min_similarity);

        // Memorizing the same course again adds nothing.
        let twice = fx.run(3);
        assert_eq!(twice.written(), 0, "{twice}");
        assert_eq!(twice.failures.len(), done.failures.len());
        let entries = fx.entries();
        assert_eq!(entries.len(), done.written());
        let entry = &entries[0];
        assert_eq!(entry.source, SOURCE);
        assert_eq!(entry.outcome, Outcome::Verified { epochs: 0 });
        assert_eq!((entry.pose, &entry.caption), (first.pose, &first.caption));
    }

    #[test]
    fn a_failure_no_candidate_gets_past_is_remembered_as_failed_and_ends_the_drive() {
        // A clearance floor of 0.9 m: no weight gets the Hunter past the box.
        let mut fx = Fixture::new("d_min = 0.9\nd_max = 1.0");
        let done = fx.run(2);
        assert_eq!(done.end, End::NothingVerified, "{done}");
        let last = done.failures.last().unwrap();
        assert_eq!((last.verified, last.chosen), (0, None));
        let p0 = Tunables::of(&fx.config.mpc);
        let entry = fx.entries().pop().unwrap();
        assert_eq!(entry.outcome, Outcome::Failed { epochs: 0 });
        assert_eq!(entry.params, p0);
    }
}
