//! The eye-in-hand wrapper: a joint-state history, so a camera-frame measurement is moved to
//! the base frame with the camera pose at its capture time.

use nalgebra::{Matrix3, SVector, Vector3};

use super::config::{check, VsdcConfig};
use super::estimate::{valid_covariance, BaseObservation, Estimate, Event, Rejection};
use super::estimator::TargetEstimator;
use crate::kinematics::{forward_kinematics, frame_pose};
use crate::model::{FrameId, Model};
use crate::spatial::Transform;
use crate::Data;
use crate::FieldError;

/// Where the camera is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CameraMount {
    /// On the robot: `mount` is the camera pose in `frame` (e.g. the tool or flange frame).
    EyeInHand {
        /// The robot frame the camera is fixed to.
        frame: FrameId,
        /// Camera pose in that frame.
        mount: Transform,
    },
    /// Fixed in the cell: the camera pose in the base frame.
    Fixed(Transform),
}

/// A measurement as a camera delivers it: the target pose in the camera frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraObservation {
    /// The camera (source) it came from; sequence numbers are per source (0 for a single
    /// camera).
    pub source: u32,
    /// Sequence number of the capture.
    pub seq: u64,
    /// Capture time (s), on the controller's clock.
    pub capture_time: f64,
    /// Target position in the camera frame (m).
    pub position: Vector3<f64>,
    /// Target orientation in the camera frame `R_ct`, if measured.
    pub rotation: Option<Matrix3<f64>>,
    /// This measurement's position covariance in the camera frame (m²), as a detector states it
    /// (a marker's depth is far less certain than its image position); `None`: the
    /// configuration's `meas_pos_std` per camera axis. Must be symmetric positive definite.
    pub position_cov: Option<Matrix3<f64>>,
}

/// The eye-in-hand VSDC: a [`TargetEstimator`] plus a ring buffer of the last `H` joint states,
/// so each camera-frame measurement is moved to the base frame with the camera pose at its
/// capture time (joint states linearly interpolated between ticks). With the default `H = 256`
/// and a 1 kHz loop the history covers 255 ms of latency.
#[derive(Clone, Copy, Debug)]
pub struct Vsdc<const N: usize, const H: usize = 256> {
    est: TargetEstimator,
    mount: CameraMount,
    times: [f64; H],
    qs: [SVector<f64, N>; H],
    head: usize,
    len: usize,
}

impl<const N: usize, const H: usize> Vsdc<N, H> {
    /// Builds the estimator. `H` must be at least 2.
    pub fn new(cfg: VsdcConfig, mount: CameraMount) -> Result<Self, FieldError> {
        check(H >= 2, "H", "history capacity must be >= 2")?;
        check(
            match &mount {
                CameraMount::EyeInHand { mount, .. } => mount.is_finite(),
                CameraMount::Fixed(t) => t.is_finite(),
            },
            "mount",
            "must be finite",
        )?;
        Ok(Self {
            est: TargetEstimator::new(cfg)?,
            mount,
            times: [f64::NEG_INFINITY; H],
            qs: [SVector::zeros(); H],
            head: 0,
            len: 0,
        })
    }

    /// The inner estimator.
    pub fn estimator(&self) -> &TargetEstimator {
        &self.est
    }

    /// Forgets measurements and the joint history.
    pub fn reset(&mut self) {
        self.est.reset();
        self.len = 0;
    }

    /// One control tick at time `t` with measured joint positions `q` (the model's coordinates)
    /// and, when one arrived, a measurement. Returns the estimate at `t`.
    pub fn step(
        &mut self,
        model: &Model<N>,
        data: &mut Data<N>,
        t: f64,
        q: &SVector<f64, N>,
        obs: Option<&CameraObservation>,
    ) -> Estimate {
        self.record(t, q);
        self.est.predict(t);
        if let Some(o) = obs {
            self.fuse(model, data, o);
        }
        self.est.estimate()
    }

    /// Advances the estimate to `t` without a joint sample (a tick whose joint data was bad):
    /// the history is not extended and no measurement is fused. Returns the estimate at `t`.
    pub fn predict(&mut self, t: f64) -> Estimate {
        self.est.predict(t);
        self.est.estimate()
    }

    /// Fuses one more measurement at the current time, after this tick's [`Self::step`] (e.g.
    /// one kept from a tick whose joint data was bad). Returns the estimate.
    pub fn observe(
        &mut self,
        model: &Model<N>,
        data: &mut Data<N>,
        obs: &CameraObservation,
    ) -> Estimate {
        self.fuse(model, data, obs);
        self.est.estimate()
    }

