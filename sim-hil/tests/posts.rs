//! Round posts: the lidar sees them, clearance and footprint collisions count them exactly —
//! checked against closed forms and brute-force sampling in random post fields.

use nalgebra::Vector2;
use serp_core::footprint::Footprint;
use serp_core::kinematics::Pose;
use serp_sim::lidar::{Lidar, LidarConfig, Rng};
use serp_sim::world::{Post, World, WorldError};

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

fn post(x: f64, y: f64, radius: f64) -> Post {
    Post {
        centre: v(x, y),
        radius,
    }
}

/// A field of `n` posts of radius 0.075 m in [−2, 2]².
fn field(rng: &mut Rng, n: usize) -> World {
    let mut world = World::new();
    for _ in 0..n {
        let (x, y) = (4.0 * rng.uniform() - 2.0, 4.0 * rng.uniform() - 2.0);
        world.add_post(post(x, y, 0.075)).unwrap();
    }
    world
}

#[test]
fn a_ray_hits_a_post_at_the_closed_form_distance() {
    let mut world = World::new();
    world.add_post(post(5.0, 0.0, 0.5)).unwrap();
    for k in -9..=9 {
        let a = f64::from(k) * 0.01;
        let want = 5.0 * a.cos() - (0.25 - 25.0 * a.sin().powi(2)).sqrt();
        let got = world
            .ray_cast(v(0.0, 0.0), v(a.cos(), a.sin()), 20.0)
            .unwrap();
        assert!((got - want).abs() < 1e-12, "a = {a}: {got} vs {want}");
    }
    assert_eq!(world.ray_cast(v(0.0, 0.0), v(1.0, 0.2), 20.0), None);
    assert_eq!(world.ray_cast(v(5.0, 0.1), v(0.0, 1.0), 20.0), Some(0.0));
    assert_eq!(world.posts().len(), 1);
}

#[test]
fn clearance_is_the_brute_force_distance_to_the_sampled_post_outlines() {
    let mut rng = Rng::new(11);
    let world = field(&mut rng, 40);
    let samples = 2000;
    for _ in 0..300 {
        let p = v(5.0 * rng.uniform() - 2.5, 5.0 * rng.uniform() - 2.5);
        let inside = world
            .posts()
            .iter()
            .any(|q| (p - q.centre).norm() <= q.radius);
        let outline = world
            .posts()
            .iter()
            .flat_map(|q| {
                (0..samples).map(move |k| {
                    let a = std::f64::consts::TAU * f64::from(k) / f64::from(samples);
                    q.centre + v(a.cos(), a.sin()) * q.radius
                })
            })
            .map(|s| (s - p).norm())
            .fold(f64::INFINITY, f64::min);
        let want = if inside { 0.0 } else { outline };
        // The sampled outline is at most r·(1 − cos(π/samples)) ≈ 1e-7 m farther.
        assert!((world.clearance(p) - want).abs() < 1e-6, "{p:?}");
    }
}

/// The Jackal's footprint: length and width [m], centred on the reference point.
const LENGTH: f64 = 0.508;
const WIDTH: f64 = 0.43;

/// Least distance from `c` to the footprint at `pose`, brute force: the footprint's area
/// sampled on a grid of `step` [m] (so at most `step` above the exact distance).
fn sampled_distance(pose: Pose, c: Vector2<f64>, step: f64) -> f64 {
    let (sin, cos) = pose.theta.sin_cos();
    let (length, width) = (LENGTH, WIDTH);
    let (nx, ny) = ((length / step) as i32, (width / step) as i32);
    let mut best = f64::INFINITY;
    for i in 0..=nx {
        for j in 0..=ny {
            let local = v(
                f64::from(i) * length / f64::from(nx) - 0.5 * length,
                f64::from(j) * width / f64::from(ny) - 0.5 * width,
            );
            let world =
                v(pose.x, pose.y) + v(cos * local.x - sin * local.y, sin * local.x + cos * local.y);
            best = best.min((world - c).norm());
        }
    }
    best
}

