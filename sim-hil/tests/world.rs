//! World geometry: ray casts against closed forms and an independent sphere-tracing march,
//! door events, footprint collisions, clearance and visibility.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI, SQRT_2};

use nalgebra::{Rotation2, Vector2};
use serp_core::footprint::Footprint;
use serp_core::kinematics::Pose;
use serp_sim::lidar::Rng;
use serp_sim::world::{BoxObstacle, Door, Object, Segment, World, WorldError};

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

fn dir(angle: f64) -> Vector2<f64> {
    v(angle.cos(), angle.sin())
}

fn wall(world: &mut World, a: (f64, f64), b: (f64, f64)) {
    world
        .add_wall(Segment::new(v(a.0, a.1), v(b.0, b.1)))
        .unwrap();
}

fn ball(id: &str, x: f64, y: f64, radius: f64, solid: bool) -> Object {
    Object {
        id: id.into(),
        tag: "basketball".into(),
        position: v(x, y),
        radius,
        solid,
    }
}

fn square_box(x: f64, y: f64, side: f64, yaw: f64) -> BoxObstacle {
    BoxObstacle {
        centre: v(x, y),
        size: v(side, side),
        yaw,
    }
}

fn assert_close(got: Option<f64>, want: f64, tol: f64, what: &str) {
    let got = got.unwrap_or_else(|| panic!("{what}: no hit, expected {want}"));
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, expected {want}"
    );
}

#[test]
fn ray_hits_an_axis_aligned_wall_at_the_closed_form_distance() {
    let mut world = World::new();
    wall(&mut world, (5.0, -100.0), (5.0, 100.0));
    let origin = v(1.0, 2.0);
    for k in -14..=14 {
        let a = k as f64 * 0.1;
        let want = 4.0 / a.cos();
        assert_close(
            world.ray_cast(origin, dir(a), 50.0),
            want,
            1e-12,
            &format!("a={a}"),
        );
    }
    assert_eq!(world.ray_cast(origin, dir(PI), 50.0), None, "pointing away");
    assert_eq!(
        world.ray_cast(origin, dir(1.4), 4.0),
        None,
        "beyond max range"
    );
    assert_close(
        world.ray_cast(origin, v(3.0, 0.0), 4.0),
        4.0,
        1e-12,
        "non-unit direction",
    );
    assert_eq!(
        world.ray_cast(origin, v(0.0, 0.0), 4.0),
        None,
        "zero direction"
    );
}

#[test]
fn ray_hits_a_rotated_box_at_the_closed_form_distance() {
    let mut world = World::new();
    // A 2 m square turned 45°: a diamond with its near corner at x = 5 − √2 on the x axis.
    world
        .spawn_box(square_box(5.0, 0.0, 2.0, FRAC_PI_4))
        .unwrap();
    let near = 5.0 - SQRT_2;
    for k in -10..=10 {
        let a = k as f64 * 0.02;
        // The near edges are the lines x − |y| = 5 − √2.
        let want = near / (a.cos() - a.sin().abs());
        assert_close(
            world.ray_cast(v(0.0, 0.0), dir(a), 20.0),
            want,
            1e-12,
            &format!("a={a}"),
        );
    }
    // From the centre of an arbitrarily turned box, its axes and diagonal.
    let mut world = World::new();
    let (yaw, hx, hy) = (0.7, 1.5, 0.4);
    world
        .spawn_box(BoxObstacle {
            centre: v(-2.0, 3.0),
            size: v(2.0 * hx, 2.0 * hy),
            yaw,
        })
        .unwrap();
    let c = v(-2.0, 3.0);
    let r = Rotation2::new(yaw);
    assert_close(world.ray_cast(c, r * v(1.0, 0.0), 9.0), hx, 1e-12, "x axis");
    assert_close(
        world.ray_cast(c, r * v(0.0, -1.0), 9.0),
        hy,
        1e-12,
        "y axis",
    );
    let diagonal = (hx * hx + hy * hy).sqrt();
    assert_close(
        world.ray_cast(c, r * v(hx, hy), 9.0),
        diagonal,
        1e-12,
        "corner",
    );
}

