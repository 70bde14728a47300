//! The ground truth a target gives ([`TargetState`]), and the targets that follow a given path:
//! a recorded or planned trajectory ([`Tabulated`]) and a hand-held workpiece's smooth random
//! motion ([`HandHeld`]), with exact derivatives (all re-exported by [`crate::target`]).

use kvs_core::nalgebra::{Matrix3, Rotation3, Vector3};
use kvs_core::Transform;

use crate::SimError;

/// Ground truth of the target's grasp frame, base coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetState {
    /// Pose of the grasp frame in the base frame.
    pub pose: Transform,
    /// Linear velocity of the grasp-frame origin (m/s).
    pub lin_vel: Vector3<f64>,
    /// Angular velocity (rad/s).
    pub ang_vel: Vector3<f64>,
    /// Linear acceleration of the grasp-frame origin (m/s²).
    pub lin_acc: Vector3<f64>,
    /// Angular acceleration (rad/s²).
    pub ang_acc: Vector3<f64>,
}

impl TargetState {
    /// At rest at `pose`.
    pub fn at_rest(pose: Transform) -> Self {
        Self {
            pose,
            lin_vel: Vector3::zeros(),
            ang_vel: Vector3::zeros(),
            lin_acc: Vector3::zeros(),
            ang_acc: Vector3::zeros(),
        }
    }
}

/// A recorded or planned trajectory: poses at increasing times, interpolated by a C¹ cubic
/// Hermite spline in position (finite-difference tangents) and by geodesic (slerp) segments in
/// orientation, with constant angular velocity per segment. Held at the ends.
#[derive(Clone, Debug)]
pub struct Tabulated {
    times: Vec<f64>,
    poses: Vec<Transform>,
    tangents: Vec<Vector3<f64>>,
}

impl Tabulated {
    /// From `(time, pose)` samples; times strictly increasing, at least two samples, rotations
    /// orthonormal.
    pub fn new(samples: &[(f64, Transform)]) -> Result<Self, SimError> {
        if samples.len() < 2 {
            return Err(SimError::Config {
                field: "tabulated",
                reason: "needs at least two samples",
                index: None,
            });
        }
        for (k, (t, p)) in samples.iter().enumerate() {
            if !t.is_finite() || !p.is_finite() {
                return Err(SimError::NonFinite {
                    what: "tabulated sample",
                });
            }
            if k > 0 && *t <= samples[k - 1].0 {
                return Err(SimError::Config {
                    field: "tabulated",
                    reason: "times must be strictly increasing",
                    index: Some(k),
                });
            }
            let err = (p.rot.transpose() * p.rot - Matrix3::identity())
                .abs()
                .max();
            if err > 1e-6 {
                return Err(SimError::Config {
                    field: "tabulated",
                    reason: "rotation is not orthonormal",
                    index: Some(k),
                });
            }
        }
        let times: Vec<f64> = samples.iter().map(|s| s.0).collect();
        let poses: Vec<Transform> = samples.iter().map(|s| s.1).collect();
        let n = times.len();
        let tangents = (0..n)
            .map(|k| {
                let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
                (poses[b].trans - poses[a].trans) / (times[b] - times[a])
            })
            .collect();
        Ok(Self {
            times,
            poses,
            tangents,
        })
    }

    /// Time span covered (s).
    pub fn span(&self) -> (f64, f64) {
        (self.times[0], self.times[self.times.len() - 1])
    }

    /// Ground truth at `t`.
    pub fn state(&self, t: f64) -> TargetState {
        let n = self.times.len();
        if t <= self.times[0] {
            return TargetState::at_rest(self.poses[0]);
        }
        if t >= self.times[n - 1] {
            return TargetState::at_rest(self.poses[n - 1]);
        }
        let k = self.times.partition_point(|&x| x <= t) - 1;
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let h = t1 - t0;
        let s = (t - t0) / h;
        let (p0, p1) = (self.poses[k].trans, self.poses[k + 1].trans);
        let (m0, m1) = (self.tangents[k] * h, self.tangents[k + 1] * h);
        let (s2, s3) = (s * s, s * s * s);
        let pos = p0 * (2.0 * s3 - 3.0 * s2 + 1.0)
            + m0 * (s3 - 2.0 * s2 + s)
            + p1 * (-2.0 * s3 + 3.0 * s2)
            + m1 * (s3 - s2);
        let dpos = p0 * (6.0 * s2 - 6.0 * s)
            + m0 * (3.0 * s2 - 4.0 * s + 1.0)
            + p1 * (-6.0 * s2 + 6.0 * s)
            + m1 * (3.0 * s2 - 2.0 * s);
        let ddpos = p0 * (12.0 * s - 6.0)
            + m0 * (6.0 * s - 4.0)
            + p1 * (-12.0 * s + 6.0)
            + m1 * (6.0 * s - 2.0);
        let r0 = self.poses[k].rot;
        let rel = Rotation3::from_matrix_unchecked(r0.transpose() * self.poses[k + 1].rot);
        let axis_angle_rel = rel.scaled_axis();
        let rot = r0 * Rotation3::new(axis_angle_rel * s).into_inner();
        TargetState {
            pose: Transform { rot, trans: pos },
            lin_vel: dpos / h,
            ang_vel: r0 * axis_angle_rel / h,
            lin_acc: ddpos / (h * h),
            ang_acc: Vector3::zeros(),
        }
    }
}

