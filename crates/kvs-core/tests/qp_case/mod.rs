//! The test periods shared by the QP tests.
#![allow(dead_code)] // each test file uses part of it

use kvs_core::nalgebra::{Matrix3, SVector};
use kvs_core::qp::QpData;

pub type V3 = SVector<f64, 3>;
pub const N: usize = 33;
pub const T: f64 = 1e-3;

pub struct Case {
    pub q0: V3,
    pub qd0: V3,
    pub q_tgt: Vec<V3>,
    pub qd_tgt: Vec<V3>,
    pub mass: Matrix3<f64>,
    pub coriolis: Matrix3<f64>,
    pub gravity: V3,
    pub v_max: [f64; 3],
    pub tau_max: [f64; 3],
    /// Terminal position bounds (±∞: none).
    pub q_lower: [f64; 3],
    pub q_upper: [f64; 3],
}

impl Case {
    pub fn data(&self) -> QpData<'_, 3> {
        QpData {
            dt: T,
            q0: self.q0,
            qd0: self.qd0,
            q_tgt: &self.q_tgt,
            qd_tgt: &self.qd_tgt,
            qdd_tgt: None,
            qdd_prev: None,
            per_step: None,
            mass: self.mass,
            coriolis: self.coriolis,
            gravity: self.gravity,
            v_max: self.v_max,
            tau_max: self.tau_max,
            q_lower: self.q_lower,
            q_upper: self.q_upper,
            soft: &[],
        }
    }
}

/// A target 2–4 cm (rad) away, moving: the plan must catch up within the period.
pub fn case(limits: f64) -> Case {
    let q0 = V3::new(0.3, 0.5, -0.4);
    let qd0 = V3::new(0.1, -0.05, 0.2);
    let off = V3::new(0.02, -0.03, 0.04);
    let v = V3::new(0.3, 0.2, -0.1);
    let q_tgt = (1..=N).map(|i| q0 + off + v * (i as f64 * T)).collect();
    let qd_tgt = vec![v; N];
    Case {
        q0,
        qd0,
        q_tgt,
        qd_tgt,
        mass: Matrix3::new(20.0, 2.0, 1.0, 2.0, 15.0, 3.0, 1.0, 3.0, 8.0),
        coriolis: Matrix3::new(0.5, -0.2, 0.1, 0.3, 0.4, -0.1, 0.0, 0.2, 0.3),
        gravity: V3::new(0.0, 150.0, 60.0),
        v_max: [limits * 2.0; 3],
        tau_max: [limits * 480.0, limits * 640.0, limits * 240.0],
        q_lower: [f64::NEG_INFINITY; 3],
        q_upper: [f64::INFINITY; 3],
    }
}

/// Largest |Δq̈| between two plans' accelerations, and the largest |q̈| of `b` (at least
/// `floor`).
pub fn acc_diff(a: &[V3], b: &[V3], floor: f64) -> (f64, f64) {
    let d = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).amax())
        .fold(0.0, f64::max);
    (d, b.iter().map(|x| x.amax()).fold(floor, f64::max))
}

/// Clarabel's settings for a reference solve of a dense problem: quiet, gap and feasibility
/// at 1e-12.
pub fn tight_settings() -> clarabel::solver::DefaultSettings<f64> {
    clarabel::solver::DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .build()
        .unwrap()
}
