//! The simulated lidar: ranges against closed forms, noise statistics, determinism, the
//! robot-frame points and the configuration checks.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Rotation2, Vector2};
use serp_core::kinematics::Pose;
use serp_sim::lidar::{Lidar, LidarConfig, Rng};
use serp_sim::world::{Segment, World};

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

/// Walls on the square |x| = 5, |y| = 5.
fn square_room() -> World {
    let mut world = World::new();
    let c = [v(-5.0, -5.0), v(5.0, -5.0), v(5.0, 5.0), v(-5.0, 5.0)];
    for i in 0..4 {
        world.add_wall(Segment::new(c[i], c[(i + 1) % 4])).unwrap();
    }
    world
}

/// Closed-form distance from `p` (inside the square room) along world angle `a` to its walls.
fn room_distance(p: Vector2<f64>, a: f64) -> f64 {
    // Distance to the wall x (or y) = ±5 ahead; infinite along it.
    let to_wall = |p: f64, d: f64| (d.signum() * 5.0 - p) / d;
    let (tx, ty) = (to_wall(p.x, a.cos()), to_wall(p.y, a.sin()));
    [tx, ty]
        .into_iter()
        .filter(|t| *t >= 0.0)
        .fold(f64::INFINITY, f64::min)
}

fn config(noise: f64) -> LidarConfig {
    LidarConfig {
        noise,
        range_max: 20.0,
        ..LidarConfig::default()
    }
}

#[test]
fn ranges_match_the_closed_form_in_a_square_room() {
    let world = square_room();
    let cfg = LidarConfig {
        mount_x: 0.4,
        ..config(0.0)
    };
    let mut lidar = Lidar::new(cfg).unwrap();
    let mut scan = lidar.new_scan();
    let pose = Pose::new(1.0, -2.0, 0.6);
    lidar.scan(&world, pose, &mut scan);
    let sensor = v(1.0, -2.0) + Rotation2::new(0.6) * v(0.4, 0.0);
    assert_eq!(scan.ranges.len(), 360);
    for (i, &r) in scan.ranges.iter().enumerate() {
        let a = pose.theta - PI + i as f64 * TAU / 360.0;
        let want = room_distance(sensor, a);
        assert!((r - want).abs() < 1e-9, "ray {i}: {r} vs {want}");
    }
}

#[test]
fn rays_beyond_range_read_infinity() {
    let world = square_room();
    let mut lidar = Lidar::new(LidarConfig {
        range_max: 5.5,
        ..config(0.0)
    })
    .unwrap();
    let mut scan = lidar.new_scan();
    lidar.scan(&world, Pose::default(), &mut scan);
    // Axis rays meet the walls at 5 m, diagonal ones at 7.07 m.
    assert!((scan.ranges[180] - 5.0).abs() < 1e-12);
    assert_eq!(scan.ranges[180 + 45], f64::INFINITY);
    let mut points = Vec::new();
    lidar.points(&scan, &mut points);
    let finite = scan.ranges.iter().filter(|r| r.is_finite()).count();
    assert_eq!(points.len(), finite);
    assert!(finite > 0 && finite < 360);
}

#[test]
fn noise_has_zero_mean_and_the_configured_sigma() {
    let world = square_room();
    let sigma = 0.02;
    let mut lidar = Lidar::new(config(sigma)).unwrap();
    let mut scan = lidar.new_scan();
    let (mut n, mut sum, mut sum2) = (0.0, 0.0, 0.0);
    for k in 0..60 {
        let pose = Pose::new(0.05 * k as f64 - 1.5, 0.5, 0.1 * k as f64);
        lidar.scan(&world, pose, &mut scan);
        for (i, &r) in scan.ranges.iter().enumerate() {
            let a = pose.theta - PI + i as f64 * TAU / 360.0;
            let e = r - room_distance(v(pose.x, pose.y), a);
            n += 1.0;
            sum += e;
            sum2 += e * e;
        }
    }
    let mean = sum / n;
    let std = (sum2 / n - mean * mean).sqrt();
    // 21 600 samples: the mean's standard error is σ/147, the std's about 0.5 %.
    assert!(mean.abs() < 4.0 * sigma / n.sqrt(), "mean {mean}");
    assert!((std / sigma - 1.0).abs() < 0.03, "std {std}");
}

#[test]
fn gaussian_generator_has_normal_moments() {
    let mut rng = Rng::new(99);
    let n = 200_000;
    let samples: Vec<f64> = (0..n).map(|_| rng.gaussian()).collect();
    let mean = samples.iter().sum::<f64>() / n as f64;
    let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
    let kurtosis = samples.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n as f64 / (var * var);
    let within_one = samples.iter().filter(|x| x.abs() < 1.0).count() as f64 / n as f64;
    assert!(mean.abs() < 0.01, "mean {mean}");
    assert!((var - 1.0).abs() < 0.01, "variance {var}");
    assert!((kurtosis - 3.0).abs() < 0.05, "kurtosis {kurtosis}");
    assert!(
        (within_one - 0.682_689).abs() < 0.005,
        "P(|z| < 1) = {within_one}"
    );
    let mut u = Rng::new(0);
    assert!(
        (0..10_000)
            .map(|_| u.uniform())
            .all(|x| x > 0.0 && x <= 1.0)
    );
}

