//! The constrained-optimal KVS planner (feature `qp`): once per vision period, the QP of
//! eqs. (10)–(12) over the next N control steps, solved with Clarabel.
//!
//! **Problem.** Decision `q̈_d(i)`, `i = 0..N−1`, for `M` joints (J1..J3 of the tailored law, or
//! the planar arm's two), with the double integrator of (11) from the period-start state
//! `(q₀, q̇₀)`; cost `Σ_{i=1..N} w_i (‖e(i)‖² + μ ‖ė(i) + Λ e(i)‖²)`, `e = q_d − q_tgt`
//! (Λ = 0, the paper's weight, unless [`QpConfig::sliding_gain`] is set), with
//! `w_N = 1 + λ` (the terminal weight of (10)) plus a tiny regularisation `ε ‖q̈_d‖²`;
//! `|q̇_d(i)| ≤ v̄`; `|M q̈_d(i) + C q̇_d(i) + G| ≤ τ̄` with `M, C, G` frozen at the period start (12);
//! the terminal position within bounds, `q_lower ≤ q_d(N) ≤ q_upper` (the joint limits).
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
//! **The unconstrained path.** Most periods have no active bound (two thirds of the bench's
//! periods at N = 33). Without its inequality rows the problem is a least-squares problem
//! whose Hessian depends only on the horizon, the period and the weights, so its Cholesky
//! factor is cached and each period costs a few triangular solves (`qp/condensed.rs`); when that
//! plan satisfies every bound it is the optimum (KKT with zero multipliers) and Clarabel is not
//! called ([`QpPath::Unconstrained`]).
//!
//! **The constrained periods.** Consecutive periods of a receding horizon mostly share their
//! active bounds. The planner starts the dual active-set method (Goldfarb–Idnani, on the same
//! cached factorisation; `qp/active.rs`) from the last period's active bounds: it adds the
//! most broken bound one at a time and releases a held one whose multiplier would turn
//! negative, and ends at the exact optimum, every KKT condition checked
//! ([`QpPath::WarmStart`], no Clarabel call). Where it cannot (its step limit, a degenerate or
//! infeasible period), Clarabel at a loose tolerance screens for the active bounds on a
//! coarser blocking and the polish makes the plan exact at the full resolution
//! ([`QpPath::Polished`]). Where that fails too, Clarabel solves the whole problem at the
//! tight tolerance, and the polish from its active bounds makes that plan exact
//! ([`QpPath::Polished`]) or, failing, it stands ([`QpPath::InteriorPoint`]): a period calls
//! Clarabel at most twice, and once at the full resolution.
//!
//! **Solver life cycle.** Every Clarabel instance is built on the first solve (so its
//! equilibration sees real data, and no later period pays for the setup) with presolve off and
//! structural zeros kept; every later period only overwrites the values (`update_P`,
//! `update_q`, `update_A`, `update_b`) — the sparsity pattern never changes.

use std::vec;
use std::vec::Vec;

use clarabel::solver::SolverStatus;
use nalgebra::{SMatrix, SVector};

mod active;
mod condensed;
mod dense;
mod sparse;

pub use dense::DenseQp;

