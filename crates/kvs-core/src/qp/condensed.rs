//! The exact fast path: the plan of the problem without its inequality rows, from a
//! factorisation cached across periods.
//!
//! Without the inequality rows the QP is a least-squares problem in the block accelerations
//! alone (the states are linear in them): per joint, with `n` blocks of `B` steps, `t_b = B T`,
//! `T_h = n t_b`, the position deviation at block end `i` is `T_h² Σ_{k<i} φ_ik u_k` with
//! `φ_ik = (i − k − ½)/n²` and the velocity deviation `T_h Σ_{k<i} u_k / n`. The normal
//! equations, divided by `2 T_h⁴` so that every entry is dimensionless and of order one, are
//! `H̃ u = g̃` with
//!
//! `H̃_kl = Σ_{i>max(k,l)} w_i ((1 + μΛ²) φ_ik φ_il + ν/n² + κ (φ_ik + φ_il)/n) + δ_kl ε B / T_h⁴`,
//! `ν = μ / T_h²`, `κ = μΛ / T_h` (Λ the sliding gain, 0 for the paper's weight),
//!
//! `g̃_k = Σ_{i>k} w_i ((1 + μΛ²) φ_ik r_i / T_h² + ν s_i / (n T_h)
//! + κ (φ_ik s_i / T_h + r_i / (n T_h²))) + ε Σ_{block k} q̈_tgt / T_h⁴`,
//!
//! and with the rate weight ρ, `H̃ += (ρ / T_h⁴) DᵀD` (`D` the first differences of the
//! blocks, its first row `u_0` alone: `u_0 − q̈_prev`) and `g̃_0 += ρ q̈_prev / T_h⁴`,
//!
//! where `r_i`, `s_i` are the target's deviation from the zero-input response. `H̃` is the
//! same for every joint and does not depend on the targets, the start state or `M, C, G`: only
//! on `N, B, T, λ, μ, Λ, ε, ρ`. It is factorised once (again only if `T` changes) and each period
//! costs one pair of triangular solves per joint.
//!
//! The problem is strictly convex, so when this plan satisfies every inequality row of the QP,
//! it is the QP's optimum (the KKT conditions hold with all multipliers zero) — exactly, not to
//! an interior-point tolerance.

use std::vec::Vec;

use nalgebra::{linalg::Cholesky, DMatrix, DVector, Dyn, SVector};

use super::sparse::Row;

fn sq(x: f64) -> f64 {
    x * x
}
use super::{QpConfig, QpData};

/// The cached factorisation of `H̃` and its work vector.
pub(super) struct Condensed {
    n: usize,
    block: usize,
    lambda: f64,
    mu: f64,
    /// The sliding gain Λ (1/s).
    gain: f64,
    eps: f64,
    /// The rate weight ρ (s⁴).
    rate: f64,
    /// The control period the factor is for (NaN before the first solve).
    dt: f64,
    chol: Option<Cholesky<f64, Dyn>>,
    /// `H̃` itself (for [`super::QpPlanner::dense_problem`]).
    h: DMatrix<f64>,
    rhs: DVector<f64>,
    // The polish's work, kept between its calls within one period: the factored rows,
    // H̃⁻¹Eᵀ and its running sums (row i at i·N·M and i·(N+1)·M),
    // E u0 − e, the Schur complement's Cholesky factor (row-major, stride N·M) and the
    // multipliers. Sized on first use; cleared by each period's [`Self::solve`].
    fact: Vec<Row>,
    x: Vec<f64>,
    xcum: Vec<f64>,
    /// `X`'s running sums weighted by the block index, `Σ_{k<b} k X[k]` (the terminal
    /// position rows' coefficients fall linearly with the block).
    xcum1: Vec<f64>,
    res: Vec<f64>,
    lfac: Vec<f64>,
    lam: Vec<f64>,
    /// `L⁻¹ (E u0 − e)`, the forward half of the multipliers' solve, valid for its first
    /// `y_valid` rows: a row appended extends it, only a changed row or right-hand side
    /// recomputes it from there.
    y: Vec<f64>,
    y_valid: usize,
    /// `1 / L_ii` of the factored rows.
    dinv: Vec<f64>,
    /// The plan's joint-major scratch (`[l·n + k]`).
    plan: Vec<f64>,
    vtmp: Vec<f64>,
    /// `H̃⁻¹` and its columns' running sums, `pcum[:, b] = Σ_{k<b} H̃⁻¹[:, k]` (`n × (n+1)`),
    /// and weighted by the block, `pcum1[:, b] = Σ_{k<b} k H̃⁻¹[:, k]`.
    hinv: DMatrix<f64>,
    pcum: DMatrix<f64>,
    pcum1: DMatrix<f64>,
}

