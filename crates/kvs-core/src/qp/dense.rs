//! The planner's problem exported in dense condensed form, for other solvers (a cross-check, a
//! benchmark peer: `benches/python/qp_peers.py`).

use std::vec;
use std::vec::Vec;

use super::{condensed, sparse, QpData, QpError, QpPlanner};

/// One period's problem in dense condensed form, `min ½ uᵀ H u + fᵀ u` s.t.
/// `lower ≤ A u ≤ upper` — the problem [`QpPlanner::solve`] solves, for a dense QP solver to
/// solve too (a cross-check, a benchmark peer). The variables are the block accelerations
/// `q̈_d` (rad/s²), block-major (`u[block·M + joint]`); the cost is the QP's divided by
/// `2 T_h⁴` (`T_h` the horizon's duration), less a constant, so the minimiser is the same;
/// the rows are the QP's, two-sided: the velocity at every block end (divided by `v̄`), then
/// the torque (12) at each block's first step and, with move blocking, its last (divided by
/// `τ̄`), block by block. Matrices are row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseQp {
    /// Variables (`N/B · M`).
    pub vars: usize,
    /// Hessian, `vars × vars`.
    pub h: Vec<f64>,
    /// Linear cost.
    pub f: Vec<f64>,
    /// Constraint rows, `rows × vars`.
    pub a: Vec<f64>,
    /// Lower bounds of the rows.
    pub lower: Vec<f64>,
    /// Upper bounds of the rows.
    pub upper: Vec<f64>,
    /// The soft rows ([`super::QpData::soft`]), `soft_upper.len() × vars`: the plan pays
    /// `soft_weight[r] · max(0, (soft_a u)_r − soft_upper[r])` in this problem's cost units.
    pub soft_a: Vec<f64>,
    /// Their bounds.
    pub soft_upper: Vec<f64>,
    /// Their penalties in this problem's cost units.
    pub soft_weight: Vec<f64>,
}

impl<const M: usize> QpPlanner<M> {
    /// The problem of `d` in dense condensed form ([`DenseQp`]), for another solver. Hard
    /// limits only (`slack_penalty` 0). Allocates.
    pub fn dense_problem(&mut self, d: &QpData<'_, M>) -> Result<DenseQp, QpError> {
        self.check(d)?;
        if M > 3 {
            return Err(QpError::BadData("dense_problem: up to 3 joints"));
        }
        if self.cfg.slack_penalty > 0.0 {
            return Err(QpError::BadData(
                "dense_problem: hard limits only (slack_penalty 0)",
            ));
        }
        if !self.condensed.solve(d, &mut self.u0) {
            return Err(QpError::Solver);
        }
        let (bs, n) = (self.cfg.block, self.cfg.horizon / self.cfg.block);
        let vars = n * M;
        let ht = self.condensed.hessian();
        let mut h = vec![0.0; vars * vars];
        for k in 0..n {
            for l in 0..n {
                for j in 0..M {
                    h[(k * M + j) * vars + l * M + j] = ht[(k, l)];
                }
            }
        }
        // H u0 = −f: the unconstrained minimiser is the path's solution.
        let u0: Vec<f64> = self.u0.iter().flat_map(|v| v.iter().copied()).collect();
        let f = (0..vars)
            .map(|r| -(0..vars).map(|c| h[r * vars + c] * u0[c]).sum::<f64>())
            .collect();
        let mut rows = Vec::new();
        for end in 1..=n {
            for joint in 0..M {
                rows.push(sparse::Row::Velocity {
                    end,
                    joint,
                    sign: 1.0,
                });
            }
        }
        for blk in 0..n {
            let steps = if bs > 1 {
                vec![blk * bs, blk * bs + bs - 1]
            } else {
                vec![blk]
            };
            for step in steps {
                for joint in 0..M {
                    rows.push(sparse::Row::Torque {
                        step,
                        joint,
                        sign: 1.0,
                    });
                }
            }
        }
        // The terminal position rows of the joints with a bound (the other side ±∞).
        for joint in 0..M {
            if d.q_lower[joint].is_finite() || d.q_upper[joint].is_finite() {
                rows.push(sparse::Row::Position { joint, sign: 1.0 });
            }
        }
        let mut a = vec![0.0; rows.len() * vars];
        let (mut lower, mut upper) = (Vec::new(), Vec::new());
        let mut scratch = vec![0.0; vars];
        for (r, row) in rows.iter().enumerate() {
            upper.push(condensed::row_into(
                d,
                bs,
                *row,
                &mut a[r * vars..(r + 1) * vars],
            ));
            scratch.fill(0.0);
            lower.push(-condensed::row_into(d, bs, row.opposite(), &mut scratch));
        }
        // The soft rows, in the rows' units (divided by t_b²): the penalty per unit of
        // gᵀq − h becomes ρ t_b² / (2 T_h⁴) per unit of the row, the cost's scale.
        let tb = bs as f64 * d.dt;
        let th = n as f64 * tb;
        let mut soft_a = vec![0.0; d.soft.len() * vars];
        let (mut soft_upper, mut soft_weight) = (Vec::new(), Vec::new());
        for (index, r) in d.soft.iter().enumerate() {
            soft_upper.push(condensed::row_into(
                d,
                bs,
                sparse::Row::Soft { index },
                &mut soft_a[index * vars..(index + 1) * vars],
            ));
            soft_weight.push(r.penalty * tb * tb / (2.0 * th.powi(4)));
        }
        Ok(DenseQp {
            vars,
            h,
            f,
            a,
            lower,
            upper,
            soft_a,
            soft_upper,
            soft_weight,
        })
    }
}
