//! NeuPAN-style model-predictive controller on clarabel, with bounded memory.
//!
//! Each tick solves, `relin_passes` times, the QP
//!
//! ```text
//! min  Σ_h q_s‖s_h − s*_h‖² + p_v(v_h − v*_h)² − η d_h            (paper's F(A|P), linear weights)
//!      + bk/2 (‖s − s̄‖² + ‖u − ū‖² + ‖d − d̄‖²)                    (proximal term)
//!      + ρ Σ_h σ_h                                                (exact penalty on the shortfall)
//! s.t. s_{h+1} = A_h s_h + B_h u_h + c_h,  s_0 = current pose
//!      d_h ≤ dist_{h,i}(s_h) for the K points i chosen for step h  (clearance constraint)
//!      d_h ≥ d_min − σ_h,  σ_h ≥ 0,  d_h ≤ d_max
//!      |v| ≤ v_max, |δ| ≤ δ_max, |Δv| ≤ a_max·dt, |Δδ| ≤ δ̇_max·dt
//! ```
//!
//! linearised around the previous pass (first pass: the previous tick's plan shifted one step,
//! rolled out on the exact model). `dist_{h,i}` is the exact signed distance from obstacle point
//! i to the footprint, linearised in the pose; only K points of each step enter, the nearest
//! on either side of the footprint (see `obstacles`).
//!
//! The clearance d_h is thus at most the smallest distance of step h, and the reward −η d_h
//! pushes the robot away from its nearest obstacle (up to d_max). The footprint must keep
//! d_min clear: that is a constraint, made soft by the shortfall σ_h so the QP stays feasible
//! when nothing can keep it (the robot already stands closer). Its penalty is linear (ℓ1),
//! hence exact: for ρ above the constraint's multiplier the solution has σ = 0 whenever a
//! plan keeping d_min exists, unlike a quadratic penalty, which always trades some
//! penetration against tracking. [`Plan::shortfall`] reports σ.

mod detour;
pub mod layout;
mod obstacles;

pub use obstacles::NearPoint;

use crate::footprint::Footprint;
use crate::kinematics::{Control, Kinematics, Pose, wrap_angle};
use crate::params::{ParamError, ParamId, PlannerParams, Scope, TABLE};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use layout::{Layout, STEER, Slots, V};
use nalgebra::Vector2;
use std::fmt;

/// Right-hand side of an obstacle row with no point behind it [m]: never active.
const FAR: f64 = 100.0;
/// The reference window accepted, in horizons: the horizon and twice as much look-ahead, in
/// which a detour round an obstacle on the reference can start early (see [`detour`]).
const WINDOW_HORIZONS: usize = 3;

/// What the MPC needs to know about the vehicle.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotModel {
    /// Motion model (bicycle with wheelbase, or diff-drive).
    pub kinematics: Kinematics,
    /// Footprint polygon around the pose's reference point.
    pub footprint: Footprint,
    /// Speed limit |v| ≤ max_speed [m/s].
    pub max_speed: f64,
    /// Steering limit: |δ| [rad] (bicycle) or |ω| [rad/s] (diff-drive).
    pub max_steer: f64,
    /// Acceleration limit [m/s²].
    pub max_accel: f64,
    /// Steering-rate limit: δ̇ [rad/s] (bicycle) or ω̇ [rad/s²] (diff-drive).
    pub max_steer_rate: f64,
}

impl RobotModel {
    /// The command that stops the robot: zero speed; a car-like base holds its steering angle
    /// (it brakes along its current arc rather than jerking the wheels), a diff-drive base
    /// also zeroes its yaw rate (holding ω at v = 0 would spin it in place).
    pub fn stop_command(&self, last: Control) -> Control {
        let steer = match self.kinematics {
            Kinematics::Bicycle { .. } => last.steer,
            Kinematics::DiffDrive => 0.0,
        };
        Control { v: 0.0, steer }
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let limits = [
            ("max_speed", self.max_speed),
            ("max_steer", self.max_steer),
            ("max_accel", self.max_accel),
            ("max_steer_rate", self.max_steer_rate),
        ];
        for (name, value) in limits {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::Robot { name, value });
            }
        }
        if let Kinematics::Bicycle { wheelbase } = self.kinematics {
            if !(wheelbase.is_finite() && wheelbase > 0.0) {
                return Err(ConfigError::Robot {
                    name: "wheelbase",
                    value: wheelbase,
                });
            }
            if self.max_steer >= std::f64::consts::FRAC_PI_2 {
                return Err(ConfigError::Robot {
                    name: "max_steer",
                    value: self.max_steer,
                });
            }
        }
        Ok(())
    }
}

