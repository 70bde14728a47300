//! Camera geometry: the pinhole projection used by the image-feature sensors.
//!
//! Conventions (OpenCV): the camera frame has z along the optical axis (forward), x to the right
//! and y down in the image; pixel `(u, v)` has u to the right and v down, origin at the top-left.

use nalgebra::Vector3;

/// Intrinsics of an ideal pinhole camera (no distortion).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pinhole {
    /// Focal length in pixels, x (px).
    pub fx: f64,
    /// Focal length in pixels, y (px).
    pub fy: f64,
    /// Principal point, u (px).
    pub cx: f64,
    /// Principal point, v (px).
    pub cy: f64,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
}

/// A [`Pinhole`] field that is out of range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraError {
    /// Focal lengths must be finite and > 0.
    FocalLength,
    /// The principal point must be finite.
    PrincipalPoint,
    /// The image must be at least 1×1 pixel.
    ImageSize,
}

impl core::fmt::Display for CameraError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::FocalLength => write!(f, "pinhole: focal lengths must be finite and > 0"),
            Self::PrincipalPoint => write!(f, "pinhole: principal point must be finite"),
            Self::ImageSize => write!(f, "pinhole: image must be at least 1x1 px"),
        }
    }
}

impl core::error::Error for CameraError {}

impl Pinhole {
    /// Checked constructor.
    pub fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: u32,
        height: u32,
    ) -> Result<Self, CameraError> {
        let p = Self {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        };
        p.validate()?;
        Ok(p)
    }

    /// A 640×480 camera with the given horizontal field of view (rad), principal point centred.
    pub fn vga(hfov: f64) -> Result<Self, CameraError> {
        let f = 320.0 / crate::math::tan(0.5 * hfov);
        Self::new(f, f, 320.0, 240.0, 640, 480)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), CameraError> {
        if !(self.fx.is_finite() && self.fx > 0.0 && self.fy.is_finite() && self.fy > 0.0) {
            return Err(CameraError::FocalLength);
        }
        if !(self.cx.is_finite() && self.cy.is_finite()) {
            return Err(CameraError::PrincipalPoint);
        }
        if self.width == 0 || self.height == 0 {
            return Err(CameraError::ImageSize);
        }
        Ok(())
    }

    /// Pixel of camera-frame point `p` (m), or `None` when it is not in front of the camera
    /// (`z ≤ 1 mm`) or falls outside the image.
    pub fn project(&self, p: &Vector3<f64>) -> Option<[f64; 2]> {
        let uv = self.project_unclipped(p)?;
        let inside = uv[0] >= 0.0
            && uv[1] >= 0.0
            && uv[0] <= f64::from(self.width)
            && uv[1] <= f64::from(self.height);
        inside.then_some(uv)
    }

    /// Pixel of `p` without the image-bounds check; `None` only when `z ≤ 1 mm`.
    pub fn project_unclipped(&self, p: &Vector3<f64>) -> Option<[f64; 2]> {
        if p.z.is_nan() || p.z <= 1e-3 || !p.x.is_finite() || !p.y.is_finite() {
            return None;
        }
        Some([self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy])
    }

    /// Normalised image coordinates `(x/z, y/z)` of pixel `uv`.
    pub fn normalize(&self, uv: &[f64; 2]) -> [f64; 2] {
        [(uv[0] - self.cx) / self.fx, (uv[1] - self.cy) / self.fy]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_round_trip_and_bounds() {
        let cam = Pinhole::vga(1.0).unwrap();
        let p = Vector3::new(0.1, -0.05, 0.8);
        let uv = cam.project(&p).unwrap();
        let n = cam.normalize(&uv);
        assert!((n[0] - 0.125).abs() < 1e-12 && (n[1] + 0.0625).abs() < 1e-12);
        assert!(cam.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
        assert!(cam.project(&Vector3::new(5.0, 0.0, 1.0)).is_none());
        assert!(cam
            .project_unclipped(&Vector3::new(5.0, 0.0, 1.0))
            .is_some());
        assert_eq!(
            Pinhole::new(0.0, 1.0, 0.0, 0.0, 1, 1),
            Err(CameraError::FocalLength)
        );
        assert_eq!(
            Pinhole::new(1.0, 1.0, 0.0, 0.0, 0, 1),
            Err(CameraError::ImageSize)
        );
    }
}