    fn fuse(&mut self, model: &Model<N>, data: &mut Data<N>, obs: &CameraObservation) {
        match self.to_base(model, data, obs) {
            Ok(b) => {
                self.est.update(&b);
            }
            Err(r) => {
                self.est.event = Event::Rejected(r);
                self.est.counters.reject(r);
            }
        }
    }

    /// Pushes a joint state into the history (non-finite or non-increasing times are skipped).
    pub fn record(&mut self, t: f64, q: &SVector<f64, N>) {
        if !t.is_finite() || !q.iter().all(|v| v.is_finite()) {
            return;
        }
        if self.len > 0 && t <= self.times[(self.head + H - 1) % H] {
            return;
        }
        self.times[self.head] = t;
        self.qs[self.head] = *q;
        self.head = (self.head + 1) % H;
        self.len = (self.len + 1).min(H);
    }

    /// Joint state at time `t`, interpolated from the history.
    pub fn joints_at(&self, t: f64) -> Option<SVector<f64, N>> {
        if self.len == 0 || !t.is_finite() {
            return None;
        }
        let idx = |k: usize| (self.head + H - self.len + k) % H; // k = 0 oldest
        let (first, last) = (idx(0), idx(self.len - 1));
        if t < self.times[first] || t > self.times[last] + 1e-9 {
            return None;
        }
        if t >= self.times[last] {
            return Some(self.qs[last]);
        }
        // Binary search for the last sample with time ≤ t.
        let (mut lo, mut hi) = (0usize, self.len - 1);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.times[idx(mid)] <= t {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let (a, b) = (idx(lo), idx(hi));
        let s = (t - self.times[a]) / (self.times[b] - self.times[a]);
        Some(self.qs[a] + (self.qs[b] - self.qs[a]) * s)
    }

    /// Camera pose in the base frame at time `t` (from the joint history for an eye-in-hand
    /// camera).
    pub fn camera_pose_at(
        &self,
        model: &Model<N>,
        data: &mut Data<N>,
        t: f64,
    ) -> Option<Transform> {
        match &self.mount {
            CameraMount::Fixed(p) => Some(*p),
            CameraMount::EyeInHand { frame, mount } => {
                let q = self.joints_at(t)?;
                forward_kinematics(model, data, &q);
                Some(frame_pose(model, data, *frame).compose(mount))
            }
        }
    }

    /// Moves a camera-frame measurement to the base frame at its capture time.
    pub fn to_base(
        &self,
        model: &Model<N>,
        data: &mut Data<N>,
        obs: &CameraObservation,
    ) -> Result<BaseObservation, Rejection> {
        let finite = obs.capture_time.is_finite()
            && obs.position.iter().all(|v| v.is_finite())
            && obs.rotation.is_none_or(|r| r.iter().all(|v| v.is_finite()))
            && obs.position_cov.is_none_or(|c| valid_covariance(&c));
        if !finite {
            return Err(Rejection::NonFinite);
        }
        if obs.capture_time > self.est.now.t + self.est.cfg.future_tolerance {
            return Err(Rejection::Future);
        }
        if obs.position.norm() > self.est.cfg.max_range {
            return Err(Rejection::OutOfRange);
        }
        let rotation = match &obs.rotation {
            Some(r) => Some(
                crate::so3::orthonormalize(r, self.est.cfg.rotation_tolerance)
                    .ok_or(Rejection::BadRotation)?,
            ),
            None => None,
        };
        let t_bc = self
            .camera_pose_at(model, data, obs.capture_time)
            .ok_or(Rejection::TooOld)?;
        let cfg = &self.est.cfg;
        let s = &cfg.meas_pos_std;
        let cov_c = obs.position_cov.unwrap_or_else(|| {
            Matrix3::from_diagonal(&Vector3::new(s[0] * s[0], s[1] * s[1], s[2] * s[2]))
        });
        // The whole covariance turns with the camera: a tilted camera's depth noise lands on
        // several base axes, correlated. A detector's own covariance knows the image only: the
        // camera pose's error is added to it.
        let mut cov_b = t_bc.rot * cov_c * t_bc.rot.transpose();
        if obs.position_cov.is_some() {
            cov_b += Matrix3::identity() * (cfg.camera_pose_std * cfg.camera_pose_std);
        }
        Ok(BaseObservation {
            source: obs.source,
            seq: obs.seq,
            capture_time: obs.capture_time,
            position: t_bc.transform_point(&obs.position),
            position_cov: (cov_b + cov_b.transpose()) * 0.5,
            rotation: rotation.map(|r| t_bc.rot * r),
        })
    }
}