#[test]
fn footprint_collisions_agree_with_brute_force_sampling_in_post_fields() {
    let fp = Footprint::rectangle(LENGTH, WIDTH, 0.5 * LENGTH).unwrap();
    let step = 0.004;
    let mut rng = Rng::new(5);
    let (mut colliding, mut free) = (0, 0);
    for _ in 0..20 {
        let world = field(&mut rng, 30);
        for _ in 0..100 {
            let pose = Pose::new(
                4.0 * rng.uniform() - 2.0,
                4.0 * rng.uniform() - 2.0,
                7.0 * rng.uniform(),
            );
            let d = world
                .posts()
                .iter()
                .map(|q| sampled_distance(pose, q.centre, step) - q.radius)
                .fold(f64::INFINITY, f64::min);
            if (0.0..=step).contains(&d) {
                continue; // within the sampling resolution of contact
            }
            let expected = d < 0.0;
            assert_eq!(
                world.collides_footprint(&fp, pose),
                expected,
                "{pose:?}, d = {d}"
            );
            if expected { colliding += 1 } else { free += 1 }
        }
    }
    assert!(
        colliding > 200 && free > 200,
        "{colliding} colliding, {free} free"
    );
}

#[test]
fn contact_with_a_post_is_exact_at_the_footprint_edge() {
    let mut world = World::new();
    world.add_post(post(1.0, 0.0, 0.075)).unwrap();
    let fp = Footprint::rectangle(LENGTH, WIDTH, 0.5 * LENGTH).unwrap();
    // The front edge x + 0.254 reaches the post at 1 − 0.075.
    let touch = 1.0 - 0.075 - 0.254;
    assert!(!world.collides_footprint(&fp, Pose::new(touch - 1e-9, 0.0, 0.0)));
    assert!(world.collides_footprint(&fp, Pose::new(touch + 1e-9, 0.0, 0.0)));
    // A post wholly inside the footprint.
    assert!(world.collides_footprint(&fp, Pose::new(1.0, 0.0, 0.3)));
    // The corner (0.254, 0.215) against a post diagonally off it.
    let corner = v(0.254, 0.215);
    let off = corner + v(1.0, 1.0).normalize() * (0.075 + 1e-6);
    let mut diagonal = World::new();
    diagonal.add_post(post(off.x, off.y, 0.075)).unwrap();
    assert!(!diagonal.collides_footprint(&fp, Pose::new(0.0, 0.0, 0.0)));
    assert!(diagonal.collides_footprint(&fp, Pose::new(1e-5, 1e-5, 0.0)));
}

#[test]
fn the_lidar_returns_points_on_the_posts() {
    let mut rng = Rng::new(8);
    let world = field(&mut rng, 25);
    let mut lidar = Lidar::new(LidarConfig {
        rays: 1080,
        ..LidarConfig::default()
    })
    .unwrap();
    let pose = Pose::new(-3.0, 0.0, 0.2);
    let mut scan = lidar.new_scan();
    lidar.scan(&world, pose, &mut scan);
    let mut points = Vec::new();
    lidar.points(&scan, &mut points);
    assert!(points.len() > 100, "{} returns", points.len());
    let (sin, cos) = pose.theta.sin_cos();
    for p in &points {
        let w = v(
            pose.x + cos * p.x - sin * p.y,
            pose.y + sin * p.x + cos * p.y,
        );
        let on_a_post = world
            .posts()
            .iter()
            .any(|q| ((w - q.centre).norm() - q.radius).abs() < 1e-9);
        assert!(on_a_post, "{w:?}");
    }
}

#[test]
fn bad_posts_are_refused() {
    let mut world = World::new();
    assert_eq!(
        world.add_post(post(0.0, 0.0, 0.0)),
        Err(WorldError::NonPositive {
            what: "post radius",
            value: 0.0
        })
    );
    assert_eq!(
        world.add_post(post(f64::NAN, 0.0, 0.1)),
        Err(WorldError::NonFinite { what: "post" })
    );
    assert!(world.posts().is_empty());
}