#[test]
fn ray_hits_a_solid_circle_at_the_closed_form_distance() {
    let mut world = World::new();
    world.add_object(ball("b", 5.0, 0.0, 0.5, true)).unwrap();
    world
        .add_object(ball("ghost", 2.0, 0.0, 0.5, false))
        .unwrap();
    for k in -9..=9 {
        let a = k as f64 * 0.01;
        let want = 5.0 * a.cos() - (0.25 - 25.0 * a.sin().powi(2)).sqrt();
        assert_close(
            world.ray_cast(v(0.0, 0.0), dir(a), 20.0),
            want,
            1e-12,
            &format!("a={a}"),
        );
    }
    // sin a > 0.1 passes outside the circle.
    assert_eq!(world.ray_cast(v(0.0, 0.0), dir(0.101), 20.0), None);
    assert_eq!(
        world.ray_cast(v(5.0, 0.1), dir(2.0), 20.0),
        Some(0.0),
        "inside"
    );
}

/// Independent check of [`World::ray_cast`]: march along the ray by the clearance (sphere
/// tracing), which only uses point–segment and point–circle distances.
fn sphere_trace(world: &World, origin: Vector2<f64>, d: Vector2<f64>, max: f64) -> Option<f64> {
    let mut t = 0.0;
    for _ in 0..1_000_000 {
        let c = world.clearance(origin + d * t);
        if c < 1e-10 {
            return Some(t);
        }
        t += c;
        if t > max {
            return None;
        }
    }
    panic!("sphere tracing did not converge");
}

fn random_world(rng: &mut Rng) -> World {
    let mut u = || 20.0 * rng.uniform() - 10.0;
    let mut world = World::new();
    for _ in 0..6 {
        wall(&mut world, (u(), u()), (u(), u()));
    }
    for _ in 0..4 {
        let (x, y, yaw) = (u(), u(), u());
        world.spawn_box(square_box(x, y, 1.0, yaw)).unwrap();
    }
    for i in 0..4 {
        let (x, y) = (u(), u());
        world
            .add_object(ball(&format!("o{i}"), x, y, 0.4, true))
            .unwrap();
    }
    world
}

#[test]
fn ray_cast_agrees_with_sphere_tracing_in_random_worlds() {
    let mut rng = Rng::new(42);
    let mut hits = 0;
    for _ in 0..20 {
        let world = random_world(&mut rng);
        for _ in 0..50 {
            let origin = v(16.0 * rng.uniform() - 8.0, 16.0 * rng.uniform() - 8.0);
            if world.clearance(origin) < 0.05 {
                continue;
            }
            let d = dir(std::f64::consts::TAU * rng.uniform());
            let fast = world.ray_cast(origin, d, 30.0);
            let slow = sphere_trace(&world, origin, d, 30.0);
            match (fast, slow) {
                (Some(a), Some(b)) => {
                    assert!(
                        (a - b).abs() < 1e-6,
                        "{a} vs {b} from {origin:?} along {d:?}"
                    );
                    hits += 1;
                }
                (None, None) => {}
                other => panic!("{other:?} from {origin:?} along {d:?}"),
            }
        }
    }
    assert!(hits > 300, "the check must exercise hits: {hits}");
}

/// Wall line x = 5 with a 4 m door frame from y = −2 to 2, a back wall at x = 10.
fn door_world(width: f64) -> World {
    let mut world = World::new();
    wall(&mut world, (5.0, -10.0), (5.0, -2.0));
    wall(&mut world, (5.0, 2.0), (5.0, 10.0));
    wall(&mut world, (10.0, -10.0), (10.0, 10.0));
    let door = Door {
        id: "kitchen".into(),
        from: v(5.0, -2.0),
        to: v(5.0, 2.0),
        width,
    };
    world.add_door(door).unwrap();
    world
}

