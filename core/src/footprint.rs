//! Exact signed distance from points to the robot's convex polygon footprint.
//!
//! This replaces NeuPAN's learned DUNE network: for a convex polygon the signed distance and
//! its gradient w.r.t. the robot pose have a cheap closed form, so the MPC gets exact
//! collision margins and linearisations with no training and no approximation error.
//! Everything is stored inline (at most [`MAX_VERTICES`] vertices); no query allocates.

use core::f64::consts::TAU;
use core::fmt;

use nalgebra::{Vector2, Vector3};

use crate::kinematics::Pose;

/// Maximum number of vertices of a footprint polygon (bounds the inline storage).
pub const MAX_VERTICES: usize = 8;

/// Smallest accepted `sin` of the turn angle at a vertex: rejects collinear (redundant) and
/// reflex (non-convex) vertices.
const MIN_TURN_SIN: f64 = 1e-9;

/// Tolerance [rad] on the total turning (2π) that separates simple polygons from
/// self-overlapping ones (e.g. a pentagram turns 4π with only left turns).
const TURNING_TOL: f64 = 1e-6;

/// Inline storage for per-vertex or per-edge data.
type Inline<T> = heapless::Vec<T, MAX_VERTICES>;

/// Convex polygon in the body frame (x forward, y left, origin = the pose's reference point),
/// with counter-clockwise vertices and precomputed outward edge normals.
///
/// Edge `i` runs from vertex `i` to vertex `i + 1` (cyclically); the polygon is
/// `{ q : normals[i]·q <= offsets[i] for all i }`.
#[derive(Clone, Debug, PartialEq)]
pub struct Footprint {
    /// CCW vertices in the body frame [m].
    vertices: Inline<Vector2<f64>>,
    /// Outward unit normal of each edge.
    normals: Inline<Vector2<f64>>,
    /// Support offset `normals[i]·vertices[i]` of each edge [m].
    offsets: Inline<f64>,
    /// Largest vertex distance from the body origin [m].
    circumradius: f64,
}

/// Why a footprint could not be built.
#[derive(Debug, Clone, PartialEq)]
pub enum FootprintError {
    /// Fewer than 3 vertices were given (the count given).
    TooFewVertices(usize),
    /// More than [`MAX_VERTICES`] vertices were given (the count given).
    TooManyVertices(usize),
    /// The vertices do not form a strictly convex simple polygon.
    NotConvex,
    /// A coordinate or dimension is NaN or infinite (or the polygon is too large to measure).
    NonFinite,
    /// A size that must be positive is not: `what` names it, `value` is its value [m].
    NonPositiveSize {
        /// Name of the offending quantity.
        what: &'static str,
        /// Its value [m].
        value: f64,
    },
}

impl fmt::Display for FootprintError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TooFewVertices(n) => {
                write!(
                    f,
                    "footprint polygon has {n} vertices; at least 3 are needed"
                )
            }
            Self::TooManyVertices(n) => write!(
                f,
                "footprint polygon has {n} vertices; at most {MAX_VERTICES} are supported"
            ),
            Self::NotConvex => write!(
                f,
                "footprint polygon is not strictly convex and simple \
                 (reflex, collinear or self-intersecting vertices)"
            ),
            Self::NonFinite => write!(f, "footprint has a NaN or infinite coordinate or size"),
            Self::NonPositiveSize { what, value } => {
                write!(f, "footprint {what} must be positive, got {value} m")
            }
        }
    }
}

impl std::error::Error for FootprintError {}

