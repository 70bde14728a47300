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
                    if self.expand(d, POLISH_FEASIBILITY) {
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
    /// exact optimum (every bound within [`POLISH_FEASIBILITY`], every multiplier ≥ 0) with
    /// `self.rows` its active bounds. `false`: the iterations ran out, or a broken row was
    /// implied by the held ones (degenerate; the caller falls back to Clarabel).
    pub(super) fn dual_active_set(&mut self, d: &QpData<'_, M>, iterations: usize) -> bool {
        // Bounds the period does not have (a terminal position bound now infinite) go.
        let bs = self.cfg.block;
        self.rows
            .retain(|&r| super::condensed::compact::<M>(d, bs, r).rhs.is_finite());
        // A dual-feasible start: release negative multipliers, the most negative first (each
        // release changes the others).
        loop {
            match self
                .condensed
                .polish(d, &mut self.rows, &self.u0, &mut self.blocks)
            {
                None => return false,
                Some(true) => break,
                Some(false) => {
                    let c = &self.condensed;
                    let worst = (0..self.rows.len())
                        .min_by(|&a, &b| c.multiplier(a).total_cmp(&c.multiplier(b)))
                        .unwrap_or(0);
                    self.rows.remove(worst);
                }
            }
        }
        self.lam.clear();
        self.lam
            .extend((0..self.rows.len()).map(|r| self.condensed.multiplier(r).max(0.0)));
        let mut adding = None;
        for _ in 0..iterations {
            let p = match adding {
                Some(p) => p,
                None => {
                    if self.expand(d, POLISH_FEASIBILITY) {
                        return true;
                    }
                    let Some(p) = self.most_broken_row(d) else {
                        return false;
                    };
                    self.rows.push(p);
                    self.lam.push(0.0);
                    p
                }
            };
            // The optimum with A ∪ {p} held: the end of the full step.
            if self
                .condensed
                .polish(d, &mut self.rows, &self.u0, &mut self.trial)
                .is_none()
            {
                return false;
            }
            if self.rows.last() != Some(&p) {
                // p is implied by A (the polish released it): the step is in the multipliers
                // alone, λ_A − t c and λ_p + t, until the first of A's reaches zero; that row
                // gives way to p. None can (no c_i > 0): the period is infeasible.
                let k = self.rows.len();
                self.coef.resize(k, 0.0);
                self.condensed.implied_coefficients::<M>(k, &mut self.coef);
                let Some((t, out)) = (0..k)
                    .filter(|&r| self.coef[r] > 0.0)
                    .map(|r| (self.lam[r] / self.coef[r], r))
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                else {
                    return false;
                };
                for r in 0..k {
                    self.lam[r] -= t * self.coef[r];
                }
                self.lam[k] += t;
                self.rows.remove(out);
                self.lam.remove(out);
                self.rows.push(p);
                adding = Some(p);
                continue;
            }
            let k = self.rows.len();
            // The partial step: the first multiplier of A to reach zero on the way.
            let mut step = (1.0, k);
            for r in 0..k - 1 {
                let (now, end) = (self.lam[r], self.condensed.multiplier(r));
                if end < 0.0 {
                    let theta = now / (now - end);
                    if theta < step.0 {
                        step = (theta, r);
                    }
                }
            }
            let theta = step.0;
            for (u, t) in self.blocks.iter_mut().zip(&self.trial) {
                *u += (t - *u) * theta;
            }
            for r in 0..k {
                let end = self.condensed.multiplier(r);
                self.lam[r] += (end - self.lam[r]) * theta;
            }
            if step.1 < k {
                // That row leaves A; p is still on its way in.
                self.rows.remove(step.1);
                self.lam.remove(step.1);
                adding = Some(p);
            } else {
                adding = None;
            }
        }
        false
    }

    /// The bound the expanded plan breaks most (relative to its limit: torque and velocity
    /// rows by `τ̄` and `v̄`, the terminal position by a period's reach `v̄ T_h`), beyond
    /// [`POLISH_FEASIBILITY`] as `expand` judges it, among those not held.
    fn most_broken_row(&self, d: &QpData<'_, M>) -> Option<Row> {
        let (bs, n, plan) = (self.cfg.block, self.cfg.horizon, &self.plan);
        let mut best: Option<(f64, Row)> = None;
        let mut consider = |broken: bool, excess: f64, r: Row| {
            if broken && best.is_none_or(|(b, _)| excess > b) && !self.rows.contains(&r) {
                best = Some((excess, r));
            }
        };
        for i in 0..n {
            for j in 0..M {
                if i % bs == 0 || i % bs == bs - 1 {
                    let tau = plan.torque[i][j];
                    let excess = tau.abs() / d.tau_max[j] - 1.0;
                    consider(
                        excess > POLISH_FEASIBILITY,
                        excess,
                        Row::Torque {
                            step: i,
                            joint: j,
                            sign: tau.signum(),
                        },
                    );
                }
                if (i + 1) % bs == 0 {
                    let v = plan.qd[i + 1][j];
                    let excess = v.abs() / d.v_max[j] - 1.0;
                    consider(
                        excess > POLISH_FEASIBILITY,
                        excess,
                        Row::Velocity {
                            end: (i + 1) / bs,
                            joint: j,
                            sign: v.signum(),
                        },
                    );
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
                consider(over > tol, over / reach, Row::Position { joint: j, sign });
            }
        }
        best.map(|(_, r)| r)
    }
}