use condensed::Condensed;
use sparse::Sparse;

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
    /// The velocity term's sliding gain Λ (1/s, ≥ 0): it weighs `ė + Λe` (the sliding variable
    /// of the KVS law (3)) instead of `ė`, `e = q_d − q_tgt`, i.e. (10)'s `S` with the
    /// off-diagonal `μΛ` and `1 + μΛ²` on the positions. 0: the paper's `S = diag(I, μI)`,
    /// whose velocity term asks every one-period plan to end at the target's velocity: while
    /// the arm is far off, each plan accelerates and then brakes, and the next accelerates
    /// again (a sawtooth at the vision rate). With Λ > 0 a plan ends approaching at
    /// `q̇_tgt − Λe`, the rate at which the sliding law would close the distance.
    pub sliding_gain: f64,
    /// Regularisation ε of the accelerations (s⁴), ≥ 0: keeps the plan unique where the cost is
    /// flat.
    pub regularization: f64,
    /// Weight ρ (s⁴, ≥ 0) of the acceleration's changes: `ρ Σ_k ‖q̈_k − q̈_{k−1}‖²` over the
    /// block boundaries, `q̈_{−1}` the acceleration applied before the plan
    /// ([`QpData::qdd_prev`]). A plan then starts from the acceleration the arm has and
    /// changes it gradually instead of stepping at the period boundary and braking toward its
    /// terminal state (the sawtooth at the vision rate, which a torque-rate limit downstream
    /// turns into tracking lag). 0: off, the paper's cost.
    pub rate_weight: f64,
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
    /// Try the exact unconstrained path first ([`QpPath::Unconstrained`]): solve the problem
    /// without its inequality rows from a cached factorisation and return that plan when it
    /// satisfies every bound. Off: every period goes to Clarabel (for comparison).
    pub unconstrained_path: bool,
    /// Clarabel's tolerance when its solution only has to find which bounds are active (0:
    /// the polish and the warm start off): the coarse screen's (at least 1e-6). The plan is
    /// recomputed exactly with the bounds held as equalities (the polish: small linear solves
    /// on the cached factorisation) and accepted when it meets every KKT condition — every
    /// bound within 1e-9, every multiplier ≥ 0 ([`QpPath::Polished`]); otherwise Clarabel
    /// solves at `tolerance` and the polish tries again from its bounds. Needs the hard
    /// limits (`slack_penalty` 0).
    pub active_set_tolerance: f64,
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
            sliding_gain: 0.0,
            regularization: 1e-10,
            rate_weight: 0.0,
            tolerance: 1e-10,
            max_iter: 50,
            block: 1,
            slack_penalty: 0.0,
            unconstrained_path: true,
            active_set_tolerance: 1e-8,
        }
    }
}

/// Why a plan could not be made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum QpError {
    /// A configuration field is out of range.
    Config(crate::FieldError),
    /// The problem data has a non-finite value or a wrong length.
    BadData(&'static str),
    /// Clarabel refused to build or update the problem.
    Solver,
}

impl core::fmt::Display for QpError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "qp config: {e}"),
            Self::BadData(what) => write!(f, "qp data: {what}"),
            Self::Solver => write!(f, "qp: the solver rejected the problem"),
        }
    }
}

impl std::error::Error for QpError {}

impl QpConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), QpError> {
        let bad = |field, reason| Err(QpError::Config(crate::FieldError { field, reason }));
        if !(1..=1000).contains(&self.horizon) {
            return bad("qp.horizon", "must be in 1..=1000 steps");
        }
        for (v, f) in [
            (self.lambda, "qp.lambda"),
            (self.mu, "qp.mu"),
            (self.sliding_gain, "qp.sliding_gain"),
            (self.regularization, "qp.regularization"),
            (self.rate_weight, "qp.rate_weight"),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, "must be finite and >= 0");
            }
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 1e-2) {
            return bad("qp.tolerance", "must be in (0, 1e-2)");
        }
        if !(self.active_set_tolerance.is_finite()
            && (self.active_set_tolerance == 0.0
                || (self.active_set_tolerance >= self.tolerance
                    && self.active_set_tolerance < 1e-2)))
        {
            return bad(
                "qp.active_set_tolerance",
                "must be 0 (off) or in [tolerance, 1e-2)",
            );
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
    /// The acceleration applied just before the plan's first step (rad/s²): the start of
    /// [`QpConfig::rate_weight`]'s first change. `None`: `qdd_tgt`'s first entry, else zero.
    pub qdd_prev: Option<SVector<f64, M>>,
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
    /// Joint position bounds (rad) on the plan's terminal state, `q_lower ≤ q_d(N) ≤ q_upper`
    /// (`±∞`: none; the joint limits less a margin, from the optimal law). Terminal only: one
    /// vision period moves a joint by at most `v̄ T_h`, and a plan that ends inside its bounds
    /// from a start inside them could leave them only by turning back within the period.
    pub q_lower: [f64; M],
    /// Upper bounds (rad).
    pub q_upper: [f64; M],
    /// Soft bounds on the positions at block ends (`&[]`: none).
    pub soft: &'a [SoftRow<M>],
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

/// A soft bound on the joint positions at a block end, `gᵀ q_d(end·B) ≤ h`: the plan may break
/// it at the cost `penalty · (gᵀq − h)` (an exact penalty: with `penalty` above the bound's
/// multiplier the plan keeps it whenever it can, and otherwise breaks it least in that
/// weighted sense; every period still has a plan). What the optimal law puts here: the
/// target's image point within the camera's field of view, linearised along the plan. Only
/// the dual active-set method sees these rows; a period it cannot solve falls back to
/// Clarabel without them ([`QpPlan::soft_excess`] says by how much the plan breaks them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftRow<const M: usize> {
    /// Block end `1..=N/B` (with `B = 1`, the step).
    pub end: usize,
    /// Coefficients on the joint positions (any unit: `h`'s per radian).
    pub g: [f64; M],
    /// Bound.
    pub h: f64,
    /// Cost per unit of excess (the QP's cost units per unit of `gᵀq − h`), > 0.
    pub penalty: f64,
}

