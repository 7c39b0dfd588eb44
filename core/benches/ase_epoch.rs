//! Compute per ASE epoch (`cargo bench -p serp-core --bench ase_epoch`), the figure the
//! daemon spends on the control thread and the ASE thread when a failure fires, advisor
//! latency excluded (the offline rules take microseconds; an LLM's wait is not compute).
//!
//! The scene is the one of `tests/ase.rs`: a Hunter 2.0 with NeuPAN's weights (η = 10,
//! d_max = 1 m) stalls before a 1.2 m gap. The drive is run once to the stall; then, 500
//! times each, on the MPC solved at the failing tick: the evaluation (re-solve + exact
//! gradient + the AD line search's re-solves, `Ase::evaluate`), an AD epoch (`Ase::next` at k = 0) and an IL epoch with the
//! offline advisor (`Ase::next` at k = 1, IL at every epoch). Prints median / p99 / max in
//! ms and one JSON line. A plain binary (`harness = false`).

use serde_json::json;
use serp_core::ase::episode::{attempt, failing_tick};
use serp_core::ase::{
    Ase, AseSettings, EpochInput, Evaluation, Failure, FailureDetector, FailureThresholds,
    OfflineAdvisor, Outcome, Tunables,
};
use serp_core::closed_loop::Timing;
use serp_core::mpc::Mpc;
use serp_core::sensitivity::{LossWeights, Sensitivity};
use serp_core::vehicle::VehicleProfile;
use serp_core::world::World;
use std::process::ExitCode;
use std::time::Instant;

const RUNS: usize = 500;
/// Target compute per epoch [ms] (issue 5).
const TARGET_MS: f64 = 10.0;

fn main() -> ExitCode {
    let mut w = World::default();
    w.wall((-1.0, -1.25), (16.0, -1.25));
    w.wall((-1.0, 1.25), (16.0, 1.25));
    w.rect((6.0, 0.6), (6.4, 1.25));
    w.rect((6.0, -1.25), (6.4, -0.6));
    let robot = match VehicleProfile::hunter2().robot_model() {
        Ok(r) => r,
        Err(e) => return fail(&format!("Hunter profile: {e}")),
    };
    let mut s = w.scenario(
        robot,
        &[(0.0, 0.0), (14.0, 0.0)],
        (0.0, 0.0, 0.0),
        (14.0, 0.0, 0.0),
    );
    (s.params.eta, s.params.d_max, s.max_steps) = (10.0, 1.0, 400);
    let thresholds = FailureThresholds {
        goal_time: 30.0,
        ..FailureThresholds::default()
    };
    let Ok(mut detector) = FailureDetector::new(thresholds, 50) else {
        return fail("detector");
    };
    let failure = match attempt(&s, &mut detector).map(|a| a.failure) {
        Ok(Some(f)) => f,
        other => return fail(&format!("the NeuPAN weights did not stall: {other:?}")),
    };
    let Ok(mut mpc) = failing_tick(&s, &failure) else {
        return fail("failing tick");
    };
    let mut sens = Sensitivity::new(&mpc);
    let p0 = Tunables::of(&s.params);
    let il_every_epoch = AseSettings {
        il_every: 1,
        ..AseSettings::default()
    };
    let (mut eval, mut ad, mut il) = (vec![], vec![], vec![]);
    for _ in 0..RUNS {
        let Some(ev) = timed(&mut eval, || {
            fresh(p0, il_every_epoch)
                .evaluate(&mut mpc, &mut sens, s.goal)
                .ok()
        }) else {
            return fail("evaluation failed");
        };
        let mut ase = fresh(p0, il_every_epoch);
        if timed(&mut ad, || epoch(&mut ase, &failure, ev)).is_none()
            || ase.record(Outcome::Failed(failure.kind)).is_err()
            || timed(&mut il, || epoch(&mut ase, &failure, ev)).is_none()
        {
            return fail("epoch refused");
        }
    }
    report(
        &mpc,
        [
            ("evaluate", eval),
            ("AD epoch", ad),
            ("IL epoch (offline)", il),
        ],
    )
}

/// A new loop from `p0` with the default loss weights.
fn fresh(p0: Tunables, settings: AseSettings) -> Ase {
    Ase::new(p0, LossWeights::default(), settings).expect("the table's values start a loop")
}

/// One epoch after `failure`; `None` if refused.
fn epoch(ase: &mut Ase, failure: &Failure, evaluation: Evaluation) -> Option<()> {
    let input = EpochInput {
        failure,
        evaluation,
    };
    ase.next(&input, &OfflineAdvisor).ok().map(drop)
}

/// Runs `f`, appending its time [ms] to `times`.
fn timed<R>(times: &mut Vec<f64>, f: impl FnOnce() -> Option<R>) -> Option<R> {
    let began = Instant::now();
    let r = f();
    times.push(began.elapsed().as_secs_f64() * 1e3);
    r
}

fn report(mpc: &Mpc, parts: [(&str, Vec<f64>); 3]) -> ExitCode {
    let layout = mpc.layout();
    println!("ASE epoch compute, T = {}, {RUNS} runs [ms]", layout.t);
    println!("{:<20} {:>8} {:>8} {:>8}", "part", "median", "p99", "max");
    let mut summary = serde_json::Map::new();
    let mut p99 = Vec::new();
    for (name, mut times) in parts {
        let t = Timing::of(&mut times);
        println!("{name:<20} {:>8.3} {:>8.3} {:>8.3}", t.median, t.p99, t.max);
        summary.insert(
            name.into(),
            json!({"median": t.median, "p99": t.p99, "max": t.max}),
        );
        p99.push(t.p99);
    }
    // An epoch is one evaluation and one step, the IL step being the dearer one.
    let worst = p99[0] + p99[1].max(p99[2]);
    println!("evaluate + IL epoch p99: {worst:.3} ms (target ≤ {TARGET_MS} ms)");
    println!("{}", json!({"ase_epoch_ms": summary, "p99_sum": worst}));
    ExitCode::SUCCESS
}

fn fail(why: &str) -> ExitCode {
    eprintln!("ase_epoch: {why}");
    ExitCode::FAILURE
}
