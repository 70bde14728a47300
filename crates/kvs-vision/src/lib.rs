//! Camera frames of the workpiece's fiducial and the detector that turns them into
//! measurements for the estimator, in Rust: what `kvs-sim --vision rendered` runs in process
//! and the `kvs-vision` process of `kvs-ipc` runs between the camera and the controller.
//!
//! - [`Lens`]: a pinhole with Brown–Conrady distortion (OpenCV's coefficients).
//! - [`Marker`]: an AprilTag (family, id, size); its printed image is the AprilTag library's
//!   own (`apriltag_to_image`), so the renderer and the detector agree on the code.
//! - [`Renderer`]: a frame of the marker at a pose — exact homography, supersampled, lens
//!   distortion, motion blur, gain, noise; deterministic per seed.
//! - [`Detector`]: the marker's pose from a frame, both solutions of the planar ambiguity, the
//!   covariance from the reprojection Jacobian.
//!
//! The Python package's `kvs.vision` is the same chain on OpenCV (for a user's own camera and
//! as this crate's independent cross-check: `tests/python/test_vision.py`).
#![warn(missing_docs)]

pub mod detect;
mod family;
mod ffi;
pub mod lens;
pub mod marker;
pub mod render;

pub use detect::{Detection, Detections, Detector, DetectorConfig};
pub use lens::Lens;
pub use marker::{Family, Marker, Texture};
pub use render::{Frame, Imaging, RenderStats, Renderer};

/// A setting or an input out of range: which, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VisionError {
    /// The field or input at fault.
    pub field: &'static str,
    /// What is wrong with it.
    pub reason: String,
}

impl VisionError {
    pub(crate) fn field(field: &'static str, reason: impl Into<String>) -> Self {
        Self {
            field,
            reason: reason.into(),
        }
    }
}

impl core::fmt::Display for VisionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl std::error::Error for VisionError {}
