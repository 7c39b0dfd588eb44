//! Choice of the K nearest obstacle points at each predicted pose, by exact signed distance.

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

/// Writes the up to `out.len()` points nearest to `footprint` at `pose` into `out`, nearest
/// first, and returns how many were written. Points are culled with the footprint's
/// circumradius before the exact distance is computed; no allocation.
pub fn nearest(
    footprint: &Footprint,
    pose: Pose,
    points: &[Vector2<f64>],
    out: &mut [NearPoint],
) -> usize {
    let k = out.len();
    let mut count = 0;
    let centre = Vector2::new(pose.x, pose.y);
    let radius = footprint.circumradius();
    for (index, p) in points.iter().enumerate() {
        if count == k && (p - centre).norm() - radius >= out[k - 1].distance {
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
    for near in &mut out[..count] {
        let (distance, grad) = footprint.signed_distance_grad(pose, points[near.index]);
        near.distance = distance;
        near.grad = grad;
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn picks_the_k_nearest_like_a_full_sort() {
        let fp = Footprint::rectangle(0.98, 0.745, 0.165).unwrap();
        let pose = Pose::new(0.3, -0.2, 0.7);
        let mut rng = crate::test_rng::Rng(12345);
        let points: Vec<_> = (0..256)
            .map(|_| Vector2::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0)))
            .collect();
        let mut out = [NearPoint {
            index: 0,
            distance: 0.0,
            grad: Vector3::zeros(),
        }; 10];
        assert_eq!(nearest(&fp, pose, &points, &mut out), 10);
        let mut all: Vec<f64> = points
            .iter()
            .map(|p| fp.signed_distance(pose, *p))
            .collect();
        all.sort_by(f64::total_cmp);
        for (near, want) in out.iter().zip(&all) {
            assert!((near.distance - want).abs() < 1e-12);
        }
        assert_eq!(nearest(&fp, pose, &points[..3], &mut out), 3);
    }
}
