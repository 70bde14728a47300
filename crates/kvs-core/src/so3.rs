//! SO(3) in one place: the cross-product matrix, the exponential and logarithm of rotations,
//! the left Jacobian and its inverse, and roll-pitch-yaw both ways.

use nalgebra::{Matrix3, Vector3};

use crate::math::{atan2, sincos, sqrt};

/// The skew-symmetric cross-product matrix `[a]×` with `[a]× b = a × b`.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Rotation matrix `exp([r]×)` of rotation vector `r`.
pub fn rotation_exp(r: &Vector3<f64>) -> Matrix3<f64> {
    let theta = r.norm();
    if theta < 1e-12 {
        return Matrix3::identity() + skew(r);
    }
    axis_angle(&(r / theta), theta)
}

/// Rotation vector `θu` of `r` (`|θu| ≤ π`).
pub fn rotation_log(r: &Matrix3<f64>) -> Vector3<f64> {
    let c = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let w = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    let s = 0.5 * w.norm();
    let theta = atan2(s, c);
    if theta < 1e-6 {
        return w * 0.5;
    }
    if c > -0.99 {
        return w * (theta / (2.0 * s));
    }
    // Near π the antisymmetric part vanishes: take the axis from the symmetric part.
    let b = (r + r.transpose()) * 0.5 - Matrix3::identity() * c;
    let mut k = 0;
    for i in 1..3 {
        if b[(i, i)] > b[(k, k)] {
            k = i;
        }
    }
    let mut axis = Vector3::new(b[(0, k)], b[(1, k)], b[(2, k)]);
    axis /= axis.norm();
    if axis.dot(&w) < 0.0 {
        axis = -axis;
    }
    axis * theta
}

/// Left Jacobian of SO(3): `d/dt exp(φ) = [J_l(φ) φ̇]× exp(φ)`.
pub fn left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let k = skew(phi);
    let (a, b) = if t2 < 1e-8 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        let t = sqrt(t2);
        let (st, ct) = sincos(t);
        ((1.0 - ct) / t2, (t - st) / (t2 * t))
    };
    Matrix3::identity() + k * a + k * k * b
}

/// Inverse of the left Jacobian of SO(3) at `r = θu`: `d r/dt = J_l⁻¹(r) ω` when `Ṙ = [ω]× R`.
pub fn left_jacobian_inv(r: &Vector3<f64>) -> Matrix3<f64> {
    let theta = r.norm();
    let k = skew(r);
    if theta < 1e-5 {
        return Matrix3::identity() - k * 0.5 + k * k * (1.0 / 12.0);
    }
    let (s, c) = sincos(theta);
    let coef = 1.0 / (theta * theta) - (1.0 + c) / (2.0 * theta * s);
    Matrix3::identity() - k * 0.5 + k * k * coef
}

/// Rotation by `angle` (rad) about the unit `axis` (Rodrigues' formula).
#[inline]
pub fn axis_angle(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let (s, c) = sincos(angle);
    let t = 1.0 - c;
    let (x, y, z) = (axis.x, axis.y, axis.z);
    Matrix3::new(
        t * x * x + c,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        t * y * y + c,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        t * z * z + c,
    )
}

/// Rotation by `angle` (rad) about coordinate axis `k` (0 = x, 1 = y, 2 = z).
#[inline]
pub fn elementary_rotation(k: usize, angle: f64) -> Matrix3<f64> {
    let (s, c) = sincos(angle);
    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
    let mut r = Matrix3::identity();
    r[(i, i)] = c;
    r[(i, j)] = -s;
    r[(j, i)] = s;
    r[(j, j)] = c;
    r
}

/// URDF roll-pitch-yaw (rad) to a rotation matrix, `Rz(y) Ry(p) Rx(r)`.
pub fn rpy_to_matrix(rpy: [f64; 3]) -> Matrix3<f64> {
    let (sr, cr) = sincos(rpy[0]);
    let (sp, cp) = sincos(rpy[1]);
    let (sy, cy) = sincos(rpy[2]);
    Matrix3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

/// Roll-pitch-yaw (rad) of a rotation matrix, inverse of [`rpy_to_matrix`].
pub fn matrix_to_rpy(r: &Matrix3<f64>) -> [f64; 3] {
    // The pitch from atan2(−r₂₀, |cos p|): exact near ±90° where asin(−r₂₀) loses half the
    // digits (a URDF's 1.570796325 came back 1e-8 off, and its dynamics with it).
    let c = sqrt(r[(0, 0)] * r[(0, 0)] + r[(1, 0)] * r[(1, 0)]);
    let pitch = atan2(-r[(2, 0)], c);
    if c > 1e-12 {
        [
            atan2(r[(2, 1)], r[(2, 2)]),
            pitch,
            atan2(r[(1, 0)], r[(0, 0)]),
        ]
    } else {
        // Gimbal lock: put everything into roll.
        [atan2(-r[(1, 2)], r[(1, 1)]), pitch, 0.0]
    }
}

/// The rotation nearest `r` when `r` is one up to `tolerance` (`max |rᵀr − I|` at most that and
/// `det r > 0`), by the polar iteration `R ← (R + R⁻ᵀ)/2` (quadratic convergence); `None` for a
/// matrix that is not a rotation within the tolerance (a reflection, a scaled or sheared
/// matrix, a non-finite one). A measured rotation passes through this before it is fused.
pub fn orthonormalize(r: &Matrix3<f64>, tolerance: f64) -> Option<Matrix3<f64>> {
    let det = r.determinant();
    if !r.iter().all(|x| x.is_finite()) || det.is_nan() || det <= 0.0 {
        return None;
    }
    let err = |m: &Matrix3<f64>| (m.transpose() * m - Matrix3::identity()).amax();
    if err(r) > tolerance {
        return None;
    }
    let mut m = *r;
    for _ in 0..8 {
        if err(&m) <= 1e-14 {
            break;
        }
        let inv_t = m.try_inverse()?.transpose();
        m = (m + inv_t) * 0.5;
    }
    (err(&m) <= 1e-12).then_some(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Roll-pitch-yaw and back is exact to rounding everywhere, the pitch near ±90° included
    /// (a URDF's `rpy="0 1.570796325 0"`: `asin` there lost half the digits).
    #[test]
    fn rpy_round_trips_to_rounding_near_gimbal_lock_too() {
        let mut worst: f64 = 0.0;
        for &p in &[
            0.3,
            1.570796325,
            -1.570796325,
            core::f64::consts::FRAC_PI_2,
            1.57,
            -1.5,
            2.9,
        ] {
            for &(r, y) in &[(0.0, 0.0), (0.4, -1.1), (-2.0, 3.0), (1e-9, 0.7)] {
                let m = rpy_to_matrix([r, p, y]);
                let back = rpy_to_matrix(matrix_to_rpy(&m));
                worst = worst.max((back - m).amax());
            }
        }
        assert!(worst < 1e-15, "{worst:e}");
    }
}
