//! The joint velocity and position limits applied to `q̇_d` before the DSC.

use nalgebra::SVector;

use super::config::LimitConfig;
use crate::data::Data;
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

/// A plan's references pass the limits every law's command passes: each planned joint's
/// velocity within `velocity_fraction` of its limit and within the position damper's
/// bounds at the measured `q`, its position within the DSC's `max_deviation` of `q` and
/// `position_margin` inside its limits. A clamped joint's plan acceleration (and
/// feedforward) is dropped, so nothing drives it on past the bound. Returns the clamped
/// joints' bits (reported with the command's, [`super::Telemetry::position_limited`]).
pub(super) fn guard_plan<const N: usize>(
    model: &Model<N>,
    velocity_limits: &[f64; N],
    lc: &LimitConfig,
    dev: f64,
    q: &SVector<f64, N>,
    g: &mut super::GivenPlan,
) -> u32 {
    let mut bits = 0u32;
    for j in 0..g.joints.min(N) {
        let l = model.joint(j).limits;
        let v = velocity_limits[j] * lc.velocity_fraction;
        let (mut v_lo, mut v_hi) = if v.is_finite() && v > 0.0 {
            (-v, v)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        let (mut q_lo, mut q_hi) = (q[j] - dev, q[j] + dev);
        if l.lower.is_finite() && l.upper.is_finite() {
            let (lo, hi) = (l.lower + lc.position_margin, l.upper - lc.position_margin);
            v_hi = v_hi.min(lc.position_gain * (hi - q[j]));
            v_lo = v_lo.max(lc.position_gain * (lo - q[j]));
            q_lo = q_lo.max(lo.min(q[j]));
            q_hi = q_hi.min(hi.max(q[j]));
        }
        let qd = if v_lo > v_hi {
            0.5 * (v_lo + v_hi)
        } else {
            g.qd[j].clamp(v_lo, v_hi)
        };
        let qr = g.q[j].clamp(q_lo.min(q_hi), q_hi.max(q_lo));
        if qd != g.qd[j] || qr != g.q[j] {
            bits |= 1 << j;
            g.qd[j] = qd;
            g.q[j] = qr;
            g.qdd[j] = 0.0;
            g.qdd_ff[j] = 0.0;
        }
    }
    bits
}

/// The factor in [0, 1] by which the tick's change of the velocity reference must be scaled so
/// that the references' rigid-body torque `RNEA(q, q̇, s q̈_d)` stays within
/// `reference_torque_fraction` of each joint's limit (`q`, `q̇`: measured). The torque is
/// affine in `s` (`τ = b + s (τ₁ − b)`, `b` the bias at zero acceleration), so the largest
/// such `s` is [`crate::rdc::headroom_scale`]'s; a joint whose bias alone exceeds its share
/// only lets the acceleration pull it back. 1 when the fraction is 0 (off), or when the
/// torque at `q̈_d` is within the share already (one RNEA; the bias is needed only past it).
pub(super) fn reference_torque_scale<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    lc: &LimitConfig,
    torque_limits: &[f64; N],
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    qdd: &SVector<f64, N>,
) -> f64 {
    let frac = lc.reference_torque_fraction;
    if frac <= 0.0 || qdd.iter().all(|a| *a == 0.0) {
        return 1.0;
    }
    let full = *crate::dynamics::rnea(model, data, q, qd, qdd);
    if (0..N).all(|j| full[j].abs() <= torque_limits[j] * frac) {
        // Within its share: the common tick costs one RNEA.
        return 1.0;
    }
    let bias = *crate::dynamics::rnea(model, data, q, qd, &SVector::zeros());
    // `data` is left as the full RNEA leaves it, whichever path is taken (what reads it
    // later in the tick sees the same state).
    let _ = crate::dynamics::rnea(model, data, q, qd, qdd);
    crate::rdc::headroom_scale(&bias, &(full - bias), 0..N, |j| torque_limits[j] * frac)
}
