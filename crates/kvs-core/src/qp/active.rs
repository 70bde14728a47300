//! The active-set corrections on the cached factorisation ([`super::condensed`]): the polish
//! of a guessed active set (the warm start's or Clarabel's), and the dual active-set method
//! that gives a constrained period its exact optimum from the last period's active bounds.
//!
//! **The dual active-set method** (Goldfarb and Idnani, "A numerically stable dual method for
//! solving strictly convex quadratic programs", Math. Programming 27, 1983). Its state is a
//! set `A` of rows held as equalities with multipliers `λ ≥ 0` and the plan `u` that is
//! stationary for them (`H̃ u − g̃ + E_Aᵀ λ = 0`, `E_A u = e_A`): dual feasible, and primal
//! feasible only at the end. The unconstrained optimum is such a state (`A` empty), and so is
//! the equality-constrained optimum of the last period's active rows when its multipliers are
//! all ≥ 0 — the warm start. Each iteration takes the most broken row `p` and raises its
//! multiplier from zero: `(u, λ)` then moves on the straight line toward the optimum with
//! `A ∪ {p}` held (the polish's equality solve, one bordered row of its factor). When a
//! multiplier of `A` would cross zero first, the step stops there (a partial step) and that
//! row leaves `A` (a rank-one downdate); otherwise `p` joins `A` (a full step). The dual
//! objective rises strictly at every full step, so no active set repeats and the method ends,
//! exactly, at the optimum or at a proof of infeasibility (a broken row implied by `A`'s rows
//! whose multipliers cannot give way). DAQP, the peer of `benches/python/qp_peers.py`, is a
//! method of the same family.

use super::sparse::Row;
use super::{QpData, QpPlanner, POLISH_FEASIBILITY};

impl<const M: usize> QpPlanner<M> {
    /// The polish from the active rows in `self.rows` (a guess: the warm start's or Clarabel's):
    /// the exact optimum with them held as equalities, accepted when every multiplier is ≥ 0
    /// and every other bound holds. Clarabel's guess can miss rows at the edge of an active
    /// stretch, where the multipliers fade to zero, so up to [`POLISH_ROUNDS`] corrections add
    /// the rows the polished plan violates and drop those with negative multipliers; then the
    /// caller falls back to Clarabel. `true`: the plan is the optimum.
    pub(super) fn polish(&mut self, d: &QpData<'_, M>, rounds: usize) -> bool {
        for _ in 0..=rounds {
            match self
                .condensed
                .polish(d, &mut self.rows, &self.u0, &mut self.blocks)
            {
                None => return false,
                Some(false) => {
                    // Release the row with the most negative multiplier (one at a time: the
                    // others' signs change with it), keeping the order of the others (the
                    // polish then updates its factor instead of making a new one).
                    let c = &self.condensed;
                    let worst = (0..self.rows.len())
                        .min_by(|&a, &b| c.multiplier(a).total_cmp(&c.multiplier(b)))
                        .unwrap_or(0);
                    self.rows.remove(worst);
                }
                Some(true) => {
                    if self.expand(d, POLISH_FEASIBILITY, false) {
                        return true;
                    }
                    self.push_violated_rows(d);
                }
            }
        }
        false
    }

    /// Maps the coarse screen's active rows (torque rows at the first or last step of a coarse
    /// block, velocity rows at coarse block ends) to the full resolution: an active torque row
    /// stands for every row of the same joint and sign within its coarse block.
    pub(super) fn refine_coarse_rows(&mut self, factor: usize) {
        let (bs, cb) = (self.cfg.block, self.cfg.block * factor);
        let coarse = self.rows.len();
        for row in &mut self.rows {
            // Block ends are counted in the screen's blocks.
            if let Row::Velocity { end, .. } = row {
                *end *= factor;
            }
        }
        for r in 0..coarse {
            if let Row::Torque { step, joint, sign } = self.rows[r] {
                let first = step / cb * cb;
                for fine in (first..first + cb).step_by(bs) {
                    for s in [fine, fine + bs - 1] {
                        let dup = self.rows.iter().any(|x| {
                            matches!(*x, Row::Torque { step: t, joint: j, .. } if t == s && j == joint)
                        });
                        if !dup {
                            self.rows.push(Row::Torque {
                                step: s,
                                joint,
                                sign,
                            });
                        }
                    }
                }
            }
        }
    }