type StepMcg<const M: usize> = (SMatrix<f64, M, M>, SMatrix<f64, M, M>, SVector<f64, M>);

impl<const M: usize> QpData<'_, M> {
    /// Joint `j`'s acceleration before the plan ([`QpData::qdd_prev`], else `qdd_tgt`'s
    /// first entry, else 0).
    fn prev_acc(&self, j: usize) -> f64 {
        match (self.qdd_prev, self.qdd_tgt) {
            (Some(a), _) => a[j],
            (None, Some(t)) if !t.is_empty() => t[0][j],
            _ => 0.0,
        }
    }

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
    /// Solver status (`Solved` on the unconstrained path).
    pub status: SolverStatus,
    /// How the plan was found.
    pub path: QpPath,
    /// Interior-point iterations (0 on the unconstrained path).
    pub iterations: u32,
    /// Wall time of the [`QpPlanner::solve`] call that made the plan (s): the data check, the
    /// unconstrained path and, where it was needed, the problem's update and Clarabel's solve.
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
    /// Largest `gᵀq − h` over the soft rows ([`QpData::soft`]), 0 when the plan keeps them
    /// all: the slack the plan needed.
    pub soft_excess: f64,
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

/// How a plan was found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum QpPath {
    /// No plan yet.
    #[default]
    None,
    /// No inequality row is active: the optimum of the problem without them, from the cached
    /// factorisation, satisfies every bound and is therefore the QP's optimum (exact).
    Unconstrained,
    /// Clarabel (the coarse screen at [`QpConfig::active_set_tolerance`], or the solve at
    /// [`QpConfig::tolerance`]) found the active bounds; the plan is the exact optimum with
    /// them held as equalities, checked against every KKT condition.
    Polished,
    /// The dual active-set method from the last period's active bounds gave the exact optimum
    /// (every KKT condition checked) without calling Clarabel. Needs
    /// [`QpConfig::active_set_tolerance`] > 0 (the polish) and the unconstrained path.
    WarmStart,
    /// Clarabel's interior-point solve of the whole problem at [`QpConfig::tolerance`].
    InteriorPoint,
}

/// The QP planner: build once, call [`QpPlanner::solve`] once per vision period.
pub struct QpPlanner<const M: usize> {
    cfg: QpConfig,
    sparse: Sparse,
    /// The polish and the warm start are on (`active_set_tolerance` > 0, hard limits, M ≤ 3).
    polish_on: bool,
    /// The coarse screen: the same problem with blocks `factor` times longer and the
    /// factor (`None`: off, or no factor of [`COARSE`] divides the horizon into ≥ 4 blocks).
    coarse: Option<(usize, Sparse)>,
    condensed: Condensed,
    blocks: Vec<SVector<f64, M>>,
    /// Clarabel's block accelerations while the polish tries to make them exact.
    clarabel: Vec<SVector<f64, M>>,
    /// The dual active-set method's step end (the optimum with the held rows and the one
    /// joining them) and the held rows' multipliers (`qp/active.rs`).
    trial: Vec<SVector<f64, M>>,
    lam: Vec<f64>,
    /// A row's coefficients over the held rows that imply it.
    coef: Vec<f64>,
    u0: Vec<SVector<f64, M>>,
    /// The dual method's `u0` less the saturated soft rows' share (`qp/active.rs`), and those
    /// rows (indices into [`QpData::soft`]).
    u0_eff: Vec<SVector<f64, M>>,
    saturated: Vec<usize>,
    rows: Vec<sparse::Row>,
    /// The active bounds of the last plan with any (its polish's, or Clarabel's): with the
    /// bounds the unconstrained plan breaks, the first guess for the next period.
    warm: Vec<sparse::Row>,
    plan: QpPlan<M>,
    solves: u64,
    unconstrained: u64,
    polished: u64,
    warm_started: u64,
}

