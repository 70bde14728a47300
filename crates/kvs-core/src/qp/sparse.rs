//! The sparse, scaled form of the planner's QP and its Clarabel solver (the formulation is
//! described in the module docs of [`super`]): states as variables, deviations from the
//! zero-input response, scaled by the horizon, the KKT system banded.

use std::vec;
use std::vec::Vec;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolution, DefaultSolver, IPSolver,
    SupportedConeT,
};

use super::{QpConfig, QpData, QpError};

/// Variable and row layout of the sparse problem.
#[derive(Clone, Copy, Debug)]
pub(super) struct Layout {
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
    pub(super) fn u(&self, i: usize, j: usize) -> usize {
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
    /// For the variable `c` = `b(i, j)` (a velocity), `(i − 1)·m + j`; `None` for the others.
    /// Its position `a(i, j)` is `c − m`.
    fn velocity_slot(&self, c: usize) -> Option<usize> {
        let group = 3 * self.m;
        if c >= self.n * group || c % group < 2 * self.m {
            return None;
        }
        Some(c / group * self.m + (c % group - 2 * self.m))
    }
    /// For the variable `c` = `u(i, j)` with `i ≥ 1`, `(i − 1)·m + j` (the rate term's entry
    /// with `u(i − 1, j)`, `c − 3m`, above it); `None` for the others.
    fn rate_slot(&self, c: usize) -> Option<usize> {
        let group = 3 * self.m;
        if c < group || c >= self.n * group || c % group >= self.m {
            return None;
        }
        Some((c / group - 1) * self.m + c % group)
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
            + 2 * self.m
            + if self.slack { self.m } else { 0 }
    }
}

/// An inequality row of the QP (as the polish sees it), `sign` ±1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Row {
    /// `sign · q̇_j ≤ v̄_j` at block end `end` (1..=n).
    Velocity { end: usize, joint: usize, sign: f64 },
    /// `sign · τ_j ≤ τ̄_j` at step `step` (a block's first or last).
    Torque {
        step: usize,
        joint: usize,
        sign: f64,
    },
    /// `q_j(N) ≤ q_upper,j` (sign +1) or `q_j(N) ≥ q_lower,j` (sign −1): the terminal position.
    Position { joint: usize, sign: f64 },
    /// Soft row `index` of [`super::QpData::soft`] (the dual active-set method's only; one-sided).
    Soft { index: usize },
}

impl Row {
    /// The same bound at the other limit.
    pub(super) fn opposite(self) -> Self {
        match self {
            Self::Velocity { end, joint, sign } => Self::Velocity {
                end,
                joint,
                sign: -sign,
            },
            Self::Torque { step, joint, sign } => Self::Torque {
                step,
                joint,
                sign: -sign,
            },
            Self::Position { joint, sign } => Self::Position { joint, sign: -sign },
            // One-sided: no bound at the other limit.
            Self::Soft { index } => Self::Soft { index },
        }
    }
}

/// The sparse problem and its solver, built on the first solve and updated in place after.
pub(super) struct Sparse {
    cfg: QpConfig,
    pub(super) lay: Layout,
    solver: Option<DefaultSolver<f64>>,
    settings: DefaultSettings<f64>,
    // Triplets of A in a fixed order, and their positions in the CSC value array.
    trip: Vec<(usize, usize, f64)>,
    a_perm: Vec<usize>,
    a_csc: Option<CscMatrix<f64>>,
    p_diag: Vec<f64>,
    /// P's upper off-diagonal entries `(a(i,j), b(i,j))` (the sliding gain's cross term),
    /// one per block end and joint in the order of `b`'s index.
    p_ab: Vec<f64>,
    /// P's upper off-diagonal entries `(u(i−1,j), u(i,j))` (the rate term), one per block
    /// boundary and joint in the order of `u`'s index.
    p_uu: Vec<f64>,
    /// P's values in its CSC order (for `update_P`).
    p_nz: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
}

