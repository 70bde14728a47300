//! Dynamic surface control (DSC, the paper's refs. \[2\], \[8\]): the KVS output `q̇_d` is passed
//! through a first-order filter, whose output is the velocity reference and whose derivative —
//! known without differentiating noise, `(q̇_d − z)/τ` — is the acceleration reference `q̈_d`; the
//! position reference `q_d` integrates the filtered velocity from the measured state at
//! engagement.
//!
//! The filter is discretised exactly (`z ← z + (1 − e^{−Δt/τ})(q̇_d − z)`), `q_d` by the trapezoid
//! rule, and `q_d` is kept within `max_deviation` of the measured `q` so that a saturated or
//! blocked arm does not leave the reference running away (which would wind up a PID in RDC).

use nalgebra::SVector;

/// DSC settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct DscConfig {
    /// Filter time constant τ (s), > 0.
    pub time_constant: f64,
    /// Largest `|q_d − q|` per joint (rad) before `q_d` is dragged along with `q`; > 0.
    pub max_deviation: f64,
}

impl Default for DscConfig {
    /// τ = 15 ms, 0.1 rad.
    fn default() -> Self {
        Self {
            time_constant: 0.015,
            max_deviation: 0.1,
        }
    }
}

impl DscConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), crate::FieldError> {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        if !ok(self.time_constant) {
            return Err(crate::FieldError {
                field: "dsc.time_constant",
                reason: "must be finite and > 0 (s)",
            });
        }
        if !ok(self.max_deviation) {
            return Err(crate::FieldError {
                field: "dsc.max_deviation",
                reason: "must be finite and > 0 (rad)",
            });
        }
        Ok(())
    }
}

/// A reference given for the first `q.len()` joints (rad, rad/s, rad/s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GivenReference<'a> {
    /// Positions.
    pub q: &'a [f64],
    /// Velocities.
    pub qd: &'a [f64],
    /// Accelerations.
    pub qdd: &'a [f64],
}

/// The DSC state: the references.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dsc<const N: usize> {
    /// Position reference `q_d` (rad).
    pub q: SVector<f64, N>,
    /// Velocity reference (the filter output) (rad/s).
    pub qd: SVector<f64, N>,
    /// Acceleration reference `q̈_d` (rad/s²).
    pub qdd: SVector<f64, N>,
}

impl<const N: usize> Default for Dsc<N> {
    fn default() -> Self {
        Self {
            q: SVector::zeros(),
            qd: SVector::zeros(),
            qdd: SVector::zeros(),
        }
    }
}

impl<const N: usize> Dsc<N> {
    /// Anchors the references to the measured state.
    pub fn anchor(&mut self, q: &SVector<f64, N>, qd: &SVector<f64, N>) {
        self.q = *q;
        self.qd = *qd;
        self.qdd = SVector::zeros();
    }

    /// One step of length `dt` with KVS output `qd_cmd` and measured position `q_meas`.
    pub fn step(
        &mut self,
        cfg: &DscConfig,
        dt: f64,
        qd_cmd: &SVector<f64, N>,
        q_meas: &SVector<f64, N>,
    ) {
        self.step_with(cfg, dt, qd_cmd, q_meas, None);
    }

    /// One step like [`Self::step`], except that the first joints take a given reference
    /// instead of the filtered command (the optimal law's plan with its feedback (13)): the
    /// one place the references are written.
    pub fn step_with(
        &mut self,
        cfg: &DscConfig,
        dt: f64,
        qd_cmd: &SVector<f64, N>,
        q_meas: &SVector<f64, N>,
        given: Option<GivenReference<'_>>,
    ) {
        self.filter(cfg, dt, qd_cmd, q_meas);
        if let Some(g) = given {
            let k = g.q.len().min(g.qd.len()).min(g.qdd.len()).min(N);
            for j in 0..k {
                self.q[j] = g.q[j];
                self.qd[j] = g.qd[j];
                self.qdd[j] = g.qdd[j];
            }
        }
    }

    fn filter(
        &mut self,
        cfg: &DscConfig,
        dt: f64,
        qd_cmd: &SVector<f64, N>,
        q_meas: &SVector<f64, N>,
    ) {
        let tau = cfg.time_constant;
        let a = 1.0 - crate::math::exp(-dt / tau);
        let z_old = self.qd;
        let z = z_old + (qd_cmd - z_old) * a;
        // The mean acceleration of the filter over the tick, so that q̇_d and q̈_d are exactly
        // consistent from tick to tick (the closed-form derivative `(q̇_d − z)/τ` at either end of
        // the tick differs from it by O(Δt/τ) when the command moves).
        self.qdd = (z - z_old) / dt.max(f64::MIN_POSITIVE);
        self.q += (z_old + z) * (0.5 * dt);
        self.qd = z;
        for i in 0..N {
            let lo = q_meas[i] - cfg.max_deviation;
            let hi = q_meas[i] + cfg.max_deviation;
            self.q[i] = self.q[i].clamp(lo, hi);
        }
    }
}
