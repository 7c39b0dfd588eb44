//! A simulated 2-D scanning lidar: evenly spaced rays cast into the [`World`], with seeded
//! Gaussian range noise.
//!
//! All rays of one scan are cast from a single pose (no motion skew during the sweep). Ray
//! `i` points at `angle_min + i · angle_increment` [rad] from the robot's heading
//! (CCW positive): the rays span `[−fov/2, +fov/2]` with both ends included, except for a
//! full circle, which starts at −π and leaves out the duplicate ray at +π. A range is the
//! true distance to the first solid segment or solid object plus `N(0, noise²)`, clamped at
//! 0; a ray that hits nothing within `range_max` reads `+∞` (the ROS convention). Readings
//! outside `[range_min, range_max]` are kept in the scan and dropped by [`Lidar::points`].
//!
//! The noise comes from [`Rng`] (SplitMix64 + Box–Muller), so a given seed, world and
//! sequence of poses always produce the same scans. Scans and point lists live in buffers
//! the caller keeps; nothing allocates per scan once they have grown to size.

use core::f64::consts::{PI, TAU};
use core::fmt;

use nalgebra::Vector2;
use serde::Deserialize;
use serp_core::kinematics::Pose;

use crate::world::World;

/// A field of view within this much of 2π [rad] is a full circle (so `6.2832` means 2π).
pub const FULL_CIRCLE_TOL: f64 = 1e-3;

/// Most rays a lidar may have (bounds the buffers a typo could ask for).
pub const MAX_RAYS: usize = 100_000;

/// Lidar parameters. Every field has a default, so a scenario may give any subset.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LidarConfig {
    /// Number of rays per scan, 1 ..= [`MAX_RAYS`].
    pub rays: usize,
    /// Field of view [rad], centred on the heading, in (0, 2π] (see [`FULL_CIRCLE_TOL`]).
    pub fov: f64,
    /// Nearest usable range [m], ≥ 0.
    pub range_min: f64,
    /// Farthest range [m], > `range_min`.
    pub range_max: f64,
    /// Standard deviation σ of the Gaussian range noise [m], ≥ 0.
    pub noise: f64,
    /// Scan rate [Hz], > 0.
    pub rate: f64,
    /// Mounting offset along the robot's x axis (forward) from its reference point [m].
    pub mount_x: f64,
    /// Seed of the noise generator.
    pub seed: u64,
}

impl Default for LidarConfig {
    /// 360 rays over a full circle, 0.05–10 m, no noise, 10 Hz, mounted at the reference point.
    fn default() -> Self {
        LidarConfig {
            rays: 360,
            fov: TAU,
            range_min: 0.05,
            range_max: 10.0,
            noise: 0.0,
            rate: 10.0,
            mount_x: 0.0,
            seed: 1,
        }
    }
}

/// A lidar parameter out of its range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LidarError {
    /// Which field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub expected: &'static str,
}

impl fmt::Display for LidarError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (field, value, expected) = (self.field, self.value, self.expected);
        write!(
            f,
            "lidar {field} = {value} is invalid: it must be {expected}"
        )
    }
}

impl std::error::Error for LidarError {}

impl LidarConfig {
    /// Checks every field against the range its doc gives.
    pub fn validate(&self) -> Result<(), LidarError> {
        let err = |field, value, expected| {
            Err(LidarError {
                field,
                value,
                expected,
            })
        };
        if !(1..=MAX_RAYS).contains(&self.rays) {
            return err("rays", self.rays as f64, "between 1 and 100000");
        }
        if !(self.fov > 0.0 && self.fov <= TAU + FULL_CIRCLE_TOL) {
            return err("fov", self.fov, "in (0, 2π]");
        }
        if !(self.range_min >= 0.0 && self.range_min.is_finite()) {
            return err("range_min", self.range_min, "finite and ≥ 0");
        }
        if !(self.range_max > self.range_min && self.range_max.is_finite()) {
            return err("range_max", self.range_max, "finite and > range_min");
        }
        if !(self.noise >= 0.0 && self.noise.is_finite()) {
            return err("noise", self.noise, "finite and ≥ 0");
        }
        if !(self.rate > 0.0 && self.rate.is_finite()) {
            return err("rate", self.rate, "finite and > 0");
        }
        if !self.mount_x.is_finite() {
            return err("mount_x", self.mount_x, "finite");
        }
        Ok(())
    }

    /// Whether the field of view is a full circle (within [`FULL_CIRCLE_TOL`] of 2π).
    pub fn is_full_circle(&self) -> bool {
        self.fov >= TAU - FULL_CIRCLE_TOL
    }

    /// Angle of ray 0 from the heading [rad].
    pub fn angle_min(&self) -> f64 {
        if self.is_full_circle() {
            -PI
        } else if self.rays > 1 {
            -0.5 * self.fov
        } else {
            0.0
        }
    }