impl Sparse {
    pub(super) fn new(cfg: QpConfig, m: usize) -> Result<Self, QpError> {
        let lay = Layout {
            n: cfg.horizon / cfg.block,
            m,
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
        let nnz_a = 2 * lay.n * m * 4 + 4 * lay.torque_sets() * lay.n * m * (m + 2) + 2 * m + m;
        Ok(Self {
            cfg,
            lay,
            solver: None,
            settings,
            trip: Vec::with_capacity(nnz_a),
            a_perm: Vec::new(),
            a_csc: None,
            p_diag: vec![0.0; lay.vars()],
            p_ab: vec![0.0; lay.n * m],
            p_uu: vec![0.0; lay.n.saturating_sub(1) * m],
            p_nz: Vec::with_capacity(lay.vars() + 2 * lay.n * m),
            q: vec![0.0; lay.vars()],
            b: vec![0.0; lay.eq_rows() + lay.ineq_rows()],
        })
    }

    /// The inequality rows Clarabel's last solution holds active (dual above slack), into
    /// `rows`; `false` if a torque slack is among them (soft limits: no polish).
    pub(super) fn active_rows(&self, rows: &mut Vec<Row>) -> bool {
        rows.clear();
        let Some(solver) = self.solver.as_ref() else {
            return false;
        };
        let sol = &solver.solution;
        let lay = self.lay;
        let (eq, m) = (lay.eq_rows(), lay.m);
        let vel = 2 * lay.n * m;
        let torque = 2 * lay.torque_sets() * lay.n * m;
        for k in 0..lay.ineq_rows() {
            let r = eq + k;
            if sol.z[r] <= sol.s[r] && sol.s[r] > 1e-4 {
                continue;
            }
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            let joint = (k / 2) % m;
            if k < vel {
                rows.push(Row::Velocity {
                    end: k / (2 * m) + 1,
                    joint,
                    sign,
                });
            } else if k < vel + torque {
                let set = (k - vel) / (2 * m);
                let (i, last) = (set / lay.torque_sets(), set % lay.torque_sets() == 1);
                let step = i * lay.block + if last { lay.block - 1 } else { 0 };
                rows.push(Row::Torque { step, joint, sign });
            } else if k < vel + torque + 2 * m {
                rows.push(Row::Position { joint, sign });
            } else {
                return false;
            }
        }
        true
    }

    /// Solves the problem of `d` with Clarabel.
    pub(super) fn solve<const M: usize>(
        &mut self,
        d: &QpData<'_, M>,
    ) -> Result<&DefaultSolution<f64>, QpError> {
        self.load(d)?;
        let solver = self.solver.as_mut().ok_or(QpError::Solver)?;
        solver.solve();
        Ok(&solver.solution)
    }

    /// Builds Clarabel for `d` if it is not built yet (its setup — symbolic analysis,
    /// equilibration — is a few times one solve), without solving.
    pub(super) fn prepare<const M: usize>(&mut self, d: &QpData<'_, M>) -> Result<(), QpError> {
        if self.solver.is_none() {
            self.load(d)?;
        }
        Ok(())
    }

    /// Writes `d` into the solver, building it on the first call.
    fn load<const M: usize>(&mut self, d: &QpData<'_, M>) -> Result<(), QpError> {
        self.fill(d);
        self.p_values();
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
                solver.update_P(&self.p_nz).map_err(|_| QpError::Solver)?;
                solver.update_q(&self.q).map_err(|_| QpError::Solver)?;
                solver.update_A(&a.nzval).map_err(|_| QpError::Solver)?;
                solver.update_b(&self.b).map_err(|_| QpError::Solver)?;
            }
        }
        Ok(())
    }

    /// Fills the triplets of A (fixed order), P's diagonal, q and b for `d`.
    fn fill<const M: usize>(&mut self, d: &QpData<'_, M>) {
        let lay = self.lay;
        let (n, t) = (lay.n, d.dt);
        let bs = lay.block;
        // One block lasts tb; the horizon is n·tb = N·T.
        let tb = bs as f64 * t;
        let th = n as f64 * tb;
        let (sq_, sv) = (th * th, th);
        let (eps, rate) = (self.cfg.regularization, self.cfg.rate_weight);
        // Cost: ε‖q̈ − q̈_tgt‖² over every step (a block's acceleration counts `bs` times; the
        // linear term sums the block's target accelerations).
        for i in 0..n {
            for j in 0..M {
                // The rate term ρ ((u_0 − q̈_prev)² + Σ (u_i − u_{i−1})²).
                let changes = if i + 1 < n { 2.0 } else { 1.0 };
                self.p_diag[lay.u(i, j)] = 2.0 * eps * bs as f64 + 2.0 * rate * changes;
                if i > 0 {
                    self.p_uu[(i - 1) * M + j] = -2.0 * rate;
                }
                let target: f64 = match d.qdd_tgt {
                    Some(a) => (i * bs..(i + 1) * bs).map(|k| a[k][j]).sum(),
                    None => 0.0,
                };
                self.q[lay.u(i, j)] = -2.0 * eps * target;
                if i == 0 {
                    self.q[lay.u(i, j)] -= 2.0 * rate * d.prev_acc(j);
                }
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
                // w (e² + μ (ė + Λe)²) with e = σq a − r, ė = σv b − s.
                let (mu, gain) = (self.cfg.mu, self.cfg.sliding_gain);
                let sl = s + gain * r;
                self.p_diag[lay.a(i, j)] = 2.0 * w * sq_ * sq_ * (1.0 + mu * gain * gain);
                self.q[lay.a(i, j)] = -2.0 * w * sq_ * (r + mu * gain * sl);
                self.p_diag[lay.b(i, j)] = 2.0 * w * mu * sv * sv;
                self.q[lay.b(i, j)] = -2.0 * w * mu * sv * sl;
                self.p_ab[(i - 1) * M + j] = 2.0 * w * mu * gain * sq_ * sv;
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
        // The terminal position: ±a_n ≤ ±(bound − zq_N)/σq. The rows are always there (the
        // pattern never changes); a bound beyond what the velocity rows let the horizon reach
        // (|q(N) − q₀| ≤ max(v̄, |q̇₀|) T_h) is replaced by twice that reach — implied, never
        // active, and of the scale of the other rows (a far or infinite bound made Clarabel's
        // iterations stall short of its tolerance).
        for j in 0..M {
            let zq = d.q0[j] + (n * bs) as f64 * t * d.qd0[j];
            let reach = 2.0 * d.v_max[j].max(d.qd0[j].abs()) * th;
            let hi = d.q_upper[j].min(d.q0[j] + reach);
            let lo = d.q_lower[j].max(d.q0[j] - reach);
            self.trip.push((row, lay.a(n, j), 1.0));
            self.b[row] = (hi - zq) / sq_;
            row += 1;
            self.trip.push((row, lay.a(n, j), -1.0));
            self.b[row] = (zq - lo) / sq_;
            row += 1;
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

    /// P's values into `p_nz`, in CSC order: the diagonal, in each velocity variable's column
    /// the cross term with its block end's position above it, and in each acceleration's
    /// column (but the first block's) the rate term with the block before (structural entries
    /// even at Λ = 0 and ρ = 0, so the pattern never changes).
    fn p_values(&mut self) {
        let (lay, out) = (self.lay, &mut self.p_nz);
        out.clear();
        for (c, &v) in self.p_diag.iter().enumerate() {
            if let Some(k) = lay.velocity_slot(c) {
                out.push(self.p_ab[k]);
            }
            if let Some(k) = lay.rate_slot(c) {
                out.push(self.p_uu[k]);
            }
            out.push(v);
        }
    }

    fn p_matrix(&mut self) -> CscMatrix<f64> {
        let n = self.p_diag.len();
        let (mut colptr, mut rowval) = (
            vec![0; n + 1],
            Vec::with_capacity(n + self.p_ab.len() + self.p_uu.len()),
        );
        for c in 0..n {
            if self.lay.velocity_slot(c).is_some() {
                rowval.push(c - self.lay.m);
            }
            if self.lay.rate_slot(c).is_some() {
                rowval.push(c - 3 * self.lay.m);
            }
            rowval.push(c);
            colptr[c + 1] = rowval.len();
        }
        CscMatrix::new(n, n, colptr, rowval, self.p_nz.clone())
    }
}
