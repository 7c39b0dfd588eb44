//! ASE end to end: failure detection on closed-loop runs, AD on the exact gradient of a real
//! MPC tick, and the demonstration of the paper's local replanning — a Hunter with
//! NeuPAN-like weights stalls before a narrow gap, and ASE epochs (AD + offline IL), each
//! verified by re-running the closed loop from the start, find parameters that pass.

mod common;
#[path = "support/counting_alloc.rs"]
mod counting_alloc;

use common::*;
use counting_alloc::counted;
use nalgebra::Vector2;
use serp_core::ase::failure::Sample;
use serp_core::ase::{
    Ase, AseSettings, EpochInput, EpochKind, EpochRecord, Failure, FailureDetector, FailureKind,
    FailureThresholds, OfflineAdvisor, Outcome, Tunables, episode,
};
use serp_core::closed_loop::Scenario;
use serp_core::kinematics::Control;
use serp_core::kinematics::Pose;
use serp_core::mpc::Mpc;
use serp_core::params::PlannerParams;
use serp_core::sensitivity::{LossWeights, Sensitivity};

/// Width of the gap [m]: 0.23 m each side of the 0.745 m wide Hunter.
const GAP: f64 = 1.2;

/// A 2.5 m corridor along +x, closed at x = 6 m by two boxes that leave a centred gap.
fn gap_world() -> World {
    let mut w = World::default();
    w.wall((-1.0, -1.25), (16.0, -1.25));
    w.wall((-1.0, 1.25), (16.0, 1.25));
    w.rect((6.0, GAP / 2.0), (6.4, 1.25));
    w.rect((6.0, -1.25), (6.4, -GAP / 2.0));
    w
}

/// The Hunter driving the corridor's centre line through the gap with `params`.
fn gap_scenario(w: &World, params: PlannerParams) -> Scenario {
    let path = [(0.0, 0.0), (14.0, 0.0)];
    let mut s = hunter_scenario(w, &path, (0.0, 0.0, 0.0), (14.0, 0.0, 0.0));
    s.params = params;
    s.max_steps = 400;
    s
}

/// NeuPAN's weights (η = 10, d_max = 1 m), otherwise the table defaults.
fn neupan() -> PlannerParams {
    let mut p = PlannerParams::default();
    (p.eta, p.d_max) = (10.0, 1.0);
    p
}

/// Thresholds for a 14 m drive at 1 m/s.
fn thresholds() -> FailureThresholds {
    FailureThresholds {
        goal_time: 30.0,
        ..FailureThresholds::default()
    }
}

/// `verify_plan` from the start: the failure, if any (else the drive arrived).
fn attempt(s: &Scenario, detector: &mut FailureDetector) -> Option<Failure> {
    episode::attempt(s, detector)
        .expect("scenario runs")
        .failure
}

fn print_table(history: &[EpochRecord]) {
    eprintln!(
        "{:>2} {:>2} {:<12} {:>9} {:>8} {:>8} {:>8} | {:>6} {:>6} {:>6} {:>5} {:>5} | {:>4} {:>4} {:>4} {:>4} | outcome",
        "k",
        "",
        "failure",
        "L",
        "dL/dq_s",
        "dL/dp_v",
        "dL/deta",
        "q_s",
        "p_v",
        "eta",
        "d_max",
        "d_min",
        "α",
        "β",
        "γ",
        "ω"
    );
    for r in history {
        let (p, w, g) = (&r.params, &r.weights, &r.gradient);
        eprintln!(
            "{:>2} {:>2} {:<12} {:>9.3} {:>8.3} {:>8.3} {:>8.3} | {:>6.3} {:>6.3} {:>6.3} {:>5.3} {:>5.3} | {:>4.2} {:>4.2} {:>4.2} {:>4.2} | {:?}",
            r.k,
            format!("{:?}", r.kind).to_uppercase(),
            r.failure.name(),
            r.loss,
            g.q_s,
            g.p_v,
            g.eta,
            p.q_s,
            p.p_v,
            p.eta,
            p.d_max,
            p.d_min,
            w.alpha,
            w.beta,
            w.gamma,
            w.omega,
            r.outcome
        );
        eprintln!("      {}", r.reason);
    }
}

/// Local replanning from the NeuPAN stall: ASE epochs, each retried from the start of the
/// course. The epoch history, and the verified P if one was found within Y epochs.
fn self_evolve(settings: AseSettings) -> (Vec<EpochRecord>, Option<Tunables>) {
    let w = gap_world();
    let s = gap_scenario(&w, PlannerParams::default());
    let mut detector = FailureDetector::new(thresholds(), 50).unwrap();
    let p0 = Tunables::of(&neupan());
    let episode = episode::run_episode(
        &s,
        p0,
        LossWeights::default(),
        settings,
        &mut detector,
        &OfflineAdvisor,
    )
    .unwrap();
    let failure = episode.first.failure.as_ref().expect("NeuPAN weights fail");
    assert_eq!(
        failure.kind,
        FailureKind::Stationary,
        "{}",
        failure.summary()
    );
    assert!(failure.context.tick.pose.x < 5.0, "{}", failure.summary());
    eprintln!("P(0) = {p0:?}\n  {}", failure.summary());
    let history = episode.history;
    print_table(&history);
    assert!(history.iter().all(|r| r.status_text().len() <= 50));
    for r in &history {
        // IL at k ∈ X, and at once when AD stalls (only where X is not empty).
        let stalled = r.reason.contains("AD stalled");
        assert!(!stalled || settings.schedules_il(), "epoch {}", r.k);
        assert_eq!(
            r.kind == EpochKind::Il,
            settings.is_il(r.k) || stalled,
            "epoch {}",
            r.k
        );
    }
    assert_eq!(episode.last.verified(), episode.verified.is_some());
    (history, episode.verified)
}