/// One reference sample: the pose wanted after step h and the speed wanted during step h.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RefPoint {
    /// Reference pose s*_{h+1}.
    pub pose: Pose,
    /// Reference speed v*_h [m/s].
    pub v: f64,
}

/// Inputs of one tick.
#[derive(Clone, Copy, Debug)]
pub struct StepInput<'a> {
    /// Current pose s_0 (world frame).
    pub pose: Pose,
    /// Control applied since the last tick (for the rate limits).
    pub last_control: Control,
    /// Reference samples: the first T are the horizon's (h = 0..T); up to
    /// [`Mpc::reference_capacity`] may be given, the rest being look-ahead in which a detour
    /// round an obstacle on the reference starts early (it is only checked, not tracked).
    pub reference: &'a [RefPoint],
    /// Obstacle points in the world frame [m], at most `max_points`.
    pub obstacles: &'a [Vector2<f64>],
}

/// The result of a tick: the control to apply now and the predicted horizon.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Control to apply now (u_0).
    pub control: Control,
    /// Predicted poses s_0..s_T (QP solution; θ continuous, not wrapped).
    pub states: Vec<Pose>,
    /// Planned controls u_0..u_{T−1}.
    pub controls: Vec<Control>,
    /// Clearance variables d_1..d_T [m]: the smallest linearised distance of each step,
    /// capped at d_max.
    pub clearance: Vec<f64>,
    /// Clearance shortfall σ_1..σ_T [m]: how far each step's clearance is below d_min
    /// (0 when the clearance constraint holds).
    pub shortfall: Vec<f64>,
    /// Largest lateral offset of the reference's detour round an obstacle on it [m], + to the
    /// left of the reference heading; 0 when the reference was clear and tracked as given.
    pub detour: f64,
    /// Interior-point iterations summed over the passes.
    pub iterations: u32,
    /// QP solves made (1..=relin_passes; fewer when the passes converged early).
    pub passes: u32,
}

