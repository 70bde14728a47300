//! The vision process between the camera and the controller (`kvs-vision`): it reads the
//! newest frame on `<prefix>/frames` where the camera wrote it, finds the workpiece's AprilTag
//! ([`kvs_vision::Detector`]), and publishes the target's pose in the camera frame with its
//! capture time and variances on `<prefix>/vision` — what `kvs-controller` takes from any
//! vision pipeline.
//!
//! - Frames are never queued: a frame that arrives while one is being detected replaces the
//!   older one (counted as skipped); the measurement carries the frame's capture stamp, so the
//!   controller compensates the whole latency, the detection's included.
//! - Of the planar ambiguity's two poses, the one nearer the previous detection is taken
//!   (the process does not see the controller's estimate).
//! - The measurement's variances are the diagonal of the detection's covariance (camera axes):
//!   what `msg::VisionMeasurement` carries.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use kvs_core::Transform;
use kvs_vision::{Detector, DetectorConfig, Lens, Marker};
use serde::Serialize;

use crate::msg::{Header, VisionMeasurement};
use crate::{monotonic_ns, IpcError, Names, Ports};

/// What the vision process measures and how.
#[derive(Clone, Debug)]
pub struct VisionConfig {
    /// Service prefix.
    pub prefix: String,
    /// The camera's lens (its frames' size).
    pub lens: Lens,
    /// The tag on the workpiece.
    pub marker: Marker,
    /// The marker frame in the target's grasp frame (the measurement is the grasp frame's pose).
    pub marker_in_target: Transform,
    /// Detector settings.
    pub detector: DetectorConfig,
    /// Source id of the measurements.
    pub source: u32,
}

/// What the vision process did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct VisionSummary {
    /// Frames read.
    pub frames: u64,
    /// Frames released unread (a newer one was waiting).
    pub skipped: u64,
    /// Frames with the marker found (measurements published).
    pub detected: u64,
    /// Detections flagged ambiguous.
    pub ambiguous: u64,
    /// Detection time per frame (ms): median, 90th percentile, largest.
    pub detect_ms: [f64; 3],
    /// Capture to publication (ms): median, 90th percentile, largest.
    pub capture_to_publish_ms: [f64; 3],
}

fn percentiles(mut v: Vec<f64>) -> [f64; 3] {
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    v.sort_by(f64::total_cmp);
    let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    [at(0.5), at(0.9), at(1.0)]
}

/// Runs until `stop` is set: frames in, measurements out.
pub fn run(cfg: &VisionConfig, stop: &AtomicBool) -> Result<VisionSummary, IpcError> {
    let node = crate::node(&format!("kvs-vision-{}", std::process::id()))?;
    let ports = Ports::new(&node, Names::new(&cfg.prefix)?);
    let mut rx = ports.frame_receiver()?;
    let mut tx = ports.sender::<VisionMeasurement>("vision", cfg.source)?;
    let mut det = Detector::new(cfg.lens, cfg.marker, cfg.detector)
        .map_err(|e| IpcError::Config(e.to_string()))?;
    let target_in_marker = cfg.marker_in_target.inverse();
    let mut last: Option<Transform> = None;
    let mut sum = VisionSummary::default();
    let (mut t_detect, mut t_latency) = (Vec::new(), Vec::new());
    while !stop.load(Ordering::Relaxed) {
        rx.wait(Duration::from_millis(50))?;
        let got =
            rx.latest(|h, px| (*h, det.detect_pixels(h.width, h.height, px, last.as_ref())))?;
        let Some((h, res)) = got else { continue };
        sum.frames += 1;
        // A frame of another size than the lens's: reported once per frame, not fatal.
        let found = match res {
            Ok(f) => f,
            Err(e) => {
                eprintln!("kvs-vision: frame {}: {e}", h.header.seq);
                continue;
            }
        };
        t_detect.push(found.processing_time * 1e3);
        let Some(d) = found.markers.first() else {
            continue;
        };
        last = Some(d.pose);
        sum.detected += 1;
        sum.ambiguous += d.ambiguous as u64;
        let target = d.pose.compose(&target_in_marker);
        let mut rotation = [0.0; 9];
        for k in 0..9 {
            rotation[k] = target.rot[(k / 3, k % 3)];
        }
        let c = &d.position_cov;
        let r = &d.rotation_cov;
        tx.send(VisionMeasurement {
            header: Header {
                stamp_ns: h.header.stamp_ns,
                ..Header::default()
            },
            position: target.trans.into(),
            rotation,
            has_rotation: 1,
            reserved: 0,
            quality: (d.decision_margin as f64 / 100.0).clamp(0.0, 1.0),
            variance: [
                c[(0, 0)],
                c[(1, 1)],
                c[(2, 2)],
                r[(0, 0)],
                r[(1, 1)],
                r[(2, 2)],
            ],
        })?;
        t_latency.push(monotonic_ns().saturating_sub(h.header.stamp_ns) as f64 * 1e-6);
    }
    sum.skipped = rx.skipped;
    sum.detect_ms = percentiles(t_detect);
    sum.capture_to_publish_ms = percentiles(t_latency);
    Ok(sum)
}
