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
//! `H̃_kl = Σ_{i>max(k,l)} w_i (φ_ik φ_il + ν/n²) + δ_kl ε B / T_h⁴`, `ν = μ / T_h²`,
//!
//! `g̃_k = Σ_{i>k} w_i (φ_ik r_i / T_h² + ν s_i / (n T_h)) + ε Σ_{block k} q̈_tgt / T_h⁴`,
//!
//! where `r_i`, `s_i` are the target's deviation from the zero-input response. `H̃` is the
//! same for every joint and does not depend on the targets, the start state or `M, C, G`: only
//! on `N, B, T, λ, μ, ε`. It is factorised once (again only if `T` changes) and each period
//! costs one pair of triangular solves per joint.
//!
//! The problem is strictly convex, so when this plan satisfies every inequality row of the QP,
//! it is the QP's optimum (the KKT conditions hold with all multipliers zero) — exactly, not to
//! an interior-point tolerance.

use nalgebra::{linalg::Cholesky, DMatrix, DVector, Dyn, SVector};

use super::{QpConfig, QpData};

/// The cached factorisation of `H̃` and its work vector.
pub(super) struct Condensed {
    n: usize,
    block: usize,
    lambda: f64,
    mu: f64,
    eps: f64,
    /// The control period the factor is for (NaN before the first solve).
    dt: f64,
    chol: Option<Cholesky<f64, Dyn>>,
    rhs: DVector<f64>,
}

impl Condensed {
    pub(super) fn new(cfg: &QpConfig) -> Self {
        let n = cfg.horizon / cfg.block;
        Self {
            n,
            block: cfg.block,
            lambda: cfg.lambda,
            mu: cfg.mu,
            eps: cfg.regularization,
            dt: f64::NAN,
            chol: None,
            rhs: DVector::zeros(n),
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

    fn phi(&self, i: usize, k: usize) -> f64 {
        (i as f64 - k as f64 - 0.5) / (self.n * self.n) as f64
    }

    /// Factorises `H̃` for the control period `dt` (allocates; once per period length).
    fn factor(&mut self, dt: f64) {
        let n = self.n;
        let th = n as f64 * self.block as f64 * dt;
        let nu = self.mu / (th * th);
        let reg = self.eps * self.block as f64 / th.powi(4);
        let mut h = DMatrix::<f64>::zeros(n, n);
        for k in 0..n {
            for l in 0..=k {
                let s: f64 = (k + 1..=n)
                    .map(|i| {
                        self.weight(i) * (self.phi(i, k) * self.phi(i, l) + nu / (n * n) as f64)
                    })
                    .sum();
                h[(k, l)] = s;
                h[(l, k)] = s;
            }
            h[(k, k)] += reg;
        }
        self.chol = Cholesky::new(h);
        self.dt = dt;
    }

    /// The block accelerations of the problem without its inequality rows, into
    /// `out[0..n]`; `false` when `H̃` could not be factorised (numerically not definite).
    pub(super) fn solve<const M: usize>(
        &mut self,
        d: &QpData<'_, M>,
        out: &mut [SVector<f64, M>],
    ) -> bool {
        if self.dt != d.dt {
            self.factor(d.dt);
        }
        let (n, bs) = (self.n, self.block);
        let th = n as f64 * bs as f64 * d.dt;
        let nu = self.mu / (th * th);
        let reg = self.eps / th.powi(4);
        let Some(chol) = self.chol.as_ref() else {
            return false;
        };
        let inv_n2 = 1.0 / (n * n) as f64;
        for j in 0..M {
            // g̃_k = Σ_{i>k} (i − k − ½) c_i + ν/(n T_h) Σ_{i>k} e_i (+ the regularisation), with
            // c_i = w_i r_i / (n² T_h²), e_i = w_i s_i: suffix sums, O(n).
            let (mut s1, mut s0, mut se) = (0.0, 0.0, 0.0);
            for k in (0..n).rev() {
                let i = k + 1;
                let step = i * bs;
                let zq = d.q0[j] + step as f64 * d.dt * d.qd0[j];
                let c = self.weight(i) * (d.q_tgt[step - 1][j] - zq) * inv_n2 / (th * th);
                s1 += (i as f64 - 0.5) * c;
                s0 += c;
                se += self.weight(i) * (d.qd_tgt[step - 1][j] - d.qd0[j]);
                let mut g = s1 - k as f64 * s0 + nu * se / (n as f64 * th);
                if let Some(a) = d.qdd_tgt {
                    g += reg * (k * bs..(k + 1) * bs).map(|t| a[t][j]).sum::<f64>();
                }
                self.rhs[k] = g;
            }
            chol.solve_mut(&mut self.rhs);
            for k in 0..n {
                out[k][j] = self.rhs[k];
            }
        }
        true
    }
}