impl Condensed {
    pub(super) fn new(cfg: &QpConfig) -> Self {
        let n = cfg.horizon / cfg.block;
        Self {
            n,
            block: cfg.block,
            lambda: cfg.lambda,
            mu: cfg.mu,
            gain: cfg.sliding_gain,
            eps: cfg.regularization,
            rate: cfg.rate_weight,
            dt: f64::NAN,
            chol: None,
            h: DMatrix::zeros(0, 0),
            rhs: DVector::zeros(n),
            fact: Vec::new(),
            x: Vec::new(),
            xcum: Vec::new(),
            xcum1: Vec::new(),
            res: Vec::new(),
            lfac: Vec::new(),
            lam: Vec::new(),
            y: Vec::new(),
            y_valid: 0,
            dinv: Vec::new(),
            plan: Vec::new(),
            vtmp: Vec::new(),
            hinv: DMatrix::zeros(0, 0),
            pcum: DMatrix::zeros(0, 0),
            pcum1: DMatrix::zeros(0, 0),
        }
    }

    /// Block-end weight `w_i`, `i = 1..=n` (the terminal one carries λ).
    fn weight(&self, i: usize) -> f64 {
        let b = self.block as f64;
        if i == self.n {
            b + self.lambda
        } else {
            b
        }
    }

    /// The sliding gain's factors for the horizon `th`: `1 + μΛ²` on the position term and
    /// `κ = μΛ / T_h` on the position–velocity cross term.
    fn sliding(&self, th: f64) -> (f64, f64) {
        (
            1.0 + self.mu * self.gain * self.gain,
            self.mu * self.gain / th,
        )
    }

    fn phi(&self, i: usize, k: usize) -> f64 {
        (i as f64 - k as f64 - 0.5) / (self.n * self.n) as f64
    }

    /// Factorises `H̃` for the control period `dt` (allocates; once per period length).
    fn factor(&mut self, dt: f64) {
        let n = self.n;
        let th = n as f64 * self.block as f64 * dt;
        let nu = self.mu / (th * th);
        let (pos, kappa) = self.sliding(th);
        let reg = self.eps * self.block as f64 / th.powi(4);
        let mut h = DMatrix::<f64>::zeros(n, n);
        for k in 0..n {
            for l in 0..=k {
                let s: f64 = (k + 1..=n)
                    .map(|i| {
                        let (pk, pl) = (self.phi(i, k), self.phi(i, l));
                        self.weight(i)
                            * (pos * pk * pl + nu / (n * n) as f64 + kappa * (pk + pl) / n as f64)
                    })
                    .sum();
                h[(k, l)] = s;
                h[(l, k)] = s;
            }
            h[(k, k)] += reg;
        }
        // The rate term: (u_0 − q̈_prev)² and (u_k − u_{k−1})².
        let rr = self.rate / th.powi(4);
        for k in 0..n {
            h[(k, k)] += if k + 1 < n { 2.0 * rr } else { rr };
            if k > 0 {
                h[(k, k - 1)] -= rr;
                h[(k - 1, k)] -= rr;
            }
        }
        self.h = h.clone();
        self.chol = Cholesky::new(h);
        if let Some(c) = &self.chol {
            self.hinv = c.inverse();
            self.pcum = DMatrix::zeros(n, n + 1);
            self.pcum1 = DMatrix::zeros(n, n + 1);
            for b in 0..n {
                for r in 0..n {
                    self.pcum[(r, b + 1)] = self.pcum[(r, b)] + self.hinv[(r, b)];
                    self.pcum1[(r, b + 1)] = self.pcum1[(r, b)] + b as f64 * self.hinv[(r, b)];
                }
            }
        }
        self.dt = dt;
    }

