//! Choice of the K obstacle points at each predicted pose, by exact signed distance: the
//! nearest on each side of the footprint's long axis, half of K each (a side with fewer points
//! leaves its share to the other). Taking the K nearest overall would, in a gap barely wider
//! than the robot, pick them all on the nearer jamb; the QP would push the robot away from it
//! into the jamb it cannot see.

use crate::footprint::Footprint;
use crate::kinematics::Pose;
use nalgebra::{Vector2, Vector3};

/// One obstacle point chosen for a horizon step: its signed distance to the footprint at the
/// nominal pose [m] and the gradient of that distance with respect to the pose.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NearPoint {
    /// Index of the point in the tick's input slice.
    pub index: usize,
    /// Signed distance at the nominal pose [m].
    pub distance: f64,
    /// ∂distance/∂(x, y, θ) at the nominal pose.
    pub grad: Vector3<f64>,
}

/// Writes up to `out.len()` points chosen for `footprint` at `pose` into `out` (module doc),
/// nearest first, and returns how many were written. `spare` (at least as long as `out`) is
/// scratch space. Points are culled with the footprint's circumradius before the exact
/// distance is computed; no allocation.
pub fn nearest(
    footprint: &Footprint,
    pose: Pose,
    points: &[Vector2<f64>],
    out: &mut [NearPoint],
    spare: &mut [NearPoint],
) -> usize {
    let k = out.len();
    let (s, c) = pose.theta.sin_cos();
    let left_of = |p: &Vector2<f64>| c * (p.y - pose.y) - s * (p.x - pose.x) >= 0.0;
    let left = select(footprint, pose, points, |p| left_of(p), out);
    let right = select(footprint, pose, points, |p| !left_of(p), &mut spare[..k]);
    // Each side's share is half of K; what one side cannot fill goes to the other.
    let left_share = left.min(k - right.min(k / 2));
    let right_share = right.min(k - left_share);
    out[left_share..left_share + right_share].copy_from_slice(&spare[..right_share]);
    let count = left_share + right_share;
    out[..count].sort_by(|a, b| a.distance.total_cmp(&b.distance));
    for near in &mut out[..count] {
        let (distance, grad) = footprint.signed_distance_grad(pose, points[near.index]);
        near.distance = distance;
        near.grad = grad;
    }
    count
}

/// The up to `out.len()` points passing `keep` nearest to `footprint` at `pose`, nearest
/// first, into `out` (distances only); returns how many.
fn select(
    footprint: &Footprint,
    pose: Pose,
    points: &[Vector2<f64>],
    keep: impl Fn(&Vector2<f64>) -> bool,
    out: &mut [NearPoint],
) -> usize {
    let k = out.len();
    let mut count = 0;
    let centre = Vector2::new(pose.x, pose.y);
    let radius = footprint.circumradius();
    for (index, p) in points.iter().enumerate() {
        if !keep(p) || (count == k && (p - centre).norm() - radius >= out[k - 1].distance) {
            continue;
        }
        let distance = footprint.signed_distance(pose, *p);
        if count == k && distance >= out[k - 1].distance {
            continue;
        }
        let mut slot = count.min(k - 1);
        while slot > 0 && out[slot - 1].distance > distance {
            out[slot] = out[slot - 1];
            slot -= 1;
        }
        out[slot] = NearPoint {
            index,
            distance,
            grad: Vector3::zeros(),
        };
        count = (count + 1).min(k);
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn picks_the_nearest_of_each_side_like_a_full_sort() {
        let fp = Footprint::rectangle(0.98, 0.745, 0.165).unwrap();
        let pose = Pose::new(0.3, -0.2, 0.7);
        let mut rng = crate::test_rng::Rng(12345);
        let points: Vec<_> = (0..256)
            .map(|_| Vector2::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0)))
            .collect();
        let mut out = [NearPoint::default(); 10];
        let mut spare = [NearPoint::default(); 10];
        assert_eq!(nearest(&fp, pose, &points, &mut out, &mut spare), 10);
        let (s, c) = pose.theta.sin_cos();
        let side = |p: &Vector2<f64>| c * (p.y - pose.y) - s * (p.x - pose.x) >= 0.0;
        for left in [true, false] {
            let mut all: Vec<f64> = points
                .iter()
                .filter(|p| side(p) == left)
                .map(|p| fp.signed_distance(pose, *p))
                .collect();
            all.sort_by(f64::total_cmp);
            let got: Vec<f64> = out
                .iter()
                .filter(|n| side(&points[n.index]) == left)
                .map(|n| n.distance)
                .collect();
            assert_eq!(got.len(), 5);
            for (g, want) in got.iter().zip(&all) {
                assert!((g - want).abs() < 1e-12);
            }
        }
        assert!(out.windows(2).all(|w| w[0].distance <= w[1].distance));
        assert_eq!(nearest(&fp, pose, &points[..3], &mut out, &mut spare), 3);
        // All on one side: that side fills every slot.
        let left: Vec<_> = points.iter().copied().filter(side).collect();
        assert_eq!(nearest(&fp, pose, &left, &mut out, &mut spare), 10);
    }
}
