//! The camera's lens: a pinhole ([`kvs_core::camera::Pinhole`]) with Brown–Conrady distortion,
//! in OpenCV's convention and coefficient order (`k1, k2, p1, p2, k3`), so a calibration from
//! OpenCV is used as it is.

use kvs_core::camera::Pinhole;
use nalgebra::{Matrix2, Matrix2x3, Vector3};

use crate::VisionError;

/// A pinhole with Brown–Conrady distortion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lens {
    /// Intrinsics and image size.
    pub pinhole: Pinhole,
    /// `k1, k2, p1, p2, k3` (OpenCV's order); all zero: an ideal pinhole.
    pub dist: [f64; 5],
}

impl Lens {
    /// Checked: the pinhole's own checks, finite coefficients.
    pub fn new(pinhole: Pinhole, dist: [f64; 5]) -> Result<Self, VisionError> {
        pinhole
            .validate()
            .map_err(|e| VisionError::field("lens.pinhole", e.to_string()))?;
        if dist.iter().any(|d| !d.is_finite()) {
            return Err(VisionError::field(
                "lens.dist",
                "coefficients must be finite",
            ));
        }
        Ok(Self { pinhole, dist })
    }

    /// Square pixels, the principal point at the centre (`(w − 1)/2`, `(h − 1)/2`), `vfov` (rad)
    /// across the height; no distortion.
    pub fn from_vertical_fov(width: u32, height: u32, vfov: f64) -> Result<Self, VisionError> {
        if !(vfov > 0.0 && vfov < core::f64::consts::PI) {
            return Err(VisionError::field("vfov", "must lie in (0, π)"));
        }
        let f = 0.5 * height as f64 / (0.5 * vfov).tan();
        let p = Pinhole::new(
            f,
            f,
            (width as f64 - 1.0) / 2.0,
            (height as f64 - 1.0) / 2.0,
            width,
            height,
        )
        .map_err(|e| VisionError::field("lens.pinhole", e.to_string()))?;
        Ok(Self {
            pinhole: p,
            dist: [0.0; 5],
        })
    }

    /// Whether the lens distorts.
    pub fn distorts(&self) -> bool {
        self.dist.iter().any(|&d| d != 0.0)
    }

    /// Normalised image point `(x, y) = (X/Z, Y/Z)` → its distorted normalised point, and the
    /// 2×2 Jacobian of that map.
    pub fn distort(&self, x: f64, y: f64) -> ([f64; 2], Matrix2<f64>) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        // d(radial)/d(r2)
        let dr = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let j = Matrix2::new(
            radial + 2.0 * x * x * dr + 2.0 * p1 * y + 6.0 * p2 * x,
            2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y,
            2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y,
            radial + 2.0 * y * y * dr + 6.0 * p1 * y + 2.0 * p2 * x,
        );
        ([xd, yd], j)
    }

    /// The pixel of camera-frame point `p` (`p.z > 0`, else `None`), distortion included.
    pub fn project(&self, p: &Vector3<f64>) -> Option<[f64; 2]> {
        self.project_with_jacobian(p).map(|(uv, _)| uv)
    }

    /// The pixel of `p` and `∂(u, v)/∂p` (px/m), distortion included.
    pub fn project_with_jacobian(&self, p: &Vector3<f64>) -> Option<([f64; 2], Matrix2x3<f64>)> {
        if p.z.is_nan() || p.z <= 0.0 || !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        let iz = 1.0 / p.z;
        let (x, y) = (p.x * iz, p.y * iz);
        let ([xd, yd], jd) = self.distort(x, y);
        let c = &self.pinhole;
        // ∂(x, y)/∂p
        let jn = Matrix2x3::new(iz, 0.0, -x * iz, 0.0, iz, -y * iz);
        let jf = Matrix2::new(c.fx, 0.0, 0.0, c.fy);
        Some(([c.fx * xd + c.cx, c.fy * yd + c.cy], jf * jd * jn))
    }

    /// The ideal pinhole pixel a distorted pixel `uv` shows (the inverse of the distortion, by
    /// OpenCV's fixed-point iteration, 20 steps).
    pub fn undistort_pixel(&self, uv: [f64; 2]) -> [f64; 2] {
        let c = &self.pinhole;
        if !self.distorts() {
            return uv;
        }
        let (xd, yd) = ((uv[0] - c.cx) / c.fx, (uv[1] - c.cy) / c.fy);
        let (mut x, mut y) = (xd, yd);
        let [k1, k2, p1, p2, k3] = self.dist;
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            x = (xd - dx) / radial;
            y = (yd - dy) / radial;
        }
        [c.fx * x + c.cx, c.fy * y + c.cy]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lens() -> Lens {
        let mut l = Lens::from_vertical_fov(640, 480, 1.2).unwrap();
        l.dist = [-0.12, 0.03, 1e-3, -5e-4, 0.0];
        l
    }

    #[test]
    fn projection_jacobian_matches_finite_differences() {
        let l = lens();
        let p = Vector3::new(0.11, -0.07, 0.6);
        let (_, j) = l.project_with_jacobian(&p).unwrap();
        let h = 1e-6;
        for k in 0..3 {
            let mut a = p;
            let mut b = p;
            a[k] += h;
            b[k] -= h;
            let (ua, ub) = (l.project(&a).unwrap(), l.project(&b).unwrap());
            for r in 0..2 {
                let fd = (ua[r] - ub[r]) / (2.0 * h);
                assert!((fd - j[(r, k)]).abs() < 1e-4 * fd.abs().max(1.0), "{r},{k}");
            }
        }
    }

    #[test]
    fn undistortion_inverts_distortion() {
        let l = lens();
        for p in [
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.3, 0.2, 0.8),
            Vector3::new(-0.4, 0.25, 0.7),
        ] {
            let uv = l.project(&p).unwrap();
            let ideal = l.undistort_pixel(uv);
            let c = &l.pinhole;
            let want = [c.fx * p.x / p.z + c.cx, c.fy * p.y / p.z + c.cy];
            assert!((ideal[0] - want[0]).abs() < 1e-6 && (ideal[1] - want[1]).abs() < 1e-6);
        }
    }

    #[test]
    fn bad_lenses_are_refused() {
        let p = Lens::from_vertical_fov(640, 480, 1.2).unwrap().pinhole;
        assert!(Lens::new(p, [f64::NAN, 0.0, 0.0, 0.0, 0.0]).is_err());
        assert!(Lens::from_vertical_fov(640, 480, 4.0).is_err());
    }
}
