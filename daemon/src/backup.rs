//! Backing up before a retry.
//!
//! A stall in front of a gap barely wider than the robot is often geometric: a car-like
//! robot that arrives 0.2 m off the gap's centre line cannot shift sideways in the last
//! decimetre, whatever its cost weights, and its MPC (a few seconds of horizon, no
//! reversing manoeuvres) will not plan the way back. So after a stall or a near collision
//! the retry starts with a straight reverse of `ASE_BACKUP_DIST` at [`SPEED`]: the new
//! parameters then get room to approach again. The reverse ends early when going further
//! back would bring the footprint closer than `ASE_CLEAR_MIN` to something that is already
//! nearer than where the robot stands (an obstacle behind), or after a time limit (a robot
//! that does not move).

use serp_core::kinematics::{Control, Pose};

/// Reversing speed [m/s].
pub const SPEED: f64 = 0.2;

/// Time allowed beyond `dist / SPEED` before the reverse gives up [s].
const SLACK: f64 = 2.0;

/// One reverse manoeuvre, started at the first tick it commands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Backup {
    dist: f64,
    start: Option<(f64, Pose)>,
}

/// Why a reverse ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Ended {
    /// It reversed the whole distance [m].
    Done(f64),
    /// Something behind: it stopped after this distance [m].
    Blocked(f64),
    /// The time limit passed after this distance [m].
    Timeout(f64),
}

impl std::fmt::Display for Ended {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Ended::Done(d) => write!(f, "reversing {d:.2} m"),
            Ended::Blocked(d) => write!(f, "reversing {d:.2} m: blocked behind"),
            Ended::Timeout(d) => write!(f, "reversing {d:.2} m: time limit"),
        }
    }
}

impl Backup {
    /// A reverse of `dist` [m].
    pub fn new(dist: f64) -> Self {
        Backup { dist, start: None }
    }

    /// The command at time `now` [s] and `pose`, where the footprint's clearance is `here`
    /// and `behind` a little further back [m]; `Err` once the reverse is over.
    pub fn command(
        &mut self,
        now: f64,
        pose: Pose,
        (here, behind): (f64, f64),
        clear_min: f64,
    ) -> Result<Control, Ended> {
        let (t0, p0) = *self.start.get_or_insert((now, pose));
        let moved = (pose.x - p0.x).hypot(pose.y - p0.y);
        if moved >= self.dist {
            return Err(Ended::Done(moved));
        }
        if behind < clear_min && behind < here {
            return Err(Ended::Blocked(moved));
        }
        if now - t0 > self.dist / SPEED + SLACK {
            return Err(Ended::Timeout(moved));
        }
        Ok(Control {
            v: -SPEED,
            steer: 0.0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLEAR: (f64, f64) = (1.0, 1.0);

    #[test]
    fn it_reverses_straight_until_the_distance_is_covered() {
        let mut b = Backup::new(1.0);
        let mut x = 5.0;
        let mut t = 0.0;
        loop {
            match b.command(t, Pose::new(x, 0.0, 0.0), CLEAR, 0.05) {
                Ok(c) => {
                    assert_eq!((c.v, c.steer), (-SPEED, 0.0));
                    x += c.v * 0.02;
                    t += 0.02;
                }
                Err(e) => {
                    assert!(
                        matches!(e, Ended::Done(d) if (1.0..1.01).contains(&d)),
                        "{e:?}"
                    );
                    break;
                }
            }
        }
        assert!((3.99..=4.0).contains(&x), "{x}");
    }

    #[test]
    fn something_behind_or_no_motion_ends_it_early() {
        let mut b = Backup::new(1.0);
        let at = Pose::new(0.0, 0.0, 0.0);
        assert!(
            b.command(0.0, at, (0.05, 0.2), 0.1).is_ok(),
            "nearer in front: go"
        );
        assert_eq!(
            b.command(0.1, at, (0.3, 0.04), 0.1),
            Err(Ended::Blocked(0.0))
        );
        // At a door frame (5 cm each side) reversing does not get closer: not blocked.
        let mut b = Backup::new(1.0);
        assert!(b.command(0.0, at, (0.05, 0.05), 0.1).is_ok());
        assert!(b.command(6.9, at, (0.05, 0.05), 0.1).is_ok());
        assert_eq!(
            b.command(7.1, at, (0.05, 0.05), 0.1),
            Err(Ended::Timeout(0.0))
        );
    }
}