/// Why a tick produced no plan.
#[derive(Clone, Debug, PartialEq)]
pub enum StepErrorKind {
    /// A NaN or infinite input value; names which.
    NonFiniteInput(&'static str),
    /// More obstacle points than `max_points`.
    TooManyPoints { given: usize, max: usize },
    /// The reference has fewer than T samples or more than the window holds.
    ReferenceLength {
        given: usize,
        expected: usize,
        most: usize,
    },
    /// clarabel did not reach `Solved` (inaccurate, iteration cap, numerical trouble).
    Solver { status: SolverStatus, pass: usize },
    /// The solver reported success but returned a non-finite value.
    NonFiniteSolution,
    /// No tick has been solved yet (for gradient/re-solve calls).
    NoPlan,
    /// Parameters given to [`Mpc::resolve`] were refused.
    Param(ParamError),
}

/// A failed tick: what went wrong, and the command that stops the robot safely.
#[derive(Clone, Debug, PartialEq)]
pub struct StepError {
    /// What went wrong.
    pub kind: StepErrorKind,
    /// Safe command ([`RobotModel::stop_command`]).
    pub stop: Control,
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.kind {
            StepErrorKind::NonFiniteInput(what) => write!(f, "non-finite {what} in MPC input"),
            StepErrorKind::TooManyPoints { given, max } => {
                write!(f, "{given} obstacle points given, at most {max} allowed")
            }
            StepErrorKind::ReferenceLength {
                given,
                expected,
                most,
            } => write!(
                f,
                "reference has {given} samples, the horizon needs {expected} and at most {most} are accepted"
            ),
            StepErrorKind::Solver { status, pass } => {
                write!(f, "QP solve failed in pass {pass}: {status:?}")
            }
            StepErrorKind::NonFiniteSolution => write!(f, "QP solution is not finite"),
            StepErrorKind::NoPlan => write!(f, "no solved tick yet"),
            StepErrorKind::Param(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for StepError {}

/// The MPC could not be built.
#[derive(Clone, Debug, PartialEq)]
pub enum ConfigError {
    /// A planner parameter is invalid.
    Param(ParamError),
    /// A vehicle limit is not a positive finite number (or δ_max ≥ π/2).
    Robot { name: &'static str, value: f64 },
    /// clarabel refused the problem.
    Solver(String),
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::Param(e) => write!(f, "{e}"),
            ConfigError::Robot { name, value } => write!(f, "robot {name} = {value} is invalid"),
            ConfigError::Solver(e) => write!(f, "solver set-up failed: {e}"),
        }
    }
}

impl std::error::Error for ConfigError {}

impl From<ParamError> for ConfigError {
    fn from(e: ParamError) -> Self {
        ConfigError::Param(e)
    }
}

/// QP data in unscaled form, written in place each tick.
struct QpData {
    p: Vec<f64>,
    q: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
}

/// The point a pass is linearised around (also the proximal centre).
struct Linearisation {
    states: Vec<Pose>,
    controls: Vec<Control>,
    clearance: Vec<f64>,
}

/// The model-predictive controller. Build once; call [`Mpc::step`] every tick.
pub struct Mpc {
    robot: RobotModel,
    params: PlannerParams,
    layout: Layout,
    slots: Slots,
    solver: DefaultSolver<f64>,
    data: QpData,
    lin: Linearisation,
    near: Vec<NearPoint>,
    /// Scratch for the obstacle choice of one step (K).
    spare: Vec<NearPoint>,
    detour: detour::Detour,
    window: Vec<RefPoint>,
    reference: Vec<RefPoint>,
    start: Pose,
    last_control: Control,
    plan: Plan,
    solved: bool,
}

impl Mpc {
    /// Builds the controller and its one clarabel solver; all buffers are sized here.
    pub fn new(robot: RobotModel, params: PlannerParams) -> Result<Self, ConfigError> {
        params.validate()?;
        robot.validate()?;
        let layout = Layout {
            t: params.horizon,
            k: params.points_per_step,
        };
        let (a, slots) = layout::constraint_matrix(&layout);
        let (n, m, t) = (layout.n(), layout.m(), layout.t);
        let data = QpData {
            p: vec![0.0; n],
            q: vec![0.0; n],
            a: a.nzval.clone(),
            b: vec![0.0; m],
        };
        let solver = build_solver(&layout, &a, &params)?;
        let mut mpc = Mpc {
            robot,
            params,
            slots,
            solver,
            data,
            lin: Linearisation {
                states: vec![Pose::default(); t + 1],
                controls: vec![Control::default(); t],
                clearance: vec![0.0; t],
            },
            near: vec![NearPoint::default(); t * layout.k],
            spare: vec![NearPoint::default(); layout.k],
            detour: detour::Detour::new(WINDOW_HORIZONS * t),
            window: Vec::with_capacity(WINDOW_HORIZONS * t),
            reference: vec![RefPoint::default(); t],
            start: Pose::default(),
            last_control: Control::default(),
            plan: Plan {
                control: Control::default(),
                states: vec![Pose::default(); t + 1],
                controls: vec![Control::default(); t],
                clearance: vec![0.0; t],
                shortfall: vec![0.0; t],
                detour: 0.0,
                iterations: 0,
                passes: 0,
            },
            layout,
            solved: false,
        };
        mpc.write_cost();
        Ok(mpc)
    }

    /// The parameters in force.
    pub fn params(&self) -> &PlannerParams {
        &self.params
    }

    /// The vehicle model.
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// The last plan (valid after a successful [`Mpc::step`]).
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Most reference samples a tick accepts: the horizon T and 2T of look-ahead.
    pub fn reference_capacity(&self) -> usize {
        WINDOW_HORIZONS * self.layout.t
    }

    /// The QP layout (for sensitivity analysis and tests).
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Sets one live parameter, checked against the table; restart-scope parameters are refused.
    pub fn set_param(&mut self, id: ParamId, value: f64) -> Result<(), ParamError> {
        let mut next = self.params;
        next.set(id, value)?;
        self.set_params(&next)
    }

    /// Replaces all live parameters at once (restart-scope values must be unchanged); on error
    /// nothing changes.
    pub fn set_params(&mut self, params: &PlannerParams) -> Result<(), ParamError> {
        params.validate()?;
        for s in TABLE.iter().filter(|s| s.scope == Scope::Restart) {
            if params.get(s.id) != self.params.get(s.id) {
                return Err(ParamError::NeedsRestart { name: s.name });
            }
        }
        if (params.tolerance, params.max_iter) != (self.params.tolerance, self.params.max_iter) {
            self.apply_settings(params)?;
        }
        self.params = *params;
        Ok(())
    }

    /// Forgets the previous plan: the next tick starts from a fresh linearisation.
    pub fn reset(&mut self) {
        self.solved = false;
        self.detour.reset();
    }

    /// Runs one tick: up to `relin_passes` QP solves, each linearised around the previous one
    /// (stopping early once a solve moves less than `relin_tol` from its linearisation).
    /// Allocates nothing beyond clarabel's one constant allocation per solve.
    pub fn step(&mut self, input: &StepInput) -> Result<&Plan, StepError> {
        let stop = self.robot.stop_command(input.last_control);
        let fail = |kind| StepError { kind, stop };
        self.check_input(input).map_err(fail)?;
        self.start = input.pose;
        self.last_control = self.clamp(input.last_control);
        self.window.clear();
        self.window.extend_from_slice(input.reference);
        let offset = self.detour.apply(
            &self.robot.footprint,
            &mut self.window,
            input.obstacles,
            self.params.d_min,
        );
        self.store_reference();
        self.initial_linearisation();
        self.solved = false;
        for pass in 0..self.params.relin_passes {
            if pass > 0 {
                if self.converged() {
                    break;
                }
                self.relinearise_from_solution();
            }
            self.write_linearisation(input.obstacles);
            self.write_cost();
            self.write_bounds();
            self.solve(pass).map_err(fail)?;
        }
        self.solved = true;
        self.plan.detour = offset;
        Ok(&self.plan)
    }

    /// Solves the final QP of the last tick again with other live parameters, at the same
    /// linearisation and obstacle selection. Used for finite-difference checks and by ASE to
    /// evaluate a candidate P without moving the robot. The MPC keeps the new parameters.
    pub fn resolve(&mut self, params: &PlannerParams) -> Result<&Plan, StepError> {
        let stop = self.robot.stop_command(self.last_control);
        let fail = |kind| StepError { kind, stop };
        if !self.solved {
            return Err(fail(StepErrorKind::NoPlan));
        }
        self.set_params(params)
            .map_err(|e| fail(StepErrorKind::Param(e)))?;
        self.write_cost();
        self.write_bounds();
        // Counted as a fresh single solve: `plan.iterations` and `plan.passes` describe it alone.
        if let Err(kind) = self.solve(0) {
            self.solved = false;
            return Err(fail(kind));
        }
        Ok(&self.plan)
    }

    fn check_input(&self, input: &StepInput) -> Result<(), StepErrorKind> {
        let (t, most) = (self.layout.t, self.reference_capacity());
        if !(t..=most).contains(&input.reference.len()) {
            return Err(StepErrorKind::ReferenceLength {
                given: input.reference.len(),
                expected: t,
                most,
            });
        }
        if input.obstacles.len() > self.params.max_points {
            return Err(StepErrorKind::TooManyPoints {
                given: input.obstacles.len(),
                max: self.params.max_points,
            });
        }
        let pose_ok = |p: &Pose| p.x.is_finite() && p.y.is_finite() && p.theta.is_finite();
        if !pose_ok(&input.pose) {
            return Err(StepErrorKind::NonFiniteInput("pose"));
        }
        if !(input.last_control.v.is_finite() && input.last_control.steer.is_finite()) {
            return Err(StepErrorKind::NonFiniteInput("last control"));
        }
        if !input
            .reference
            .iter()
            .all(|r| pose_ok(&r.pose) && r.v.is_finite())
        {
            return Err(StepErrorKind::NonFiniteInput("reference"));
        }
        if !input
            .obstacles
            .iter()
            .all(|p| p.x.is_finite() && p.y.is_finite())
        {
            return Err(StepErrorKind::NonFiniteInput("obstacle point"));
        }
        Ok(())
    }

    /// Copies the horizon's part of the window, unwrapping headings so each is within π of
    /// its predecessor (starting from the current heading): the quadratic cost must not see a
    /// 2π jump.
    fn store_reference(&mut self) {
        let mut previous = self.start.theta;
        for (dst, src) in self.reference.iter_mut().zip(&self.window) {
            *dst = *src;
            dst.pose.theta = previous + wrap_angle(src.pose.theta - previous);
            previous = dst.pose.theta;
        }
    }

    fn clamp(&self, u: Control) -> Control {
        let r = &self.robot;
        Control {
            v: u.v.clamp(-r.max_speed, r.max_speed),
            steer: u.steer.clamp(-r.max_steer, r.max_steer),
        }
    }

    /// First pass: the previous plan shifted by one step, or a fresh guess (reference speed,
    /// straight wheels), rolled out from the current pose on the exact model.
    fn initial_linearisation(&mut self) {
        let t = self.layout.t;
        if self.solved {
            for h in 0..t {
                let src = (h + 1).min(t - 1);
                self.lin.controls[h] = self.clamp(self.plan.controls[src]);
                self.lin.clearance[h] = self.plan.clearance[src];
            }
        } else {
            for h in 0..t {
                let v = self.reference[h].v;
                self.lin.controls[h] = self.clamp(Control { v, steer: 0.0 });
                self.lin.clearance[h] = self.params.d_max;
            }
        }
        self.rollout_linearisation();
    }

    /// Whether the last solution stayed within `relin_tol` of its linearisation point
    /// (position [m] and heading [rad]), so another pass would change nothing that matters.
    fn converged(&self) -> bool {
        let tol = self.params.relin_tol;
        self.plan.states[1..]
            .iter()
            .zip(&self.lin.states[1..])
            .all(|(a, b)| (a.x - b.x).hypot(a.y - b.y) < tol && (a.theta - b.theta).abs() < tol)
    }

    /// Later passes: around the previous pass's controls and clearances.
    fn relinearise_from_solution(&mut self) {
        for h in 0..self.layout.t {
            self.lin.controls[h] = self.clamp(self.plan.controls[h]);
            self.lin.clearance[h] = self.plan.clearance[h];
        }
        self.rollout_linearisation();
    }

    fn rollout_linearisation(&mut self) {
        self.lin.states[0] = self.start;
        let (states, controls) = (&mut self.lin.states, &self.lin.controls);
        self.robot
            .kinematics
            .rollout(self.start, controls, self.params.dt, &mut states[1..]);
    }

    /// Dynamics and obstacle rows: the parts of A and b that depend on the linearisation.
    fn write_linearisation(&mut self, obstacles: &[Vector2<f64>]) {
        let (l, dt) = (&self.layout, self.params.dt);
        for h in 0..l.t {
            let (s, u) = (self.lin.states[h], self.lin.controls[h]);
            let (a, b) = self.robot.kinematics.linearize(s, u, dt);
            let next = self.robot.kinematics.step(s, u, dt).to_vector();
            let (sv, uv) = (s.to_vector(), nalgebra::Vector2::new(u.v, u.steer));
            // For h = 0 the pose is data: A_0 s_0 moves to the right-hand side and cancels.
            let c = next
                - b * uv
                - if h == 0 {
                    nalgebra::Vector3::zeros()
                } else {
                    a * sv
                };
            for j in 0..3 {
                self.data.b[l.row_dyn(h, j)] = c[j];
                for col in 0..2 {
                    self.data.a[self.slots.dyn_control[(h * 3 + j) * 2 + col]] = -b[(j, col)];
                }
                if h >= 1 {
                    for col in 0..3 {
                        self.data.a[self.slots.dyn_state[((h - 1) * 3 + j) * 3 + col]] =
                            -a[(j, col)];
                    }
                }
            }
        }
        for p in 1..=l.t {
            self.write_obstacle_rows(p, obstacles);
        }
    }

    fn write_obstacle_rows(&mut self, p: usize, obstacles: &[Vector2<f64>]) {
        let (l, k) = (&self.layout, self.layout.k);
        let pose = self.lin.states[p];
        let near = &mut self.near[(p - 1) * k..p * k];
        let footprint = &self.robot.footprint;
        let count = obstacles::nearest(footprint, pose, obstacles, near, &mut self.spare);
        let sv = pose.to_vector();
        for (i, point) in near.iter_mut().enumerate() {
            if i >= count {
                *point = NearPoint::default();
            }
            let row = l.row_obs(p, i);
            self.data.b[row] = if i < count {
                point.distance - point.grad.dot(&sv)
            } else {
                FAR
            };
            for j in 0..3 {
                self.data.a[self.slots.obs_grad[((p - 1) * k + i) * 3 + j]] = -point.grad[j];
            }
        }
    }

    /// P and q: tracking weights, clearance reward, proximal term, exact penalty.
    fn write_cost(&mut self) {
        let (l, pr) = (&self.layout, &self.params);
        let (p, q) = (&mut self.data.p, &mut self.data.q);
        for h in 0..l.t {
            let (r, u) = (self.reference[h], self.lin.controls[h]);
            p[l.u(h, V)] = 2.0 * pr.p_v + pr.bk;
            q[l.u(h, V)] = -2.0 * pr.p_v * r.v - pr.bk * u.v;
            p[l.u(h, STEER)] = pr.bk;
            q[l.u(h, STEER)] = -pr.bk * u.steer;
            let (target, near) = (r.pose.to_vector(), self.lin.states[h + 1].to_vector());
            for j in 0..3 {
                p[l.s(h + 1, j)] = 2.0 * pr.q_s + pr.bk;
                q[l.s(h + 1, j)] = -2.0 * pr.q_s * target[j] - pr.bk * near[j];
            }
            p[l.d(h + 1)] = pr.bk;
            q[l.d(h + 1)] = -pr.eta - pr.bk * self.lin.clearance[h];
            p[l.sigma(h + 1)] = 0.0;
            q[l.sigma(h + 1)] = pr.rho;
        }
    }

    /// The bound rows: control box, rate limits (relative to the last applied control),
    /// clearance box.
    fn write_bounds(&mut self) {
        let (l, r, dt) = (&self.layout, &self.robot, self.params.dt);
        let b = &mut self.data.b;
        let max = [r.max_speed, r.max_steer];
        let rate = [r.max_accel * dt, r.max_steer_rate * dt];
        let last = [self.last_control.v, self.last_control.steer];
        for h in 0..l.t {
            for c in 0..2 {
                b[l.row_ubox(h, c, false)] = max[c];
                b[l.row_ubox(h, c, true)] = max[c];
                let shift = if h == 0 { last[c] } else { 0.0 };
                b[l.row_rate(h, c, false)] = rate[c] + shift;
                b[l.row_rate(h, c, true)] = rate[c] - shift;
            }
            b[l.row_dbox(h + 1, false)] = self.params.d_max;
            b[l.row_dbox(h + 1, true)] = -self.params.d_min;
        }
    }

    /// Pushes tolerance and iteration cap to clarabel (clones its settings: only on a change).
    fn apply_settings(&mut self, params: &PlannerParams) -> Result<(), ParamError> {
        let mut settings = self.solver.settings().clone();
        settings.max_iter = params.max_iter;
        set_tolerance(&mut settings, params.tolerance);
        self.solver
            .update_settings(settings)
            .map_err(|_| ParamError::Inconsistent("clarabel refused the tolerance settings"))
    }

    fn solve(&mut self, pass: usize) -> Result<(), StepErrorKind> {
        let d = &self.data;
        let update = self
            .solver
            .update_P(&d.p)
            .and_then(|_| self.solver.update_q(&d.q))
            .and_then(|_| self.solver.update_A(&d.a))
            .and_then(|_| self.solver.update_b(&d.b));
        if update.is_err() {
            return Err(StepErrorKind::Solver {
                status: SolverStatus::NumericalError,
                pass,
            });
        }
        self.solver.solve();
        let status = self.solver.solution.status;
        if status != SolverStatus::Solved {
            return Err(StepErrorKind::Solver { status, pass });
        }
        self.extract_plan(pass)
    }

    fn extract_plan(&mut self, pass: usize) -> Result<(), StepErrorKind> {
        let (l, x) = (&self.layout, &self.solver.solution.x);
        if !x.iter().all(|v| v.is_finite()) {
            return Err(StepErrorKind::NonFiniteSolution);
        }
        let plan = &mut self.plan;
        plan.states[0] = self.start;
        for h in 0..l.t {
            plan.controls[h] = Control {
                v: x[l.u(h, V)],
                steer: x[l.u(h, STEER)],
            };
            plan.states[h + 1] = Pose::new(x[l.s(h + 1, 0)], x[l.s(h + 1, 1)], x[l.s(h + 1, 2)]);
            plan.clearance[h] = x[l.d(h + 1)];
            plan.shortfall[h] = x[l.sigma(h + 1)].max(0.0);
        }
        plan.control = Control {
            v: plan.controls[0]
                .v
                .clamp(-self.robot.max_speed, self.robot.max_speed),
            steer: plan.controls[0]
                .steer
                .clamp(-self.robot.max_steer, self.robot.max_steer),
        };
        let iterations = self.solver.solution.iterations;
        (plan.iterations, plan.passes) = if pass == 0 {
            (iterations, 1)
        } else {
            (plan.iterations + iterations, plan.passes + 1)
        };
        Ok(())
    }

    /// Read access for the sensitivity module: QP data, solution, linearisation, reference.
    pub(crate) fn internals(&self) -> Internals<'_> {
        Internals {
            layout: &self.layout,
            slots: &self.slots,
            p: &self.data.p,
            a: &self.data.a,
            x: &self.solver.solution.x,
            z: &self.solver.solution.z,
            s: &self.solver.solution.s,
            reference: &self.reference,
            solved: self.solved,
        }
    }
}

/// Borrowed view of the final QP of the last tick.
pub(crate) struct Internals<'a> {
    pub layout: &'a Layout,
    pub slots: &'a Slots,
    pub p: &'a [f64],
    pub a: &'a [f64],
    pub x: &'a [f64],
    pub z: &'a [f64],
    pub s: &'a [f64],
    pub reference: &'a [RefPoint],
    pub solved: bool,
}

fn set_tolerance(settings: &mut DefaultSettings<f64>, tol: f64) {
    settings.tol_gap_abs = tol;
    settings.tol_gap_rel = tol;
    settings.tol_feas = tol;
    settings.tol_ktratio = tol.sqrt().min(1e-4);
}

fn build_solver(
    l: &Layout,
    a: &CscMatrix<f64>,
    params: &PlannerParams,
) -> Result<DefaultSolver<f64>, ConfigError> {
    // In-place updates need presolve off and explicit zeros kept. Equilibration would be
    // computed once from the placeholder data below and then applied to every tick's data,
    // so it is off; the QP is scaled by construction (metres, radians, unit coefficients).
    // Iterative refinement roughly doubles the cost of each KKT solve on this small system and
    // is not needed for convergence: termination is judged on the true residuals.
    let mut settings = DefaultSettings {
        verbose: false,
        presolve_enable: false,
        input_sparse_dropzeros: false,
        equilibrate_enable: false,
        iterative_refinement_enable: false,
        max_iter: params.max_iter,
        ..DefaultSettings::default()
    };
    set_tolerance(&mut settings, params.tolerance);
    let n = l.n();
    let p = layout::cost_matrix(n);
    let mut b = vec![1.0; l.m()];
    for h in 0..l.t {
        for i in 0..l.k {
            b[l.row_obs(h + 1, i)] = FAR;
        }
    }
    let cones = [
        SupportedConeT::ZeroConeT(l.m_eq()),
        SupportedConeT::NonnegativeConeT(l.m() - l.m_eq()),
    ];
    DefaultSolver::new(&p, &vec![0.0; n], a, &b, &cones, settings)
        .map_err(|e| ConfigError::Solver(e.to_string()))
}
