//! The constrained-optimal KVS planner (feature `qp`): once per vision period, the QP of
//! eqs. (10)–(12) over the next N control steps, solved with Clarabel.
//!
//! **Problem.** Decision `q̈_d(i)`, `i = 0..N−1`, for `M` joints (J1..J3 of the tailored law, or
//! the planar arm's two), with the double integrator of (11) from the period-start state
//! `(q₀, q̇₀)`; cost `Σ_{i=1..N} w_i (‖q_d(i) − q_tgt(i)‖² + μ ‖q̇_d(i) − q̇_tgt(i)‖²)` with
//! `w_N = 1 + λ` (the terminal weight of (10)) plus a tiny regularisation `ε ‖q̈_d‖²`;
//! `|q̇_d(i)| ≤ v̄`; `|M q̈_d(i) + C q̇_d(i) + G| ≤ τ̄` with `M, C, G` frozen at the period start (12).
//!
//! **Formulation, chosen by measurement.** As written the problem is badly scaled: positions are
//! ~0.5 rad while one step's acceleration moves them by `T²/2 ≈ 5·10⁻⁷` times its value. This
//! planner uses the sparse form with the states as variables, written as **deviations from the
//! zero-input response** (`q₀ + iT q̇₀`, `q̇₀`), so every state starts at zero, and **scaled** by
//! the horizon `T_h = N T` (`δq / T_h²`, `δq̇ / T_h`: every variable is then an acceleration of
//! similar size); the torque rows are divided by their limits and the velocity rows by `T_h`.
//! The KKT system stays sparse (banded), and the plan agrees with an exact reference solve to
//! ~1e-6 rad/s² (`tests/qp.rs`).
//!
//! **Solver life cycle.** Clarabel is built on the first solve (so its equilibration sees real
//! data) with presolve off and structural zeros kept; every later period only overwrites the
//! values (`update_P`, `update_q`, `update_A`, `update_b`) — the sparsity pattern never changes.

use std::vec;
use std::vec::Vec;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{SMatrix, SVector};

/// Planner settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct QpConfig {
    /// Steps per plan `N` (the vision period over the control period; 33 at 30 Hz / 1 kHz).
    pub horizon: usize,
    /// Terminal weight λ (1).
    pub lambda: f64,
    /// Velocity-error weight μ (s²).
    pub mu: f64,
    /// Regularisation ε of the accelerations (s⁴), ≥ 0: keeps the plan unique where the cost is
    /// flat.
    pub regularization: f64,
    /// Interior-point tolerance (gap and feasibility, relative).
    pub tolerance: f64,
    /// Iteration limit.
    pub max_iter: u32,
    /// Move blocking: the acceleration is held over blocks of this many steps (1: every step
    /// free, the problem as written). With `B > 1` the states are variables only at block ends,
    /// the position/velocity cost is sampled there (each weighted `B`, the terminal one
    /// `B + λ`), the velocity bounds hold at block ends — exactly at every step, since the
    /// velocity is linear within a block — and the torque bounds at the first and last step of
    /// each block — exactly at every step for the affine model (12). The KKT system shrinks by
    /// about `B`. `horizon` must be a multiple of `B`.
    pub block: usize,
    /// Soft torque limits: 0 keeps them hard (a period whose limits cannot all hold has no
    /// plan). A positive ρ gives each joint one slack `s_j ≥ 0` (a fraction of its limit) that
    /// every torque row of the joint may use, at the cost `ρ Σ s_j`: the plan then minimises the
    /// peak excess `max |τ̃|/τ̄ − 1` per joint (an exact penalty: with ρ above the limits'
    /// multipliers the plan is the hard one whenever that exists). Every period has a plan — the
    /// least-violating one — and [`QpPlan::torque_excess`] reports the violation. The velocity
    /// limits stay hard (the torque slack keeps them feasible).
    pub slack_penalty: f64,
}

impl Default for QpConfig {
    /// N = 33, λ = 10, μ = 0.01 s², ε = 1e-10 s⁴, tolerance 1e-10 (1e-8 leaves ~1e-3 relative
    /// error in the accelerations where torque rows bind; 1e-10 costs one more iteration and
    /// leaves 2e-5), 50 iterations.
    fn default() -> Self {
        Self {
            horizon: 33,
            lambda: 10.0,
            mu: 0.01,
            regularization: 1e-10,
            tolerance: 1e-10,
            max_iter: 50,
            block: 1,
            slack_penalty: 0.0,
        }
    }
}

