//! The one parameter table: name, unit, bounds, default and meaning of every planner tunable.
//!
//! MAVLink PARAM, config files, field dumps and ASE all read [`TABLE`]; nothing else states a
//! default or a bound. Names are MAVLink-safe (≤ 16 ASCII characters); `key` is the config-file
//! (TOML) spelling. The MPC cost uses the paper's *linear* weight convention:
//! `q_s‖s−s*‖² + p_v(v−v*)² − η·d` (NeuPAN's code squares q_s and p_u instead).

use serde::{Deserialize, Serialize};
use std::fmt;

/// Identifies one tunable; the discriminant is its fixed index in [`TABLE`] (MAVLink param_index).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ParamId {
    /// State-tracking weight q_s.
    QS,
    /// Speed-tracking weight p_v.
    PV,
    /// Clearance reward weight η.
    Eta,
    /// Upper bound of the distance variable d_h.
    DMax,
    /// Lower bound of the distance variable d_h (safety margin).
    DMin,
    /// Exact-penalty weight ρ on the clearance shortfall below d_min.
    Rho,
    /// Proximal weight bk towards the previous solution.
    Bk,
    /// Horizon length T.
    Horizon,
    /// Step length of the horizon.
    Dt,
    /// Obstacle points per horizon step K.
    PointsPerStep,
    /// Maximum obstacle points accepted per tick.
    MaxPoints,
    /// Re-linearisation passes per tick.
    Passes,
    /// Early-exit threshold of the re-linearisation passes.
    RelinTol,
    /// Interior-point tolerance.
    Tolerance,
    /// Interior-point iteration cap.
    MaxIter,
    /// ASE: time limit for reaching a local goal.
    GoalTime,
    /// ASE: how long the robot must stand still before it counts as stationary.
    StallTime,
    /// ASE: speed below which the robot may count as stationary.
    StallSpeed,
    /// ASE: displacement below which the robot may count as stationary.
    StallDist,
    /// ASE: clearance below which a tick counts as a near collision.
    ClearMin,
    /// ASE: most self-evolution epochs Y before global replanning.
    Epochs,
    /// ASE: first trial step of the AD line search (log-factor of the steepest value).
    LearningRate,
    /// ASE: spacing of the IL epochs (X = its positive multiples).
    IlEvery,
    /// ASE: largest factor one epoch may change a tuned value or loss weight by.
    StepMax,
    /// ASE: progress towards the goal past a failure that verifies the retry.
    PassDist,
    /// ASE: how far the robot reverses after a stall or near collision before a retry.
    BackupDist,
    /// Global planner: clearance kept beyond the footprint on every side.
    PlanMargin,
    /// ASE: window over which the goal must be approached (oscillation test).
    ProgressTime,
    /// ASE: how much closer to the goal the robot must get within that window.
    ProgressDist,
}

/// When a change to a parameter can take effect.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scope {
    /// Applied to the running MPC at the next tick.
    Live,
    /// Changes buffer sizes or the QP's sparsity: takes effect when the MPC is rebuilt.
    Restart,
}

/// One row of the parameter table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ParamSpec {
    /// Which parameter this row describes.
    pub id: ParamId,
    /// MAVLink name (≤ 16 chars, upper case).
    pub name: &'static str,
    /// Config-file key.
    pub key: &'static str,
    /// SI unit of the value ("1" for dimensionless).
    pub unit: &'static str,
    /// Smallest accepted value.
    pub min: f64,
    /// Largest accepted value.
    pub max: f64,
    /// Value used when nothing else is configured.
    pub default: f64,
    /// Whether only whole numbers are valid.
    pub integer: bool,
    /// When a change takes effect.
    pub scope: Scope,
    /// One-line meaning, for dumps and ground stations.
    pub description: &'static str,
}

/// Builds one table row; positional so the table below reads as a table.
#[allow(clippy::too_many_arguments)]
const fn spec(
    id: ParamId,
    name: &'static str,
    key: &'static str,
    unit: &'static str,
    bounds: (f64, f64, f64),
    integer: bool,
    scope: Scope,
    description: &'static str,
) -> ParamSpec {
    ParamSpec {
        id,
        name,
        key,
        unit,
        min: bounds.0,
        max: bounds.1,
        default: bounds.2,
        integer,
        scope,
        description,
    }
}