#[test]
fn narrowing_a_door_changes_what_a_ray_through_the_opening_hits() {
    let mut world = door_world(2.0);
    let through = |w: &World, y: f64| w.ray_cast(v(0.0, y), v(1.0, 0.0), 20.0);
    // Opening |y| < 1: both rays reach the back wall.
    assert_eq!(through(&world, 0.8), Some(10.0));
    assert_eq!(through(&world, 0.0), Some(10.0));
    assert_eq!(through(&world, 1.2), Some(5.0), "jamb");
    world.set_door_width("kitchen", 1.0).unwrap();
    assert_eq!(through(&world, 0.8), Some(5.0), "now blocked by the jamb");
    assert_eq!(through(&world, 0.4), Some(10.0), "still open in the middle");
    world.set_door_width("kitchen", 0.0).unwrap();
    assert_eq!(through(&world, 0.0), Some(5.0), "closed");
    world.set_door_width("kitchen", 4.0).unwrap();
    assert_eq!(through(&world, 1.9), Some(10.0), "fully open");
    assert_eq!(world.segments().len(), 3, "a fully open door has no jambs");
}

#[test]
fn refused_door_changes_leave_the_door_as_it_was() {
    let mut world = door_world(2.0);
    let err = world.set_door_width("kitchen", 4.5).unwrap_err();
    assert_eq!(
        err,
        WorldError::DoorWidth {
            width: 4.5,
            frame: 4.0
        }
    );
    assert_eq!(err.to_string(), "width 4.5 exceeds the frame length 4.0");
    assert!(matches!(
        world.set_door_width("kitchen", -0.1),
        Err(WorldError::DoorWidth { .. })
    ));
    assert_eq!(
        world.set_door_width("garage", 1.0),
        Err(WorldError::UnknownDoor("garage".into()))
    );
    assert_eq!(world.door("kitchen").map(|d| d.width), Some(2.0));
}

#[test]
fn footprint_collides_with_a_box_exactly_at_contact() {
    let mut world = World::new();
    world.spawn_box(square_box(5.0, 0.0, 1.0, 0.0)).unwrap();
    // 1 m × 0.7 m, reference point 0.2 m ahead of the rear edge: the front is 0.8 m ahead.
    let fp = Footprint::rectangle(1.0, 0.7, 0.2).unwrap();
    let at = |x: f64, y: f64, th: f64| world.collides_footprint(&fp, Pose::new(x, y, th));
    assert!(!at(4.5 - 0.8 - 1e-9, 0.0, 0.0));
    assert!(at(4.5 - 0.8 + 1e-9, 0.0, 0.0));
    // Sideways: the box's lower face y = −0.5 against the footprint's upper side y + 0.35.
    assert!(!at(5.0, -0.85 - 1e-9, 0.0));
    assert!(at(5.0, -0.85 + 1e-9, 0.0));
    // Footprint inside a big box, and a small box inside the footprint: no edges cross.
    let mut big = World::new();
    big.spawn_box(square_box(0.0, 0.0, 10.0, 0.3)).unwrap();
    assert!(big.collides_footprint(&fp, Pose::new(0.5, 0.5, 1.0)));
    let mut small = World::new();
    small.spawn_box(square_box(0.1, 0.0, 0.1, 0.0)).unwrap();
    assert!(small.collides_footprint(&fp, Pose::new(0.0, 0.0, 0.0)));
    assert!(!small.collides_footprint(&fp, Pose::new(3.0, 0.0, 0.0)));
}

/// Independent reference for box collisions: the footprint's exact signed distance to
/// densely sampled box boundary points, plus footprint-inside-box containment.
fn sampled_box_contact(fp: &Footprint, pose: Pose, b: &BoxObstacle) -> f64 {
    let c = b.corners();
    let mut min = f64::INFINITY;
    for i in 0..4 {
        let (p, q) = (c[i], c[(i + 1) % 4]);
        for k in 0..=400 {
            let s = k as f64 / 400.0;
            min = min.min(fp.signed_distance(pose, p + (q - p) * s));
        }
    }
    min
}

fn inside_box(p: Vector2<f64>, b: &BoxObstacle) -> bool {
    let local = Rotation2::new(-b.yaw) * (p - b.centre);
    local.x.abs() < 0.5 * b.size.x && local.y.abs() < 0.5 * b.size.y
}

