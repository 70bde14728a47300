//! The joint velocity and position limits applied to `q̇_d` before the DSC.

use nalgebra::SVector;

use super::config::LimitConfig;
use crate::model::Model;

/// What the limits did to a command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Limited {
    /// The factor the command was scaled by for the velocity limits (1: not scaled).
    pub scale: f64,
    /// Bit `i` set: joint `i` was slowed by its position limit.
    pub position_limited: u32,
}

/// Limits `qd_cmd` in place: first scaled as a whole (keeping its direction) so no joint exceeds
/// `velocity_fraction` of its velocity limit, then each joint through the velocity damper
/// `k (q_min + margin − q) ≤ q̇_d,i ≤ k (q_max − margin − q)`, so a joint slows down before its
/// position limit and never crosses it (`q`: measured, rad).
pub(super) fn apply<const N: usize>(
    model: &Model<N>,
    velocity_limits: &[f64; N],
    lc: &LimitConfig,
    q: &SVector<f64, N>,
    qd_cmd: &mut SVector<f64, N>,
) -> Limited {
    let mut worst = 0.0f64;
    for i in 0..N {
        let v = velocity_limits[i] * lc.velocity_fraction;
        if v > 0.0 && v.is_finite() {
            worst = worst.max(qd_cmd[i].abs() / v);
        }
    }
    let scale = if worst > 1.0 { 1.0 / worst } else { 1.0 };
    *qd_cmd *= scale;
    let mut limited = 0u32;
    for i in 0..N {
        let l = model.joint(i).limits;
        if !(l.lower.is_finite() && l.upper.is_finite()) {
            continue;
        }
        let vmax = lc.position_gain * (l.upper - lc.position_margin - q[i]);
        let vmin = lc.position_gain * (l.lower + lc.position_margin - q[i]);
        let c = if vmin > vmax {
            0.5 * (vmin + vmax)
        } else {
            qd_cmd[i].clamp(vmin, vmax)
        };
        if c != qd_cmd[i] {
            limited |= 1 << i;
            qd_cmd[i] = c;
        }
    }
    Limited {
        scale,
        position_limited: limited,
    }
}