impl Footprint {
    /// Rectangle `length` × `width` [m] aligned with the body axes, centred on the body x axis;
    /// the reference point is `rear_overhang` [m] ahead of the rear edge (Ackermann: the rear
    /// axle; diff-drive: pass `length / 2` to centre it). Any finite overhang is accepted.
    pub fn rectangle(length: f64, width: f64, rear_overhang: f64) -> Result<Self, FootprintError> {
        if !(length.is_finite() && width.is_finite() && rear_overhang.is_finite()) {
            return Err(FootprintError::NonFinite);
        }
        for (what, value) in [("length", length), ("width", width)] {
            if value <= 0.0 {
                return Err(FootprintError::NonPositiveSize { what, value });
            }
        }
        let (rear, front, half) = (-rear_overhang, length - rear_overhang, 0.5 * width);
        Self::polygon(&[
            Vector2::new(rear, -half),
            Vector2::new(front, -half),
            Vector2::new(front, half),
            Vector2::new(rear, half),
        ])
    }

    /// Convex polygon from body-frame vertices [m] in CCW or CW order (stored CCW).
    ///
    /// Rejects fewer than 3 or more than [`MAX_VERTICES`] vertices, non-finite coordinates,
    /// zero-length edges, and polygons that are not strictly convex and simple.
    pub fn polygon(vertices: &[Vector2<f64>]) -> Result<Self, FootprintError> {
        if vertices.len() < 3 {
            return Err(FootprintError::TooFewVertices(vertices.len()));
        }
        if vertices.len() > MAX_VERTICES {
            return Err(FootprintError::TooManyVertices(vertices.len()));
        }
        if vertices
            .iter()
            .any(|v| !(v.x.is_finite() && v.y.is_finite()))
        {
            return Err(FootprintError::NonFinite);
        }
        check_edge_lengths(vertices)?;
        // The `collect`s below cannot overflow: the length was checked above.
        let ordered: Inline<Vector2<f64>> = if is_ccw(vertices)? {
            vertices.iter().copied().collect()
        } else {
            vertices.iter().rev().copied().collect()
        };
        let normals: Inline<Vector2<f64>> = edges(&ordered)
            .map(|(a, b)| {
                let e = b - a;
                Vector2::new(e.y, -e.x) / e.norm()
            })
            .collect();
        let offsets = normals
            .iter()
            .zip(&ordered)
            .map(|(n, v)| n.dot(v))
            .collect();
        let circumradius = ordered.iter().map(|v| v.norm()).fold(0.0, f64::max);
        Ok(Self {
            vertices: ordered,
            normals,
            offsets,
            circumradius,
        })
    }

    /// The CCW vertices in the body frame [m].
    pub fn vertices(&self) -> &[Vector2<f64>] {
        &self.vertices
    }

    /// Radius [m] of the smallest origin-centred circle containing the polygon, for cheap
    /// culling: `signed_distance(pose, p) >= |p - t| - circumradius`.
    pub fn circumradius(&self) -> f64 {
        self.circumradius
    }

    /// Exact signed distance [m] from world point `p` [m] to the footprint placed at `pose`:
    /// positive outside (Euclidean distance to the polygon), negative inside (minus the
    /// distance to the boundary), zero on the boundary.
    pub fn signed_distance(&self, pose: Pose, p: Vector2<f64>) -> f64 {
        self.local_query(to_body(pose, p)).0
    }

    /// Signed distance [m] and its exact gradient w.r.t. the pose `(∂/∂x, ∂/∂y [m/m],
    /// ∂/∂θ [m/rad])`, closed form. At ties (medial axis inside, a corner on the boundary) a
    /// valid subgradient is returned.
    pub fn signed_distance_grad(&self, pose: Pose, p: Vector2<f64>) -> (f64, Vector3<f64>) {
        let q = to_body(pose, p);
        let (sd, g) = self.local_query(q);
        // q = Rᵀ(θ)(p − t): ∂q/∂t = −Rᵀ, so ∂sd/∂t = −R·g; ∂q/∂θ = (q_y, −q_x).
        let d_t = -rotate(pose.theta, g);
        (sd, Vector3::new(d_t.x, d_t.y, g.x * q.y - g.y * q.x))
    }

