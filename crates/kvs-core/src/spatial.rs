//! Spatial (6D) algebra in the style of Featherstone, stored as pairs of 3-vectors.
//!
//! Motion vectors carry an angular part `w` (rad/s) and a linear part `v` (m/s, the velocity of the
//! point at the origin of the frame they are expressed in). Force vectors carry a moment `n` (N·m,
//! about the frame origin) and a force `f` (N). Keeping the halves as named fields makes the ordering
//! unambiguous; the public Jacobians of [`crate::kinematics`] use the order `[linear; angular]` of the
//! paper's eq. (8).

pub use crate::so3::{axis_angle, elementary_rotation, rpy_to_matrix, skew};
use nalgebra::{Matrix3, Vector3};

/// A rigid transform `(R, p)`: the pose of a child frame in its parent.
///
/// A point with child coordinates `x_c` has parent coordinates `R x_c + p`. `p` is in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Rotation matrix from child to parent coordinates.
    pub rot: Matrix3<f64>,
    /// Position of the child origin in parent coordinates (m).
    pub trans: Vector3<f64>,
}

impl Default for Transform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Transform {
    /// The identity transform.
    pub const IDENTITY: Self = Self {
        rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        trans: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Builds a transform from a rotation matrix and a translation (m).
    #[inline]
    pub const fn new(rot: Matrix3<f64>, trans: Vector3<f64>) -> Self {
        Self { rot, trans }
    }

    /// A pure translation (m).
    #[inline]
    pub fn from_translation(trans: Vector3<f64>) -> Self {
        Self {
            rot: Matrix3::identity(),
            trans,
        }
    }

    /// Transform from URDF-style `xyz` (m) and fixed-axis roll-pitch-yaw (rad):
    /// `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        Self {
            rot: rpy_to_matrix(rpy),
            trans: Vector3::new(xyz[0], xyz[1], xyz[2]),
        }
    }

    /// Composition `self * other`: the pose of `other`'s child in `self`'s parent.
    #[inline]
    pub fn compose(&self, other: &Transform) -> Transform {
        Transform {
            rot: self.rot * other.rot,
            trans: self.rot * other.trans + self.trans,
        }
    }

    /// The inverse transform.
    #[inline]
    pub fn inverse(&self) -> Transform {
        let rt = self.rot.transpose();
        Transform {
            rot: rt,
            trans: -(rt * self.trans),
        }
    }

    /// Maps a point from child to parent coordinates.
    #[inline]
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rot * p + self.trans
    }

    /// Expresses a motion given in parent coordinates in child coordinates.
    #[inline]
    pub fn motion_to_child(&self, m: &Motion) -> Motion {
        let rt = self.rot.transpose();
        Motion {
            w: rt * m.w,
            v: rt * (m.v + m.w.cross(&self.trans)),
        }
    }

    /// Expresses a motion given in child coordinates in parent coordinates.
    #[inline]
    pub fn motion_to_parent(&self, m: &Motion) -> Motion {
        let w = self.rot * m.w;
        Motion {
            w,
            v: self.rot * m.v + self.trans.cross(&w),
        }
    }

    /// Expresses a force given in child coordinates in parent coordinates.
    #[inline]
    pub fn force_to_parent(&self, f: &Force) -> Force {
        let ff = self.rot * f.f;
        Force {
            n: self.rot * f.n + self.trans.cross(&ff),
            f: ff,
        }
    }

    /// Expresses a force given in parent coordinates in child coordinates.
    #[inline]
    pub fn force_to_child(&self, f: &Force) -> Force {
        let rt = self.rot.transpose();
        Force {
            n: rt * (f.n - self.trans.cross(&f.f)),
            f: rt * f.f,
        }
    }

    /// True when every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.rot.iter().all(|x| x.is_finite()) && self.trans.iter().all(|x| x.is_finite())
    }
}

/// `R M Rᵀ` for `R` an elementary rotation about axis `k` whose cosine and sine are `c`, `s`:
/// only the two rows and columns other than `k` mix (24 multiplications instead of 54).
#[inline]
fn conjugate_elementary(m: &Matrix3<f64>, k: usize, c: f64, s: f64) -> Matrix3<f64> {
    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
    let mut t = *m;
    for col in 0..3 {
        let (a, b) = (m[(i, col)], m[(j, col)]);
        t[(i, col)] = c * a - s * b;
        t[(j, col)] = s * a + c * b;
    }
    let mut out = t;
    for row in 0..3 {
        let (a, b) = (t[(row, i)], t[(row, j)]);
        out[(row, i)] = c * a - s * b;
        out[(row, j)] = s * a + c * b;
    }
    out
}