    /// The block accelerations of the problem without its inequality rows, into
    /// `out[0..n]`; `false` when `H̃` could not be factorised (numerically not definite).
    pub(super) fn solve<const M: usize>(
        &mut self,
        d: &QpData<'_, M>,
        out: &mut [SVector<f64, M>],
    ) -> bool {
        // A new period: the polish's factored rows were for the last one's data.
        self.fact.clear();
        self.y_valid = 0;
        if self.dt != d.dt {
            self.factor(d.dt);
        }
        let (n, bs) = (self.n, self.block);
        let th = n as f64 * bs as f64 * d.dt;
        let nu = self.mu / (th * th);
        let (pos, kappa) = self.sliding(th);
        let reg = self.eps / th.powi(4);
        let Some(chol) = self.chol.as_ref() else {
            return false;
        };
        let inv_n2 = 1.0 / (n * n) as f64;
        for j in 0..M {
            // g̃_k = Σ_{i>k} (i − k − ½) c_i + Σ_{i>k} e_i (+ the regularisation), with
            // c_i = w_i ((1 + μΛ²) r_i / T_h² + κ s_i / T_h) / n² and
            // e_i = w_i (ν s_i / T_h + κ r_i / T_h²) / n: suffix sums, O(n).
            let (mut s1, mut s0, mut se) = (0.0, 0.0, 0.0);
            for k in (0..n).rev() {
                let i = k + 1;
                let step = i * bs;
                let zq = d.q0[j] + step as f64 * d.dt * d.qd0[j];
                let (r, sv) = (d.q_tgt[step - 1][j] - zq, d.qd_tgt[step - 1][j] - d.qd0[j]);
                let w = self.weight(i);
                let c = w * (pos * r / (th * th) + kappa * sv / th) * inv_n2;
                s1 += (i as f64 - 0.5) * c;
                s0 += c;
                se += w * (nu * sv / th + kappa * r / (th * th)) / n as f64;
                let mut g = s1 - k as f64 * s0 + se;
                if let Some(a) = d.qdd_tgt {
                    g += reg * (k * bs..(k + 1) * bs).map(|t| a[t][j]).sum::<f64>();
                }
                self.rhs[k] = g;
            }
            self.rhs[0] += self.rate / th.powi(4) * d.prev_acc(j);
            chol.solve_mut(&mut self.rhs);
            for k in 0..n {
                out[k][j] = self.rhs[k];
            }
        }
        true
    }

    /// The polish: the optimum with `rows` held as equalities, from the unconstrained optimum
    /// `u0` (block accelerations, from [`Self::solve`]), into `out`. With `E u = e` the active
    /// rows (each normalised), the KKT system `H̃ u − g̃ + Eᵀλ = 0`, `E u = e` gives
    /// `(E H̃⁻¹ Eᵀ) λ = E u0 − e` and `u = u0 − H̃⁻¹ Eᵀ λ`. Every row is, per joint, a
    /// multiple of one block plus a multiple of the blocks before it ([`Compact`]), so
    /// `H̃⁻¹ Eᵀ` comes from cached columns of `H̃⁻¹` and their running sums, O(N) per row, and
    /// the Schur complement from running sums of those, O(M) per entry.
    ///
    /// The Schur complement's Cholesky factor is kept between calls of one period: rows that
    /// `rows` shares with the last call's as a prefix keep their factor rows, a row appended
    /// costs one bordered row (O(k²)), and one row removed from the last call's costs a
    /// rank-one update of the rows after it (O(k²)) instead of a new factor (O(k³)). The
    /// corrections of [`super::QpPlanner`] remove one row or append a few per call.
    ///
    /// A row implied by the rows before it is removed from `rows` (its multiplier is zero);
    /// whether it holds is the caller's check like every other row's. `None` when a row is
    /// zero or not finite; otherwise `out` holds the equality-constrained optimum and the
    /// result is `Some(false)` when a multiplier is negative (the rows are not the active set;
    /// [`Self::multiplier`] says which), `Some(true)` otherwise; whether every other row holds
    /// is the caller's check.
    pub(super) fn polish<const M: usize>(
        &mut self,
        d: &QpData<'_, M>,
        rows: &mut Vec<Row>,
        u0: &[SVector<f64, M>],
        out: &mut [SVector<f64, M>],
    ) -> Option<bool> {
        let n = self.n;
        let nm = n * M;
        // One row more than the variables may be asked for: it can only be implied by the
        // others (the dual method's next row when the held ones span every direction).
        if M > 3 || rows.len() > nm + 1 || self.hinv.nrows() != n {
            self.fact.clear();
            self.y_valid = 0;
            return None;
        }
        let w = (n + 1) * M;
        self.x.resize((nm + 1) * nm, 0.0);
        self.xcum.resize(w * (nm + 1), 0.0);
        self.xcum1.resize(w * (nm + 1), 0.0);
        self.lfac.resize((nm + 1) * nm, 0.0);
        self.res.resize(nm + 1, 0.0);
        self.lam.resize(nm + 1, 0.0);
        self.y.resize(nm + 1, 0.0);
        self.dinv.resize(nm + 1, 0.0);
        self.plan.resize(nm, 0.0);
        let shared = self
            .fact
            .iter()
            .zip(rows.iter())
            .take_while(|(a, b)| a == b)
            .count();
        if self.fact.len() == rows.len() + 1 && rows[shared..] == self.fact[shared + 1..] {
            self.remove_row::<M>(shared);
        } else {
            self.fact.truncate(shared);
            self.y_valid = self.y_valid.min(shared);
        }
        let mut i = self.fact.len();
        while i < rows.len() {
            if self.append_row::<M>(d, rows[i], u0)? {
                i += 1;
            } else {
                // Implied by the rows before it (with move blocking, a block's two torque rows
                // of one joint where C is nil): released, with multiplier zero.
                rows.remove(i);
            }
        }
        let k = rows.len();
        // λ from the factor: two triangular solves, the forward one kept for the rows it
        // is still valid for, the backward one by rows of L (axpy: contiguous).
        let (l, y, dinv) = (&self.lfac, &mut self.y, &self.dinv);
        for i in self.y_valid.min(k)..k {
            y[i] = (self.res[i] - dot(&l[i * nm..i * nm + i], &y[..i])) * dinv[i];
        }
        self.y_valid = k;
        let lam = &mut self.lam;
        lam[..k].copy_from_slice(&y[..k]);
        back_substitute(l, nm, dinv, &mut lam[..k]);
        let scale = lam[..k].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut all = true;
        for l in &mut lam[..k] {
            // Zero within rounding: a weakly active row.
            if *l < 0.0 && *l >= -1e-8 * scale {
                *l = 0.0;
            }
            all &= *l >= 0.0;
        }
        // The equality-constrained optimum, also when a multiplier is negative: the dual
        // active-set method steps toward it (`qp/dual.rs`).
        // u = u0 − Σ λ_r X_r, joint-major like X's rows (contiguous axpys).
        let plan = &mut self.plan[..nm];
        for l in 0..M {
            for kk in 0..n {
                plan[l * n + kk] = u0[kk][l];
            }
        }
        for r in 0..k {
            let lam = self.lam[r];
            for (o, xv) in plan.iter_mut().zip(&self.x[r * nm..(r + 1) * nm]) {
                *o -= lam * xv;
            }
        }
        for (kk, o) in out[..n].iter_mut().enumerate() {
            for l in 0..M {
                o[l] = plan[l * n + kk];
            }
        }
        Some(all)
    }