    /// Writes the footprint's vertices in the world frame at `pose` [m] into `out` and returns
    /// how many were written (`vertices().len()` when `out` is long enough, else `out.len()`).
    pub fn world_vertices(&self, pose: Pose, out: &mut [Vector2<f64>]) -> usize {
        let mut count = 0;
        for (slot, v) in out.iter_mut().zip(&self.vertices) {
            *slot = Vector2::new(pose.x, pose.y) + rotate(pose.theta, *v);
            count += 1;
        }
        count
    }

    /// Signed distance and its gradient w.r.t. the body-frame point `q`.
    fn local_query(&self, q: Vector2<f64>) -> (f64, Vector2<f64>) {
        let (depth, normal) = self.max_edge_violation(q);
        if depth > 0.0 {
            self.outside_distance(q, normal)
        } else {
            (depth, normal)
        }
    }

    /// `max_i (normals[i]·q − offsets[i])` and the maximising normal. For a convex polygon
    /// this is the exact signed distance whenever it is ≤ 0; NaN propagates.
    fn max_edge_violation(&self, q: Vector2<f64>) -> (f64, Vector2<f64>) {
        self.normals.iter().zip(&self.offsets).fold(
            (f64::NEG_INFINITY, Vector2::zeros()),
            |best, (n, c)| {
                let d = n.dot(&q) - c;
                if d > best.0 || d.is_nan() {
                    (d, *n)
                } else {
                    best
                }
            },
        )
    }

    /// Euclidean distance from the outside point `q` to the polygon and its unit gradient;
    /// `fallback` (an outward normal) is the gradient if `q` is too close to give a direction.
    fn outside_distance(&self, q: Vector2<f64>, fallback: Vector2<f64>) -> (f64, Vector2<f64>) {
        let (dist, offset) = edges(&self.vertices)
            .map(|(a, b)| {
                let offset = q - closest_on_segment(q, a, b);
                (offset.norm(), offset)
            })
            .fold((f64::INFINITY, Vector2::zeros()), |best, cand| {
                if cand.0 < best.0 { cand } else { best }
            });
        let grad = if dist > 0.0 { offset / dist } else { fallback };
        (dist, grad)
    }
}

/// World point `p` in the body frame of `pose`: `Rᵀ(θ)(p − t)`.
fn to_body(pose: Pose, p: Vector2<f64>) -> Vector2<f64> {
    rotate(-pose.theta, p - Vector2::new(pose.x, pose.y))
}

/// `v` rotated counter-clockwise by `angle` [rad]: `R(angle)·v`.
fn rotate(angle: f64, v: Vector2<f64>) -> Vector2<f64> {
    let (sin, cos) = angle.sin_cos();
    Vector2::new(cos * v.x - sin * v.y, sin * v.x + cos * v.y)
}