use ParamId as P;
use Scope::{Live, Restart};

/// Every planner tunable, in fixed order (index = `ParamId as usize`).
/// Columns: id, MAVLink name, config key, unit, (min, max, default), integer, scope, meaning.
#[rustfmt::skip]
pub const TABLE: [ParamSpec; 29] = [
    spec(P::QS, "MPC_Q_S", "q_s", "1/m^2", (0.0, 100.0, 1.0), false, Live,
        "weight of the squared deviation from the reference path states"),
    spec(P::PV, "MPC_P_V", "p_v", "s^2/m^2", (0.0, 100.0, 1.0), false, Live,
        "weight of the squared deviation from the reference speed"),
    spec(P::Eta, "MPC_ETA", "eta", "1/m", (0.0, 100.0, 1.0), false, Live,
        "reward per metre of obstacle clearance, summed over the horizon"),
    spec(P::DMax, "MPC_D_MAX", "d_max", "m", (0.1, 5.0, 0.5), false, Live,
        "clearance beyond which no further reward is given"),
    spec(P::DMin, "MPC_D_MIN", "d_min", "m", (0.02, 1.0, 0.1), false, Live,
        "clearance the footprint keeps from every obstacle point (exact-penalty constraint); ASE may lower it, not below 2 cm"),
    spec(P::Rho, "MPC_RHO", "rho", "1/m", (1.0, 1.0e5, 400.0), false, Live,
        "exact (l1) penalty per metre of clearance below d_min, per horizon step"),
    spec(P::Bk, "MPC_BK", "bk", "1", (1.0e-3, 10.0, 0.1), false, Live,
        "proximal weight keeping each solve near its linearisation point"),
    spec(P::Horizon, "MPC_HORIZON", "horizon", "steps", (2.0, 50.0, 10.0), true, Restart,
        "number of steps T of the receding horizon"),
    spec(P::Dt, "MPC_DT", "dt", "s", (0.02, 0.5, 0.1), false, Restart,
        "duration of one horizon step"),
    spec(P::PointsPerStep, "MPC_PTS_STEP", "points_per_step", "points", (1.0, 32.0, 10.0), true, Restart,
        "nearest obstacle points K considered at each horizon step"),
    spec(P::MaxPoints, "MPC_MAX_PTS", "max_points", "points", (1.0, 1024.0, 256.0), true, Restart,
        "most obstacle points accepted per tick"),
    spec(P::Passes, "MPC_PASSES", "relin_passes", "passes", (1.0, 5.0, 2.0), true, Live,
        "most QP solves per tick, each re-linearised around the previous one"),
    spec(P::RelinTol, "MPC_RELIN_TOL", "relin_tol", "m", (0.0, 1.0, 0.02), false, Live,
        "skip further passes once a solution moves less than this from its linearisation"),
    spec(P::Tolerance, "MPC_TOL", "tolerance", "1", (1.0e-10, 1.0e-3, 1.0e-6), false, Live,
        "interior-point feasibility and gap tolerance"),
    spec(P::MaxIter, "MPC_MAX_ITER", "max_iter", "iterations", (5.0, 200.0, 50.0), true, Live,
        "interior-point iteration cap; hitting it is a failed solve"),
    spec(P::GoalTime, "ASE_GOAL_TIME", "goal_time", "s", (1.0, 3600.0, 120.0), false, Live,
        "a local goal not reached within this time is a failure"),
    spec(P::StallTime, "ASE_STALL_TIME", "stall_time", "s", (0.5, 120.0, 5.0), false, Live,
        "standing still this long with a goal active is a failure"),
    spec(P::StallSpeed, "ASE_STALL_SPEED", "stall_speed", "m/s", (0.0, 1.0, 0.05), false, Live,
        "a mean speed below this while within ASE_STALL_DIST is standing still"),
    spec(P::StallDist, "ASE_STALL_DIST", "stall_dist", "m", (0.0, 2.0, 0.15), false, Live,
        "moving less than this over ASE_STALL_TIME is standing still"),
    spec(P::ClearMin, "ASE_CLEAR_MIN", "clear_min", "m", (0.0, 1.0, 0.05), false, Live,
        "footprint clearance below this is a near-collision failure (0 or less: a collision)"),
    spec(P::Epochs, "ASE_EPOCHS", "epochs", "epochs", (1.0, 100.0, 20.0), true, Live,
        "self-evolution epochs Y before handing over to global replanning"),
    spec(P::LearningRate, "ASE_LR", "lr", "1", (1.0e-3, 1.0, 0.4), false, Live,
        "AD line search: first trial step, as ln of the factor the steepest value moves by"),
    spec(P::IlEvery, "ASE_IL_EVERY", "il_every", "epochs", (1.0, 100.0, 5.0), true, Live,
        "IL at the positive multiples of this (X), and when AD stalls (X not empty); else AD"),
    spec(P::StepMax, "ASE_STEP_MAX", "step_max", "1", (1.05, 10.0, 2.0), false, Live,
        "largest factor by which one epoch may change a tuned value or loss weight"),
    spec(P::PassDist, "ASE_PASS_DIST", "pass_dist", "m", (0.5, 100.0, 3.0), false, Live,
        "a retry that gets this much closer to the goal than where it failed is verified"),
    spec(P::BackupDist, "ASE_BACKUP_DIST", "backup_dist", "m", (0.0, 5.0, 1.0), false, Live,
        "after a stall or near collision, reverse this far (straight) before the retry; 0: no"),
    spec(P::PlanMargin, "NAV_MARGIN", "plan_margin", "m", (0.01, 1.0, 0.08), false, Live,
        "clearance the global path keeps beyond the footprint on every side; ASE lowers it, not below 1 cm, when no path is found"),
    spec(P::ProgressTime, "ASE_PROG_TIME", "progress_time", "s", (1.0, 600.0, 30.0), false, Live,
        "getting less than ASE_PROG_DIST closer to the goal within this time is a failure (oscillation)"),
    spec(P::ProgressDist, "ASE_PROG_DIST", "progress_dist", "m", (0.0, 10.0, 0.5), false, Live,
        "progress towards the goal the robot must make within ASE_PROG_TIME"),
];