    /// Appends `row` (normalised) to the factored rows: its `H̃⁻¹ Eᵀ` and running sums, its
    /// right-hand side `E u0 − e` and its bordered row of the Schur complement's Cholesky
    /// factor. `Some(false)` (nothing appended) when it depends on the rows before it, `None`
    /// when it is zero or not finite.
    fn append_row<const M: usize>(
        &mut self,
        d: &QpData<'_, M>,
        row: Row,
        u0: &[SVector<f64, M>],
    ) -> Option<bool> {
        let (n, i) = (self.n, self.fact.len());
        let (nm, w) = (n * M, (n + 1) * M);
        let c = compact::<M>(d, self.block, row);
        let norm = compact_norm::<M>(&c);
        if norm.is_nan() || norm <= 0.0 {
            return None;
        }
        let (blk, mut a, mut b, mut g) = (c.blk, [0.0; 3], [0.0; 3], [0.0; 3]);
        for l in 0..M {
            a[l] = c.alpha[l] / norm;
            b[l] = c.beta[l] / norm;
            g[l] = c.gamma[l] / norm;
        }
        // X_i = H̃⁻¹ E_iᵀ (joint-major: [l·n + k]; hinv_entry's sum over whole columns of
        // the column-major caches) and its running sums.
        fn column(m: &DMatrix<f64>, c: usize) -> &[f64] {
            let n = m.nrows();
            &m.as_slice()[c * n..(c + 1) * n]
        }
        let (pc, pc1) = (column(&self.pcum, blk), column(&self.pcum1, blk));
        let hc = (blk < n).then(|| column(&self.hinv, blk));
        for l in 0..M {
            let (x, xc, xc1) = (
                &mut self.x[i * nm + l * n..i * nm + (l + 1) * n],
                &mut self.xcum[i * w + l * (n + 1)..i * w + (l + 1) * (n + 1)],
                &mut self.xcum1[i * w + l * (n + 1)..i * w + (l + 1) * (n + 1)],
            );
            for (xv, p) in x.iter_mut().zip(pc) {
                *xv = b[l] * p;
            }
            if g[l] != 0.0 {
                for (xv, p) in x.iter_mut().zip(pc1) {
                    *xv -= g[l] * p;
                }
            }
            if let Some(hc) = hc {
                for (xv, h) in x.iter_mut().zip(hc) {
                    *xv += a[l] * h;
                }
            }
            let (mut acc, mut acc1) = (0.0, 0.0);
            xc[0] = 0.0;
            xc1[0] = 0.0;
            for (kk, v) in x.iter().enumerate() {
                acc += v;
                acc1 += kk as f64 * v;
                xc[kk + 1] = acc;
                xc1[kk + 1] = acc1;
            }
        }
        let mut eu = 0.0;
        for l in 0..M {
            eu += (0..blk)
                .map(|kk| (b[l] - g[l] * kk as f64) * u0[kk][l])
                .sum::<f64>();
            if blk < n {
                eu += a[l] * u0[blk][l];
            }
        }
        self.res[i] = eu - c.rhs / norm;
        // Row i of the Schur complement, S_ij = E_i X_j, and of its factor.
        let schur = |j: usize| -> f64 {
            let mut v = 0.0;
            for l in 0..M {
                v += b[l] * self.xcum[j * w + l * (n + 1) + blk];
                if g[l] != 0.0 {
                    v -= g[l] * self.xcum1[j * w + l * (n + 1) + blk];
                }
                if blk < n {
                    v += a[l] * self.x[j * nm + l * n + blk];
                }
            }
            v
        };
        let sii = schur(i);
        for j in 0..i {
            let sij = schur(j);
            let lf = &mut self.lfac;
            let (done, new) = lf.split_at_mut(i * nm);
            let v = sij - dot(&new[..j], &done[j * nm..j * nm + j]);
            new[j] = v * self.dinv[j];
        }
        let lf = &mut self.lfac;
        let new = &lf[i * nm..i * nm + i];
        let diag = sii - dot(new, new);
        if diag.is_nan() {
            return None;
        }
        if i >= nm || diag <= 1e-12 * sii.abs().max(f64::MIN_POSITIVE) {
            return Some(false);
        }
        lf[i * nm + i] = diag.sqrt();
        self.dinv[i] = 1.0 / lf[i * nm + i];
        self.fact.push(row);
        Some(true)
    }