/// Closest point to `q` on the segment `a`–`b` (which has non-zero length).
fn closest_on_segment(q: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> Vector2<f64> {
    let e = b - a;
    let t = ((q - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
    a + e * t
}

/// The polygon's edges `(vertices[i], vertices[i + 1])`, cyclically.
fn edges(
    vertices: &[Vector2<f64>],
) -> impl Iterator<Item = (Vector2<f64>, Vector2<f64>)> + Clone + '_ {
    vertices
        .iter()
        .zip(vertices.iter().cycle().skip(1))
        .map(|(a, b)| (*a, *b))
}

/// Rejects zero-length edges (repeated vertices) and edges too long to measure.
fn check_edge_lengths(vertices: &[Vector2<f64>]) -> Result<(), FootprintError> {
    let mut lengths = edges(vertices).map(|(a, b)| (b - a).norm());
    match lengths.find(|l| !(*l > 0.0 && l.is_finite())) {
        None => Ok(()),
        Some(value) if value.is_finite() => Err(FootprintError::NonPositiveSize {
            what: "edge length",
            value,
        }),
        Some(_) => Err(FootprintError::NonFinite),
    }
}

/// `true` if the vertices (finite, with non-zero edges) form a strictly convex simple polygon
/// in CCW order, `false` if in CW order, [`FootprintError::NotConvex`] otherwise.
fn is_ccw(vertices: &[Vector2<f64>]) -> Result<bool, FootprintError> {
    let edge_vectors = edges(vertices).map(|(a, b)| b - a);
    let (mut left, mut right, mut turning) = (0, 0, 0.0);
    for (e0, e1) in edge_vectors.clone().zip(edge_vectors.cycle().skip(1)) {
        let (cross, dot) = (e0.perp(&e1), e0.dot(&e1));
        let sin = cross / (e0.norm() * e1.norm());
        left += usize::from(sin > MIN_TURN_SIN);
        right += usize::from(sin < -MIN_TURN_SIN);
        turning += cross.atan2(dot);
    }
    let n = vertices.len();
    if (left == n || right == n) && (turning.abs() - TAU).abs() < TURNING_TOL {
        Ok(left == n)
    } else {
        Err(FootprintError::NotConvex)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;
    use parry2d_f64::math::{Pose as PPose, Vector as PVec};
    use parry2d_f64::query::PointQuery;
    use parry2d_f64::shape::{ConvexPolygon, Cuboid};

    use crate::test_rng::Rng;

    /// A random pose within 20 m of the origin, any heading.
    trait RandomPose {
        fn pose(&mut self) -> Pose;
    }

    impl RandomPose for Rng {
        fn pose(&mut self) -> Pose {
            Pose::new(
                self.uniform(-20.0, 20.0),
                self.uniform(-20.0, 20.0),
                self.uniform(-7.0, 7.0),
            )
        }
    }

    /// Hunter 2.0: 0.98 m × 0.745 m, rear axle 0.165 m ahead of the rear bumper.
    fn hunter() -> Footprint {
        Footprint::rectangle(0.98, 0.745, 0.165).expect("valid rectangle")
    }

    /// Irregular hexagon, off-centre w.r.t. the reference point, given clockwise.
    fn hexagon_cw() -> [Vector2<f64>; 6] {
        core::array::from_fn(|i| {
            let a = -(i as f64) * PI / 3.0 + 0.2;
            Vector2::new(0.1 + 0.5 * a.cos(), 0.05 + 0.35 * a.sin())
        })
    }

    fn world(pose: Pose, q: Vector2<f64>) -> Vector2<f64> {
        Vector2::new(pose.x, pose.y) + rotate(pose.theta, q)
    }

    /// Body-frame sample points: in the scaled bounding box (inside and outside), within
    /// 2 cm of a vertex (corner regions), and far away.
    fn sample_body_point(rng: &mut Rng, fp: &Footprint, i: usize) -> Vector2<f64> {
        let r = fp.circumradius();
        let verts = fp.vertices();
        match i % 3 {
            0 => Vector2::new(
                rng.uniform(-1.3 * r, 1.3 * r),
                rng.uniform(-1.3 * r, 1.3 * r),
            ),
            1 => {
                let v = verts[(rng.uniform(0.0, verts.len() as f64) as usize) % verts.len()];
                v + Vector2::new(rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02))
            }
            _ => Vector2::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0)),
        }
    }

    /// Compares against a parry shape placed at `shape_pose(pose)`, over 3000 random queries
    /// per footprint; returns how many points were inside, so callers can check coverage.
    fn check_against_oracle(
        fp: &Footprint,
        oracle: &dyn PointQuery,
        shape_pose: impl Fn(Pose) -> PPose,
        seed: u64,
    ) -> usize {
        let mut rng = Rng(seed);
        let mut inside = 0;
        for i in 0..3000 {
            let pose = rng.pose();
            let p = world(pose, sample_body_point(&mut rng, fp, i));
            let ours = fp.signed_distance(pose, p);
            let theirs = oracle.distance_to_point(&shape_pose(pose), PVec::new(p.x, p.y), false);
            assert!(
                (ours - theirs).abs() <= 1e-9,
                "{pose:?} {p:?}: {ours} vs {theirs}"
            );
            assert_eq!(fp.signed_distance_grad(pose, p).0, ours);
            inside += usize::from(ours < 0.0);
        }
        inside
    }

    fn parry_pose(pose: Pose) -> PPose {
        PPose::new(PVec::new(pose.x, pose.y), pose.theta)
    }

    #[test]
    fn rectangles_match_parry_cuboid() {
        for (seed, (length, width, overhang)) in
            [(0.98, 0.745, 0.165), (2.0, 0.5, 1.0), (0.6, 1.4, -0.3)]
                .into_iter()
                .enumerate()
        {
            let fp = Footprint::rectangle(length, width, overhang).expect("valid rectangle");
            let cuboid = Cuboid::new(PVec::new(length / 2.0, width / 2.0));
            let centre = PVec::new(length / 2.0 - overhang, 0.0);
            let at = |pose| parry_pose(pose).prepend_translation(centre);
            let inside = check_against_oracle(&fp, &cuboid, at, seed as u64);
            assert!(inside > 300 && inside < 2700, "coverage: {inside} inside");
        }
    }

    #[test]
    fn polygons_match_parry_convex_polygon() {
        let hex = hexagon_cw();
        let ccw_hex: Vec<PVec> = hex.iter().rev().map(|v| PVec::new(v.x, v.y)).collect();
        let hunter_pts: Vec<PVec> = hunter()
            .vertices()
            .iter()
            .map(|v| PVec::new(v.x, v.y))
            .collect();
        for (seed, (fp, pts)) in [
            (Footprint::polygon(&hex).expect("valid hexagon"), ccw_hex),
            (hunter(), hunter_pts),
        ]
        .into_iter()
        .enumerate()
        {
            let shape = ConvexPolygon::from_convex_polyline(pts).expect("parry polygon");
            let inside = check_against_oracle(&fp, &shape, parry_pose, 10 + seed as u64);
            assert!(inside > 300 && inside < 2700, "coverage: {inside} inside");
        }
    }

    #[test]
    fn gradient_matches_central_differences_away_from_ties() {
        let h = 1e-6;
        for (seed, fp) in [
            hunter(),
            Footprint::polygon(&hexagon_cw()).expect("hexagon"),
        ]
        .iter()
        .enumerate()
        {
            let mut rng = Rng(20 + seed as u64);
            let mut checked = 0;
            for i in 0..2000 {
                let pose = rng.pose();
                let p = world(pose, sample_body_point(&mut rng, fp, i));
                let (_, grad) = fp.signed_distance_grad(pose, p);
                let bumped = |k: usize, sign: f64| {
                    let mut v = pose.to_vector();
                    v[k] += sign * h;
                    Pose::from_vector(&v)
                };
                // Skip points whose nearest feature switches within ±h (inside ties).
                let stable = (0..3).all(|k| {
                    [1.0, -1.0]
                        .iter()
                        .all(|&s| (fp.signed_distance_grad(bumped(k, s), p).1 - grad).amax() < 1e-4)
                });
                if !stable {
                    continue;
                }
                let numeric = Vector3::from_fn(|k, _| {
                    let plus = fp.signed_distance(bumped(k, 1.0), p);
                    (plus - fp.signed_distance(bumped(k, -1.0), p)) / (2.0 * h)
                });
                assert!(
                    (grad - numeric).amax() <= 1e-6,
                    "{pose:?} {p:?}: {grad} vs {numeric}"
                );
                checked += 1;
            }
            assert!(checked > 1900, "only {checked} samples away from ties");
        }
    }

    #[test]
    fn hunter_known_values() {
        let fp = hunter();
        let origin = Pose::default();
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        // Body extent: x in [-0.165, 0.815], y in [-0.3725, 0.3725].
        let (sd, g) = fp.signed_distance_grad(origin, Vector2::new(1.815, 0.0));
        assert!(
            close(sd, 1.0) && (g - Vector3::new(-1.0, 0.0, 0.0)).amax() < 1e-12,
            "{g}"
        );
        assert!(
            close(fp.signed_distance(origin, Vector2::new(0.3, 0.8725)), 0.5),
            "left side"
        );
        assert!(
            close(fp.signed_distance(origin, Vector2::new(-0.365, 0.0)), 0.2),
            "behind"
        );
        // Front-left corner plus a 3-4-5 offset: distance 0.5 along (0.6, 0.8).
        let (sd, g) = fp.signed_distance_grad(origin, Vector2::new(1.115, 0.7725));
        let expected_dtheta = 0.6 * 0.7725 - 0.8 * 1.115;
        assert!(close(sd, 0.5) && (g - Vector3::new(-0.6, -0.8, expected_dtheta)).amax() < 1e-12);
        // The reference point itself is 0.165 from the rear edge; driving forward reduces it.
        let (sd, g) = fp.signed_distance_grad(origin, Vector2::zeros());
        assert!(
            close(sd, -0.165) && (g - Vector3::new(1.0, 0.0, 0.0)).amax() < 1e-12,
            "{g}"
        );
        // Facing +y from (1, 2): "straight ahead" is +y in the world.
        let turned = Pose::new(1.0, 2.0, PI / 2.0);
        assert!(close(
            fp.signed_distance(turned, Vector2::new(1.0, 3.815)),
            1.0
        ));
        assert!(
            close(fp.signed_distance(turned, Vector2::new(0.0, 2.3)), 0.6275),
            "left = -x"
        );
        assert!(close(fp.circumradius(), 0.815f64.hypot(0.3725)));
    }

    #[test]
    fn circumradius_bounds_distance() {
        let fp = Footprint::polygon(&hexagon_cw()).expect("hexagon");
        assert!(
            fp.vertices()
                .iter()
                .any(|v| (v.norm() - fp.circumradius()).abs() < 1e-15)
        );
        let mut rng = Rng(30);
        for _ in 0..1000 {
            let pose = rng.pose();
            let p = Vector2::new(
                pose.x + rng.uniform(-2.0, 2.0),
                pose.y + rng.uniform(-2.0, 2.0),
            );
            let centre_dist = (p - Vector2::new(pose.x, pose.y)).norm();
            assert!(fp.signed_distance(pose, p) >= centre_dist - fp.circumradius() - 1e-12);
        }
    }

    #[test]
    fn clockwise_input_is_stored_ccw() {
        let cw = hexagon_cw();
        let from_cw = Footprint::polygon(&cw).expect("cw hexagon");
        let mut ccw = cw;
        ccw.reverse();
        assert_eq!(from_cw, Footprint::polygon(&ccw).expect("ccw hexagon"));
        assert_eq!(from_cw.vertices(), &ccw[..]);
        let vs = from_cw.vertices();
        let area2: f64 = edges(vs).map(|(a, b)| a.perp(&b)).sum();
        assert!(area2 > 0.0);
    }

    #[test]
    fn world_vertices_places_and_counts() {
        let fp = hunter();
        let pose = Pose::new(1.0, 2.0, PI / 2.0);
        let mut out = [Vector2::zeros(); MAX_VERTICES];
        assert_eq!(fp.world_vertices(pose, &mut out), 4);
        // Body rear-right (-0.165, -0.3725) -> world (1 + 0.3725, 2 - 0.165).
        assert!(
            (out[0] - Vector2::new(1.3725, 1.835)).amax() < 1e-12,
            "{}",
            out[0]
        );
        assert!(
            out[..4]
                .iter()
                .all(|v| fp.signed_distance(pose, *v).abs() < 1e-12)
        );
        let mut short = [Vector2::zeros(); 2];
        assert_eq!(fp.world_vertices(pose, &mut short), 2);
        assert_eq!(short[..], out[..2]);
    }

    #[test]
    fn constructor_errors() {
        use FootprintError::*;
        let v = |x: f64, y: f64| Vector2::new(x, y);
        let square = [v(0.0, 0.0), v(1.0, 0.0), v(1.0, 1.0), v(0.0, 1.0)];
        let octagon: [Vector2<f64>; 9] = core::array::from_fn(|i| {
            let a = i as f64 * TAU / 9.0;
            v(a.cos(), a.sin())
        });
        let pentagram: [Vector2<f64>; 5] = core::array::from_fn(|i| {
            let a = i as f64 * 2.0 * TAU / 5.0;
            v(a.cos(), a.sin())
        });
        let cases: [(&[Vector2<f64>], FootprintError); 9] = [
            (&square[..2], TooFewVertices(2)),
            (&octagon, TooManyVertices(9)),
            (
                &[v(0.0, 0.0), v(2.0, 0.0), v(0.5, 0.5), v(0.0, 2.0)],
                NotConvex,
            ),
            (
                &[v(0.0, 0.0), v(1.0, 1.0), v(1.0, 0.0), v(0.0, 1.0)],
                NotConvex,
            ),
            (
                &[v(0.0, 0.0), v(0.5, 0.0), v(1.0, 0.0), v(1.0, 1.0)],
                NotConvex,
            ),
            (&pentagram, NotConvex),
            (&[v(0.0, 0.0), v(f64::NAN, 0.0), v(0.0, 1.0)], NonFinite),
            (&[v(-1e308, 0.0), v(1e308, 0.0), v(0.0, 1e308)], NonFinite),
            (
                &[v(0.0, 0.0), v(1.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)],
                NonPositiveSize {
                    what: "edge length",
                    value: 0.0,
                },
            ),
        ];
        for (vertices, expected) in cases {
            assert_eq!(Footprint::polygon(vertices), Err(expected), "{vertices:?}");
        }
        assert!(
            Footprint::polygon(&octagon[..8]).is_ok(),
            "8 vertices are allowed"
        );
        assert_eq!(
            Footprint::rectangle(1.0, -0.5, 0.2),
            Err(NonPositiveSize {
                what: "width",
                value: -0.5
            })
        );
        assert_eq!(
            Footprint::rectangle(0.0, 0.5, 0.2),
            Err(NonPositiveSize {
                what: "length",
                value: 0.0
            })
        );
        assert_eq!(Footprint::rectangle(1.0, 0.5, f64::NAN), Err(NonFinite));
        assert_eq!(
            Footprint::rectangle(f64::INFINITY, 0.5, 0.0),
            Err(NonFinite)
        );
    }

    #[test]
    fn error_messages_say_what_is_wrong() {
        let msg = |e: FootprintError| e.to_string();
        assert!(msg(FootprintError::TooFewVertices(2)).contains("2 vertices"));
        assert!(msg(FootprintError::TooManyVertices(9)).contains("at most 8"));
        assert!(msg(FootprintError::NotConvex).contains("convex"));
        assert!(msg(FootprintError::NonFinite).contains("NaN"));
        let size = FootprintError::NonPositiveSize {
            what: "width",
            value: -0.5,
        };
        assert_eq!(msg(size), "footprint width must be positive, got -0.5 m");
    }

    #[test]
    fn non_finite_queries_do_not_panic() {
        let fp = hunter();
        let nan = f64::NAN;
        assert!(
            fp.signed_distance(Pose::default(), Vector2::new(nan, 0.0))
                .is_nan()
        );
        assert!(
            fp.signed_distance(Pose::new(0.0, 0.0, nan), Vector2::zeros())
                .is_nan()
        );
        for x in [f64::INFINITY, f64::NEG_INFINITY, f64::MAX] {
            let _ = fp.signed_distance_grad(Pose::new(x, 0.0, 0.0), Vector2::new(0.0, x));
        }
    }
}
