//! The camera with a detector in the loop: each capture is a rendered frame of the AprilTag on
//! the workpiece ([`kvs_vision::Renderer`]), read by the AprilTag detector
//! ([`kvs_vision::Detector`]); the detection's pose and covariance are the measurement, and a
//! frame without a detection is lost. [`crate::CameraConfig::imaging`] turns it on.
//!
//! - The frame's motion blur comes from the marker's motion relative to the camera since the
//!   previous capture; its noise is drawn from the camera's seed and the capture's number.
//! - Of the planar ambiguity's two poses, the one nearer the controller's own estimate (moved
//!   into the camera frame at the capture) is taken: the episode hands the estimate to the
//!   sensor every tick ([`crate::CameraSensor::set_prediction`]); without one (before the
//!   estimator starts), the previous detection, then the lower reprojection error.

use std::time::Instant;

use kvs_core::nalgebra::{Matrix3, Vector3};
use kvs_core::so3::{rotation_log, skew};
use kvs_core::Transform;
pub use kvs_vision::{
    Detection, Detector, DetectorConfig, Family, Frame, Imaging, Lens, Marker, Renderer,
};

use crate::SimError;

/// What the rendered camera sees and how it reads it.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderedCamera {
    /// The lens (the camera frame is its optical frame: z forward, x right, y down).
    pub lens: Lens,
    /// The tag on the workpiece.
    pub marker: Marker,
    /// The marker frame in the target's grasp frame.
    pub marker_in_target: Transform,
    /// Exposure and sensor.
    pub imaging: Imaging,
    /// The detector's settings.
    pub detector: DetectorConfig,
    /// Detect in this process (the measurement is the detection). `false`: render only — the
    /// frame is handed to the controller adapter at its capture (`ControlInput::frame`) for a
    /// vision process elsewhere (`kvs-robot-sim --vision rendered`), and no measurement is
    /// produced here.
    pub detect_in_process: bool,
    /// Of the planar ambiguity's two poses, take the one nearer the controller's estimate (the
    /// previous detection before there is one). `false`: the lower reprojection error — what
    /// the image alone says (for showing what the estimate is spared).
    pub choose_by_estimate: bool,
    /// Keep every frame with its detection for the run's log (`RunLog::frames`: the MCAP's
    /// camera image and annotations); off in sweeps (a 640×480 frame is 300 kB).
    pub log_frames: bool,
}

/// A frame kept for the log, with what the detector found in it.
#[derive(Clone, Debug, PartialEq)]
pub struct LoggedFrame {
    /// Capture time (s).
    pub capture_time: f64,
    /// The frame.
    pub frame: Frame,
    /// The detected corners (px, [`Marker::corners`]' order), if the marker was found here.
    pub corners: Option<[[f64; 2]; 4]>,
    /// The detection was ambiguous.
    pub ambiguous: bool,
}

impl Default for RenderedCamera {
    /// 640×480 whose height spans 90° (the sensor's 35° half-angle cone fits inside with 10° to
    /// spare, so a marker the cone calls in view is whole in the frame), an 8 cm tag36h11 at the
    /// grasp frame's origin with its face towards the approaching camera (the grasp frame's −z:
    /// a half turn about x), 4 ms of exposure, 2 grey levels of noise.
    fn default() -> Self {
        Self {
            lens: Lens::from_vertical_fov(640, 480, core::f64::consts::FRAC_PI_2)
                .expect("valid default lens"),
            marker: Marker::default(),
            marker_in_target: Transform {
                rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0),
                trans: Vector3::zeros(),
            },
            imaging: Imaging::default(),
            detector: DetectorConfig::default(),
            detect_in_process: true,
            choose_by_estimate: true,
            log_frames: false,
        }
    }
}

/// Counters and timings of the rendered camera over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VisionStats {
    /// Frames rendered.
    pub frames: u64,
    /// Frames with the marker detected.
    pub detected: u64,
    /// Detections the image alone could not disambiguate.
    pub ambiguous: u64,
    /// Detections whose pose differed from the lower-error one (the prediction chose).
    pub resolved_by_prediction: u64,
    /// Total and largest rendering time (s).
    pub render_total: f64,
    /// Largest rendering time (s).
    pub render_max: f64,
    /// Total detection time (s).
    pub detect_total: f64,
    /// Largest detection time (s).
    pub detect_max: f64,
}

impl VisionStats {
    /// The counters and the mean and largest times (ms) as JSON.
    #[cfg(feature = "mcap")]
    pub fn to_json(&self) -> serde_json::Value {
        let n = self.frames.max(1) as f64;
        serde_json::json!({
            "frames": self.frames,
            "detected": self.detected,
            "ambiguous": self.ambiguous,
            "resolved_by_prediction": self.resolved_by_prediction,
            "render_mean_ms": self.render_total / n * 1e3,
            "render_max_ms": self.render_max * 1e3,
            "detect_mean_ms": self.detect_total / n * 1e3,
            "detect_max_ms": self.detect_max * 1e3,
        })
    }
}