/// Why a plan could not be made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum QpError {
    /// A configuration field is out of range.
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
    /// The problem data has a non-finite value or a wrong length.
    BadData(&'static str),
    /// Clarabel refused to build or update the problem.
    Solver,
}

impl core::fmt::Display for QpError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config { field, reason } => write!(f, "qp config: {field}: {reason}"),
            Self::BadData(what) => write!(f, "qp data: {what}"),
            Self::Solver => write!(f, "qp: the solver rejected the problem"),
        }
    }
}

impl std::error::Error for QpError {}

impl QpConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), QpError> {
        let bad = |field, reason| Err(QpError::Config { field, reason });
        if !(1..=1000).contains(&self.horizon) {
            return bad("qp.horizon", "must be in 1..=1000 steps");
        }
        for (v, f) in [
            (self.lambda, "qp.lambda"),
            (self.mu, "qp.mu"),
            (self.regularization, "qp.regularization"),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, "must be finite and >= 0");
            }
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 1e-2) {
            return bad("qp.tolerance", "must be in (0, 1e-2)");
        }
        if self.max_iter == 0 {
            return bad("qp.max_iter", "must be >= 1");
        }
        if !(self.slack_penalty.is_finite() && self.slack_penalty >= 0.0) {
            return bad(
                "qp.slack_penalty",
                "must be finite and >= 0 (0: hard limits)",
            );
        }
        if self.block == 0 || !self.horizon.is_multiple_of(self.block) {
            return bad("qp.block", "must be >= 1 and divide the horizon");
        }
        Ok(())
    }
}

/// One period's problem data (`M` joints).
#[derive(Clone, Copy, Debug)]
pub struct QpData<'a, const M: usize> {
    /// Control period T (s).
    pub dt: f64,
    /// Period-start joint positions (rad) and velocities (rad/s).
    pub q0: SVector<f64, M>,
    /// Period-start velocities (rad/s).
    pub qd0: SVector<f64, M>,
    /// Target joint positions at steps `1..=N` (`N` entries).
    pub q_tgt: &'a [SVector<f64, M>],
    /// Target joint velocities at steps `1..=N`.
    pub qd_tgt: &'a [SVector<f64, M>],
    /// Target joint accelerations at steps `0..N` (`N` entries), optional: with them the
    /// regularisation is `ε ‖q̈_d − q̈_tgt‖²` instead of `ε ‖q̈_d‖²`, so following a moving
    /// target exactly costs nothing (with `ε ‖q̈_d‖²` the plan trades position error for
    /// acceleration and lags an accelerating target: ~3 mm on the swinging workpiece at
    /// ε = 1e-6 s⁴).
    pub qdd_tgt: Option<&'a [SVector<f64, M>]>,
    /// `M`, `C`, `G` of (12), frozen at the period start.
    pub mass: SMatrix<f64, M, M>,
    /// Coriolis matrix.
    pub coriolis: SMatrix<f64, M, M>,
    /// Gravity (and any other velocity-independent) torque (N·m).
    pub gravity: SVector<f64, M>,
    /// Per-step `M, C, G` (`N` entries each, steps `0..N`) to use in the torque rows instead of
    /// the frozen ones: the re-linearisation along a previous plan. `None`: frozen (12).
    pub per_step: Option<StepDynamics<'a, M>>,
    /// Velocity limits `v̄` (rad/s), > 0.
    pub v_max: [f64; M],
    /// Torque limits `τ̄` (N·m), > 0.
    pub tau_max: [f64; M],
}

/// `M, C, G` at every step of the horizon (re-linearised along a trajectory).
#[derive(Clone, Copy, Debug)]
pub struct StepDynamics<'a, const M: usize> {
    /// Mass matrices.
    pub mass: &'a [SMatrix<f64, M, M>],
    /// Coriolis matrices.
    pub coriolis: &'a [SMatrix<f64, M, M>],
    /// Gravity torques.
    pub gravity: &'a [SVector<f64, M>],
}

type StepMcg<const M: usize> = (SMatrix<f64, M, M>, SMatrix<f64, M, M>, SVector<f64, M>);

