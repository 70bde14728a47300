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
use crate::dynamics::{coriolis_matrix, crba, friction, gravity, rnea, rnea_rigid};
use crate::model::Model;
use crate::FieldError;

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
    /// Scale each joint's feedback into the headroom its feedforward leaves instead of
    /// clipping the sum ([`Rdc::compute_with_feedforward`]): the feedforward (the references'
    /// acceleration, the optimal law's plan) keeps priority.
    pub feedback_headroom: bool,
    /// Gain of a generalized-momentum disturbance observer (1/s, ≥ 0; 0: off): it estimates
    /// the joint torques the model does not explain — an unknown payload, heavier links,
    /// friction errors — from `M(q) q̇` and the torque sent, as a first-order filter of this
    /// bandwidth, and the command subtracts the estimate. Costs a mass and a Coriolis matrix
    /// per tick.
    pub disturbance_observer: f64,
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
            feedback_headroom: false,
            disturbance_observer: 0.0,
        }
    }
}

impl RdcConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), FieldError> {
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
            return Err(FieldError {
                field: "rdc.law",
                reason: "gains and widths must be finite and >= 0",
            });
        }
        if !(self.disturbance_observer.is_finite() && self.disturbance_observer >= 0.0) {
            return Err(FieldError {
                field: "rdc.disturbance_observer",
                reason: "must be finite and >= 0 (1/s)",
            });
        }
        if !(self.torque_fraction > 0.0 && self.torque_fraction <= 1.0) {
            return Err(FieldError {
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
    /// How many joints were clipped this tick (a count).
    pub joints_clipped: u32,
    /// How many joints' requested torque was NaN or infinite (sent as 0 instead; the
    /// controller treats any as a fault and safe-stops).
    pub non_finite: u32,
    /// The factor the feedback part was scaled by to fit the torque headroom the feedforward
    /// leaves ([`RdcConfig::feedback_headroom`]); 1 otherwise.
    pub feedback_scale: f64,
}

impl<const N: usize> Default for Clipping<N> {
    fn default() -> Self {
        Self {
            requested: SVector::zeros(),
            clipped: SVector::zeros(),
            margin: SVector::repeat(1.0),
            peak_ratio: 0.0,
            joints_clipped: 0,
            non_finite: 0,
            feedback_scale: 1.0,
        }
    }
}

/// Clips `tau` to `±fraction · limits` in place and reports it. A NaN or infinite entry is set
/// to 0 and counted ([`Clipping::non_finite`]): what leaves is always finite and within the
/// limits.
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
        if !tau[i].is_finite() {
            // `NaN > lim` is false: without this a NaN would pass the limits.
            rep.non_finite += 1;
            rep.clipped[i] = tau[i];
            tau[i] = 0.0;
        } else if tau[i] > lim {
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

/// The largest `s ∈ [0, 1]` with `|base_j + s · delta_j| ≤ limit(j)` for every `j` in `rows`:
/// how much of `delta` fits on top of `base`. A row already beyond its limit only lets `delta`
/// pull it back (`s = 0` if `delta` pushes it further); rows with a non-positive or non-finite
/// limit are ignored.
pub fn headroom_scale<const N: usize>(
    base: &SVector<f64, N>,
    delta: &SVector<f64, N>,
    rows: core::ops::Range<usize>,
    limit: impl Fn(usize) -> f64,
) -> f64 {
    let mut scale = 1.0f64;
    for j in rows {
        let lim = limit(j);
        if !(lim > 0.0 && lim.is_finite()) || delta[j] == 0.0 {
            continue;
        }
        let s_j = if base[j].abs() > lim {
            if delta[j] * base[j] > 0.0 {
                0.0
            } else {
                1.0
            }
        } else if delta[j] > 0.0 {
            (lim - base[j]) / delta[j]
        } else {
            (-lim - base[j]) / delta[j]
        };
        scale = scale.min(s_j.clamp(0.0, 1.0));
    }
    scale
}

/// RDC state (the PID integral).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rdc<const N: usize> {
    /// Integral of `q_d − q` (rad·s).
    pub integral: SVector<f64, N>,
    clipped_last: [bool; N],
    /// The first joints whose reference carries its own position feedback (a plan's state
    /// feedback (13)): the PID acts on their velocity error only ([`Rdc::set_planned_joints`]).
    planned: usize,
    /// The disturbance observer ([`RdcConfig::disturbance_observer`]).
    observer: Observer<N>,
}

/// The generalized-momentum observer's state: `r = K (p − p₀ − ∫ (τ − F + Cᵀq̇ − G + r))`,
/// `p = M(q) q̇`, which follows the unmodelled joint torque through a first-order filter of
/// bandwidth `K`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Observer<const N: usize> {
    p0: SVector<f64, N>,
    integral: SVector<f64, N>,
    /// The estimate of the unmodelled torque (N·m).
    r: SVector<f64, N>,
    /// The torque sent last tick (after the limits).
    last_tau: SVector<f64, N>,
    started: bool,
    /// The controller's clock at this step and at the last one (s; NaN: not given, the
    /// step's `dt` is used).
    clock: f64,
    last_clock: f64,
}

impl<const N: usize> Default for Observer<N> {
    fn default() -> Self {
        Self {
            p0: SVector::zeros(),
            integral: SVector::zeros(),
            r: SVector::zeros(),
            last_tau: SVector::zeros(),
            started: false,
            clock: f64::NAN,
            last_clock: f64::NAN,
        }
    }
}

impl<const N: usize> Default for Rdc<N> {
    fn default() -> Self {
        Self {
            integral: SVector::zeros(),
            clipped_last: [false; N],
            planned: 0,
            observer: Observer::default(),
        }
    }
}

impl<const N: usize> Rdc<N> {
    /// Clears the integral.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The first `joints` joints follow a reference with its own position feedback from now on
    /// (0: none): the PID variant then adds only its velocity term there, and their integrals
    /// are cleared — two position loops on one joint fight.
    pub fn set_planned_joints(&mut self, joints: usize) {
        self.planned = joints.min(N);
    }

    /// The controller's clock for this tick (s): the disturbance observer integrates over the
    /// time since its last step, and across a gap (a stalled host, ticks ridden through or
    /// skipped: more than 2.5 `dt`) it holds its estimate instead of integrating torques it did
    /// not see applied.
    pub fn set_clock(&mut self, t: f64) {
        self.observer.clock = t;
    }

    /// The disturbance observer's estimate of the unmodelled joint torque (N·m; zero when off).
    pub fn disturbance(&self) -> &SVector<f64, N> {
        &self.observer.r
    }

    /// One step of the disturbance observer at the measured state, with last tick's torque.
    fn observe(
        &mut self,
        model: &Model<N>,
        data: &mut Data<N>,
        cfg: &RdcConfig,
        dt: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        limits: &[f64; N],
    ) {
        let k = cfg.disturbance_observer;
        let p = *crba(model, data, q) * qd;
        let o = &mut self.observer;
        if !o.started || !p.iter().all(|x| x.is_finite()) {
            *o = Observer {
                p0: if p.iter().all(|x| x.is_finite()) {
                    p
                } else {
                    SVector::zeros()
                },
                started: p.iter().all(|x| x.is_finite()),
                last_tau: o.last_tau,
                clock: o.clock,
                last_clock: o.clock,
                ..Observer::default()
            };
            return;
        }
        let (clock, last) = (o.clock, o.last_clock);
        o.last_clock = clock;
        let h = if clock.is_finite() && last.is_finite() {
            clock - last
        } else {
            dt
        };
        if !(h > 0.0 && h <= 2.5 * dt) {
            // A gap: re-anchor so that the estimate holds, `r = K (p − p₀ − I)` unchanged.
            if k > 0.0 {
                o.p0 = p - o.integral - o.r / k;
            }
            return;
        }
        let ct_qd = coriolis_matrix(model, data, q, qd).transpose() * qd;
        let g = *gravity(model, data, q);
        let f = if cfg.friction {
            friction(model, qd)
        } else {
            SVector::zeros()
        };
        o.integral += (o.last_tau - f + ct_qd - g + o.r) * h;
        o.r = (p - o.p0 - o.integral) * k;
        for i in 0..N {
            // Never more than the joint's torque limit: the observer sees the plant through
            // the model, and a fault must not make it command beyond what the drive has.
            let lim = if limits[i].is_finite() {
                limits[i]
            } else {
                0.0
            };
            o.r[i] = if o.r[i].is_finite() {
                o.r[i].clamp(-lim, lim)
            } else {
                0.0
            };
        }
    }

    /// `q̈_d` plus the feedback term (robust or PID) as an acceleration; updates the integral.
    fn feedback_acceleration(
        &mut self,
        cfg: &RdcConfig,
        dt: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        r: &Dsc<N>,
    ) -> SVector<f64, N> {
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
                for i in 0..self.planned {
                    self.integral[i] = 0.0;
                    a[i] += kd * (r.qd[i] - qd[i]);
                }
                for i in self.planned..N {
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
        a
    }

    /// The torque for references `r` at the measured `q`, `qd`, clipped to the limits. Writes
    /// `tau`. The references' own acceleration `r.qdd` is the feedforward
    /// ([`Rdc::compute_with_feedforward`]).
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
        let ff = r.qdd;
        self.compute_with_feedforward(model, data, cfg, dt, q, qd, r, &ff, limits, tau)
    }

    /// [`Rdc::compute`] with the feedforward part of the acceleration given: `qdd_ff` is what
    /// the references ask without feedback (the optimal law's plan accelerations; `r.qdd`
    /// also carries its state feedback (13)). It matters with
    /// [`RdcConfig::feedback_headroom`]: each joint's feedback is then scaled into the torque
    /// headroom that `τ_ff = RNEA(q, q̇, qdd_ff)` leaves it, `τ_j = τ_ff,j + s_j (τ_j − τ_ff,j)`
    /// with the largest `s_j ∈ [0, 1]` that keeps the joint within `torque_fraction · limit_j`
    /// (a joint whose feedforward alone is beyond its limit only lets feedback reduce it); the
    /// smallest `s_j` is reported in [`Clipping::feedback_scale`]. Per joint, not one factor
    /// for all: with one factor a joint at its limit switches every other joint's feedback off
    /// and back on, and their torques step by up to the whole limit within a tick (measured on
    /// the optimal law with a 20 % heavier arm, `docs/results.md`). Without it the sum is
    /// clipped per joint.
    pub fn compute_with_feedforward(
        &mut self,
        model: &Model<N>,
        data: &mut Data<N>,
        cfg: &RdcConfig,
        dt: f64,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        r: &Dsc<N>,
        qdd_ff: &SVector<f64, N>,
        limits: &[f64; N],
        tau: &mut SVector<f64, N>,
    ) -> Clipping<N> {
        if cfg.disturbance_observer > 0.0 {
            self.observe(model, data, cfg, dt, q, qd, limits);
        }
        let a = self.feedback_acceleration(cfg, dt, q, qd, r);
        // The observed disturbance is compensated with the model's torque (part of the
        // feedforward: the headroom scaling does not throttle it).
        let dist = self.observer.r;
        let torque = |data: &mut Data<N>, acc: &SVector<f64, N>| {
            let t = if cfg.friction {
                *rnea(model, data, q, qd, acc)
            } else {
                *rnea_rigid(model, data, q, qd, acc)
            };
            t - dist
        };
        *tau = torque(data, &a);
        let mut scale = 1.0f64;
        if cfg.feedback_headroom {
            let ff = torque(data, qdd_ff);
            let delta = *tau - ff;
            for j in 0..N {
                let lim = limits[j] * cfg.torque_fraction;
                let s = headroom_scale(&ff, &delta, j..j + 1, |_| lim);
                tau[j] = ff[j] + delta[j] * s;
                if s < 1.0 && ff[j].abs() <= lim {
                    // At the limit by construction; no rounding past it.
                    tau[j] = tau[j].clamp(-lim, lim);
                }
                scale = scale.min(s);
            }
        }
        let mut rep = clip_torque(tau, limits, cfg.torque_fraction);
        rep.feedback_scale = scale;
        self.observer.last_tau = *tau;
        for i in 0..N {
            self.clipped_last[i] = rep.clipped[i] != 0.0;
        }
        rep
    }
}