#[test]
fn footprint_collisions_agree_with_sampled_signed_distances() {
    let b = BoxObstacle {
        centre: v(0.0, 0.0),
        size: v(1.0, 0.6),
        yaw: 0.4,
    };
    let mut world = World::new();
    world.spawn_box(b).unwrap();
    let fp = Footprint::rectangle(0.98, 0.745, 0.2).unwrap();
    let mut rng = Rng::new(3);
    let (mut colliding, mut free) = (0, 0);
    for _ in 0..2000 {
        let pose = Pose::new(
            4.0 * rng.uniform() - 2.0,
            4.0 * rng.uniform() - 2.0,
            7.0 * rng.uniform(),
        );
        let d = sampled_box_contact(&fp, pose, &b);
        if d.abs() < 0.01 {
            continue; // within the sampling resolution of the boundary
        }
        let mut corners = [v(0.0, 0.0); 8];
        let n = fp.world_vertices(pose, &mut corners);
        let contained = corners[..n].iter().all(|&p| inside_box(p, &b));
        let expected = d < 0.0 || contained;
        assert_eq!(
            world.collides_footprint(&fp, pose),
            expected,
            "{pose:?}, d = {d}"
        );
        if expected { colliding += 1 } else { free += 1 }
    }
    assert!(
        colliding > 200 && free > 200,
        "{colliding} colliding, {free} free"
    );
}

#[test]
fn footprint_collides_with_walls_and_solid_objects_only() {
    let mut world = World::new();
    wall(&mut world, (0.0, 1.0), (10.0, 1.0));
    world
        .add_object(ball("solid", 3.0, 0.0, 0.3, true))
        .unwrap();
    world
        .add_object(ball("ghost", 6.0, 0.0, 0.3, false))
        .unwrap();
    let fp = Footprint::rectangle(1.0, 0.6, 0.5).unwrap();
    // The front edge x + 0.5 reaches the circle at 3 − 0.3.
    assert!(!world.collides_footprint(&fp, Pose::new(2.2 - 1e-9, 0.0, 0.0)));
    assert!(world.collides_footprint(&fp, Pose::new(2.2 + 1e-9, 0.0, 0.0)));
    assert!(
        !world.collides_footprint(&fp, Pose::new(6.0, 0.0, 0.0)),
        "non-solid object"
    );
    assert!(
        world.collides_footprint(&fp, Pose::new(6.0, 0.75, 0.0)),
        "straddles the wall"
    );
    assert!(
        !world.collides(&[v(0.0, 0.0), v(9.0, 0.0)]),
        "not a polygon"
    );
}

#[test]
fn clearance_matches_closed_forms() {
    let mut world = World::new();
    assert_eq!(world.clearance(v(0.0, 0.0)), f64::INFINITY);
    wall(&mut world, (0.0, 0.0), (4.0, 0.0));
    world.spawn_box(square_box(10.0, 0.0, 2.0, 0.0)).unwrap();
    world.add_object(ball("b", 0.0, 10.0, 1.0, true)).unwrap();
    assert!(
        (world.clearance(v(2.0, 1.5)) - 1.5).abs() < 1e-12,
        "above the wall"
    );
    assert!(
        (world.clearance(v(-3.0, 4.0)) - 5.0).abs() < 1e-12,
        "from the wall's end"
    );
    assert!(
        (world.clearance(v(0.0, 7.0)) - 2.0).abs() < 1e-12,
        "to the circle"
    );
    assert!(
        (world.clearance(v(7.0, 0.0)) - 2.0).abs() < 1e-12,
        "to the box"
    );
    assert_eq!(world.clearance(v(10.2, 0.3)), 0.0, "inside the box");
    assert_eq!(world.clearance(v(0.0, 10.5)), 0.0, "inside the circle");
}