impl ParamId {
    /// This parameter's row in [`TABLE`].
    pub fn spec(self) -> &'static ParamSpec {
        &TABLE[self as usize]
    }

    /// Looks a parameter up by its MAVLink name or its config key.
    pub fn find(name: &str) -> Option<ParamId> {
        TABLE
            .iter()
            .find(|s| s.name == name || s.key == name)
            .map(|s| s.id)
    }
}

/// Why a parameter value was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamError {
    /// No parameter has this name or key.
    Unknown(String),
    /// NaN or infinite.
    NonFinite { name: &'static str },
    /// Outside the table bounds.
    OutOfBounds {
        name: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    /// A fractional value for a whole-number parameter.
    NotInteger { name: &'static str, value: f64 },
    /// Cross-parameter rule broken (e.g. d_min ≥ d_max).
    Inconsistent(&'static str),
    /// A restart-scope parameter cannot change on a running MPC.
    NeedsRestart { name: &'static str },
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamError::Unknown(n) => write!(f, "unknown parameter `{n}`"),
            ParamError::NonFinite { name } => write!(f, "{name}: value is not finite"),
            ParamError::OutOfBounds {
                name,
                value,
                min,
                max,
            } => write!(f, "{name}: {value} is outside [{min}, {max}]"),
            ParamError::NotInteger { name, value } => {
                write!(f, "{name}: {value} is not a whole number")
            }
            ParamError::Inconsistent(why) => write!(f, "inconsistent parameters: {why}"),
            ParamError::NeedsRestart { name } => {
                write!(
                    f,
                    "{name} changes buffer sizes: rebuild the planner to apply it"
                )
            }
        }
    }
}

impl std::error::Error for ParamError {}

/// Checks one value against its table row.
pub fn check(id: ParamId, value: f64) -> Result<(), ParamError> {
    let s = id.spec();
    if !value.is_finite() {
        return Err(ParamError::NonFinite { name: s.name });
    }
    if value < s.min || value > s.max {
        return Err(ParamError::OutOfBounds {
            name: s.name,
            value,
            min: s.min,
            max: s.max,
        });
    }
    if s.integer && value.fract() != 0.0 {
        return Err(ParamError::NotInteger {
            name: s.name,
            value,
        });
    }
    Ok(())
}

/// Values of every row of [`TABLE`]; field names are the config keys. The MPC's own rows are
/// fields here, ASE's rows are in [`PlannerParams::ase`] (the MPC ignores them), so that one
/// value set, one PARAM list and one dump cover the whole table.
///
/// Deserialises from the `[mpc]` table of `config/planner.toml` (ASE's rows from its
/// `[mpc.ase]` sub-table); missing keys take the table default, unknown keys are an error.
/// Call [`PlannerParams::validate`] after loading.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerParams {
    /// See [`ParamId::QS`].
    pub q_s: f64,
    /// See [`ParamId::PV`].
    pub p_v: f64,
    /// See [`ParamId::Eta`].
    pub eta: f64,
    /// See [`ParamId::DMax`] [m].
    pub d_max: f64,
    /// See [`ParamId::DMin`] [m].
    pub d_min: f64,
    /// See [`ParamId::Rho`].
    pub rho: f64,
    /// See [`ParamId::Bk`].
    pub bk: f64,
    /// See [`ParamId::Horizon`] [steps].
    pub horizon: usize,
    /// See [`ParamId::Dt`] [s].
    pub dt: f64,
    /// See [`ParamId::PointsPerStep`].
    pub points_per_step: usize,
    /// See [`ParamId::MaxPoints`].
    pub max_points: usize,
    /// See [`ParamId::Passes`].
    pub relin_passes: usize,
    /// See [`ParamId::RelinTol`] [m].
    pub relin_tol: f64,
    /// See [`ParamId::Tolerance`].
    pub tolerance: f64,
    /// See [`ParamId::MaxIter`].
    pub max_iter: u32,
    /// See [`ParamId::PlanMargin`] [m] (the global planner's, not the MPC's).
    pub plan_margin: f64,
    /// ASE's rows: failure thresholds and the self-evolution settings.
    pub ase: AseParams,
}

/// Values of ASE's rows of [`TABLE`] (failure detection and the self-evolution loop); the
/// `[mpc.ase]` table of `config/planner.toml`. Defaults are the table defaults.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AseParams {
    /// See [`ParamId::GoalTime`] [s].
    pub goal_time: f64,
    /// See [`ParamId::StallTime`] [s].
    pub stall_time: f64,
    /// See [`ParamId::StallSpeed`] [m/s].
    pub stall_speed: f64,
    /// See [`ParamId::StallDist`] [m].
    pub stall_dist: f64,
    /// See [`ParamId::ClearMin`] [m].
    pub clear_min: f64,
    /// See [`ParamId::Epochs`].
    pub epochs: usize,
    /// See [`ParamId::LearningRate`].
    pub lr: f64,
    /// See [`ParamId::IlEvery`].
    pub il_every: usize,
    /// See [`ParamId::StepMax`].
    pub step_max: f64,
    /// See [`ParamId::PassDist`] [m].
    pub pass_dist: f64,
    /// See [`ParamId::BackupDist`] [m].
    pub backup_dist: f64,
    /// See [`ParamId::ProgressTime`] [s].
    pub progress_time: f64,
    /// See [`ParamId::ProgressDist`] [m].
    pub progress_dist: f64,
}