/// A target moved by hand: a smooth random path about a centre, per base axis a sum of
/// sinusoids with random frequencies (below `bandwidth`), phases and amplitudes, scaled so the
/// peak speed along each axis stays under `max_speed` and the displacement under `amplitude`.
/// Position, velocity and acceleration are analytic; the orientation is fixed.
#[derive(Clone, Debug, PartialEq)]
pub struct HandHeld {
    /// Pose at the centre of the motion.
    pub centre: Transform,
    /// Per axis: (amplitude (m), angular frequency (rad/s), phase (rad)) of each component.
    pub components: [[(f64, f64, f64); HANDHELD_COMPONENTS]; 3],
}

/// Sinusoids per axis of a [`HandHeld`] path.
pub const HANDHELD_COMPONENTS: usize = 4;

impl HandHeld {
    /// A random path about `centre`: per axis with a non-zero entry in `amplitude` (m),
    /// [`HANDHELD_COMPONENTS`] sinusoids with frequencies uniform in
    /// `[0.2, 1] · bandwidth` (Hz), random phases, and amplitudes scaled so that the sum of
    /// amplitudes is `amplitude` and the sum of `a·ω` at most `max_speed` (m/s).
    pub fn random(
        centre: Transform,
        amplitude: Vector3<f64>,
        bandwidth: f64,
        max_speed: f64,
        seed: u64,
    ) -> Result<Self, SimError> {
        if !(amplitude.iter().all(|a| a.is_finite() && *a >= 0.0)) {
            return Err(SimError::config(
                "target.amplitude",
                "must be finite and >= 0",
            ));
        }
        if !(bandwidth.is_finite() && bandwidth > 0.0) {
            return Err(SimError::config(
                "target.bandwidth",
                "must be finite and > 0 (Hz)",
            ));
        }
        if !(max_speed.is_finite() && max_speed > 0.0) {
            return Err(SimError::config(
                "target.max_speed",
                "must be finite and > 0 (m/s)",
            ));
        }
        let mut rng = crate::rng::Rng::new(seed);
        let mut components = [[(0.0, 0.0, 0.0); HANDHELD_COMPONENTS]; 3];
        for (axis, comps) in components.iter_mut().enumerate() {
            let mut raw = [(0.0, 0.0, 0.0); HANDHELD_COMPONENTS];
            let mut sum_a = 0.0;
            for c in raw.iter_mut() {
                let w = 2.0 * core::f64::consts::PI * bandwidth * (0.2 + 0.8 * rng.uniform());
                let a = 0.2 + rng.uniform();
                *c = (a, w, 2.0 * core::f64::consts::PI * rng.uniform());
                sum_a += a;
            }
            let scale = amplitude[axis] / sum_a;
            let speed: f64 = raw.iter().map(|(a, w, _)| a * w * scale).sum();
            let scale = if speed > max_speed {
                scale * max_speed / speed
            } else {
                scale
            };
            for (c, r) in comps.iter_mut().zip(raw) {
                *c = (r.0 * scale, r.1, r.2);
            }
        }
        Ok(Self { centre, components })
    }

    /// Ground truth at `t` (s).
    pub fn state(&self, t: f64) -> TargetState {
        let mut p = Vector3::zeros();
        let mut v = Vector3::zeros();
        let mut a = Vector3::zeros();
        for axis in 0..3 {
            for &(amp, w, ph) in &self.components[axis] {
                // Starts at rest relative to its own offset: x(t) = A (sin(ωt + φ) − sin φ).
                let (s, c) = (w * t + ph).sin_cos();
                p[axis] += amp * (s - ph.sin());
                v[axis] += amp * w * c;
                a[axis] -= amp * w * w * s;
            }
        }
        TargetState {
            pose: Transform {
                rot: self.centre.rot,
                trans: self.centre.trans + p,
            },
            lin_vel: v,
            lin_acc: a,
            ..TargetState::at_rest(self.centre)
        }
    }
}