    /// Removes factored row `p`: the rows after it move up one, and the factor of the
    /// Schur complement without row and column `p` is the old trailing factor updated by the
    /// old column `p` below the diagonal (rank one).
    fn remove_row<const M: usize>(&mut self, p: usize) {
        self.y_valid = self.y_valid.min(p);
        let (n, k) = (self.n, self.fact.len());
        let (nm, w) = (n * M, (n + 1) * M);
        let lf = &mut self.lfac;
        self.vtmp.clear();
        for i in p + 1..k {
            self.vtmp.push(lf[i * nm + p]);
            // Row i becomes row i − 1 without column p.
            lf.copy_within(i * nm..i * nm + p, (i - 1) * nm);
            lf.copy_within(i * nm + p + 1..i * nm + i + 1, (i - 1) * nm + p);
        }
        let v = &mut self.vtmp;
        for c in 0..k - 1 - p {
            let cc = (p + c) * nm + p + c;
            let r = lf[cc].hypot(v[c]);
            let (cs, sn) = (r / lf[cc], v[c] / lf[cc]);
            let ics = lf[cc] / r;
            lf[cc] = r;
            self.dinv[p + c] = 1.0 / r;
            for rr in c + 1..k - 1 - p {
                let e = (p + rr) * nm + p + c;
                lf[e] = (lf[e] + sn * v[rr]) * ics;
                v[rr] = cs * v[rr] - sn * lf[e];
            }
        }
        self.x.copy_within((p + 1) * nm..k * nm, p * nm);
        self.xcum.copy_within((p + 1) * w..k * w, p * w);
        self.xcum1.copy_within((p + 1) * w..k * w, p * w);
        self.res.copy_within(p + 1..k, p);
        self.fact.remove(p);
    }

    /// `H̃` (after a [`Self::solve`] for the current period length).
    pub(super) fn hessian(&self) -> &DMatrix<f64> {
        &self.h
    }

    /// The multiplier bound of soft row `row` in the polish's units (its row normalised,
    /// the cost divided by `2 T_h⁴`): the penalty's `ρ` per unit of `gᵀq − h` is
    /// `ρ t_b² ‖c‖ / (2 T_h⁴)` per unit of the normalised row.
    pub(super) fn soft_bound<const M: usize>(&self, d: &QpData<'_, M>, row: Row) -> f64 {
        let Row::Soft { index } = row else {
            return f64::INFINITY;
        };
        let tb = self.block as f64 * d.dt;
        let th = self.n as f64 * tb;
        let c = compact::<M>(d, self.block, row);
        d.soft[index].penalty * tb * tb * compact_norm::<M>(&c) / (2.0 * th.powi(4))
    }

