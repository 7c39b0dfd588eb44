//! Table II's trials: a deviated P⁽⁰⁾ per trial, repaired (or not) by each method.
//!
//! **Deviation.** For a bin [lo, hi) and P* = (q_s*, p_v*, η*), each coordinate is drawn
//! independently as `P0_i = P*_i · (1 + s_i·u_i)` with a random sign `s_i = ±1` (each with
//! probability ½) and a magnitude `u_i` uniform in [lo, hi), so `|P0_i − P*_i| / P*_i = u_i`
//! lies in the bin; the result is clipped into the table bounds (which the grid keeps far
//! from: P* ≤ 31.6, bounds [0, 100]). d_max and d_min stay at the table defaults. The draws
//! come from [`Rng::keyed`]`(seed, scenario index, bin index, trial index)`, so every method
//! sees the same P⁽⁰⁾ in a trial, and a trial's P⁽⁰⁾ does not depend on the others, on the
//! job count or on which methods run.
//!
//! **Methods.** SERP (ILAD) = [`Ase`](serp_core::ase::Ase) with the default settings (Y = 20,
//! lr, IL at k = 5, 10, 15) and the [`OfflineAdvisor`]; AD-only = the same with no IL epoch
//! (`il_every` = 100 > Y); IL-only = the advisor at every epoch k ≥ 1 (`il_every` = 1; epoch
//! 0 is AD, as the loop never advises before it has a gradient history); frozen = P⁽⁰⁾ only.
//!
//! **Metrics.** SR = fraction of trials verified within Y epochs (frozen: the first drive
//! passes). MAEC (mean adaptation epoch count), printed both ways: over all trials, counting
//! a trial verified by P⁽⁰⁾ as 0 and an exhausted (or broken) one as Y; and over the
//! verified trials only. A trial whose episode cannot be carried out (an [`EpisodeError`],
//! e.g. a failed re-solve) counts as a failure with Y epochs and keeps its error text.

use crate::rng::Rng;
use crate::scenarios::{Named, thresholds};
use serde::Serialize;
use serp_core::ase::episode::{self, EpisodeError};
use serp_core::ase::{AseSettings, FailureDetector, OfflineAdvisor, Tunables, weights_to_array};
use serp_core::params::ParamId;
use serp_core::sensitivity::LossWeights;

/// IL period that puts no IL epoch within Y = 20 (the table's largest `il_every`).
const NO_IL: usize = 100;

/// A way of adapting P⁽⁰⁾.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// ASE with AD and IL (ILAD).
    Serp,
    /// ASE with AD epochs only.
    AdOnly,
    /// ASE with IL at every epoch after the first.
    IlOnly,
    /// No adaptation.
    Frozen,
}

impl Method {
    /// All, in table order.
    pub const ALL: [Method; 4] = [Method::Serp, Method::AdOnly, Method::IlOnly, Method::Frozen];

    /// Column name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Serp => "SERP (ILAD)",
            Method::AdOnly => "AD-only",
            Method::IlOnly => "IL-only",
            Method::Frozen => "frozen",
        }
    }

    /// The epoch loop's settings, or none for [`Method::Frozen`].
    pub fn settings(self) -> Option<AseSettings> {
        let base = AseSettings::default();
        match self {
            Method::Serp => Some(base),
            Method::AdOnly => Some(AseSettings {
                il_every: NO_IL,
                ..base
            }),
            Method::IlOnly => Some(AseSettings {
                il_every: 1,
                ..base
            }),
            Method::Frozen => None,
        }
    }

    /// Y, the epoch budget counted for a failed trial (0 for frozen).
    pub fn budget(self) -> usize {
        self.settings().map_or(0, |s| s.epochs)
    }
}

/// A relative-deviation bin [lo, hi) (fractions, 0.3 = 30 %).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Bin {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

impl Bin {
    /// Table II's bins: 0–30 %, 30–60 %, 60–90 %.
    pub const TABLE2: [Bin; 3] = [
        Bin { lo: 0.0, hi: 0.3 },
        Bin { lo: 0.3, hi: 0.6 },
        Bin { lo: 0.6, hi: 0.9 },
    ];

    /// "0–30 %".
    pub fn label(&self) -> String {
        format!("{:.0}–{:.0} %", self.lo * 100.0, self.hi * 100.0)
    }
}