    /// Appends the bounds the expanded plan breaks (beyond [`POLISH_FEASIBILITY`]) to
    /// `self.rows`.
    pub(super) fn push_violated_rows(&mut self, d: &QpData<'_, M>) {
        let (bs, plan) = (self.cfg.block, &self.plan);
        let over = 1.0 + POLISH_FEASIBILITY;
        let rows = &mut self.rows;
        // A broken bound replaces the same bound at the other limit (both held at once are
        // contradictory).
        let mut push = |r: Row| {
            rows.retain(|x| *x != r.opposite());
            if !rows.contains(&r) {
                rows.push(r);
            }
        };
        for i in 0..self.cfg.horizon {
            for j in 0..M {
                let tau = plan.torque[i][j];
                if (i % bs == 0 || i % bs == bs - 1) && tau.abs() > d.tau_max[j] * over {
                    push(Row::Torque {
                        step: i,
                        joint: j,
                        sign: tau.signum(),
                    });
                }
                let v = plan.qd[i + 1][j];
                if (i + 1) % bs == 0 && v.abs() > d.v_max[j] * over {
                    push(Row::Velocity {
                        end: (i + 1) / bs,
                        joint: j,
                        sign: v.signum(),
                    });
                }
            }
        }
        let end = plan.q[self.cfg.horizon];
        for j in 0..M {
            let slack = POLISH_FEASIBILITY * (1.0 + end[j].abs());
            if end[j] > d.q_upper[j] + slack {
                push(Row::Position {
                    joint: j,
                    sign: 1.0,
                });
            } else if end[j] < d.q_lower[j] - slack {
                push(Row::Position {
                    joint: j,
                    sign: -1.0,
                });
            }
        }
    }

    /// The dual active-set method from the rows in `self.rows` (the last period's active
    /// bounds; any set, its rows with negative multipliers released first) and the
    /// unconstrained optimum `self.u0`, at most `iterations` steps. `true`: `self.plan` is the
    /// exact optimum (every bound within [`POLISH_FEASIBILITY`], every multiplier ≥ 0 and a
    /// soft row's at most its bound) with `self.rows` its active bounds. `false`: the
    /// iterations ran out, or a broken row was implied by the held ones (degenerate; the
    /// caller falls back to Clarabel).
    ///
    /// Soft rows ([`QpData::soft`]) are the exact penalty's dual: a multiplier bounded by the
    /// penalty. A held soft row whose multiplier reaches its bound leaves the factor and
    /// becomes *saturated*: its share of the plan at the bound moves into `u0_eff`, and it
    /// stays broken at that price. A saturated row the plan no longer breaks comes back from
    /// its bound like a broken row from zero.
    pub(super) fn dual_active_set(&mut self, d: &QpData<'_, M>, iterations: usize) -> bool {
        let solved = self.dual_steps(d, iterations);
        if !solved && !self.saturated.is_empty() {
            // The factored rows' right-hand sides are for `u0_eff`; the polish after Clarabel
            // starts from `u0`.
            self.condensed.forget();
        }
        solved
    }