#[test]
fn the_same_seed_gives_the_same_scans() {
    let world = square_room();
    let run = |seed: u64| {
        let mut lidar = Lidar::new(LidarConfig {
            seed,
            ..config(0.05)
        })
        .unwrap();
        let mut scan = lidar.new_scan();
        let mut all = Vec::new();
        for k in 0..3 {
            lidar.scan(&world, Pose::new(0.0, 0.0, k as f64), &mut scan);
            all.extend_from_slice(&scan.ranges);
        }
        all
    };
    assert_eq!(run(5), run(5));
    assert_ne!(run(5), run(6));
    // Successive scans from one pose differ (the generator advances).
    let all = run(5);
    let mut lidar = Lidar::new(LidarConfig {
        seed: 5,
        ..config(0.05)
    })
    .unwrap();
    let mut scan = lidar.new_scan();
    lidar.scan(&world, Pose::default(), &mut scan);
    let first = scan.ranges.clone();
    lidar.scan(&world, Pose::default(), &mut scan);
    assert_ne!(first, scan.ranges);
    assert_eq!(first, all[..360]);
}

#[test]
fn points_are_in_the_robot_frame() {
    let mut world = World::new();
    world
        .add_wall(Segment::new(v(-10.0, 4.0), v(10.0, 4.0)))
        .unwrap();
    let cfg = LidarConfig {
        rays: 181,
        fov: PI,
        mount_x: 0.3,
        range_min: 0.1,
        ..config(0.0)
    };
    let mut lidar = Lidar::new(cfg).unwrap();
    let mut scan = lidar.new_scan();
    // Facing +y, 3 m from the wall; the lidar is 0.3 m ahead of the reference point.
    let pose = Pose::new(2.0, 1.0, FRAC_PI_2);
    lidar.scan(&world, pose, &mut scan);
    let mut points = Vec::with_capacity(181);
    lidar.points(&scan, &mut points);
    assert!((scan.ranges[90] - 2.7).abs() < 1e-12, "straight ahead");
    assert!(
        points.iter().any(|p| (p - v(3.0, 0.0)).norm() < 1e-9),
        "dead-ahead point"
    );
    let to_world = |p: &Vector2<f64>| v(pose.x, pose.y) + Rotation2::new(pose.theta) * p;
    assert!(points.len() > 100);
    for p in &points {
        let w = to_world(p);
        assert!(
            (w.y - 4.0).abs() < 1e-9,
            "{p:?} maps to {w:?}, off the wall"
        );
        assert!(p.x >= 0.3 - 1e-9, "the wall is ahead: {p:?}");
    }
    // Ranges below range_min are dropped.
    lidar.scan(&world, Pose::new(2.0, 3.65, FRAC_PI_2), &mut scan);
    lidar.points(&scan, &mut points);
    assert!(scan.ranges[90] < 0.1);
    let short = scan.ranges.iter().filter(|r| **r < 0.1).count();
    assert_eq!(
        points.len(),
        scan.ranges.iter().filter(|r| r.is_finite()).count() - short
    );
}

#[test]
#[expect(
    clippy::approx_constant,
    reason = "6.2832 is what a scenario file says for 2π"
)]
fn ray_angles_span_the_field_of_view() {
    let half = LidarConfig {
        rays: 181,
        fov: PI,
        ..LidarConfig::default()
    };
    assert_eq!(half.angle_min(), -FRAC_PI_2);
    assert!((half.angle_min() + 180.0 * half.angle_increment() - FRAC_PI_2).abs() < 1e-12);
    let full = LidarConfig {
        rays: 360,
        fov: 6.2832,
        ..LidarConfig::default()
    };
    assert!(full.is_full_circle());
    assert_eq!(full.angle_min(), -PI);
    assert!((full.angle_increment() - TAU / 360.0).abs() < 1e-15);
    let one = LidarConfig {
        rays: 1,
        fov: 0.5,
        ..LidarConfig::default()
    };
    assert_eq!((one.angle_min(), one.angle_increment()), (0.0, 0.0));
    assert_eq!(LidarConfig::default().period(), 0.1);
}

#[test]
fn bad_configurations_are_refused() {
    let bad = |f: fn(&mut LidarConfig)| {
        let mut c = LidarConfig::default();
        f(&mut c);
        Lidar::new(c).unwrap_err().field
    };
    assert_eq!(bad(|c| c.rays = 0), "rays");
    assert_eq!(bad(|c| c.fov = 7.0), "fov");
    assert_eq!(bad(|c| c.fov = 0.0), "fov");
    assert_eq!(bad(|c| c.range_min = -1.0), "range_min");
    assert_eq!(bad(|c| c.range_max = 0.01), "range_max");
    assert_eq!(bad(|c| c.noise = f64::NAN), "noise");
    assert_eq!(bad(|c| c.rate = 0.0), "rate");
    assert_eq!(bad(|c| c.mount_x = f64::INFINITY), "mount_x");
    let e = Lidar::new(LidarConfig {
        rays: 0,
        ..LidarConfig::default()
    })
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "lidar rays = 0 is invalid: it must be between 1 and 100000"
    );
}
