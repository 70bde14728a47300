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

mod factor;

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

    /// Forgets the factored rows (their right-hand sides `E u0 − e` are for the `u0` they
    /// were factored with; the next polish factors from scratch).
    pub(super) fn forget(&mut self) {
        self.fact.clear();
        self.y_valid = 0;
    }

    /// `u0` moved by `s · H̃⁻¹ Eᵀ` of `row` (normalised): a saturated soft row's share of the
    /// plan, its multiplier at its bound `s` no longer the factor's to solve for. Adds it to
    /// `u` (the dual method's `u0_eff`), and moves the factored rows' right-hand sides
    /// `E u0 − e` by `s · E_i H̃⁻¹ E_rowᵀ`, so the factor stays.
    pub(super) fn shift_u0<const M: usize>(
        &mut self,
        d: &QpData<'_, M>,
        row: Row,
        s: f64,
        u: &mut [SVector<f64, M>],
    ) {
        let n = self.n;
        // dv = s H̃⁻¹ Eᵀ, joint-major ([l·n + k]), in the polish's scratch.
        let c = compact::<M>(d, self.block, row);
        let f = s / compact_norm::<M>(&c);
        let mut dv = core::mem::take(&mut self.vtmp);
        dv.clear();
        dv.resize(M * n, 0.0);
        for l in 0..M {
            let part = &mut dv[l * n..(l + 1) * n];
            let caches = (&self.hinv, &self.pcum, &self.pcum1);
            hinv_column(caches, (c.alpha[l], c.beta[l], c.gamma[l]), c.blk, part);
            for (v, uk) in part.iter_mut().zip(u.iter_mut()) {
                *v *= f;
                uk[l] += *v;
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

/// One joint's part of `H̃⁻¹ Eᵀ` for a row with that joint's coefficients `(α, β, γ)` on block
/// `blk` ([`Compact`]), into `out` (`n` entries, `n` blocks): `β`, `−γ` and `α` times whole
/// columns of [`Condensed`]'s cached running sums `pcum`, `pcum1` and of `H̃⁻¹` (column-major).
pub(super) fn hinv_column(
    (hinv, pcum, pcum1): (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>),
    (a, b, g): (f64, f64, f64),
    blk: usize,
    out: &mut [f64],
) {
    let n = hinv.nrows();
    for (o, p) in out.iter_mut().zip(&pcum.as_slice()[blk * n..(blk + 1) * n]) {
        *o = b * p;
    }
    if g != 0.0 {
        for (o, p) in out
            .iter_mut()
            .zip(&pcum1.as_slice()[blk * n..(blk + 1) * n])
        {
            *o -= g * p;
        }
    }
    if blk < n {
        for (o, h) in out.iter_mut().zip(&hinv.as_slice()[blk * n..(blk + 1) * n]) {
            *o += a * h;
        }
    }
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