/// The error of `tool` against `target`, both base-frame poses: the position error
/// `p_target − p_tool` (m, base frame) and the rotation error `log(R_target R_toolᵀ)` (rad,
/// base frame; its norm is the angle between the two orientations).
pub fn pose_error(tool: &Transform, target: &Transform) -> (Vector3<f64>, Vector3<f64>) {
    (
        target.trans - tool.trans,
        crate::so3::rotation_log(&(target.rot * tool.rot.transpose())),
    )
}

/// A spatial motion vector (twist or spatial acceleration).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// Angular part (rad/s or rad/s²).
    pub w: Vector3<f64>,
    /// Linear part at the frame origin (m/s or m/s²).
    pub v: Vector3<f64>,
}

impl Motion {
    /// The zero motion.
    pub const ZERO: Self = Self {
        w: Vector3::new(0.0, 0.0, 0.0),
        v: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Builds a motion from angular and linear parts.
    #[inline]
    pub const fn new(w: Vector3<f64>, v: Vector3<f64>) -> Self {
        Self { w, v }
    }

    /// Spatial cross product for motions, `self ×ₘ m`.
    #[inline]
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion {
            w: self.w.cross(&m.w),
            v: self.w.cross(&m.v) + self.v.cross(&m.w),
        }
    }

    /// Spatial cross product for forces, `self ×f f` (the dual of [`Self::cross_motion`]).
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            n: self.w.cross(&f.n) + self.v.cross(&f.f),
            f: self.w.cross(&f.f),
        }
    }

    /// Scales both parts.
    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion {
            w: self.w * s,
            v: self.v * s,
        }
    }

    /// Componentwise sum.
    #[inline]
    pub fn add(&self, o: &Motion) -> Motion {
        Motion {
            w: self.w + o.w,
            v: self.v + o.v,
        }
    }

    /// The power pairing `self · f` (W when a velocity meets a force).
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.w.dot(&f.n) + self.v.dot(&f.f)
    }
}

/// A spatial force vector (wrench).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Force {
    /// Moment about the frame origin (N·m).
    pub n: Vector3<f64>,
    /// Force (N).
    pub f: Vector3<f64>,
}

impl Force {
    /// The zero force.
    pub const ZERO: Self = Self {
        n: Vector3::new(0.0, 0.0, 0.0),
        f: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Componentwise sum.
    #[inline]
    pub fn add(&self, o: &Force) -> Force {
        Force {
            n: self.n + o.n,
            f: self.f + o.f,
        }
    }

    /// Componentwise difference.
    #[inline]
    pub fn sub(&self, o: &Force) -> Force {
        Force {
            n: self.n - o.n,
            f: self.f - o.f,
        }
    }

    /// Scales both parts.
    #[inline]
    pub fn scale(&self, s: f64) -> Force {
        Force {
            n: self.n * s,
            f: self.f * s,
        }
    }
}

/// The rigid-body spatial inertia of a link, expressed in some frame `F`.
///
/// Stored as mass `m` (kg), first moment `h = m c` (kg·m, `c` the centre of mass in `F`), and the
/// rotational inertia `i_o` about the origin of `F` (kg·m²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialInertia {
    /// Mass (kg).
    pub mass: f64,
    /// First moment of mass `m c` (kg·m).
    pub h: Vector3<f64>,
    /// Rotational inertia about the frame origin (kg·m²).
    pub i_o: Matrix3<f64>,
}

impl Default for SpatialInertia {
    fn default() -> Self {
        Self::ZERO
    }
}