    /// `u += s · H̃⁻¹ Eᵀ` for `row` normalised (a saturated soft row's share of the plan:
    /// its multiplier at its bound `s` is no longer the factor's to solve for).
    pub(super) fn add_hinv_row<const M: usize>(
        &self,
        d: &QpData<'_, M>,
        row: Row,
        s: f64,
        u: &mut [SVector<f64, M>],
    ) {
        let n = self.n;
        let c = compact::<M>(d, self.block, row);
        let f = s / compact_norm::<M>(&c);
        for l in 0..M {
            let coef = (c.alpha[l], c.beta[l], c.gamma[l]);
            for (kk, uk) in u.iter_mut().enumerate().take(n) {
                uk[l] += f * hinv_entry((&self.hinv, &self.pcum, &self.pcum1), coef, c.blk, kk);
            }
        }
    }

    /// Forgets the factored rows (their right-hand sides `E u0 − e` are for the `u0` they
    /// were factored with; the next polish factors from scratch).
    pub(super) fn forget(&mut self) {
        self.fact.clear();
        self.y_valid = 0;
    }

    /// `u0` moved by `s · H̃⁻¹ Eᵀ` of `row` (normalised; [`Self::add_hinv_row`]): the factored
    /// rows' right-hand sides `E u0 − e` move by `s · E_i H̃⁻¹ E_rowᵀ`, so the factor stays.
    pub(super) fn shift_u0<const M: usize>(&mut self, d: &QpData<'_, M>, row: Row, s: f64) {
        let n = self.n;
        // dv = s H̃⁻¹ Eᵀ, joint-major ([l·n + k]), in the polish's scratch.
        let c = compact::<M>(d, self.block, row);
        let f = s / compact_norm::<M>(&c);
        let mut dv = core::mem::take(&mut self.vtmp);
        dv.clear();
        for l in 0..M {
            let coef = (c.alpha[l], c.beta[l], c.gamma[l]);
            for kk in 0..n {
                dv.push(f * hinv_entry((&self.hinv, &self.pcum, &self.pcum1), coef, c.blk, kk));
            }
        }
        for i in 0..self.fact.len() {
            let c = compact::<M>(d, self.block, self.fact[i]);
            let norm = compact_norm::<M>(&c);
            let mut e = 0.0;
            for l in 0..M {
                e += (0..c.blk.min(n))
                    .map(|k| (c.beta[l] - c.gamma[l] * k as f64) * dv[l * n + k])
                    .sum::<f64>();
                if c.blk < n {
                    e += c.alpha[l] * dv[l * n + c.blk];
                }
            }
            self.res[i] += e / norm;
        }
        self.y_valid = 0;
        self.vtmp = dv;
    }

    /// After a polish released the row it was asked to append last because the `k` rows
    /// before it imply it: the coefficients `c` of that row over them (`E_pᵀ = Σ c_i E_iᵀ`,
    /// the rows normalised as factored), `c = S⁻¹ E H̃⁻¹ E_pᵀ` from the bordered row the
    /// factor had computed for it (`L⁻¹ S_{·p}`, still in the factor's row `k`).
    pub(super) fn implied_coefficients<const M: usize>(&self, k: usize, c: &mut [f64]) {
        let nm = self.n * M;
        let l = &self.lfac;
        c[..k].copy_from_slice(&l[k * nm..k * nm + k]);
        back_substitute(l, nm, &self.dinv, &mut c[..k]);
    }

    /// The multiplier of active row `r` in the last polish.
    pub(super) fn multiplier(&self, r: usize) -> f64 {
        self.lam[r]
    }
}

/// `aᵀb`, in four lanes (the compiler keeps them in vector registers; a single running sum
/// is a chain it may not reorder).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0.0; 4];
    for (x, y) in ca.zip(cb) {
        for q in 0..4 {
            acc[q] += x[q] * y[q];
        }
    }
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

/// Solves `Lᵀ z = v` in place (`L` lower triangular, row-major with row stride `stride`, its
/// first `v.len()` rows, `dinv` the reciprocals of its diagonal), by rows of `L`: each solved
/// entry is taken out of those before it.
fn back_substitute(l: &[f64], stride: usize, dinv: &[f64], v: &mut [f64]) {
    for i in (0..v.len()).rev() {
        let zi = v[i] * dinv[i];
        v[i] = zi;
        for (vq, lq) in v[..i].iter_mut().zip(&l[i * stride..i * stride + i]) {
            *vq -= lq * zi;
        }
    }
}