impl Default for AseParams {
    fn default() -> Self {
        PlannerParams::default().ase
    }
}

impl Default for PlannerParams {
    fn default() -> Self {
        let mut p = PlannerParams {
            q_s: 0.0,
            p_v: 0.0,
            eta: 0.0,
            d_max: 0.0,
            d_min: 0.0,
            rho: 0.0,
            bk: 0.0,
            horizon: 0,
            dt: 0.0,
            points_per_step: 0,
            max_points: 0,
            relin_passes: 0,
            relin_tol: 0.0,
            tolerance: 0.0,
            max_iter: 0,
            plan_margin: 0.0,
            ase: AseParams {
                goal_time: 0.0,
                stall_time: 0.0,
                stall_speed: 0.0,
                stall_dist: 0.0,
                clear_min: 0.0,
                epochs: 0,
                lr: 0.0,
                il_every: 0,
                step_max: 0.0,
                pass_dist: 0.0,
                backup_dist: 0.0,
                progress_time: 0.0,
                progress_dist: 0.0,
            },
        };
        for s in &TABLE {
            p.store(s.id, s.default);
        }
        p
    }
}

impl PlannerParams {
    /// Current value of one parameter (whole numbers as f64, as MAVLink REAL32 carries them).
    pub fn get(&self, id: ParamId) -> f64 {
        match id {
            P::QS => self.q_s,
            P::PV => self.p_v,
            P::Eta => self.eta,
            P::DMax => self.d_max,
            P::DMin => self.d_min,
            P::Rho => self.rho,
            P::Bk => self.bk,
            P::Horizon => self.horizon as f64,
            P::Dt => self.dt,
            P::PointsPerStep => self.points_per_step as f64,
            P::MaxPoints => self.max_points as f64,
            P::Passes => self.relin_passes as f64,
            P::RelinTol => self.relin_tol,
            P::Tolerance => self.tolerance,
            P::MaxIter => self.max_iter as f64,
            P::GoalTime => self.ase.goal_time,
            P::StallTime => self.ase.stall_time,
            P::StallSpeed => self.ase.stall_speed,
            P::StallDist => self.ase.stall_dist,
            P::ClearMin => self.ase.clear_min,
            P::Epochs => self.ase.epochs as f64,
            P::LearningRate => self.ase.lr,
            P::IlEvery => self.ase.il_every as f64,
            P::StepMax => self.ase.step_max,
            P::PassDist => self.ase.pass_dist,
            P::BackupDist => self.ase.backup_dist,
            P::PlanMargin => self.plan_margin,
            P::ProgressTime => self.ase.progress_time,
            P::ProgressDist => self.ase.progress_dist,
        }
    }