impl SpatialInertia {
    /// A massless body.
    pub const ZERO: Self = Self {
        mass: 0.0,
        h: Vector3::new(0.0, 0.0, 0.0),
        i_o: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// From mass (kg), centre of mass `com` (m) and the inertia tensor about the centre of mass
    /// (kg·m², in the axes of the frame), by the parallel-axis theorem.
    pub fn from_com(mass: f64, com: Vector3<f64>, i_com: Matrix3<f64>) -> Self {
        let cx = skew(&com);
        Self {
            mass,
            h: com * mass,
            i_o: i_com - cx * cx * mass,
        }
    }

    /// Centre of mass (m); the origin for a massless body.
    pub fn com(&self) -> Vector3<f64> {
        if self.mass > 0.0 {
            self.h / self.mass
        } else {
            Vector3::zeros()
        }
    }

    /// Rotational inertia about the centre of mass (kg·m²).
    pub fn inertia_about_com(&self) -> Matrix3<f64> {
        if self.mass > 0.0 {
            let c = self.h / self.mass;
            let cx = skew(&c);
            self.i_o + cx * cx * self.mass
        } else {
            self.i_o
        }
    }

    /// The momentum `I v`.
    #[inline]
    pub fn mul_motion(&self, m: &Motion) -> Force {
        Force {
            n: self.i_o * m.w + self.h.cross(&m.v),
            f: m.v * self.mass - self.h.cross(&m.w),
        }
    }

    /// Sum of two inertias expressed in the same frame.
    #[inline]
    pub fn add(&self, o: &SpatialInertia) -> SpatialInertia {
        SpatialInertia {
            mass: self.mass + o.mass,
            h: self.h + o.h,
            i_o: self.i_o + o.i_o,
        }
    }

    /// Re-expresses an inertia given in the child frame of `x` in its parent frame.
    pub fn to_parent(&self, x: &Transform) -> SpatialInertia {
        // Rotate to parent axes (still about the child origin), then shift the origin by p.
        let r = &x.rot;
        let h_r = r * self.h;
        let i_r = r * self.i_o * r.transpose();
        let p = &x.trans;
        let px = skew(p);
        let hx = skew(&h_r);
        // I_parent_origin = I_r - [p]x[h]x - [h + m p]x [p]x  (Featherstone, eq. 2.63 form)
        let i_o = i_r - px * hx - skew(&(h_r + p * self.mass)) * px;
        SpatialInertia {
            mass: self.mass,
            h: h_r + p * self.mass,
            i_o: symmetrize(&i_o),
        }
    }

    /// True when every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.mass.is_finite()
            && self.h.iter().all(|x| x.is_finite())
            && self.i_o.iter().all(|x| x.is_finite())
    }
}

/// An articulated-body inertia as three 3×3 blocks, mapping `[ω; v]` to `[n; f]`:
/// `n = A ω + B v`, `f = Bᵀ ω + C v` (`A`, `C` symmetric). Used by the articulated-body algorithm,
/// where the block form halves the work of the 6×6 congruence `Xᵀ I X`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ArtInertia {
    pub(crate) a: Matrix3<f64>,
    pub(crate) b: Matrix3<f64>,
    pub(crate) c: Matrix3<f64>,
}

