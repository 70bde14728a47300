//! The polish's factor: the optimum with a set of rows held as equalities, the Cholesky
//! factor of their Schur complement kept across the calls of one period (rows appended, one
//! removed), and the multipliers from it.

use std::vec::Vec;

use super::{compact, compact_norm, hinv_column, Condensed, Row};
use crate::qp::QpData;
use nalgebra::SVector;

impl Condensed {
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
    pub(in crate::qp) fn polish<const M: usize>(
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
        // active-set method steps toward it (`qp/active.rs`).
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
    pub(super) fn append_row<const M: usize>(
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
        // X_i = H̃⁻¹ E_iᵀ (joint-major: [l·n + k]) and its running sums.
        for l in 0..M {
            let (x, xc, xc1) = (
                &mut self.x[i * nm + l * n..i * nm + (l + 1) * n],
                &mut self.xcum[i * w + l * (n + 1)..i * w + (l + 1) * (n + 1)],
                &mut self.xcum1[i * w + l * (n + 1)..i * w + (l + 1) * (n + 1)],
            );
            let caches = (&self.hinv, &self.pcum, &self.pcum1);
            hinv_column(caches, (a[l], b[l], g[l]), blk, x);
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
    pub(super) fn remove_row<const M: usize>(&mut self, p: usize) {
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

    /// After a polish released the row it was asked to append last because the `k` rows
    /// before it imply it: the coefficients `c` of that row over them (`E_pᵀ = Σ c_i E_iᵀ`,
    /// the rows normalised as factored), `c = S⁻¹ E H̃⁻¹ E_pᵀ` from the bordered row the
    /// factor had computed for it (`L⁻¹ S_{·p}`, still in the factor's row `k`).
    pub(in crate::qp) fn implied_coefficients<const M: usize>(&self, k: usize, c: &mut [f64]) {
        let nm = self.n * M;
        let l = &self.lfac;
        c[..k].copy_from_slice(&l[k * nm..k * nm + k]);
        back_substitute(l, nm, &self.dinv, &mut c[..k]);
    }

    /// The multiplier of active row `r` in the last polish.
    pub(in crate::qp) fn multiplier(&self, r: usize) -> f64 {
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
