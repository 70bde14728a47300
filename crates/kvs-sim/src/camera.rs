//! The eye-in-hand vision sensor: a stereo camera on the flange that measures the target pose in
//! the camera frame at a fixed rate and delivers each measurement late, with noise, dropouts and a
//! field of view; optionally image-point features through a pinhole model, or a PSD-like point
//! sensor for the planar arm.
//!
//! Capture happens on the control-tick grid (the first tick at or after each capture instant);
//! delivery at the first tick at or after `capture_time + latency (+ jitter)`. Each measurement
//! carries its capture time, so a compensator knows the true latency.

use std::collections::VecDeque;

use kvs_core::camera::Pinhole;
use kvs_core::nalgebra::{Rotation3, Vector3};
use kvs_core::Transform;

use crate::rng::Rng;
use crate::target::TargetState;
use crate::SimError;

/// Most image-point markers one measurement carries.
pub const MAX_MARKERS: usize = 8;

/// What a measurement contains besides the pose.
#[derive(Clone, Debug, PartialEq)]
pub enum Features {
    /// Only the pose (a stereo rig's triangulated target frame).
    Pose,
    /// Pixels of markers fixed in the target's grasp frame (up to [`MAX_MARKERS`]).
    ImagePoints {
        /// Intrinsics (of the left camera; the camera frame is its optical frame).
        intrinsics: Pinhole,
        /// Marker positions in the grasp frame (m).
        markers: Vec<Vector3<f64>>,
        /// Pixel noise, standard deviation (px).
        pixel_noise: f64,
    },
    /// A position-sensitive detector: the target's x, y in the sensor frame, visible while
    /// `|x|, |y| ≤ half_width` (m) (the 2-DOF planar case).
    PointSensor {
        /// Half side of the square sensitive area, projected to the target plane (m).
        half_width: f64,
    },
}

/// Camera configuration. Defaults are the paper's: 30 Hz, 33 ms.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraConfig {
    /// Camera frame in the tool (flange) frame.
    pub mount: Transform,
    /// Sampling period (s), > 0.
    pub period: f64,
    /// Time of the first capture (s).
    pub phase: f64,
    /// Latency from capture to delivery (s), ≥ 0.
    pub latency: f64,
    /// Standard deviation of a Gaussian jitter added to the latency (s), ≥ 0 (clipped at 0).
    pub latency_jitter: f64,
    /// Position noise per camera axis, standard deviation (m).
    pub position_noise: f64,
    /// Orientation noise per axis (rotation vector), standard deviation (rad).
    pub orientation_noise: f64,
    /// Probability that a due capture is lost, in [0, 1].
    pub dropout: f64,
    /// A window `[from, to)` (s) in which every due capture is lost (counted as dropped): a
    /// camera blackout.
    pub blackout: Option<(f64, f64)>,
    /// Half angle of the field-of-view cone about the camera z axis (rad), in (0, π].
    pub fov_half_angle: f64,
    /// Working range, min and max distance to the target (m).
    pub range: (f64, f64),
    /// Extra content of each measurement.
    pub features: Features,
    /// Rendered frames read by a detector instead of the pose with Gaussian noise
    /// ([`crate::rendered`]): the detection's pose and covariance are the measurement (the
    /// position and orientation noise above are then not added), a frame without one is lost.
    pub imaging: Option<crate::rendered::RenderedCamera>,
    /// Noise seed.
    pub seed: u64,
}

impl Default for CameraConfig {
    /// 30 Hz, 33 ms latency, 1 mm and 0.2° noise, no dropouts, a 35° half-angle cone from 0.05 m
    /// to 3 m; the camera looks along the tool z axis from the flange centre.
    fn default() -> Self {
        Self {
            mount: Transform::IDENTITY,
            period: 1.0 / 30.0,
            phase: 0.0,
            latency: 0.033,
            latency_jitter: 0.0,
            position_noise: 1e-3,
            orientation_noise: 0.2f64.to_radians(),
            dropout: 0.0,
            blackout: None,
            fov_half_angle: 35f64.to_radians(),
            range: (0.05, 3.0),
            features: Features::Pose,
            imaging: None,
            seed: 2,
        }
    }
}