#[test]
fn walls_hide_objects_from_detection() {
    let mut world = World::new();
    wall(&mut world, (3.0, -1.0), (3.0, 1.0));
    world
        .add_object(ball("behind", 5.0, 0.0, 0.1, true))
        .unwrap();
    world
        .add_object(ball("open", 2.0, 2.0, 0.1, false))
        .unwrap();
    world.add_object(ball("far", 9.0, 9.0, 0.1, true)).unwrap();
    world
        .add_object(ball("back", -2.0, 0.0, 0.1, true))
        .unwrap();
    let seen = |w: &World| -> Vec<String> {
        w.visible_objects(Pose::new(0.0, 0.0, 0.0), 10.0, 2.0)
            .map(|s| s.object.id.clone())
            .collect()
    };
    assert_eq!(
        seen(&world),
        ["open"],
        "behind the wall, too far, out of the field of view"
    );
    let open = world
        .visible_objects(Pose::new(0.0, 0.0, 0.0), 10.0, 2.0)
        .next()
        .unwrap();
    assert!((open.range - 8f64.sqrt()).abs() < 1e-12);
    assert!((open.bearing - FRAC_PI_4).abs() < 1e-12);
    // Turning round brings "back" into view, dead ahead.
    let behind: Vec<_> = world
        .visible_objects(Pose::new(0.0, 0.0, PI), 10.0, 2.0)
        .collect();
    assert_eq!(behind.len(), 1);
    assert_eq!(behind[0].object.id, "back");
    assert!(behind[0].bearing.abs() < 1e-12);
    // Another object in the way does not hide one; a box does.
    world
        .add_object(ball("front", 1.0, 1.0, 0.5, true))
        .unwrap();
    assert_eq!(seen(&world), ["open", "front"]);
    world.spawn_box(square_box(1.5, 1.5, 0.2, 0.0)).unwrap();
    assert_eq!(seen(&world), ["front"]);
    assert_eq!(
        world.remove_object("front").map(|o| o.id),
        Ok("front".to_string())
    );
    assert_eq!(
        world.remove_object("front"),
        Err(WorldError::UnknownObject("front".into()))
    );
    assert!(seen(&world).is_empty());
}

#[test]
fn a_closing_door_hides_what_is_behind_it() {
    let mut world = door_world(2.0);
    world
        .add_object(ball("ball", 8.0, 0.0, 0.12, true))
        .unwrap();
    let count = |w: &World| {
        w.visible_objects(Pose::new(0.0, 0.0, 0.0), 10.0, FRAC_PI_2)
            .count()
    };
    assert_eq!(count(&world), 1);
    world.set_door_width("kitchen", 0.0).unwrap();
    assert_eq!(count(&world), 0);
}

#[test]
fn bad_elements_are_refused() {
    let mut world = World::new();
    let zero = Segment::new(v(1.0, 1.0), v(1.0, 1.0));
    assert_eq!(
        world.add_wall(zero),
        Err(WorldError::ZeroLength { what: "wall" })
    );
    let nan = Segment::new(v(f64::NAN, 1.0), v(1.0, 1.0));
    assert_eq!(
        world.add_wall(nan),
        Err(WorldError::NonFinite { what: "wall" })
    );
    let flat = BoxObstacle {
        centre: v(0.0, 0.0),
        size: v(1.0, 0.0),
        yaw: 0.0,
    };
    assert!(matches!(
        world.spawn_box(flat),
        Err(WorldError::NonPositive {
            what: "box size",
            ..
        })
    ));
    world.add_object(ball("a", 0.0, 0.0, 0.1, true)).unwrap();
    assert_eq!(
        world.add_object(ball("a", 1.0, 0.0, 0.1, true)),
        Err(WorldError::DuplicateId {
            kind: "object",
            id: "a".into()
        })
    );
    assert!(world.add_object(ball("b", 1.0, 0.0, -0.1, true)).is_err());
    let door = Door {
        id: "d".into(),
        from: v(0.0, 0.0),
        to: v(2.0, 0.0),
        width: 3.0,
    };
    assert_eq!(
        world.add_door(door),
        Err(WorldError::DoorWidth {
            width: 3.0,
            frame: 2.0
        })
    );
    assert!(world.segments().is_empty() && world.objects().len() == 1);
}