/// P⁽⁰⁾ for a trial (module doc), `keys` = (seed, scenario, bin, trial).
pub fn deviate(pstar: [f64; 3], bin: Bin, keys: [u64; 4]) -> Tunables {
    let mut rng = Rng::keyed(&keys);
    let mut t = Tunables::default();
    let ids = [ParamId::QS, ParamId::PV, ParamId::Eta];
    let mut v = [0.0; 3];
    for ((x, p), id) in v.iter_mut().zip(pstar).zip(ids) {
        let sign = rng.sign();
        let u = if bin.hi > bin.lo {
            rng.uniform(bin.lo, bin.hi)
        } else {
            bin.lo
        };
        let spec = id.spec();
        *x = (p * (1.0 + sign * u)).clamp(spec.min, spec.max);
    }
    (t.q_s, t.p_v, t.eta) = (v[0], v[1], v[2]);
    t
}

/// What to run for one trial.
#[derive(Clone, Debug)]
pub struct Job {
    /// Index into the scenario list.
    pub scenario: usize,
    /// Index into the bin list.
    pub bin: usize,
    /// Trial index within the bin.
    pub trial: usize,
    /// The method.
    pub method: Method,
    /// P⁽⁰⁾.
    pub p0: Tunables,
}

/// P and the loss weights in force at one point of an episode: after epoch `k`, or P⁽⁰⁾
/// with the initial weights for `k` = none.
#[derive(Clone, Debug, Serialize)]
pub struct EpochPoint {
    /// The epoch, none for the start.
    pub k: Option<usize>,
    /// "ad" or "il" (none for the start).
    pub kind: Option<String>,
    /// q_s, p_v, η, then the loss weights α, β, γ, ω.
    pub values: [f64; 7],
}

/// Names of [`EpochPoint::values`].
pub const POINT_NAMES: [&str; 7] = ["q_s", "p_v", "eta", "alpha", "beta", "gamma", "omega"];

/// One trial's result.
#[derive(Clone, Debug, Serialize)]
pub struct Trial {
    /// Scenario name.
    pub scenario: String,
    /// Bin label.
    pub bin: String,
    /// Trial index within the bin.
    pub trial: usize,
    /// The method.
    pub method: Method,
    /// P⁽⁰⁾ (q_s, p_v, η).
    pub p0: [f64; 3],
    /// Verified within the budget.
    pub verified: bool,
    /// Epochs used (0 if P⁽⁰⁾ passed; Y if exhausted or broken).
    pub epochs: usize,
    /// The verified P (q_s, p_v, η, d_max, d_min).
    pub verified_params: Option<[f64; 5]>,
    /// The first drive's failure, in words.
    pub first_failure: Option<String>,
    /// Why the episode could not be carried out.
    pub error: Option<String>,
    /// P and weights over the epochs (ASE methods only).
    pub path: Vec<EpochPoint>,
    /// Wall time of the trial [s].
    pub wall_s: f64,
}

/// Runs one trial.
pub fn run(job: &Job, named: &Named, bin: Bin) -> Trial {
    let began = std::time::Instant::now();
    let mut trial = Trial {
        scenario: named.name.clone(),
        bin: bin.label(),
        trial: job.trial,
        method: job.method,
        p0: [job.p0.q_s, job.p0.p_v, job.p0.eta],
        verified: false,
        epochs: job.method.budget(),
        verified_params: None,
        first_failure: None,
        error: None,
        path: Vec::new(),
        wall_s: 0.0,
    };
    if let Err(e) = fill(&mut trial, job, named) {
        trial.error = Some(e.to_string());
    }
    trial.wall_s = began.elapsed().as_secs_f64();
    trial
}

/// The episode's results into `trial`.
fn fill(trial: &mut Trial, job: &Job, named: &Named) -> Result<(), EpisodeError> {
    let mut detector = FailureDetector::new(thresholds(), 50).map_err(EpisodeError::Detector)?;
    let weights = LossWeights::default();
    let Some(settings) = job.method.settings() else {
        let mut s = named.scenario.clone();
        s.params = job.p0.apply(&s.params).map_err(EpisodeError::Param)?;
        let a = episode::attempt(&s, &mut detector)?;
        trial.verified = a.verified();
        trial.verified_params = trial.verified.then(|| job.p0.to_array());
        trial.first_failure = a.failure.map(|f| f.summary());
        return Ok(());
    };
    let e = episode::run_episode(
        &named.scenario,
        job.p0,
        weights,
        settings,
        &mut detector,
        &OfflineAdvisor,
    )?;
    trial.verified = e.verified.is_some();
    trial.epochs = e.epochs();
    trial.verified_params = e.verified.map(|p| p.to_array());
    trial.first_failure = e.first.failure.as_ref().map(|f| f.summary());
    trial.path = std::iter::once(point(None, None, &job.p0, &weights))
        .chain(e.history.iter().map(|r| {
            let kind = format!("{:?}", r.kind).to_lowercase();
            point(Some(r.k), Some(kind), &r.params, &r.weights)
        }))
        .collect();
    Ok(())
}