    /// Angle between neighbouring rays [rad] (0 for a single ray).
    pub fn angle_increment(&self) -> f64 {
        if self.is_full_circle() {
            TAU / self.rays as f64
        } else if self.rays > 1 {
            self.fov / (self.rays - 1) as f64
        } else {
            0.0
        }
    }

    /// Time between scans [s].
    pub fn period(&self) -> f64 {
        1.0 / self.rate
    }
}

/// One scan: ray `i` points at `angle_min + i · angle_increment` [rad] from the heading and
/// read `ranges[i]` [m] (`+∞`: no return).
#[derive(Clone, Debug, PartialEq)]
pub struct Scan {
    /// Angle of ray 0 [rad].
    pub angle_min: f64,
    /// Angle between neighbouring rays [rad].
    pub angle_increment: f64,
    /// Measured ranges [m], one per ray.
    pub ranges: Vec<f64>,
}

/// A simulated lidar (see the module doc).
#[derive(Clone, Debug)]
pub struct Lidar {
    config: LidarConfig,
    /// Direction (cos, sin) of each ray in the robot frame.
    directions: Vec<Vector2<f64>>,
    rng: Rng,
}

impl Lidar {
    /// A lidar with `config` (validated), its noise generator seeded from `config.seed`.
    pub fn new(config: LidarConfig) -> Result<Self, LidarError> {
        config.validate()?;
        let (a0, da) = (config.angle_min(), config.angle_increment());
        let directions = (0..config.rays)
            .map(|i| {
                let a = a0 + i as f64 * da;
                Vector2::new(a.cos(), a.sin())
            })
            .collect();
        Ok(Lidar {
            config,
            directions,
            rng: Rng::new(config.seed),
        })
    }

    /// The parameters.
    pub fn config(&self) -> &LidarConfig {
        &self.config
    }

    /// An empty scan buffer sized for this lidar (allocate it once, reuse it every scan).
    pub fn new_scan(&self) -> Scan {
        Scan {
            angle_min: self.config.angle_min(),
            angle_increment: self.config.angle_increment(),
            ranges: vec![f64::INFINITY; self.config.rays],
        }
    }

    /// Scans `world` with the robot at `pose`, writing into `out` (resized if it was not
    /// made by [`Lidar::new_scan`]). Advances the noise generator when `noise > 0`.
    pub fn scan(&mut self, world: &World, pose: Pose, out: &mut Scan) {
        let c = &self.config;
        out.angle_min = c.angle_min();
        out.angle_increment = c.angle_increment();
        out.ranges.resize(c.rays, f64::INFINITY);
        let (sin, cos) = pose.theta.sin_cos();
        let origin = Vector2::new(pose.x + c.mount_x * cos, pose.y + c.mount_x * sin);
        for (range, d) in out.ranges.iter_mut().zip(&self.directions) {
            let dir = Vector2::new(d.x * cos - d.y * sin, d.x * sin + d.y * cos);
            *range = match world.ray_cast(origin, dir, c.range_max) {
                Some(t) if c.noise > 0.0 => (t + c.noise * self.rng.gaussian()).max(0.0),
                Some(t) => t,
                None => f64::INFINITY,
            };
        }
    }

    /// Clears `out` and fills it with the end point of every ray whose range lies in
    /// `[range_min, range_max]`, in the ROBOT frame (x forward, y left, origin at the
    /// reference point, so the mounting offset is added) [m], in ray order.
    pub fn points(&self, scan: &Scan, out: &mut Vec<Vector2<f64>>) {
        let c = &self.config;
        out.clear();
        for (i, &r) in scan.ranges.iter().enumerate() {
            if (c.range_min..=c.range_max).contains(&r) {
                let a = scan.angle_min + i as f64 * scan.angle_increment;
                out.push(Vector2::new(c.mount_x + r * a.cos(), r * a.sin()));
            }
        }
    }
}

/// A tiny deterministic pseudo-random generator: SplitMix64 (Steele, Lea & Flood 2014) for
/// the bits, Box–Muller for Gaussians. Not cryptographic; same seed, same sequence.
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    /// Second Box–Muller value, returned by the next [`Rng::gaussian`].
    spare: Option<f64>,
}

impl Rng {
    /// A generator seeded with `seed` (any value, 0 included).
    pub fn new(seed: u64) -> Self {
        Rng {
            state: seed,
            spare: None,
        }
    }

    /// The next 64 uniformly distributed bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1] with 53 bits of precision (never 0, so its logarithm is finite).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal sample N(0, 1).
    pub fn gaussian(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let radius = (-2.0 * self.uniform().ln()).sqrt();
        let (sin, cos) = (TAU * self.uniform()).sin_cos();
        self.spare = Some(radius * sin);
        radius * cos
    }
}