    /// Sets one parameter after checking it against the table and the cross-parameter rules;
    /// on error nothing changes.
    pub fn set(&mut self, id: ParamId, value: f64) -> Result<(), ParamError> {
        check(id, value)?;
        let mut next = *self;
        next.store(id, value);
        next.check_consistency()?;
        *self = next;
        Ok(())
    }

    /// Checks every value against the table and the cross-parameter rules.
    pub fn validate(&self) -> Result<(), ParamError> {
        for s in &TABLE {
            check(s.id, self.get(s.id))?;
        }
        self.check_consistency()
    }

    fn check_consistency(&self) -> Result<(), ParamError> {
        if self.d_min >= self.d_max {
            return Err(ParamError::Inconsistent("d_min must be below d_max"));
        }
        Ok(())
    }

    /// Writes a value already checked by [`check`]; whole-number fields are exact there.
    fn store(&mut self, id: ParamId, value: f64) {
        match id {
            P::QS => self.q_s = value,
            P::PV => self.p_v = value,
            P::Eta => self.eta = value,
            P::DMax => self.d_max = value,
            P::DMin => self.d_min = value,
            P::Rho => self.rho = value,
            P::Bk => self.bk = value,
            P::Horizon => self.horizon = value as usize,
            P::Dt => self.dt = value,
            P::PointsPerStep => self.points_per_step = value as usize,
            P::MaxPoints => self.max_points = value as usize,
            P::Passes => self.relin_passes = value as usize,
            P::RelinTol => self.relin_tol = value,
            P::Tolerance => self.tolerance = value,
            P::MaxIter => self.max_iter = value as u32,
            P::GoalTime => self.ase.goal_time = value,
            P::StallTime => self.ase.stall_time = value,
            P::StallSpeed => self.ase.stall_speed = value,
            P::StallDist => self.ase.stall_dist = value,
            P::ClearMin => self.ase.clear_min = value,
            P::Epochs => self.ase.epochs = value as usize,
            P::LearningRate => self.ase.lr = value,
            P::IlEvery => self.ase.il_every = value as usize,
            P::StepMax => self.ase.step_max = value,
            P::PassDist => self.ase.pass_dist = value,
            P::BackupDist => self.ase.backup_dist = value,
            P::PlanMargin => self.plan_margin = value,
            P::ProgressTime => self.ase.progress_time = value,
            P::ProgressDist => self.ase.progress_dist = value,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_indexed_by_id_and_names_are_mavlink_safe() {
        for (i, s) in TABLE.iter().enumerate() {
            assert_eq!(s.id as usize, i, "{} out of order", s.name);
            assert!(s.name.len() <= 16 && s.name.is_ascii(), "{}", s.name);
            assert!(s.min <= s.default && s.default <= s.max, "{}", s.name);
            assert_eq!(ParamId::find(s.name), Some(s.id));
            assert_eq!(ParamId::find(s.key), Some(s.id));
        }
        let mut names: Vec<_> = TABLE.iter().map(|s| s.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), TABLE.len(), "duplicate names");
    }

    #[test]
    fn defaults_come_from_the_table_and_validate() {
        let p = PlannerParams::default();
        for s in &TABLE {
            assert_eq!(p.get(s.id), s.default, "{}", s.name);
        }
        p.validate().unwrap();
    }

    #[test]
    fn set_rejects_bad_values_and_changes_nothing() {
        let mut p = PlannerParams::default();
        let before = p;
        assert!(matches!(
            p.set(P::Eta, 1e9),
            Err(ParamError::OutOfBounds { .. })
        ));
        assert!(matches!(
            p.set(P::QS, f64::NAN),
            Err(ParamError::NonFinite { .. })
        ));
        assert!(matches!(
            p.set(P::Horizon, 10.5),
            Err(ParamError::NotInteger { .. })
        ));
        assert!(matches!(
            p.set(P::DMin, 0.8),
            Err(ParamError::Inconsistent(_))
        ));
        assert_eq!(p, before);
        p.set(P::Horizon, 20.0).unwrap();
        assert_eq!(p.horizon, 20);
    }

    #[test]
    fn planner_toml_matches_the_table() {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            mpc: PlannerParams,
        }
        let text = include_str!("../../config/planner.toml");
        let file: File = toml::from_str(text).expect("config/planner.toml parses");
        let raw: toml::Table = toml::from_str(text).unwrap();
        let mpc = raw["mpc"].as_table().unwrap();
        let ase = mpc["ase"].as_table().expect("planner.toml has [mpc.ase]");
        // Unknown keys are parse errors, so a key in the wrong table fails above.
        for s in &TABLE {
            let written = mpc.contains_key(s.key) || ase.contains_key(s.key);
            assert!(written, "planner.toml lacks {}", s.key);
            assert_eq!(file.mpc.get(s.id), s.default, "planner.toml {}", s.key);
        }
    }