/// A row of the QP over the block accelerations, per joint `l`: `α_l` on block `blk` plus
/// `β_l − γ_l k` on every block `k` before it (`blk` may be `n`, past the last block, with
/// `α = 0`); `Σ_l (α_l u[blk][l] + Σ_{k<blk} (β_l − γ_l k) u[k][l]) ≤ rhs`. Torque rows are
/// divided by their limit, velocity rows by theirs, the terminal position rows by `t_b²`
/// (their `γ` is the only nonzero one: a block's share of the final position falls with its
/// distance from the end). (`M ≤ 3`: the arrays hold three joints.)
pub(super) struct Compact {
    pub(super) blk: usize,
    pub(super) alpha: [f64; 3],
    pub(super) beta: [f64; 3],
    pub(super) gamma: [f64; 3],
    pub(super) rhs: f64,
}

/// Entry `kk` of one joint's part of `H̃⁻¹ Eᵀ` for a row with that joint's coefficients
/// `(α, β, γ)` on block `blk` ([`Compact`]), from the cached `H̃⁻¹` and its running sums
/// ([`Condensed`]'s `hinv`, `pcum`, `pcum1`; `n` blocks), O(1).
fn hinv_entry(
    (hinv, pcum, pcum1): (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>),
    (a, b, g): (f64, f64, f64),
    blk: usize,
    kk: usize,
) -> f64 {
    let mut v = b * pcum[(kk, blk)];
    if g != 0.0 {
        v -= g * pcum1[(kk, blk)];
    }
    if blk < hinv.ncols() {
        v += a * hinv[(kk, blk)];
    }
    v
}

/// The Euclidean norm of a row over the block accelerations.
fn compact_norm<const M: usize>(c: &Compact) -> f64 {
    (0..M)
        .map(|l| {
            let before: f64 = if c.gamma[l] == 0.0 {
                c.blk as f64 * c.beta[l] * c.beta[l]
            } else {
                (0..c.blk)
                    .map(|k| sq(c.beta[l] - c.gamma[l] * k as f64))
                    .sum()
            };
            before + c.alpha[l] * c.alpha[l]
        })
        .sum::<f64>()
        .sqrt()
}

pub(super) fn compact<const M: usize>(d: &QpData<'_, M>, bs: usize, row: Row) -> Compact {
    let t = d.dt;
    let tb = bs as f64 * t;
    let (mut alpha, mut beta, mut gamma) = ([0.0; 3], [0.0; 3], [0.0; 3]);
    match row {
        Row::Velocity { end, joint, sign } => {
            beta[joint] = sign * tb / d.v_max[joint];
            Compact {
                blk: end,
                alpha,
                beta,
                gamma,
                rhs: 1.0 - sign * d.qd0[joint] / d.v_max[joint],
            }
        }
        Row::Position { joint, sign } => {
            // q(N) = q₀ + N T q̇₀ + T_h² Σ_k (n − k − ½)/n² u_k, divided by T_h²/n² = t_b²
            // (coefficients of order n, like the other rows' order one per block).
            let n = d.q_tgt.len() / bs;
            beta[joint] = sign * (n as f64 - 0.5);
            gamma[joint] = sign;
            let zq = d.q0[joint] + (n * bs) as f64 * t * d.qd0[joint];
            let bound = if sign > 0.0 {
                d.q_upper[joint]
            } else {
                d.q_lower[joint]
            };
            Compact {
                blk: n,
                alpha,
                beta,
                gamma,
                rhs: sign * (bound - zq) / (tb * tb),
            }
        }
        Row::Soft { index } => {
            // gᵀ q(i) ≤ h at block end i, q(i) = zq(i) + t_b² Σ_{k<i} (i − k − ½) u_k, divided
            // by t_b² like the terminal position rows.
            let r = &d.soft[index];
            let step = (r.end * bs) as f64 * t;
            let mut gz = 0.0;
            for l in 0..M {
                beta[l] = r.g[l] * (r.end as f64 - 0.5);
                gamma[l] = r.g[l];
                gz += r.g[l] * (d.q0[l] + step * d.qd0[l]);
            }
            Compact {
                blk: r.end,
                alpha,
                beta,
                gamma,
                rhs: (r.h - gz) / (tb * tb),
            }
        }
        Row::Torque { step, joint, sign } => {
            let (mass, cor, grav) = d.dynamics_at(step);
            let blk = step / bs;
            let within = (step - blk * bs) as f64 * t;
            let s = sign / d.tau_max[joint];
            for l in 0..M {
                alpha[l] = s * (mass[(joint, l)] + within * cor[(joint, l)]);
                beta[l] = s * tb * cor[(joint, l)];
            }
            Compact {
                blk,
                alpha,
                beta,
                gamma,
                rhs: 1.0 - s * (grav[joint] + (cor * d.qd0)[joint]),
            }
        }
    }
}