impl CameraConfig {
    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: &'static str, reason: &'static str| Err(SimError::config(field, reason));
        if !self.mount.is_finite() {
            return bad("camera.mount", "must be finite");
        }
        if !(self.period.is_finite() && self.period > 0.0) {
            return bad("camera.period", "must be finite and > 0");
        }
        if !self.phase.is_finite() {
            return bad("camera.phase", "must be finite");
        }
        for (v, f) in [
            (self.latency, "camera.latency"),
            (self.latency_jitter, "camera.latency_jitter"),
            (self.position_noise, "camera.position_noise"),
            (self.orientation_noise, "camera.orientation_noise"),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, "must be finite and >= 0");
            }
        }
        if !(0.0..=1.0).contains(&self.dropout) {
            return bad("camera.dropout", "must be in [0, 1]");
        }
        if let Some((a, b)) = self.blackout {
            if !(a.is_finite() && b.is_finite() && b >= a) {
                return bad("camera.blackout", "needs finite from <= to");
            }
        }
        if !(self.fov_half_angle > 0.0 && self.fov_half_angle <= core::f64::consts::PI) {
            return bad("camera.fov_half_angle", "must be in (0, pi]");
        }
        let (lo, hi) = self.range;
        if !(lo.is_finite() && lo >= 0.0 && hi > lo) {
            return bad("camera.range", "needs 0 <= min < max");
        }
        match &self.features {
            Features::Pose => {}
            Features::ImagePoints {
                intrinsics,
                markers,
                pixel_noise,
            } => {
                if intrinsics.validate().is_err() {
                    return bad("camera.features.intrinsics", "invalid pinhole intrinsics");
                }
                if markers.is_empty() || markers.len() > MAX_MARKERS {
                    return bad("camera.features.markers", "needs 1..=8 markers");
                }
                if markers.iter().any(|m| m.iter().any(|x| !x.is_finite())) {
                    return bad("camera.features.markers", "must be finite");
                }
                if !(pixel_noise.is_finite() && *pixel_noise >= 0.0) {
                    return bad("camera.features.pixel_noise", "must be finite and >= 0");
                }
            }
            Features::PointSensor { half_width } => {
                if !(half_width.is_finite() && *half_width > 0.0) {
                    return bad("camera.features.half_width", "must be finite and > 0");
                }
            }
        }
        Ok(())
    }
}

/// One vision measurement as delivered to the controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VisionMeasurement {
    /// Sequence number of the capture (counts dropped captures too, so gaps show).
    pub seq: u64,
    /// When the image was taken (s, simulation clock).
    pub capture_time: f64,
    /// When the measurement reached the controller (s).
    pub arrival_time: f64,
    /// Target grasp frame in the camera frame, with noise.
    pub pose: Transform,
    /// Pixels of the markers ([`Features::ImagePoints`]); `visible[k]` says whether marker k
    /// projected into the image.
    pub pixels: [[f64; 2]; MAX_MARKERS],
    /// Marker visibility.
    pub visible: [bool; MAX_MARKERS],
    /// Number of markers configured.
    pub n_markers: usize,
    /// PSD reading `(x, y)` in the sensor frame (m) ([`Features::PointSensor`]).
    pub point: [f64; 2],
    /// The measurement's own position covariance, camera frame (m²), when its source states one
    /// (a detector in the loop); `None`: the estimator's configured noise.
    pub position_cov: Option<kvs_core::nalgebra::Matrix3<f64>>,
}

/// What happened at a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CaptureOutcome {
    /// No capture due.
    NotDue,
    /// Captured; the measurement is in flight.
    Captured,
    /// Due, but lost (dropout).
    Dropped,
    /// Due, but the target was outside the field of view or range: nothing produced.
    OutOfView,
    /// Rendered, but the detector did not find the marker in the frame.
    Undetected,
}

/// Counters over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CameraStats {
    /// Captures due.
    pub due: u64,
    /// Measurements produced.
    pub captured: u64,
    /// Lost to dropouts.
    pub dropped: u64,
    /// Not produced because the target was out of view.
    pub out_of_view: u64,
    /// Rendered, but the detector did not find the marker ([`CameraConfig::imaging`]).
    pub undetected: u64,
    /// Delivered to the controller.
    pub delivered: u64,
}