#[test]
fn ase_repairs_neupan_weights_that_stall_before_a_narrow_gap() {
    let settings = AseSettings::default();
    assert_eq!((settings.epochs, settings.il_every), (20, 5));
    let (history, verified) = self_evolve(settings);
    let verified = verified.expect("verified within Y epochs");
    assert!(history.len() <= 20);
    assert_eq!(history.last().unwrap().outcome, Some(Outcome::Verified));
    eprintln!("verified after {} epochs: {verified:?}", history.len());
    // The verified parameters drive the course cleanly, checked independently with parry2d.
    let w = gap_world();
    assert_drives(&gap_scenario(&w, verified.apply(&neupan()).unwrap()), &w);
}

#[test]
fn ad_alone_repairs_the_stall_each_step_lowering_the_failing_ticks_loss() {
    let settings = AseSettings {
        il_every: 100,
        ..AseSettings::default()
    };
    let (history, verified) = self_evolve(settings);
    assert!(history.iter().all(|r| r.kind == EpochKind::Ad));
    // With the normalised line-searched step AD moves η by up to ×1.5 an epoch; with the
    // earlier fixed learning rate (ε = 0.01, a few % per epoch) it took 12 epochs here.
    assert!(verified.is_some(), "AD alone: {} epochs", history.len());
    assert!(history.len() <= 10, "AD alone: {} epochs", history.len());
    let moved: Vec<bool> = history
        .iter()
        .map(|r| !r.reason.contains("P kept"))
        .collect();
    assert!(
        moved.iter().filter(|m| **m).count() * 2 >= history.len(),
        "{moved:?}"
    );
    let (ilad, _) = self_evolve(AseSettings::default());
    assert!(
        ilad.len() <= history.len(),
        "ILAD {} > AD {}",
        ilad.len(),
        history.len()
    );
}

#[test]
fn default_weights_pass_the_gap_without_a_failure() {
    let w = gap_world();
    let mut detector = FailureDetector::new(thresholds(), 50).unwrap();
    let s = gap_scenario(&w, PlannerParams::default());
    assert_eq!(attempt(&s, &mut detector), None);
}

/// The NeuPAN stall and the MPC solved at its failing tick.
fn stalled_tick() -> (Scenario, Failure, Mpc) {
    let w = gap_world();
    let s = gap_scenario(&w, neupan());
    let mut detector = FailureDetector::new(thresholds(), 50).unwrap();
    let failure = attempt(&s, &mut detector).expect("NeuPAN weights fail");
    let mpc = episode::failing_tick(&s, &failure).unwrap();
    (s, failure, mpc)
}

#[test]
fn ad_descends_on_the_real_loss_as_the_gradient_predicts() {
    let (s, failure, mut mpc) = stalled_tick();
    let mut sens = Sensitivity::new(&mpc);
    let settings = AseSettings {
        lr: 1e-3,
        il_every: 100,
        ..AseSettings::default()
    };
    let mut ase = Ase::new(Tunables::of(&s.params), LossWeights::default(), settings).unwrap();
    let mut previous = ase.evaluate(&mut mpc, &mut sens, s.goal).unwrap();
    for _ in 0..10 {
        let before = *ase.params();
        let input = EpochInput {
            failure: &failure,
            evaluation: previous,
        };
        let epoch = ase.next(&input, &OfflineAdvisor).unwrap();
        assert_eq!(epoch.kind, EpochKind::Ad);
        ase.record(Outcome::Failed(failure.kind)).unwrap();
        // Re-solved at the same tick with the new P (finite difference along the step).
        // Where the solution sits on a kink (tied nearest points at the stall), the gradient
        // is one element of the generalised gradient: it still predicts a descent, but the
        // change only within a factor of two.
        let smooth = sens.kinks() == 0;
        let now = ase.evaluate(&mut mpc, &mut sens, s.goal).unwrap();
        let g = previous.at.grad;
        let step = [
            epoch.params.q_s - before.q_s,
            epoch.params.p_v - before.p_v,
            epoch.params.eta - before.eta,
        ];
        let predicted = g.q_s * step[0] + g.p_v * step[1] + g.eta * step[2];
        let actual = now.at.loss - previous.at.loss;
        eprintln!(
            "L {:.6} -> {:.6}: change {actual:.3e}, predicted {predicted:.3e}, {} kinks",
            previous.at.loss,
            now.at.loss,
            sens.kinks()
        );
        // The line search saw this very loss on this tick.
        assert!((now.at.loss - previous.descent.loss).abs() <= 1e-9 * now.at.loss.abs().max(1.0));
        assert!(actual < 0.0, "not a descent: {actual}");
        let ratio = actual / predicted;
        let close = if smooth {
            (ratio - 1.0).abs() <= 0.1
        } else {
            (0.5..=2.0).contains(&ratio)
        };
        assert!(close, "{actual} vs {predicted} (smooth: {smooth})");
        previous = now;
    }
}

#[test]
fn observing_a_tick_allocates_nothing() {
    let mut detector = FailureDetector::new(FailureThresholds::default(), 16).unwrap();
    let points = [Vector2::new(3.0, 1.0); 64];
    let sample = |i: usize| Sample {
        time: i as f64 * 0.05,
        pose: Pose::new(i as f64 * 0.05, 0.0, 0.0),
        speed: 1.0,
        command: Control { v: 1.0, steer: 0.0 },
        clearance: 0.8,
        obstacles: &points,
        goal_distance: Some(10.0),
        target_seen: None,
        loss: Some(3.0),
    };
    let (fired, allocations) =
        counted(|| (0..200).any(|i| detector.observe(&sample(i)).unwrap().is_some()));
    assert!(!fired);
    assert_eq!(allocations, 0);
}