/// Writes `row` densely over the block accelerations into `e` (index block·M + joint, zeroed
/// by the caller) and returns its right-hand side.
pub(super) fn row_into<const M: usize>(
    d: &QpData<'_, M>,
    bs: usize,
    row: Row,
    e: &mut [f64],
) -> f64 {
    let c = compact::<M>(d, bs, row);
    let n = e.len() / M;
    for l in 0..M {
        for k in 0..c.blk.min(n) {
            e[k * M + l] = c.beta[l] - c.gamma[l] * k as f64;
        }
        if c.blk < n {
            e[c.blk * M + l] = c.alpha[l];
        }
    }
    c.rhs
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use std::vec;

    /// The factor kept between polish calls (rows appended, one removed, a prefix kept) gives
    /// the multipliers and plan of a factor made from scratch for the same rows.
    #[test]
    fn updated_factor_equals_a_new_one() {
        let cfg = QpConfig::default();
        let n = cfg.horizon;
        let q0 = Vector3::new(0.3, 0.5, -0.4);
        let v = Vector3::new(0.3, 0.2, -0.1);
        let q_tgt: Vec<_> = (1..=n)
            .map(|i| q0 + Vector3::new(0.02, -0.03, 0.04) + v * (i as f64 * 1e-3))
            .collect();
        let qd_tgt = vec![v; n];
        let d = QpData::<3> {
            dt: 1e-3,
            q0,
            qd0: Vector3::new(0.1, -0.05, 0.2),
            q_tgt: &q_tgt,
            qd_tgt: &qd_tgt,
            qdd_tgt: None,
            qdd_prev: None,
            per_step: None,
            mass: Matrix3::new(20.0, 2.0, 1.0, 2.0, 15.0, 3.0, 1.0, 3.0, 8.0),
            coriolis: Matrix3::new(0.5, -0.2, 0.1, 0.3, 0.4, -0.1, 0.0, 0.2, 0.3),
            gravity: Vector3::new(0.0, 150.0, 60.0),
            v_max: [0.6; 3],
            tau_max: [140.0, 190.0, 70.0],
            q_lower: [f64::NEG_INFINITY; 3],
            q_upper: [f64::INFINITY; 3],
            soft: &[],
        };
        let torque = |step, joint, sign| Row::Torque { step, joint, sign };
        let velocity = |end, joint, sign| Row::Velocity { end, joint, sign };
        let mut rows: Vec<Row> = (0..12)
            .map(|s| torque(s, s % 3, if s % 2 == 0 { 1.0 } else { -1.0 }))
            .chain([velocity(20, 0, 1.0), velocity(33, 2, -1.0)])
            .collect();
        let mut kept = Condensed::new(&cfg);
        let mut u0 = vec![SVector::<f64, 3>::zeros(); n];
        assert!(kept.solve(&d, &mut u0));
        let (mut a, mut b) = (u0.clone(), u0.clone());
        // Appended, one removed (first, middle, last), two appended, a prefix kept and a
        // different tail.
        type Edit<'a> = &'a dyn Fn(&mut Vec<Row>);
        let edits: [Edit<'_>; 6] = [
            &|_| {},
            &|r| {
                r.remove(5);
            },
            &|r| {
                r.remove(0);
            },
            &|r| {
                r.pop();
            },
            &|r| r.extend([torque(20, 1, 1.0), torque(30, 0, -1.0)]),
            &|r| {
                r.truncate(4);
                r.push(velocity(10, 1, 1.0));
            },
        ];
        for edit in edits {
            edit(&mut rows);
            let mut fresh = Condensed::new(&cfg);
            assert!(fresh.solve(&d, &mut u0));
            let got = kept.polish(&d, &mut rows, &u0, &mut a);
            let want = fresh.polish(&d, &mut rows.clone(), &u0, &mut b);
            assert_eq!(got.is_some(), want.is_some(), "{rows:?}");
            assert_eq!(kept.fact, rows);
            let scale = (0..rows.len()).fold(1e-12f64, |m, r| m.max(fresh.multiplier(r).abs()));
            for r in 0..rows.len() {
                let (x, y) = (kept.multiplier(r), fresh.multiplier(r));
                assert!((x - y).abs() <= 1e-9 * scale, "row {r}: {x} vs {y}");
            }
            if got == Some(true) {
                let du = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| (x - y).amax())
                    .fold(0.0, f64::max);
                assert!(du <= 1e-9 * b.iter().map(|x| x.amax()).fold(1.0, f64::max));
            }
        }
    }
}