impl<const M: usize> QpData<'_, M> {
    /// `M, C, G` at step `s` (per-step when given, frozen otherwise).
    fn dynamics_at(&self, s: usize) -> StepMcg<M> {
        match &self.per_step {
            Some(p) => (p.mass[s], p.coriolis[s], p.gravity[s]),
            None => (self.mass, self.coriolis, self.gravity),
        }
    }
}

/// The plan of one period.
#[derive(Clone, Debug, PartialEq)]
pub struct QpPlan<const M: usize> {
    /// Solver status.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Solve time reported by Clarabel (s).
    pub solve_time: f64,
    /// `q̈_d(i)`, `i = 0..N−1` (rad/s²).
    pub acc: Vec<SVector<f64, M>>,
    /// `q_d(i)`, `i = 0..=N` (rad).
    pub q: Vec<SVector<f64, M>>,
    /// `q̇_d(i)`, `i = 0..=N` (rad/s).
    pub qd: Vec<SVector<f64, M>>,
    /// The affine torque estimate (12) along the plan, `i = 0..N−1` (N·m).
    pub torque: Vec<SVector<f64, M>>,
    /// Largest `|τ̃|/τ̄ − 1` along the plan (0 when within the limits): what a soft-limit plan
    /// ([`QpConfig::slack_penalty`]) had to violate.
    pub torque_excess: f64,
}

impl<const M: usize> QpPlan<M> {
    /// Solved to the requested accuracy (or almost).
    pub fn is_solved(&self) -> bool {
        matches!(
            self.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        )
    }
}

/// Variable and row layout of the sparse problem.
#[derive(Clone, Copy, Debug)]
struct Layout {
    /// Blocks (= steps without move blocking).
    n: usize,
    m: usize,
    /// Steps per block.
    block: usize,
    /// Torque slack variables (soft limits).
    slack: bool,
}

impl Layout {
    // Variables interleaved per step, [u_i, a_{i+1}, b_{i+1}], so the KKT matrix is banded in
    // its natural order.
    /// Acceleration of joint `j` at step `i` (0..N).
    fn u(&self, i: usize, j: usize) -> usize {
        i * 3 * self.m + j
    }
    /// Scaled position deviation at step `i` (1..=N).
    fn a(&self, i: usize, j: usize) -> usize {
        (i - 1) * 3 * self.m + self.m + j
    }
    /// Scaled velocity deviation at step `i` (1..=N).
    fn b(&self, i: usize, j: usize) -> usize {
        (i - 1) * 3 * self.m + 2 * self.m + j
    }
    /// Torque slack of joint `j` (after all other variables).
    fn s(&self, j: usize) -> usize {
        3 * self.n * self.m + j
    }
    fn vars(&self) -> usize {
        3 * self.n * self.m + if self.slack { self.m } else { 0 }
    }
    fn eq_rows(&self) -> usize {
        2 * self.n * self.m
    }
    /// Torque rows per block and joint: ± at the block's first step, and with move blocking ±
    /// at its last step too.
    fn torque_sets(&self) -> usize {
        if self.block > 1 {
            2
        } else {
            1
        }
    }
    fn ineq_rows(&self) -> usize {
        2 * self.n * self.m
            + 2 * self.torque_sets() * self.n * self.m
            + if self.slack { self.m } else { 0 }
    }
}

/// The QP planner: build once, call [`QpPlanner::solve`] once per vision period.
pub struct QpPlanner<const M: usize> {
    cfg: QpConfig,
    lay: Layout,
    solver: Option<DefaultSolver<f64>>,
    settings: DefaultSettings<f64>,
    // Triplets of A in a fixed order, and their positions in the CSC value array.
    trip: Vec<(usize, usize, f64)>,
    a_perm: Vec<usize>,
    a_csc: Option<CscMatrix<f64>>,
    p_diag: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    plan: QpPlan<M>,
    solves: u64,
}