    /// [`Self::dual_active_set`]'s steps.
    fn dual_steps(&mut self, d: &QpData<'_, M>, iterations: usize) -> bool {
        // Bounds the period does not have (a terminal position bound now infinite, a soft row
        // beyond this period's list) go.
        let bs = self.cfg.block;
        self.rows.retain(|&r| {
            !matches!(r, Row::Soft { index } if index >= d.soft.len())
                && super::condensed::compact::<M>(d, bs, r).rhs.is_finite()
        });
        self.saturated.clear();
        self.u0_eff.copy_from_slice(&self.u0);
        // A dual-feasible start: release the multipliers out of their bounds, the worst first
        // (each release changes the others).
        loop {
            match self
                .condensed
                .polish(d, &mut self.rows, &self.u0_eff, &mut self.blocks)
            {
                None => return false,
                Some(_) => {
                    let c = &self.condensed;
                    let out = |r: usize| {
                        let (l, top) = (c.multiplier(r), c.soft_bound::<M>(d, self.rows[r]));
                        (-l).max(l - top)
                    };
                    match (0..self.rows.len())
                        .map(|r| (out(r), r))
                        .max_by(|a, b| a.0.total_cmp(&b.0))
                    {
                        Some((o, r)) if o > 0.0 => {
                            self.rows.remove(r);
                        }
                        _ => break,
                    }
                }
            }
        }
        self.lam.clear();
        self.lam
            .extend((0..self.rows.len()).map(|r| self.condensed.multiplier(r).max(0.0)));
        let mut adding = None;
        // Whether p comes down from saturation (else up from zero).
        let mut from_top = false;
        for _ in 0..iterations {
            let p = match adding {
                Some(p) => p,
                None => {
                    let hold = self.expand(d, POLISH_FEASIBILITY, false);
                    let Some((p, from_bound)) = self.most_broken_row(d) else {
                        return hold;
                    };
                    self.rows.push(p);
                    from_top = from_bound;
                    if from_bound {
                        // Back from saturation: its share leaves u0_eff, it is held at its
                        // bound and steps down from there.
                        let Row::Soft { index } = p else {
                            return false;
                        };
                        let top = self.condensed.soft_bound::<M>(d, p);
                        self.saturated.retain(|&s| s != index);
                        self.condensed.shift_u0::<M>(d, p, top, &mut self.u0_eff);
                        self.lam.push(top);
                    } else {
                        self.lam.push(0.0);
                    }
                    p
                }
            };
            // The optimum with A ∪ {p} held: the end of the full step.
            if self
                .condensed
                .polish(d, &mut self.rows, &self.u0_eff, &mut self.trial)
                .is_none()
            {
                return false;
            }
            if self.rows.last() != Some(&p) {
                // p is implied by A (the polish released it): the step is in the multipliers
                // alone, λ_A − t c and λ_p + t (the plan does not move), until the first
                // multiplier reaches a bound: one of A's zero (that row gives way to p), a
                // soft row of A its penalty (it saturates), or p's own (p saturates). None
                // can: the period is infeasible. (p coming down from saturation here:
                // degenerate; Clarabel.)
                let k = self.rows.len();
                if from_top {
                    return false;
                }
                self.coef.resize(k, 0.0);
                self.condensed.implied_coefficients::<M>(k, &mut self.coef);
                // (t, row reaching its bound (k: p), whether at its penalty)
                let mut ev = (self.condensed.soft_bound::<M>(d, p) - self.lam[k], k, true);
                for r in 0..k {
                    let c = self.coef[r];
                    let t = if c > 0.0 {
                        (self.lam[r] / c, false)
                    } else if c < 0.0 {
                        let top = self.condensed.soft_bound::<M>(d, self.rows[r]);
                        ((top - self.lam[r]) / -c, true)
                    } else {
                        continue;
                    };
                    if t.0 < ev.0 {
                        ev = (t.0, r, t.1);
                    }
                }
                let (t, at, saturates) = ev;
                if !t.is_finite() {
                    return false;
                }
                for r in 0..k {
                    self.lam[r] -= t * self.coef[r];
                }
                self.lam[k] += t;
                let (row, lam) = if at == k {
                    (p, self.lam.pop().unwrap_or(0.0))
                } else {
                    (self.rows.remove(at), self.lam.remove(at))
                };
                if saturates && !self.saturate(d, row, lam) {
                    return false;
                }
                if at == k {
                    adding = None;
                } else {
                    self.rows.push(p);
                    adding = Some(p);
                }
                continue;
            }
            let k = self.rows.len();
            // The partial step: the first multiplier to reach a bound on the way (zero, or a
            // soft row's penalty bound; p's own included).
            let mut step = (1.0, k, false);
            for r in 0..k {
                let (now, end) = (self.lam[r], self.condensed.multiplier(r));
                if end < 0.0 && now >= 0.0 && r + 1 < k {
                    let theta = now / (now - end);
                    if theta < step.0 {
                        step = (theta, r, false);
                    }
                }
                if end < 0.0 && r + 1 == k && now > 0.0 {
                    // p coming down from its bound, past zero: it leaves for the free rows.
                    let theta = now / (now - end);
                    if theta < step.0 {
                        step = (theta, r, false);
                    }
                }
                let top = self.condensed.soft_bound::<M>(d, self.rows[r]);
                if end > top && now <= top {
                    let theta = (top - now) / (end - now);
                    if theta < step.0 {
                        step = (theta, r, true);
                    }
                }
            }
            let (theta, at, saturates) = step;
            for (u, t) in self.blocks.iter_mut().zip(&self.trial) {
                *u += (t - *u) * theta;
            }
            for r in 0..k {
                let end = self.condensed.multiplier(r);
                self.lam[r] += (end - self.lam[r]) * theta;
            }
            if at == k {
                adding = None;
                continue;
            }
            // That row leaves A: for the free rows (at zero) or saturated (at its bound, its
            // share moving into u0_eff).
            let row = self.rows.remove(at);
            let lam = self.lam.remove(at);
            if saturates && !self.saturate(d, row, lam) {
                return false;
            }
            adding = if row == p { None } else { Some(p) };
        }
        false
    }

