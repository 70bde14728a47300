//! Robot dynamics compensation (RDC), eqs. (5)–(7): computed torque with **feedback** states plus
//! a robust sliding term or a PID, then the actuator limits.
//!
//! Both variants are written as one recursive Newton–Euler call: the robust term (6)
//! `−M K_rdc sat(S₂/Φ)` and the PID term are accelerations pre-multiplied by `M(q)`, so
//! `τ = RNEA(q, q̇, q̈_d + v) (+ F(q̇))` is (5) exactly, and the gains are the same in every joint
//! (units of acceleration), independent of the joint's inertia.
//!
//! Torques are link side (N·m), like the model's; the limits are the drives' motor limits times
//! the gear ratios ([`crate::Model::link_torque_limits`]).

use nalgebra::SVector;

use crate::data::Data;
use crate::dsc::Dsc;
use crate::dynamics::{rnea, rnea_rigid};
use crate::kvs::LawError;
use crate::model::Model;

/// The feedback part of RDC.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "std",
    serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)
)]
pub enum RdcLaw {
    /// The robust term (6) with a boundary layer: `v = −K sat(S₂/Φ)`, `S₂ = q̇ − q̇_d`.
    Robust {
        /// `K_rdc` (rad/s²), ≥ 0.
        gain: f64,
        /// Boundary layer Φ (rad/s), ≥ 0 (0: the `sign` law).
        width: f64,
    },
    /// The PID variant: `v = k_d (q̇_d − q̇) + k_p (q_d − q) + k_i ∫(q_d − q)`.
    Pid {
        /// Proportional gain (1/s²).
        kp: f64,
        /// Derivative gain (1/s).
        kd: f64,
        /// Integral gain (1/s³).
        ki: f64,
        /// Bound on each integral state (rad·s).
        integral_limit: f64,
    },
}

/// RDC settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct RdcConfig {
    /// Feedback law.
    pub law: RdcLaw,
    /// Add the model's friction `F(q̇)` in (7).
    pub friction: bool,
    /// Fraction of each joint's torque limit the command is clipped to, in (0, 1].
    pub torque_fraction: f64,
}

impl Default for RdcConfig {
    /// Robust term, 60 rad/s² with a 2 rad/s layer (30 1/s inside it), friction compensated,
    /// full torque.
    fn default() -> Self {
        Self {
            law: RdcLaw::Robust {
                gain: 60.0,
                width: 2.0,
            },
            friction: true,
            torque_fraction: 1.0,
        }
    }
}

impl RdcConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), LawError> {
        let nonneg = |x: f64| x.is_finite() && x >= 0.0;
        let ok = match self.law {
            RdcLaw::Robust { gain, width } => nonneg(gain) && nonneg(width),
            RdcLaw::Pid {
                kp,
                kd,
                ki,
                integral_limit,
            } => nonneg(kp) && nonneg(kd) && nonneg(ki) && nonneg(integral_limit),
        };
        if !ok {
            return Err(LawError {
                field: "rdc.law",
                reason: "gains and widths must be finite and >= 0",
            });
        }
        if !(self.torque_fraction > 0.0 && self.torque_fraction <= 1.0) {
            return Err(LawError {
                field: "rdc.torque_fraction",
                reason: "must be in (0, 1]",
            });
        }
        Ok(())
    }
}

/// What the limits did to this tick's torque.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clipping<const N: usize> {
    /// Torque before the limits (N·m).
    pub requested: SVector<f64, N>,
    /// `requested − applied` (N·m; zero where nothing was clipped).
    pub clipped: SVector<f64, N>,
    /// `1 − |τ|/τ_max` of the command per joint (1: idle, 0: at the limit).
    pub margin: SVector<f64, N>,
    /// Largest `|requested|/τ_max`.
    pub peak_ratio: f64,
    /// Joints clipped this tick.
    pub joints_clipped: u32,
}

impl<const N: usize> Default for Clipping<N> {
    fn default() -> Self {
        Self {
            requested: SVector::zeros(),
            clipped: SVector::zeros(),
            margin: SVector::repeat(1.0),
            peak_ratio: 0.0,
            joints_clipped: 0,
        }
    }
}

/// Clips `tau` to `±fraction · limits` in place and reports it.
pub fn clip_torque<const N: usize>(
    tau: &mut SVector<f64, N>,
    limits: &[f64; N],
    fraction: f64,
) -> Clipping<N> {
    let mut rep = Clipping {
        requested: *tau,
        ..Clipping::default()
    };
    for i in 0..N {
        let lim = limits[i] * fraction;
        let full = limits[i];
        if full > 0.0 && full.is_finite() {
            rep.peak_ratio = rep.peak_ratio.max(tau[i].abs() / full);
        }
        if tau[i] > lim {
            rep.clipped[i] = tau[i] - lim;
            tau[i] = lim;
        } else if tau[i] < -lim {
            rep.clipped[i] = tau[i] + lim;
            tau[i] = -lim;
        }
        if rep.clipped[i] != 0.0 {
            rep.joints_clipped += 1;
        }
        rep.margin[i] = if full > 0.0 && full.is_finite() {
            1.0 - tau[i].abs() / full
        } else {
            1.0
        };
    }
    rep
}

/// RDC state (the PID integral).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rdc<const N: usize> {
    /// Integral of `q_d − q` (rad·s).
    pub integral: SVector<f64, N>,
    clipped_last: [bool; N],
}

impl<const N: usize> Default for Rdc<N> {
    fn default() -> Self {
        Self {
            integral: SVector::zeros(),
            clipped_last: [false; N],
        }
    }
}

impl<const N: usize> Rdc<N> {
    /// Clears the integral.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The torque for references `r` at the measured `q`, `qd`, clipped to the limits. Writes
    /// `tau`.
    pub fn compute(
        &mut self,
        model: &Model<N>,
        data: &mut Data<N>,
        cfg: &RdcConfig,
        dt: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        r: &Dsc<N>,
        limits: &[f64; N],
        tau: &mut SVector<f64, N>,
    ) -> Clipping<N> {
        let mut a = r.qdd;
        match cfg.law {
            RdcLaw::Robust { gain, width } => {
                for i in 0..N {
                    let s2 = qd[i] - r.qd[i];
                    let sat = if width > 0.0 {
                        (s2 / width).clamp(-1.0, 1.0)
                    } else {
                        s2.signum() * f64::from(u8::from(s2 != 0.0))
                    };
                    a[i] -= gain * sat;
                }
            }
            RdcLaw::Pid {
                kp,
                kd,
                ki,
                integral_limit,
            } => {
                for i in 0..N {
                    let e = r.q[i] - q[i];
                    // Conditional integration: hold the integral while the joint is clipped.
                    if !self.clipped_last[i] {
                        self.integral[i] =
                            (self.integral[i] + e * dt).clamp(-integral_limit, integral_limit);
                    }
                    a[i] += kd * (r.qd[i] - qd[i]) + kp * e + ki * self.integral[i];
                }
            }
        }
        *tau = if cfg.friction {
            *rnea(model, data, q, qd, &a)
        } else {
            *rnea_rigid(model, data, q, qd, &a)
        };
        let rep = clip_torque(tau, limits, cfg.torque_fraction);
        for i in 0..N {
            self.clipped_last[i] = rep.clipped[i] != 0.0;
        }
        rep
    }
}