impl<const M: usize> QpPlanner<M> {
    /// A planner for horizon `cfg.horizon`; the solver itself is built on the first solve.
    pub fn new(cfg: QpConfig) -> Result<Self, QpError> {
        cfg.validate()?;
        let lay = Layout {
            n: cfg.horizon / cfg.block,
            m: M,
            block: cfg.block,
            slack: cfg.slack_penalty > 0.0,
        };
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .iterative_refinement_enable(false)
            .max_iter(cfg.max_iter)
            .tol_gap_abs(cfg.tolerance)
            .tol_gap_rel(cfg.tolerance)
            .tol_feas(cfg.tolerance)
            .build()
            .map_err(|_| QpError::Solver)?;
        let n = cfg.horizon;
        let nnz_a = 2 * lay.n * M * 4 + 4 * lay.torque_sets() * lay.n * M * (M + 2) + M;
        Ok(Self {
            cfg,
            lay,
            solver: None,
            settings,
            trip: Vec::with_capacity(nnz_a),
            a_perm: Vec::new(),
            a_csc: None,
            p_diag: vec![0.0; lay.vars()],
            q: vec![0.0; lay.vars()],
            b: vec![0.0; lay.eq_rows() + lay.ineq_rows()],
            plan: QpPlan {
                status: SolverStatus::Unsolved,
                iterations: 0,
                solve_time: 0.0,
                acc: vec![SVector::zeros(); n],
                q: vec![SVector::zeros(); n + 1],
                qd: vec![SVector::zeros(); n + 1],
                torque: vec![SVector::zeros(); n],
                torque_excess: 0.0,
            },
            solves: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &QpConfig {
        &self.cfg
    }

    /// Solves built so far.
    pub fn solves(&self) -> u64 {
        self.solves
    }

    /// The last plan.
    pub fn plan(&self) -> &QpPlan<M> {
        &self.plan
    }

    fn check(&self, d: &QpData<'_, M>) -> Result<(), QpError> {
        let n = self.cfg.horizon;
        if d.q_tgt.len() != n
            || d.qd_tgt.len() != n
            || d.qdd_tgt.is_some_and(|a| a.len() != n)
            || d.per_step
                .is_some_and(|p| p.mass.len() != n || p.coriolis.len() != n || p.gravity.len() != n)
        {
            return Err(QpError::BadData(
                "q_tgt, qd_tgt (and qdd_tgt, per_step) need horizon entries",
            ));
        }
        let fin = |x: &[f64]| x.iter().all(|v| v.is_finite());
        if !(d.dt.is_finite() && d.dt > 0.0) {
            return Err(QpError::BadData("dt must be finite and > 0"));
        }
        if !(fin(d.q0.as_slice())
            && fin(d.qd0.as_slice())
            && fin(d.mass.as_slice())
            && fin(d.coriolis.as_slice())
            && fin(d.gravity.as_slice())
            && d.q_tgt.iter().all(|v| fin(v.as_slice()))
            && d.qd_tgt.iter().all(|v| fin(v.as_slice()))
            && d.qdd_tgt
                .is_none_or(|a| a.iter().all(|v| fin(v.as_slice())))
            && d.per_step.is_none_or(|p| {
                p.mass.iter().all(|v| fin(v.as_slice()))
                    && p.coriolis.iter().all(|v| fin(v.as_slice()))
                    && p.gravity.iter().all(|v| fin(v.as_slice()))
            }))
        {
            return Err(QpError::BadData("non-finite value"));
        }
        if !d
            .v_max
            .iter()
            .chain(d.tau_max.iter())
            .all(|v| v.is_finite() && *v > 0.0)
        {
            return Err(QpError::BadData("limits must be finite and > 0"));
        }
        Ok(())
    }

    /// Fills the triplets of A (fixed order), P's diagonal, q and b for `d`.
    fn fill(&mut self, d: &QpData<'_, M>) {
        let lay = self.lay;
        let (n, t) = (lay.n, d.dt);
        let bs = lay.block;
        // One block lasts tb; the horizon is n·tb = N·T.
        let tb = bs as f64 * t;
        let th = n as f64 * tb;
        let (sq_, sv) = (th * th, th);
        let eps = self.cfg.regularization;
        // Cost: ε‖q̈ − q̈_tgt‖² over every step (a block's acceleration counts `bs` times; the
        // linear term sums the block's target accelerations).
        for i in 0..n {
            for j in 0..M {
                self.p_diag[lay.u(i, j)] = 2.0 * eps * bs as f64;
                let target: f64 = match d.qdd_tgt {
                    Some(a) => (i * bs..(i + 1) * bs).map(|k| a[k][j]).sum(),
                    None => 0.0,
                };
                self.q[lay.u(i, j)] = -2.0 * eps * target;
            }
        }
        if lay.slack {
            for j in 0..M {
                // A tiny quadratic keeps the slack's Hessian block definite.
                self.p_diag[lay.s(j)] = 2.0 * eps.max(1e-12);
                self.q[lay.s(j)] = self.cfg.slack_penalty;
            }
        }
        for i in 1..=n {
            let w = if i == n {
                bs as f64 + self.cfg.lambda
            } else {
                bs as f64
            };
            let step = i * bs;
            for j in 0..M {
                let zq = d.q0[j] + step as f64 * t * d.qd0[j];
                let r = d.q_tgt[step - 1][j] - zq;
                let s = d.qd_tgt[step - 1][j] - d.qd0[j];
                self.p_diag[lay.a(i, j)] = 2.0 * w * sq_ * sq_;
                self.q[lay.a(i, j)] = -2.0 * w * sq_ * r;
                self.p_diag[lay.b(i, j)] = 2.0 * w * self.cfg.mu * sv * sv;
                self.q[lay.b(i, j)] = -2.0 * w * self.cfg.mu * sv * s;
            }
        }
        // Equalities (rows 0..2NM), then inequalities.
        self.trip.clear();
        let mut row = 0;
        for i in 0..n {
            for j in 0..M {
                // a_{i+1} − a_i − (tb σv/σq) b_i − (tb²/(2σq)) u_i = 0
                self.trip.push((row, lay.a(i + 1, j), 1.0));
                if i > 0 {
                    self.trip.push((row, lay.a(i, j), -1.0));
                    self.trip.push((row, lay.b(i, j), -tb * sv / sq_));
                }
                self.trip.push((row, lay.u(i, j), -tb * tb / (2.0 * sq_)));
                self.b[row] = 0.0;
                row += 1;
                // b_{i+1} − b_i − (tb/σv) u_i = 0
                self.trip.push((row, lay.b(i + 1, j), 1.0));
                if i > 0 {
                    self.trip.push((row, lay.b(i, j), -1.0));
                }
                self.trip.push((row, lay.u(i, j), -tb / sv));
                self.b[row] = 0.0;
                row += 1;
            }
        }
        // Velocity bounds at block ends 1..=n: ±b ≤ (v̄ ∓ q̇₀)/σv.
        for i in 1..=n {
            for j in 0..M {
                self.trip.push((row, lay.b(i, j), 1.0));
                self.b[row] = (d.v_max[j] - d.qd0[j]) / sv;
                row += 1;
                self.trip.push((row, lay.b(i, j), -1.0));
                self.b[row] = (d.v_max[j] + d.qd0[j]) / sv;
                row += 1;
            }
        }
        // Torque bounds, rows scaled by 1/τ̄_j: at each block's first step
        // ±(M u_i + C σv b_i) ≤ τ̄ ∓ (G + C q̇₀), and with move blocking at its last step, where
        // the velocity is b_i σv + (bs−1) T u_i: ±((M + (bs−1) T C) u_i + C σv b_i) ≤ ….
        for i in 0..n {
            for set in 0..lay.torque_sets() {
                let lag = if set == 0 { 0.0 } else { (bs - 1) as f64 * t };
                // The step this row bounds: the block's first, or (move blocking) its last.
                let step = i * bs + if set == 0 { 0 } else { bs - 1 };
                let (mass, cor, grav) = d.dynamics_at(step);
                let bias = grav + cor * d.qd0;
                for j in 0..M {
                    let s = 1.0 / d.tau_max[j];
                    for sign in [1.0, -1.0] {
                        for k in 0..M {
                            let m_eff = mass[(j, k)] + lag * cor[(j, k)];
                            self.trip.push((row, lay.u(i, k), sign * s * m_eff));
                        }
                        if i > 0 {
                            for k in 0..M {
                                self.trip
                                    .push((row, lay.b(i, k), sign * s * sv * cor[(j, k)]));
                            }
                        }
                        if lay.slack {
                            self.trip.push((row, lay.s(j), -1.0));
                        }
                        self.b[row] = s * (d.tau_max[j] - sign * bias[j]);
                        row += 1;
                    }
                }
            }
        }
        // Slacks are nonnegative: −s ≤ 0.
        if lay.slack {
            for j in 0..M {
                self.trip.push((row, lay.s(j), -1.0));
                self.b[row] = 0.0;
                row += 1;
            }
        }
        debug_assert_eq!(row, lay.eq_rows() + lay.ineq_rows());
    }

    /// Builds the CSC of A from the triplets (first call), recording where each triplet lands.
    fn build_a(&mut self) -> CscMatrix<f64> {
        let rows = self.lay.eq_rows() + self.lay.ineq_rows();
        let cols = self.lay.vars();
        let mut order: Vec<usize> = (0..self.trip.len()).collect();
        order.sort_by_key(|&k| (self.trip[k].1, self.trip[k].0));
        let mut colptr = vec![0usize; cols + 1];
        let mut rowval = Vec::with_capacity(order.len());
        let mut nzval = Vec::with_capacity(order.len());
        self.a_perm = vec![0; order.len()];
        for (pos, &k) in order.iter().enumerate() {
            let (r, c, v) = self.trip[k];
            colptr[c + 1] += 1;
            rowval.push(r);
            nzval.push(v);
            self.a_perm[k] = pos;
        }
        for c in 0..cols {
            colptr[c + 1] += colptr[c];
        }
        CscMatrix::new(rows, cols, colptr, rowval, nzval)
    }

    fn p_matrix(&self) -> CscMatrix<f64> {
        let n = self.p_diag.len();
        CscMatrix::new(
            n,
            n,
            (0..=n).collect(),
            (0..n).collect(),
            self.p_diag.clone(),
        )
    }

    /// Plans one period. The solver is built on the first call and updated in place after.
    pub fn solve(&mut self, d: &QpData<'_, M>) -> Result<&QpPlan<M>, QpError> {
        self.check(d)?;
        self.fill(d);
        match self.solver.as_mut() {
            None => {
                let a = self.build_a();
                let p = self.p_matrix();
                let cones = [
                    SupportedConeT::ZeroConeT(self.lay.eq_rows()),
                    SupportedConeT::NonnegativeConeT(self.lay.ineq_rows()),
                ];
                let solver =
                    DefaultSolver::new(&p, &self.q, &a, &self.b, &cones, self.settings.clone())
                        .map_err(|_| QpError::Solver)?;
                self.a_csc = Some(a);
                self.solver = Some(solver);
            }
            Some(solver) => {
                let a = self.a_csc.as_mut().ok_or(QpError::Solver)?;
                for (k, &(_, _, v)) in self.trip.iter().enumerate() {
                    a.nzval[self.a_perm[k]] = v;
                }
                solver.update_P(&self.p_diag).map_err(|_| QpError::Solver)?;
                solver.update_q(&self.q).map_err(|_| QpError::Solver)?;
                solver.update_A(&a.nzval).map_err(|_| QpError::Solver)?;
                solver.update_b(&self.b).map_err(|_| QpError::Solver)?;
            }
        }
        let solver = self.solver.as_mut().ok_or(QpError::Solver)?;
        solver.solve();
        self.solves += 1;
        let sol = &solver.solution;
        let lay = self.lay;
        let t = d.dt;
        let plan = &mut self.plan;
        plan.status = sol.status;
        plan.iterations = sol.iterations;
        plan.solve_time = sol.solve_time;
        plan.q[0] = d.q0;
        plan.qd[0] = d.qd0;
        // Every step from the double integrator with the block's acceleration: exact, and equal
        // to the block-end states the solver has (with `block = 1`, to the states themselves).
        for i in 0..self.cfg.horizon {
            let k = i / lay.block;
            let a = SVector::from_fn(|j, _| sol.x[lay.u(k, j)]);
            plan.acc[i] = a;
            plan.q[i + 1] = plan.q[i] + plan.qd[i] * t + a * (0.5 * t * t);
            plan.qd[i + 1] = plan.qd[i] + a * t;
        }
        plan.torque_excess = 0.0;
        for i in 0..self.cfg.horizon {
            let (mass, cor, grav) = d.dynamics_at(i);
            plan.torque[i] = mass * plan.acc[i] + cor * plan.qd[i] + grav;
            for j in 0..M {
                plan.torque_excess = plan
                    .torque_excess
                    .max(plan.torque[i][j].abs() / d.tau_max[j] - 1.0);
            }
        }
        Ok(&self.plan)
    }
}