    /// The bound the expanded plan breaks most (relative to its limit: torque and velocity
    /// rows by `τ̄` and `v̄`, the terminal position by a period's reach `v̄ T_h`, a soft row by
    /// `1 + |h|`), beyond [`POLISH_FEASIBILITY`] as `expand` judges it, among those not held;
    /// or a saturated soft row the plan keeps (`true`: it comes back from its bound).
    /// A soft row that left A at its penalty bound with multiplier `lam`: saturated, its share
    /// moved into the unconstrained plan (`u0_eff`) and the factored rows' right-hand sides.
    /// `false` for a hard row (a bound has no penalty bound to saturate at).
    fn saturate(&mut self, d: &QpData<'_, M>, row: Row, lam: f64) -> bool {
        let Row::Soft { index } = row else {
            return false;
        };
        self.saturated.push(index);
        self.condensed.shift_u0::<M>(d, row, -lam, &mut self.u0_eff);
        true
    }

    fn most_broken_row(&self, d: &QpData<'_, M>) -> Option<(Row, bool)> {
        let (bs, n, plan) = (self.cfg.block, self.cfg.horizon, &self.plan);
        let mut best: Option<(f64, Row, bool)> = None;
        let mut consider = |broken: bool, excess: f64, r: Row, back: bool| {
            if broken && best.is_none_or(|(b, _, _)| excess > b) && !self.rows.contains(&r) {
                best = Some((excess, r, back));
            }
        };
        for i in 0..n {
            for j in 0..M {
                if i % bs == 0 || i % bs == bs - 1 {
                    let tau = plan.torque[i][j];
                    let excess = tau.abs() / d.tau_max[j] - 1.0;
                    let r = Row::Torque {
                        step: i,
                        joint: j,
                        sign: tau.signum(),
                    };
                    consider(excess > POLISH_FEASIBILITY, excess, r, false);
                }
                if (i + 1) % bs == 0 {
                    let v = plan.qd[i + 1][j];
                    let excess = v.abs() / d.v_max[j] - 1.0;
                    let r = Row::Velocity {
                        end: (i + 1) / bs,
                        joint: j,
                        sign: v.signum(),
                    };
                    consider(excess > POLISH_FEASIBILITY, excess, r, false);
                }
            }
        }
        let travel = n as f64 * d.dt;
        for j in 0..M {
            // Broken as `expand` judges it (rounding relative to the position), ranked by
            // the reach.
            let (q, reach) = (plan.q[n][j], d.v_max[j] * travel);
            let tol = POLISH_FEASIBILITY * (1.0 + q.abs());
            for (over, sign) in [(q - d.q_upper[j], 1.0), (d.q_lower[j] - q, -1.0)] {
                consider(
                    over > tol,
                    over / reach,
                    Row::Position { joint: j, sign },
                    false,
                );
            }
        }
        for (index, r) in d.soft.iter().enumerate() {
            let q = &plan.q[r.end * bs];
            let over = (0..M).map(|l| r.g[l] * q[l]).sum::<f64>() - r.h;
            let (scale, row) = (1.0 + r.h.abs(), Row::Soft { index });
            let tol = POLISH_FEASIBILITY * scale;
            if self.saturated.contains(&index) {
                consider(over < -tol, -over / scale, row, true);
            } else {
                consider(over > tol, over / scale, row, false);
            }
        }
        best.map(|(_, r, back)| (r, back))
    }
}
