//! A realistic IL situation: a Hunter-sized robot wedged in front of a narrow gap after
//! five gradient epochs.

use nalgebra::Vector2;
use serp_core::ase::failure::Sample;
use serp_core::ase::{
    AdvisorContext, EpochKind, EpochRecord, Failure, FailureDetector, FailureKind,
    FailureThresholds, Outcome, Tunables,
};
use serp_core::footprint::Footprint;
use serp_core::kinematics::{Control, Pose};
use serp_core::sensitivity::{LossGradient, LossWeights, ParamGradient};

/// The failure and the epochs before it.
pub struct Situation {
    /// The failure of the last attempt, with its context.
    pub failure: Failure,
    /// The failed epochs so far, oldest first.
    pub history: Vec<EpochRecord>,
}

/// P in force: NeuPAN's clearance-heavy weights.
pub fn params() -> Tunables {
    Tunables {
        q_s: 1.0,
        p_v: 1.0,
        eta: 10.0,
        d_max: 1.0,
        d_min: 0.1,
    }
}

/// The robot's footprint: 0.98 m × 0.75 m, reference point 0.2 m ahead of the rear.
pub fn footprint() -> Footprint {
    Footprint::rectangle(0.98, 0.75, 0.2).expect("a valid rectangle")
}

impl Situation {
    /// Stationary at (4.0, 1.0) heading 0.1 rad, 0.35 m from the posts of a gap, as core's
    /// failure detector reports it: 3 s of driving up at 0.8 m/s (10 Hz), then standing
    /// still until the stall time (5 s) runs out. Five gradient epochs have failed since.
    pub fn wedged() -> Self {
        let posts = [
            Vector2::new(5.2, 0.3),
            Vector2::new(4.9, 1.45),
            Vector2::new(3.0, 2.6),
            Vector2::new(4.95, 0.5),
            Vector2::new(5.1, 1.6),
        ];
        let mut detector =
            FailureDetector::new(FailureThresholds::default(), 100).expect("valid thresholds");
        detector.begin(params());
        let failure = (0..200)
            .find_map(|i| {
                let back = 0.08 * 30usize.saturating_sub(i) as f64;
                let speed = if i < 30 { 0.8 } else { 0.01 };
                let sample = Sample {
                    time: 20.0 + i as f64 * 0.1,
                    pose: Pose::new(4.0 - back, 1.0 - 0.1 * back, 0.1),
                    speed,
                    command: Control {
                        v: speed,
                        steer: 0.02,
                    },
                    clearance: 0.35 + back,
                    obstacles: &posts,
                    goal_distance: Some(6.2 + back),
                    target_seen: None,
                    loss: Some(41.5),
                };
                detector.observe(&sample).expect("a valid sample").cloned()
            })
            .expect("the stall is detected");
        assert_eq!(failure.kind, FailureKind::Stationary);
        // AD nudged q_s, p_v down and eta up a little each time, the loss fell slowly.
        let history = vec![
            ad_epoch(0, 48.0, [0.98, 0.96, 10.1]),
            ad_epoch(1, 46.1, [0.97, 0.93, 10.2]),
            ad_epoch(2, 44.0, [0.95, 0.9, 10.3]),
            ad_epoch(3, 42.8, [0.98, 0.95, 10.1]),
            ad_epoch(4, 42.0, [1.0, 1.0, 10.0]),
        ];
        Situation { failure, history }
    }

    /// The advisor's view at epoch 5 (an IL epoch with il_every = 5).
    pub fn context(&self) -> AdvisorContext<'_> {
        AdvisorContext {
            epoch: self.history.len(),
            failure: &self.failure,
            params: params(),
            weights: LossWeights::default(),
            initial: params(),
            evaluation: LossGradient {
                loss: 41.5,
                grad: ParamGradient {
                    q_s: 0.7,
                    p_v: 1.8,
                    eta: -0.5,
                    d_max: -3.1,
                    d_min: 0.0,
                },
            },
            step_max: 2.0,
            history: &self.history,
        }
    }
}

/// A failed AD epoch `k` with loss `loss` that proposed these (q_s, p_v, η).
fn ad_epoch(k: usize, loss: f64, [q_s, p_v, eta]: [f64; 3]) -> EpochRecord {
    let gradient = ParamGradient {
        q_s: 0.8,
        p_v: 1.9,
        eta: -0.4,
        d_max: -3.0,
        d_min: 0.0,
    };
    EpochRecord {
        k,
        kind: EpochKind::Ad,
        failure: FailureKind::Stationary,
        loss,
        gradient,
        params: Tunables {
            q_s,
            p_v,
            eta,
            ..params()
        },
        weights: LossWeights::default(),
        outcome: Some(Outcome::Failed(FailureKind::Stationary)),
        reason: format!("AD step {k}"),
    }
}