impl ArtInertia {
    pub(crate) const ZERO: Self = Self {
        a: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        b: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        c: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// The rigid-body inertia `[I_o, [h]×; −[h]×, m 1]`.
    #[inline]
    pub(crate) fn from_rigid(i: &SpatialInertia) -> Self {
        Self {
            a: i.i_o,
            b: skew(&i.h),
            c: Matrix3::from_diagonal_element(i.mass),
        }
    }

    #[inline]
    pub(crate) fn mul_motion(&self, m: &Motion) -> Force {
        Force {
            n: self.a * m.w + self.b * m.v,
            f: self.b.tr_mul(&m.w) + self.c * m.v,
        }
    }

    /// `I − u uᵀ / d` for a force-type column `u`.
    #[inline]
    pub(crate) fn sub_outer(&self, u: &Force, inv_d: f64) -> Self {
        let un = u.n * inv_d;
        let uf = u.f * inv_d;
        Self {
            a: self.a - un * u.n.transpose(),
            b: self.b - un * u.f.transpose(),
            c: self.c - uf * u.f.transpose(),
        }
    }

    /// `Xᵀ I X` for `x` the pose of the child in the parent: re-expresses a child-frame inertia
    /// in the parent frame. Rotate every block, then shift the origin by `p`:
    /// `A'' = A' + S + Sᵀ − P C' P` with `S = P B'ᵀ`, `B'' = B' + P C'`, `C'' = C'` (`P = [p]×`).
    ///
    /// `elementary = Some(k)` promises that `x.rot` is a rotation about coordinate axis `k`
    /// ([`crate::model::Joint::elementary_axis`]); the rotation step then mixes two rows and
    /// columns only.
    #[inline]
    pub(crate) fn expressed_in_parent(&self, x: &Transform, elementary: Option<usize>) -> Self {
        let r = &x.rot;
        let (a, b, c) = match elementary {
            Some(k) => {
                let i = (k + 1) % 3;
                let (cs, sn) = (r[(i, i)], r[((k + 2) % 3, i)]);
                (
                    conjugate_elementary(&self.a, k, cs, sn),
                    conjugate_elementary(&self.b, k, cs, sn),
                    conjugate_elementary(&self.c, k, cs, sn),
                )
            }
            None => {
                let rt = r.transpose();
                (r * self.a * rt, r * self.b * rt, r * self.c * rt)
            }
        };
        let p = skew(&x.trans);
        let pc = p * c;
        let s = p * b.transpose();
        Self {
            a: a + s + s.transpose() - pc * p,
            b: b + pc,
            c,
        }
    }

    #[inline]
    pub(crate) fn add_assign(&mut self, o: &Self) {
        self.a += o.a;
        self.b += o.b;
        self.c += o.c;
    }
}

/// `(A + Aᵀ)/2`.
#[inline]
pub fn symmetrize(a: &Matrix3<f64>) -> Matrix3<f64> {
    (a + a.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn inertia_shift_matches_parallel_axis() {
        let i_c = Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.2, 0.03, 0.02, 0.03, 0.1);
        let c = Vector3::new(0.1, -0.2, 0.3);
        let x = Transform::new(
            axis_angle(&Vector3::new(0.0, 0.6, 0.8), 0.7),
            Vector3::new(0.5, 0.4, -0.3),
        );
        let local = SpatialInertia::from_com(2.0, c, i_c);
        let shifted = local.to_parent(&x);
        let direct =
            SpatialInertia::from_com(2.0, x.transform_point(&c), x.rot * i_c * x.rot.transpose());
        assert!(close(shifted.mass, direct.mass));
        for k in 0..3 {
            assert!(close(shifted.h[k], direct.h[k]));
        }
        for k in 0..9 {
            assert!(
                close(shifted.i_o[k], direct.i_o[k]),
                "{shifted:?} vs {direct:?}"
            );
        }
    }

    #[test]
    fn momentum_transforms_covariantly() {
        // X* (I v) == (X I) (X v): momentum computed in either frame agrees.
        let x = Transform::new(
            axis_angle(&Vector3::new(1.0, 0.0, 0.0), 0.3),
            Vector3::new(0.1, 0.2, 0.3),
        );
        let ii = SpatialInertia::from_com(
            1.5,
            Vector3::new(0.0, 0.1, 0.2),
            Matrix3::from_diagonal(&Vector3::new(0.1, 0.2, 0.3)),
        );
        let v = Motion::new(Vector3::new(0.3, -0.1, 0.2), Vector3::new(1.0, 2.0, -1.0));
        let a = x.force_to_parent(&ii.mul_motion(&v));
        let b = ii.to_parent(&x).mul_motion(&x.motion_to_parent(&v));
        assert!((a.n - b.n).norm() < 1e-12 && (a.f - b.f).norm() < 1e-12);
        let back = x.motion_to_child(&x.motion_to_parent(&v));
        assert!((back.w - v.w).norm() < 1e-14 && (back.v - v.v).norm() < 1e-14);
        let f = Force {
            n: Vector3::new(1.0, 2.0, 3.0),
            f: Vector3::new(-1.0, 0.5, 0.2),
        };
        let fb = x.force_to_child(&x.force_to_parent(&f));
        assert!((fb.n - f.n).norm() < 1e-14 && (fb.f - f.f).norm() < 1e-14);
        // Power is frame invariant.
        assert!(close(
            v.dot(&f),
            x.motion_to_parent(&v).dot(&x.force_to_parent(&f))
        ));
    }

    #[test]
    fn elementary_congruence_matches_general() {
        let ia = ArtInertia {
            a: Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.2, 0.03, 0.02, 0.03, 0.1),
            b: Matrix3::new(0.1, -0.2, 0.3, 0.05, 0.0, -0.4, 0.7, 0.2, -0.1),
            c: Matrix3::new(2.0, 0.1, -0.2, 0.1, 1.5, 0.3, -0.2, 0.3, 1.8),
        };
        for k in 0..3 {
            let mut axis = Vector3::zeros();
            axis[k] = 1.0;
            let x = Transform::new(elementary_rotation(k, 0.83), Vector3::new(0.2, -0.5, 0.9));
            assert!((x.rot - axis_angle(&axis, 0.83)).norm() < 1e-15);
            let fast = ia.expressed_in_parent(&x, Some(k));
            let general = ia.expressed_in_parent(&x, None);
            let d = (fast.a - general.a).norm()
                + (fast.b - general.b).norm()
                + (fast.c - general.c).norm();
            assert!(d < 1e-14, "axis {k}: {d}");
        }
    }

    #[test]
    fn rpy_matches_nalgebra() {
        let r = rpy_to_matrix([0.1, -0.4, 1.2]);
        let n = nalgebra::Rotation3::from_euler_angles(0.1, -0.4, 1.2);
        assert!((r - n.matrix()).norm() < 1e-14);
        let a = axis_angle(&Vector3::new(0.0, 0.6, 0.8), 0.9);
        let n = nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(0.0, 0.6, 0.8)),
            0.9,
        );
        assert!((a - n.matrix()).norm() < 1e-14);
    }
}