fn point(k: Option<usize>, kind: Option<String>, p: &Tunables, w: &LossWeights) -> EpochPoint {
    let w = weights_to_array(w);
    EpochPoint {
        k,
        kind,
        values: [p.q_s, p.p_v, p.eta, w[0], w[1], w[2], w[3]],
    }
}

/// SR and both MAECs of a set of trials of one method.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Rates {
    /// Trials.
    pub trials: usize,
    /// Success rate (0–1).
    pub sr: f64,
    /// Mean epochs over all trials (failures count as Y).
    pub maec_all: f64,
    /// Mean epochs over the verified trials (none if no trial verified).
    pub maec_verified: Option<f64>,
}

impl Rates {
    /// The rates of `trials`.
    pub fn of<'a>(trials: impl IntoIterator<Item = &'a Trial>) -> Rates {
        let (mut n, mut ok, mut epochs, mut epochs_ok) = (0usize, 0usize, 0usize, 0usize);
        for t in trials {
            n += 1;
            epochs += t.epochs;
            if t.verified {
                ok += 1;
                epochs_ok += t.epochs;
            }
        }
        if n == 0 {
            return Rates::default();
        }
        Rates {
            trials: n,
            sr: ok as f64 / n as f64,
            maec_all: epochs as f64 / n as f64,
            maec_verified: (ok > 0).then(|| epochs_ok as f64 / ok as f64),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deviations_lie_in_their_bin_with_both_signs() {
        let pstar = [1.0, 3.0, 10.0];
        let mut signs = [0usize; 2];
        for trial in 0..200 {
            let p = deviate(pstar, Bin::TABLE2[2], [1, 0, 2, trial]);
            for (x, s) in [p.q_s, p.p_v, p.eta].into_iter().zip(pstar) {
                let rel = (x - s) / s;
                assert!((0.6..0.9).contains(&rel.abs()), "{rel}");
                signs[usize::from(rel > 0.0)] += 1;
            }
            assert_eq!((p.d_max, p.d_min), (0.5, 0.1));
        }
        assert!(signs.iter().all(|&n| n > 200), "{signs:?}");
        assert_eq!(
            deviate(pstar, Bin { lo: 0.0, hi: 0.0 }, [0; 4]),
            Tunables {
                q_s: 1.0,
                p_v: 3.0,
                eta: 10.0,
                ..Tunables::default()
            }
        );
    }

    #[test]
    fn methods_differ_only_in_il_epochs() {
        let s = Method::Serp.settings().unwrap();
        assert!(s.is_il(5) && !s.is_il(4));
        let ad = Method::AdOnly.settings().unwrap();
        assert!((0..=ad.epochs).all(|k| !ad.is_il(k)));
        let il = Method::IlOnly.settings().unwrap();
        assert!((1..=il.epochs).all(|k| il.is_il(k)));
        assert_eq!(
            (Method::Frozen.settings(), Method::Frozen.budget()),
            (None, 0)
        );
    }

    #[test]
    fn maec_is_reported_over_all_trials_and_over_successes() {
        let t = |verified, epochs| Trial {
            scenario: String::new(),
            bin: String::new(),
            trial: 0,
            method: Method::Serp,
            p0: [1.0; 3],
            verified,
            epochs,
            verified_params: None,
            first_failure: None,
            error: None,
            path: Vec::new(),
            wall_s: 0.0,
        };
        let r = Rates::of(&[t(true, 4), t(false, 20), t(true, 0), t(true, 8)]);
        assert_eq!(r.trials, 4);
        assert_eq!(r.sr, 0.75);
        assert_eq!(r.maec_all, 8.0);
        assert_eq!(r.maec_verified, Some(4.0));
        assert_eq!(Rates::of(&[]).maec_verified, None);
    }
}