/// The running sensor.
#[derive(Clone, Debug)]
pub struct CameraSensor {
    cfg: CameraConfig,
    rng: Rng,
    next_capture: f64,
    seq: u64,
    in_flight: VecDeque<VisionMeasurement>,
    stats: CameraStats,
    /// The rendered camera's chain (boxed: a frame buffer and a detector).
    chain: Option<Box<crate::rendered::Chain>>,
    /// The controller's estimate of the target (base frame), for the detector's choice.
    prediction: Option<Transform>,
    /// A frame rendered for a detector elsewhere at this capture time, not yet taken.
    frame_at: Option<f64>,
}

impl CameraSensor {
    /// A sensor whose first capture is at `cfg.phase`.
    pub fn new(cfg: CameraConfig) -> Result<Self, SimError> {
        cfg.validate()?;
        let chain = match &cfg.imaging {
            Some(r) => Some(Box::new(crate::rendered::Chain::new(r)?)),
            None => None,
        };
        Ok(Self {
            chain,
            prediction: None,
            frame_at: None,
            rng: Rng::new(cfg.seed),
            next_capture: cfg.phase,
            seq: 0,
            in_flight: VecDeque::with_capacity(8),
            stats: CameraStats::default(),
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CameraConfig {
        &self.cfg
    }

    /// Counters so far.
    pub fn stats(&self) -> &CameraStats {
        &self.stats
    }

    /// The controller's current estimate of the target's grasp frame (base frame): the
    /// rendered camera's detector takes, of the planar ambiguity's two poses, the one nearer
    /// it. Ignored without [`CameraConfig::imaging`].
    pub fn set_prediction(&mut self, estimate: Option<Transform>) {
        self.prediction = estimate.filter(|e| e.is_finite());
    }

    /// The rendered camera's last frame, its latest detection (`None` if that frame had none)
    /// and its counters; `None` without [`CameraConfig::imaging`].
    pub fn rendered(
        &self,
    ) -> Option<(
        &crate::rendered::Frame,
        Option<&crate::rendered::Detection>,
        &crate::rendered::VisionStats,
    )> {
        self.chain
            .as_ref()
            .map(|c| (c.frame(), c.detection.as_ref(), &c.stats))
    }

    /// The capture time of a frame rendered for a detector elsewhere
    /// ([`crate::rendered::RenderedCamera::detect_in_process`] off) since the last call, if
    /// any; the frame is [`Self::rendered`]'s.
    pub fn take_frame(&mut self) -> Option<f64> {
        self.frame_at.take()
    }

    /// The frames kept for the log so far ([`crate::rendered::RenderedCamera::log_frames`]),
    /// taken out.
    pub fn take_logged_frames(&mut self) -> Vec<crate::rendered::LoggedFrame> {
        self.chain
            .as_deref_mut()
            .map(|c| std::mem::take(&mut c.logged))
            .unwrap_or_default()
    }

    /// Whether a target at `target_in_camera` lies in the field of view and range.
    pub fn in_view(&self, target_in_camera: &Vector3<f64>) -> bool {
        let p = target_in_camera;
        let d = p.norm();
        if !(d >= self.cfg.range.0 && d <= self.cfg.range.1) {
            return false;
        }
        match &self.cfg.features {
            Features::PointSensor { half_width } => {
                p.x.abs() <= *half_width && p.y.abs() <= *half_width
            }
            _ => d > 0.0 && (p.z / d).clamp(-1.0, 1.0).acos() <= self.cfg.fov_half_angle,
        }
    }

    /// Call once per tick at time `t` with the true tool pose and target state. Captures when due
    /// (and the target is in view) and returns what happened.
    pub fn capture(
        &mut self,
        t: f64,
        tool_pose: &Transform,
        target: &TargetState,
    ) -> CaptureOutcome {
        // Half a microsecond of slack so a capture on the tick grid is not missed to rounding.
        if t + 5e-7 < self.next_capture {
            return CaptureOutcome::NotDue;
        }
        while self.next_capture <= t + 5e-7 {
            self.next_capture += self.cfg.period;
        }
        self.seq += 1;
        self.stats.due += 1;
        let cam = tool_pose.compose(&self.cfg.mount);
        let rel = cam.inverse().compose(&target.pose);
        if !self.in_view(&rel.trans) {
            self.stats.out_of_view += 1;
            return CaptureOutcome::OutOfView;
        }
        let blacked_out = self.cfg.blackout.is_some_and(|(a, b)| t >= a && t < b);
        if blacked_out || (self.cfg.dropout > 0.0 && self.rng.uniform() < self.cfg.dropout) {
            self.stats.dropped += 1;
            return CaptureOutcome::Dropped;
        }
        if let Some(chain) = self.chain.as_deref_mut() {
            let pred = self.prediction.map(|p| cam.inverse().compose(&p));
            let seed = self.cfg.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ self.seq;
            if !chain.detects() {
                // Frames only: the frame is the capture; a detector elsewhere measures it.
                return match chain.measure(t, seed, &rel, None) {
                    Ok(_) => {
                        self.frame_at = Some(t);
                        self.stats.captured += 1;
                        CaptureOutcome::Captured
                    }
                    Err(_) => {
                        self.stats.dropped += 1;
                        CaptureOutcome::Dropped
                    }
                };
            }
            // A renderer or detector error on a finite pose is a bug; it loses the frame.
            match chain.measure(t, seed, &rel, pred.as_ref()).ok().flatten() {
                Some((pose, cov)) => {
                    let m = self.measurement(t, pose, Some(cov));
                    self.enqueue(m);
                    return CaptureOutcome::Captured;
                }
                None => {
                    self.stats.undetected += 1;
                    return CaptureOutcome::Undetected;
                }
            }
        }
        let c = &self.cfg;
        let dp = Vector3::new(
            self.rng.gauss(c.position_noise),
            self.rng.gauss(c.position_noise),
            self.rng.gauss(c.position_noise),
        );
        let dr = Vector3::new(
            self.rng.gauss(c.orientation_noise),
            self.rng.gauss(c.orientation_noise),
            self.rng.gauss(c.orientation_noise),
        );
        let pose = Transform {
            rot: rel.rot * Rotation3::new(dr).into_inner(),
            trans: rel.trans + dp,
        };
        let mut m = self.measurement(t, pose, None);
        let c = &self.cfg;
        match &c.features {
            Features::Pose => {}
            Features::ImagePoints {
                intrinsics,
                markers,
                pixel_noise,
            } => {
                m.n_markers = markers.len();
                for (k, mk) in markers.iter().enumerate() {
                    // Pixels from the true geometry plus pixel noise (not from the noisy pose).
                    if let Some(uv) = intrinsics.project(&rel.transform_point(mk)) {
                        m.pixels[k] = [
                            uv[0] + self.rng.gauss(*pixel_noise),
                            uv[1] + self.rng.gauss(*pixel_noise),
                        ];
                        m.visible[k] = true;
                    }
                }
            }
            Features::PointSensor { .. } => {
                m.point = [rel.trans.x + dp.x, rel.trans.y + dp.y];
            }
        }
        self.enqueue(m);
        CaptureOutcome::Captured
    }

    /// The capture at `t` of `pose` (camera frame) with no extra content, due one latency later.
    fn measurement(
        &self,
        t: f64,
        pose: Transform,
        position_cov: Option<kvs_core::nalgebra::Matrix3<f64>>,
    ) -> VisionMeasurement {
        VisionMeasurement {
            seq: self.seq,
            capture_time: t,
            arrival_time: t + self.cfg.latency,
            pose,
            pixels: [[0.0; 2]; MAX_MARKERS],
            visible: [false; MAX_MARKERS],
            n_markers: 0,
            point: [0.0; 2],
            position_cov,
        }
    }

    /// Queues a measurement in arrival order, its latency jittered (which may reorder
    /// captures).
    fn enqueue(&mut self, mut m: VisionMeasurement) {
        let c = &self.cfg;
        if c.latency_jitter > 0.0 {
            m.arrival_time =
                m.capture_time + (c.latency + self.rng.gauss(c.latency_jitter)).max(0.0);
        }
        let pos = self
            .in_flight
            .iter()
            .position(|x| x.arrival_time > m.arrival_time)
            .unwrap_or(self.in_flight.len());
        self.in_flight.insert(pos, m);
        self.stats.captured += 1;
    }

    /// The next measurement that has arrived by `t`, if any (one per call, in arrival order).
    pub fn deliver(&mut self, t: f64) -> Option<VisionMeasurement> {
        if self.in_flight.front()?.arrival_time <= t + 5e-7 {
            let mut m = self.in_flight.pop_front()?;
            m.arrival_time = t;
            self.stats.delivered += 1;
            Some(m)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::target::TargetState;

    fn target_at(p: Vector3<f64>) -> TargetState {
        TargetState::at_rest(Transform::from_translation(p))
    }

    #[test]
    fn rate_latency_and_capture_time() {
        let cfg = CameraConfig {
            position_noise: 0.0,
            orientation_noise: 0.0,
            ..CameraConfig::default()
        };
        let mut cam = CameraSensor::new(cfg).unwrap();
        let tgt = target_at(Vector3::new(0.0, 0.0, 1.0));
        let mut got = Vec::new();
        for k in 0..=1000 {
            let t = k as f64 * 1e-3;
            cam.capture(t, &Transform::IDENTITY, &tgt);
            if let Some(m) = cam.deliver(t) {
                got.push(m);
            }
        }
        // Captures at 0, 34, 67, 100 ms ... 1000 ms (first tick at or after k/30 s): 31 in [0, 1].
        assert_eq!(cam.stats().due, 31);
        assert!(got.len() >= 29);
        for m in &got {
            let lat = m.arrival_time - m.capture_time;
            assert!((0.033 - 1e-9..0.034 + 1e-9).contains(&lat), "latency {lat}");
            assert!((m.pose.trans - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
        }
        assert!(got.windows(2).all(|w| w[1].seq > w[0].seq));
    }

    #[test]
    fn field_of_view_range_and_dropouts() {
        let mut cam = CameraSensor::new(CameraConfig::default()).unwrap();
        // 45° off axis with a 35° cone: not produced.
        let out = cam.capture(
            0.0,
            &Transform::IDENTITY,
            &target_at(Vector3::new(1.0, 0.0, 1.0)),
        );
        assert_eq!(out, CaptureOutcome::OutOfView);
        let out = cam.capture(
            0.04,
            &Transform::IDENTITY,
            &target_at(Vector3::new(0.0, 0.0, 5.0)),
        );
        assert_eq!(out, CaptureOutcome::OutOfView);
        let out = cam.capture(
            0.07,
            &Transform::IDENTITY,
            &target_at(Vector3::new(0.1, 0.0, 1.0)),
        );
        assert_eq!(out, CaptureOutcome::Captured);
        let mut lossy = CameraSensor::new(CameraConfig {
            dropout: 0.5,
            ..CameraConfig::default()
        })
        .unwrap();
        let tgt = target_at(Vector3::new(0.0, 0.0, 1.0));
        for k in 0..3000 {
            lossy.capture(k as f64 / 30.0, &Transform::IDENTITY, &tgt);
        }
        let s = lossy.stats();
        assert_eq!(s.due, 3000);
        let frac = s.dropped as f64 / s.due as f64;
        assert!((frac - 0.5).abs() < 0.05, "dropout fraction {frac}");
        let bad = CameraConfig {
            period: 0.0,
            ..CameraConfig::default()
        };
        assert!(matches!(
            CameraSensor::new(bad),
            Err(SimError::Config {
                field: "camera.period",
                ..
            })
        ));
    }

    #[test]
    fn image_points_match_the_pinhole_projection() {
        let intr = Pinhole::vga(1.2).unwrap();
        let markers = vec![
            Vector3::new(0.05, 0.0, 0.0),
            Vector3::new(0.0, 0.05, 0.0),
            Vector3::new(3.0, 0.0, 0.0),
        ];
        let cfg = CameraConfig {
            position_noise: 0.0,
            orientation_noise: 0.0,
            features: Features::ImagePoints {
                intrinsics: intr,
                markers: markers.clone(),
                pixel_noise: 0.0,
            },
            ..CameraConfig::default()
        };
        let mut cam = CameraSensor::new(cfg).unwrap();
        let tgt = target_at(Vector3::new(0.0, 0.0, 0.8));
        cam.capture(0.0, &Transform::IDENTITY, &tgt);
        let m = cam.deliver(1.0).unwrap();
        assert_eq!(m.n_markers, 3);
        let uv = intr.project(&Vector3::new(0.05, 0.0, 0.8)).unwrap();
        assert!(m.visible[0] && m.visible[1] && !m.visible[2]);
        assert!((m.pixels[0][0] - uv[0]).abs() < 1e-9 && (m.pixels[0][1] - uv[1]).abs() < 1e-9);
    }
}