    #[test]
    fn table_and_values_serialise_for_dumps() {
        let rows = serde_json::to_value(TABLE).unwrap();
        assert_eq!(rows[0]["name"], "MPC_Q_S");
        assert_eq!(rows[0]["unit"], "1/m^2");
        assert_eq!(rows[7]["scope"], "restart");
        let mut p = PlannerParams::default();
        p.set(P::Eta, 2.5).unwrap();
        let text = serde_json::to_string(&p).unwrap();
        assert_eq!(serde_json::from_str::<PlannerParams>(&text).unwrap(), p);
    }

    #[test]
    fn ase_rows_are_part_of_the_one_value_set() {
        let mut p = PlannerParams::default();
        p.set(P::Epochs, 30.0).unwrap();
        p.set(P::LearningRate, 0.02).unwrap();
        assert_eq!((p.ase.epochs, p.ase.lr), (30, 0.02));
        assert_eq!(p.get(P::Epochs), 30.0);
        assert!(matches!(
            p.set(P::IlEvery, 2.5),
            Err(ParamError::NotInteger { .. })
        ));
        assert_eq!(AseParams::default(), PlannerParams::default().ase);
        assert_eq!(ParamId::find("ASE_STALL_TIME"), Some(P::StallTime));
        let text = "q_s = 2.0\n[ase]\nstall_time = 8.0\n";
        let q: PlannerParams = toml::from_str(text).unwrap();
        assert_eq!((q.q_s, q.ase.stall_time), (2.0, 8.0));
        let err = toml::from_str::<PlannerParams>("[ase]\nstall = 1.0\n").unwrap_err();
        assert!(err.to_string().contains("stall"), "{err}");
    }

    #[test]
    fn unknown_config_key_is_an_error_naming_it() {
        let err = toml::from_str::<PlannerParams>("q_s = 1.0\nqs = 2.0\n").unwrap_err();
        assert!(err.to_string().contains("qs"), "{err}");
    }
}