/// The running chain: renderer, detector, the last frame and what it gave.
#[derive(Clone, Debug)]
pub(crate) struct Chain {
    cfg: RenderedCamera,
    renderer: Renderer,
    detector: Detector,
    frame: Frame,
    /// The previous capture: time and the marker's pose in the camera frame.
    last: Option<(f64, Transform)>,
    /// The previous detection's marker pose (camera frame).
    last_detection: Option<Transform>,
    /// The latest detection (for logs).
    pub detection: Option<Detection>,
    pub stats: VisionStats,
    /// The frames kept for the log ([`RenderedCamera::log_frames`]).
    pub logged: Vec<LoggedFrame>,
}

fn vision_err(e: kvs_vision::VisionError) -> SimError {
    SimError::Vision(e.to_string())
}

impl Chain {
    pub fn new(cfg: &RenderedCamera) -> Result<Self, SimError> {
        if !cfg.marker_in_target.is_finite() {
            return Err(SimError::config(
                "camera.imaging.marker_in_target",
                "must be finite",
            ));
        }
        Ok(Self {
            renderer: Renderer::new(cfg.lens, cfg.marker, cfg.imaging).map_err(vision_err)?,
            detector: Detector::new(cfg.lens, cfg.marker, cfg.detector).map_err(vision_err)?,
            frame: Frame::new(cfg.lens.pinhole.width, cfg.lens.pinhole.height),
            cfg: cfg.clone(),
            last: None,
            last_detection: None,
            detection: None,
            stats: VisionStats::default(),
            logged: Vec::new(),
        })
    }

    /// The last frame rendered.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    fn keep(&mut self, t: f64, corners: Option<[[f64; 2]; 4]>, ambiguous: bool) {
        if self.cfg.log_frames {
            self.logged.push(LoggedFrame {
                capture_time: t,
                frame: self.frame.clone(),
                corners,
                ambiguous,
            });
        }
    }

    /// Whether the detector runs here (else frames only).
    pub fn detects(&self) -> bool {
        self.cfg.detect_in_process
    }

    /// Renders the capture at `t` of the target at `target_in_camera`, detects, and returns
    /// the target's measured pose in the camera frame with its position covariance (`None`: no
    /// detection). `prediction`: the controller's estimate of the target in the camera frame.
    pub fn measure(
        &mut self,
        t: f64,
        seed: u64,
        target_in_camera: &Transform,
        prediction: Option<&Transform>,
    ) -> Result<Option<(Transform, Matrix3<f64>)>, SimError> {
        let m_in_t = self.cfg.marker_in_target;
        let marker = target_in_camera.compose(&m_in_t);
        let mut twist = [0.0; 6];
        if let Some((t0, m0)) = self.last {
            let dt = t - t0;
            if dt > 0.0 {
                let v = (marker.trans - m0.trans) / dt;
                let w = rotation_log(&(marker.rot * m0.rot.transpose())) / dt;
                twist = [v.x, v.y, v.z, w.x, w.y, w.z];
            }
        }
        self.last = Some((t, marker));
        let t0 = Instant::now();
        self.renderer
            .render(&marker, &twist, seed, &mut self.frame)
            .map_err(vision_err)?;
        let dt_render = t0.elapsed().as_secs_f64();
        if !self.cfg.detect_in_process {
            let s = &mut self.stats;
            s.frames += 1;
            s.render_total += dt_render;
            s.render_max = s.render_max.max(dt_render);
            self.keep(t, None, false);
            return Ok(None);
        }
        let predicted = if self.cfg.choose_by_estimate {
            prediction
                .map(|p| p.compose(&m_in_t))
                .or(self.last_detection)
        } else {
            None
        };
        let got = self
            .detector
            .detect(&self.frame, predicted.as_ref())
            .map_err(vision_err)?;
        let s = &mut self.stats;
        s.frames += 1;
        s.render_total += dt_render;
        s.render_max = s.render_max.max(dt_render);
        s.detect_total += got.processing_time;
        s.detect_max = s.detect_max.max(got.processing_time);
        let Some(d) = got.markers.into_iter().next() else {
            self.detection = None;
            self.keep(t, None, false);
            return Ok(None);
        };
        s.detected += 1;
        s.ambiguous += d.ambiguous as u64;
        if d.alternative.is_some() && d.reprojection_error > d.reprojection_error_alt {
            s.resolved_by_prediction += 1;
        }
        self.last_detection = Some(d.pose);
        self.keep(t, Some(d.corners), d.ambiguous);
        // The target's frame from the marker's; its origin's covariance adds the rotation's
        // lever arm when the marker is not at the origin (cross terms left out).
        let target = d.pose.compose(&m_in_t.inverse());
        let arm = d.pose.rot * m_in_t.inverse().trans;
        let cov = d.position_cov + skew(&arm) * d.rotation_cov * skew(&arm).transpose();
        self.detection = Some(d);
        Ok(Some((target, cov)))
    }
}