/// `gᵀ q` of soft row `r`.
fn soft_value<const M: usize>(r: &SoftRow<M>, q: &SVector<f64, M>) -> f64 {
    (0..M).map(|j| r.g[j] * q[j]).sum()
}

/// How far past a bound a polished plan may be (relative): rounding of the equality solve.
const POLISH_FEASIBILITY: f64 = 1e-9;

/// Corrections of Clarabel's active set the polish may make before it gives up (each one
/// row released, or the broken rows added: an update of the polish's factor, not a new one).
const POLISH_ROUNDS: usize = 10;

/// The coarse screen's tolerance (at least [`QpConfig::active_set_tolerance`]): it only has to
/// name the active bounds, which the polish then corrects and checks.
const COARSE_TOLERANCE: f64 = 1e-6;

/// The coarse screen's block factors, by preference (3: a third of the KKT system).
const COARSE: [usize; 2] = [3, 2];

/// Corrections of the coarse screen's active set (its guess misses or adds rows at the edges
/// of each active stretch, about a coarse block's worth; 10 covers every period of the bench).
const COARSE_ROUNDS: usize = 10;

impl<const M: usize> QpPlanner<M> {
    /// A planner for horizon `cfg.horizon`; its Clarabel instances are built on the first
    /// solve.
    pub fn new(cfg: QpConfig) -> Result<Self, QpError> {
        cfg.validate()?;
        let n = cfg.horizon;
        Ok(Self {
            cfg,
            sparse: Sparse::new(cfg, M)?,
            polish_on: cfg.active_set_tolerance > 0.0 && cfg.slack_penalty == 0.0 && M <= 3,
            coarse: match COARSE
                .into_iter()
                .find(|c| n.is_multiple_of(cfg.block * c) && n / (cfg.block * c) >= 4)
            {
                Some(c) if cfg.active_set_tolerance > 0.0 && cfg.slack_penalty == 0.0 && M <= 3 => {
                    let screen = QpConfig {
                        tolerance: cfg.active_set_tolerance.max(COARSE_TOLERANCE),
                        block: cfg.block * c,
                        ..cfg
                    };
                    Some((c, Sparse::new(screen, M)?))
                }
                _ => None,
            },
            condensed: Condensed::new(&cfg),
            blocks: vec![SVector::zeros(); n / cfg.block],
            clarabel: vec![SVector::zeros(); n / cfg.block],
            trial: vec![SVector::zeros(); n / cfg.block],
            lam: Vec::with_capacity(2 * n * M),
            coef: Vec::with_capacity(2 * n * M),
            u0: vec![SVector::zeros(); n / cfg.block],
            u0_eff: vec![SVector::zeros(); n / cfg.block],
            saturated: Vec::with_capacity(64),
            rows: Vec::with_capacity(2 * n * M),
            warm: Vec::with_capacity(2 * n * M),
            plan: QpPlan {
                status: SolverStatus::Unsolved,
                path: QpPath::None,
                iterations: 0,
                solve_time: 0.0,
                acc: vec![SVector::zeros(); n],
                q: vec![SVector::zeros(); n + 1],
                qd: vec![SVector::zeros(); n + 1],
                torque: vec![SVector::zeros(); n],
                torque_excess: 0.0,
                soft_excess: 0.0,
            },
            solves: 0,
            unconstrained: 0,
            polished: 0,
            warm_started: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &QpConfig {
        &self.cfg
    }

    /// Solves so far (both paths).
    pub fn solves(&self) -> u64 {
        self.solves
    }

    /// Solves so far that took the exact unconstrained path ([`QpPath::Unconstrained`]).
    pub fn unconstrained_solves(&self) -> u64 {
        self.unconstrained
    }

    /// Solves so far that were polished ([`QpPath::Polished`]).
    pub fn polished_solves(&self) -> u64 {
        self.polished
    }

    /// Solves so far that the warm start made exact ([`QpPath::WarmStart`]).
    pub fn warm_started_solves(&self) -> u64 {
        self.warm_started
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
            && d.qdd_prev.is_none_or(|a| fin(a.as_slice()))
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
        let blocks = n / self.cfg.block;
        if !d.soft.iter().all(|r| {
            (1..=blocks).contains(&r.end)
                && fin(&r.g)
                && r.g.iter().any(|g| *g != 0.0)
                && r.h.is_finite()
                && r.penalty.is_finite()
                && r.penalty > 0.0
        }) {
            return Err(QpError::BadData(
                "soft rows need an end in 1..=blocks, finite nonzero g, finite h and penalty > 0",
            ));
        }
        if !(0..M).all(|j| d.q_lower[j] < d.q_upper[j]) {
            return Err(QpError::BadData(
                "position bounds must be ordered (q_lower < q_upper, ±inf for none)",
            ));
        }
        Ok(())
    }

    /// Every step of the plan from its block accelerations (the double integrator: exact, and
    /// equal to the block-end states of the sparse form), the affine torque (12) along it, and
    /// whether every inequality row of the QP holds: the velocity at every block end and the
    /// torque at each block's first (and, with move blocking, last) step.
    fn expand(&mut self, d: &QpData<'_, M>, tol: f64, soft: bool) -> bool {
        let (t, bs) = (d.dt, self.cfg.block);
        let plan = &mut self.plan;
        plan.q[0] = d.q0;
        plan.qd[0] = d.qd0;
        for i in 0..self.cfg.horizon {
            let a = self.blocks[i / bs];
            plan.acc[i] = a;
            plan.q[i + 1] = plan.q[i] + plan.qd[i] * t + a * (0.5 * t * t);
            plan.qd[i + 1] = plan.qd[i] + a * t;
        }
        plan.torque_excess = 0.0;
        let mut hold = true;
        for i in 0..self.cfg.horizon {
            let (mass, cor, grav) = d.dynamics_at(i);
            plan.torque[i] = mass * plan.acc[i] + cor * plan.qd[i] + grav;
            let row = i % bs == 0 || i % bs == bs - 1;
            for j in 0..M {
                let ratio = plan.torque[i][j].abs() / d.tau_max[j];
                plan.torque_excess = plan.torque_excess.max(ratio - 1.0);
                hold &= !row || ratio <= 1.0 + tol;
                if (i + 1) % bs == 0 {
                    hold &= plan.qd[i + 1][j].abs() <= d.v_max[j] * (1.0 + tol);
                }
            }
        }
        let end = plan.q[self.cfg.horizon];
        for j in 0..M {
            let slack = tol * (1.0 + end[j].abs());
            hold &= end[j] <= d.q_upper[j] + slack && end[j] >= d.q_lower[j] - slack;
        }
        plan.soft_excess = 0.0;
        for r in d.soft {
            let over = soft_value(r, &plan.q[r.end * bs]) - r.h;
            plan.soft_excess = plan.soft_excess.max(over);
            hold &= !soft || over <= tol * (1.0 + r.h.abs());
        }
        hold
    }

    /// An exact optimum found by `path` with the active bounds in `self.rows` (the warm start's
    /// or a polish after Clarabel): counted, and its bounds kept for the next period.
    fn accept(&mut self, path: QpPath, iterations: u32, start: std::time::Instant) -> &QpPlan<M> {
        match path {
            QpPath::WarmStart => self.warm_started += 1,
            _ => self.polished += 1,
        }
        self.warm.clone_from(&self.rows);
        self.finish(path, iterations, start)
    }

    /// Marks the plan in `self.plan` as an exact optimum found by `path`.
    fn finish(&mut self, path: QpPath, iterations: u32, start: std::time::Instant) -> &QpPlan<M> {
        self.plan.status = SolverStatus::Solved;
        self.plan.path = path;
        self.plan.iterations = iterations;
        self.plan.solve_time = start.elapsed().as_secs_f64();
        &self.plan
    }

    /// Plans one period: the exact unconstrained path when no bound is active, else the warm
    /// start, else Clarabel's coarse screen and the polish, else Clarabel at the tight
    /// tolerance, polished from its active bounds where that holds (every instance built on
    /// the first call, updated in place after). `solve_time` is the wall time of this call.
    pub fn solve(&mut self, d: &QpData<'_, M>) -> Result<&QpPlan<M>, QpError> {
        let start = std::time::Instant::now();
        self.check(d)?;
        self.solves += 1;
        if self.solves == 1 {
            // Every Clarabel instance is set up on the first period, so that a later period's
            // first constrained solve does not pay for it.
            self.sparse.prepare(d)?;
            if let Some((_, c)) = self.coarse.as_mut() {
                c.prepare(d)?;
            }
        }
        let have_u0 = self.condensed.solve(d, &mut self.u0);
        if self.cfg.unconstrained_path && have_u0 {
            self.blocks.copy_from_slice(&self.u0);
            if self.expand(d, 0.0, true) {
                self.unconstrained += 1;
                return Ok(self.finish(QpPath::Unconstrained, 0, start));
            }
        }
        let mut iterations = 0;
        // The warm start: the dual active-set method from the last period's active bounds
        // (consecutive periods of a receding horizon mostly share their active set). No
        // Clarabel call when it ends at the optimum.
        let polish = self.cfg.unconstrained_path && have_u0 && self.polish_on;
        if polish {
            self.rows.clear();
            self.rows.extend_from_slice(&self.warm);
            // Each step adds or releases one row; at most `blocks · M` are held at once.
            let steps = 3 * (self.blocks.len() * M + d.soft.len()) + 10;
            if self.dual_active_set(d, steps) {
                return Ok(self.accept(QpPath::WarmStart, 0, start));
            }
        }
        // The coarse screen: the same problem with the accelerations held over longer blocks
        // (a third of the KKT system) finds the active bounds approximately; the polish
        // corrects them at the full resolution.
        if let (Some((factor, coarse)), true) = (self.coarse.as_mut(), polish) {
            let factor = *factor;
            let sol = coarse.solve(d)?;
            iterations += sol.iterations;
            let solved = matches!(
                sol.status,
                SolverStatus::Solved | SolverStatus::AlmostSolved
            );
            if solved && coarse.active_rows(&mut self.rows) {
                self.refine_coarse_rows(factor);
                if self.polish(d, COARSE_ROUNDS) {
                    return Ok(self.accept(QpPath::Polished, iterations, start));
                }
            }
        }
        // Clarabel at the tight tolerance; the polish from its active bounds makes the plan
        // exact where it can.
        let lay = self.sparse.lay;
        let sol = self.sparse.solve(d)?;
        iterations += sol.iterations;
        let solved = matches!(sol.status, SolverStatus::Solved);
        for (k, b) in self.blocks.iter_mut().enumerate() {
            *b = SVector::from_fn(|j, _| sol.x[lay.u(k, j)]);
        }
        self.plan.status = sol.status;
        if polish && solved && self.sparse.active_rows(&mut self.rows) {
            self.clarabel.copy_from_slice(&self.blocks);
            if self.polish(d, POLISH_ROUNDS) {
                return Ok(self.accept(QpPath::Polished, iterations, start));
            }
            self.blocks.copy_from_slice(&self.clarabel);
        }
        self.plan.iterations = iterations;
        self.plan.path = QpPath::InteriorPoint;
        self.expand(d, 0.0, false);
        if !self.sparse.active_rows(&mut self.warm) {
            self.warm.clear();
        }
        self.plan.solve_time = start.elapsed().as_secs_f64();
        Ok(&self.plan)
    }
}
