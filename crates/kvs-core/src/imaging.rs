//! Imaging kinematics: interaction matrices (the image Jacobian `J_img` of eq. (2)), the split of
//! a feature rate `ṡ` into its camera-motion part and its target-motion part `∂s/∂t`, and a
//! damped, SVD-based generalised inverse for the laws that invert them.
//!
//! # Conventions
//!
//! - The camera twist `V_c = [v_c; ω_c]` is the velocity of the camera origin and the angular
//!   velocity of the camera, both in camera axes (the usual visual-servoing order, linear first,
//!   like the Jacobians of [`crate::kinematics`]).
//! - Camera frame as in [`crate::camera`]: z along the optical axis, x right, y down.
//! - Features of a target point `P` (camera coordinates): its 3D position (stereo), its normalised
//!   image point `(X/Z, Y/Z)` or its pixel. Feature of the target orientation: `θu` of `R_ct`, the
//!   target frame's rotation in the camera frame.
//! - Every interaction matrix `L` is evaluated "as if the target stays still and only the camera
//!   moves" (the paper's words under eq. (2)): `ṡ = L V_c + ∂s/∂t`.

use nalgebra::{Matrix2x3, Matrix3, SMatrix, SVector, Vector3};

use crate::camera::Pinhole;
use crate::so3::skew;
pub use crate::so3::{left_jacobian_inv as so3_left_jacobian_inv, rotation_exp, rotation_log};
use crate::spatial::Transform;

/// `∂(u, v)/∂P` (px/m) of the pinhole projection at camera-frame point `p` (`p.z > 0`).
pub fn projection_jacobian(cam: &Pinhole, p: &Vector3<f64>) -> Matrix2x3<f64> {
    let iz = 1.0 / p.z;
    Matrix2x3::new(
        cam.fx * iz,
        0.0,
        -cam.fx * p.x * iz * iz,
        0.0,
        cam.fy * iz,
        -cam.fy * p.y * iz * iz,
    )
}

/// Interaction matrix (2×6) of the normalised image point of camera-frame point `p`:
/// `ẋ = L V_c` for a still target (Chaumette & Hutchinson's `L_x`, with depth `Z = p.z`).
pub fn normalized_point_interaction(p: &Vector3<f64>) -> SMatrix<f64, 2, 6> {
    let iz = 1.0 / p.z;
    let (x, y) = (p.x * iz, p.y * iz);
    SMatrix::<f64, 2, 6>::from_row_slice(&[
        -iz,
        0.0,
        x * iz,
        x * y,
        -(1.0 + x * x),
        y,
        0.0,
        -iz,
        y * iz,
        1.0 + y * y,
        -x * y,
        -x,
    ])
}

/// Interaction matrix (2×6, px per unit twist) of the pixel of camera-frame point `p`.
pub fn pixel_interaction(cam: &Pinhole, p: &Vector3<f64>) -> SMatrix<f64, 2, 6> {
    let mut l = normalized_point_interaction(p);
    for c in 0..6 {
        l[(0, c)] *= cam.fx;
        l[(1, c)] *= cam.fy;
    }
    l
}

/// Interaction matrix (3×6) of a 3D point feature (stereo position) `p`: `ṗ = −v_c + [p]× ω_c`.
pub fn position_interaction(p: &Vector3<f64>) -> SMatrix<f64, 3, 6> {
    let mut l = SMatrix::<f64, 3, 6>::zeros();
    l.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(-Matrix3::identity()));
    l.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(p));
    l
}

/// Interaction matrix (3×6) of the `θu` feature of `R_ct` (target orientation in the camera frame):
/// `d(θu)/dt = [0, −J_l⁻¹(θu)] V_c` for a still target.
pub fn orientation_interaction(r_ct: &Matrix3<f64>) -> SMatrix<f64, 3, 6> {
    let mut l = SMatrix::<f64, 3, 6>::zeros();
    l.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-so3_left_jacobian_inv(&rotation_log(r_ct))));
    l
}

/// Interaction matrix (6×6) of the stereo pose feature `s = (p_ct, θu(R_ct))`.
pub fn pose_interaction(t_ct: &Transform) -> SMatrix<f64, 6, 6> {
    let mut l = SMatrix::<f64, 6, 6>::zeros();
    l.fixed_view_mut::<3, 6>(0, 0)
        .copy_from(&position_interaction(&t_ct.trans));
    l.fixed_view_mut::<3, 6>(3, 0)
        .copy_from(&orientation_interaction(&t_ct.rot));
    l
}

/// Target-motion part `∂s/∂t` of the stereo pose feature: the rate the feature would have if only
/// the target moved, with the target's linear velocity `v_t` (of the target origin) and angular
/// velocity `w_t`, both in **camera** axes.
pub fn pose_target_rate(
    t_ct: &Transform,
    v_t: &Vector3<f64>,
    w_t: &Vector3<f64>,
) -> SVector<f64, 6> {
    let jr = so3_left_jacobian_inv(&rotation_log(&t_ct.rot)) * w_t;
    SVector::<f64, 6>::new(v_t.x, v_t.y, v_t.z, jr.x, jr.y, jr.z)
}

/// Target-motion part `∂s/∂t` of a pixel feature: point `p` (camera frame) moving with velocity
/// `v_p` (camera axes).
pub fn pixel_target_rate(cam: &Pinhole, p: &Vector3<f64>, v_p: &Vector3<f64>) -> [f64; 2] {
    let d = projection_jacobian(cam, p) * v_p;
    [d.x, d.y]
}

/// The split `ṡ = L V_c + ∂s/∂t` solved for the target part: `∂s/∂t = ṡ − L V_c`, the paper's way
/// of evaluating it from a measured feature rate and the known camera motion.
pub fn target_part<const M: usize>(
    s_dot: &SVector<f64, M>,
    l: &SMatrix<f64, M, 6>,
    camera_twist: &SVector<f64, 6>,
) -> SVector<f64, M> {
    s_dot - l * camera_twist
}

/// The camera twist Jacobian (6×N, `[v_c; ω_c]` in camera axes) from a frame's geometric Jacobian
/// `j_frame` (rows `[linear; angular]`, base axes, at the frame origin, as
/// [`crate::kinematics::jacobian`] gives it), the frame's pose `t_bf` in the base and the camera
/// mount `t_fc` (camera pose in that frame). `J_img · camera_jacobian` is the `J_img J_rbt` of (2).
pub fn camera_jacobian<const N: usize>(
    j_frame: &SMatrix<f64, 6, N>,
    t_bf: &Transform,
    t_fc: &Transform,
) -> SMatrix<f64, 6, N> {
    let r_bc = t_bf.rot * t_fc.rot;
    let arm = t_bf.rot * t_fc.trans; // flange origin → camera origin, base axes
    let rt = r_bc.transpose();
    let mut out = SMatrix::<f64, 6, N>::zeros();
    for c in 0..N {
        let v = Vector3::new(j_frame[(0, c)], j_frame[(1, c)], j_frame[(2, c)]);
        let w = Vector3::new(j_frame[(3, c)], j_frame[(4, c)], j_frame[(5, c)]);
        let vc = rt * (v + w.cross(&arm));
        let wc = rt * w;
        for k in 0..3 {
            out[(k, c)] = vc[k];
            out[(k + 3, c)] = wc[k];
        }
    }
    out
}

/// How a [`damped_pinv`] treated the matrix.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Damping {
    /// Largest singular value.
    pub sigma_max: f64,
    /// Smallest singular value (of the `min(rows, cols)` ones).
    pub sigma_min: f64,
    /// Damping factor `λ` applied (0 away from rank loss).
    pub lambda: f64,
    /// Singular values above `rank_tol · σ_max`.
    pub rank: usize,
}

/// Settings of [`damped_pinv`]: the damping schedule of Nakamura–Hanafusa / Chiaverini (the
/// singularity-robust inverse the paper's ref. \[2\] uses): `λ² = 0` while `σ_min ≥ ε`,
/// `λ² = (1 − (σ_min/ε)²) λ_max²` below it, so the inverse is exact away from rank loss and
/// bounded (`‖A⁺‖ ≤ 1/(2λ_max)`) at it.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct DampingSchedule {
    /// Singular-value threshold `ε` where damping starts (units of the matrix).
    pub epsilon: f64,
    /// Damping at an exact rank loss, `λ_max` (units of the matrix).
    pub lambda_max: f64,
    /// Relative threshold for the reported rank.
    pub rank_tol: f64,
}

impl Default for DampingSchedule {
    fn default() -> Self {
        Self {
            epsilon: 0.05,
            lambda_max: 0.05,
            rank_tol: 1e-9,
        }
    }
}

/// Largest number of Jacobi sweeps: quadratic convergence takes 6–10 for any full-rank matrix
/// of these sizes; the cap only bounds the time a pathological input can take.
const MAX_SWEEPS: usize = 30;

/// One-sided Jacobi SVD of `a` (M ≥ K): returns `(U Σ, V, sweeps)` with `A V = U Σ` (columns of
/// the first are `σ_k u_k`) and the sweeps it took. Accurate to machine precision,
/// allocation-free, any fixed size. A pair of columns is left alone when it is orthogonal to
/// working precision or when either column is negligible against the whole matrix
/// (`‖u_i‖ ≤ 10⁻¹² ‖A‖_F`): rotating the rounding noise of a rank-deficient matrix's null
/// columns never meets the orthogonality test and used to run every sweep (the generic law's
/// 6×6 matrix with the position features' three zero rows).
fn jacobi<const M: usize, const K: usize>(
    a: &SMatrix<f64, M, K>,
) -> (SMatrix<f64, M, K>, SMatrix<f64, K, K>, usize) {
    let mut u = *a;
    let mut v = SMatrix::<f64, K, K>::identity();
    // Columns below 1e-12 of the matrix's norm are its null space to working precision
    // (the singular values the damping schedule treats as rank loss are 1e-9 and above).
    let negligible = 1e-24 * a.norm_squared();
    let mut sweeps = 0;
    while sweeps < MAX_SWEEPS {
        sweeps += 1;
        let mut rotated = false;
        for i in 0..K {
            for j in (i + 1)..K {
                let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
                for r in 0..M {
                    alpha += u[(r, i)] * u[(r, i)];
                    beta += u[(r, j)] * u[(r, j)];
                    gamma += u[(r, i)] * u[(r, j)];
                }
                if gamma == 0.0
                    || alpha <= negligible
                    || beta <= negligible
                    || gamma.abs() <= 1e-15 * crate::math::sqrt(alpha * beta)
                {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + crate::math::sqrt(1.0 + zeta * zeta));
                let c = 1.0 / crate::math::sqrt(1.0 + t * t);
                let s = c * t;
                for r in 0..M {
                    let (x, y) = (u[(r, i)], u[(r, j)]);
                    u[(r, i)] = c * x - s * y;
                    u[(r, j)] = s * x + c * y;
                }
                for r in 0..K {
                    let (x, y) = (v[(r, i)], v[(r, j)]);
                    v[(r, i)] = c * x - s * y;
                    v[(r, j)] = s * x + c * y;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    (u, v, sweeps)
}

/// Damped generalised inverse `A⁺ = V diag(σ/(σ² + λ²)) Uᵀ` of any fixed-size `a`, with the
/// damping from `schedule` (see [`DampingSchedule`]) and a report of what it did. Equal to the
/// Moore–Penrose inverse when `σ_min ≥ ε`.
pub fn damped_pinv<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    schedule: &DampingSchedule,
) -> (SMatrix<f64, C, R>, Damping) {
    // With `A V = (UΣ)` from the one-sided Jacobi SVD, `A⁺ = V diag(1/(σ² + λ²)) (UΣ)ᵀ`: the
    // unnormalised left factor carries the σ of `σ/(σ² + λ²)`.
    if R >= C {
        let (us, mut v, _) = jacobi(a);
        let sig: SVector<f64, C> = SVector::from_fn(|m, _| us.column(m).norm());
        let (rep, lam2) = damping_report(sig.as_slice(), schedule);
        for m in 0..C {
            v.column_mut(m).scale_mut(inv_weight(sig[m], lam2));
        }
        (v * us.transpose(), rep)
    } else {
        // Aᵀ V = (UΣ) ⇒ A = V (UΣ)ᵀ / Σ…: A⁺ = (UΣ) diag(1/(σ² + λ²)) Vᵀ.
        let (mut us, v, _) = jacobi(&a.transpose());
        let sig: SVector<f64, R> = SVector::from_fn(|m, _| us.column(m).norm());
        let (rep, lam2) = damping_report(sig.as_slice(), schedule);
        for m in 0..R {
            let w = inv_weight(sig[m], lam2);
            us.column_mut(m).scale_mut(w);
        }
        (us * v.transpose(), rep)
    }
}

/// [`damped_pinv`] and the orthogonal projector onto the null space of `a`:
/// `P = I − Σ v_k v_kᵀ` over the right singular vectors whose `σ_k > rank_tol · σ_max`, so
/// `A P ẋ₀ = Σ_{σ_k ≤ tol} σ_k u_k (v_kᵀ ẋ₀)`: zero to rounding while `A` keeps its rank, and
/// below `rank_tol · σ_max` per unit of `ẋ₀` when it has lost some. A secondary task `P q̇₀`
/// added to `A⁺ ẋ` therefore never changes `A q̇` (a redundant arm's tool twist). One SVD for both.
pub fn damped_pinv_null<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    schedule: &DampingSchedule,
) -> (SMatrix<f64, C, R>, Damping, SMatrix<f64, C, C>) {
    let mut p = SMatrix::<f64, C, C>::identity();
    if R >= C {
        let (us, mut v, _) = jacobi(a);
        let sig: SVector<f64, C> = SVector::from_fn(|m, _| us.column(m).norm());
        let (rep, lam2) = damping_report(sig.as_slice(), schedule);
        for m in 0..C {
            if sig[m] > schedule.rank_tol * rep.sigma_max && sig[m] > 0.0 {
                let vk = v.column(m);
                p -= vk * vk.transpose();
            }
            v.column_mut(m).scale_mut(inv_weight(sig[m], lam2));
        }
        (v * us.transpose(), rep, p)
    } else {
        // Aᵀ V = (UΣ): the columns of the first factor are σ_k times the right singular
        // vectors of A.
        let (mut us, v, _) = jacobi(&a.transpose());
        let sig: SVector<f64, R> = SVector::from_fn(|m, _| us.column(m).norm());
        let (rep, lam2) = damping_report(sig.as_slice(), schedule);
        for m in 0..R {
            if sig[m] > schedule.rank_tol * rep.sigma_max && sig[m] > 0.0 {
                let vk = us.column(m) / sig[m];
                p -= vk * vk.transpose();
            }
            us.column_mut(m).scale_mut(inv_weight(sig[m], lam2));
        }
        (us * v.transpose(), rep, p)
    }
}

/// [`damped_pinv`] for a 3×3 matrix, faster where it matters: the singular values come in closed
/// form from the eigenvalues of `AᵀA` (trigonometric solution of the cubic), and while
/// `σ_min ≥ 2ε` (no damping, well away from the schedule's threshold, where the closed form is
/// accurate) the result is the exact inverse; otherwise it is [`damped_pinv`] itself. The
/// arm's 3×3 wrist-point Jacobian of the tailored law lives in the fast case.
pub fn damped_inv3(a: &Matrix3<f64>, schedule: &DampingSchedule) -> (Matrix3<f64>, Damping) {
    let m = a.transpose() * a;
    let p1 = m[(0, 1)] * m[(0, 1)] + m[(0, 2)] * m[(0, 2)] + m[(1, 2)] * m[(1, 2)];
    let q = m.trace() / 3.0;
    let (e_max, e_min) = if p1 == 0.0 {
        let d = [m[(0, 0)], m[(1, 1)], m[(2, 2)]];
        (d[0].max(d[1]).max(d[2]), d[0].min(d[1]).min(d[2]))
    } else {
        let sq = |x: f64| x * x;
        let p2 = sq(m[(0, 0)] - q) + sq(m[(1, 1)] - q) + sq(m[(2, 2)] - q) + 2.0 * p1;
        let p = crate::math::sqrt(p2 / 6.0);
        let b = (m - Matrix3::identity() * q) / p;
        let r = (b.determinant() * 0.5).clamp(-1.0, 1.0);
        let phi = crate::math::acos(r) / 3.0;
        let e1 = q + 2.0 * p * crate::math::cos(phi);
        let e3 = q + 2.0 * p * crate::math::cos(phi + 2.0 * core::f64::consts::PI / 3.0);
        (e1, e3)
    };
    let (smax, smin) = (
        crate::math::sqrt(e_max.max(0.0)),
        crate::math::sqrt(e_min.max(0.0)),
    );
    if smin >= 2.0 * schedule.epsilon && smin > schedule.rank_tol * smax {
        if let Some(inv) = a.try_inverse() {
            let rep = Damping {
                sigma_max: smax,
                sigma_min: smin,
                lambda: 0.0,
                rank: 3,
            };
            return (inv, rep);
        }
    }
    damped_pinv(a, schedule)
}

#[inline]
fn inv_weight(s: f64, lam2: f64) -> f64 {
    let d = s * s + lam2;
    if s > 0.0 && d > 0.0 {
        1.0 / d
    } else {
        0.0
    }
}

/// The schedule's `λ²` for singular values `sig`, and the report.
fn damping_report(sig: &[f64], schedule: &DampingSchedule) -> (Damping, f64) {
    let smax = sig.iter().fold(0.0f64, |m, &s| m.max(s));
    let smin = sig.iter().fold(f64::INFINITY, |m, &s| m.min(s));
    let lam2 = if smin >= schedule.epsilon {
        0.0
    } else {
        let r = smin / schedule.epsilon;
        (1.0 - r * r) * schedule.lambda_max * schedule.lambda_max
    };
    let rep = Damping {
        sigma_max: smax,
        sigma_min: if smin.is_finite() { smin } else { 0.0 },
        lambda: crate::math::sqrt(lam2),
        rank: sig
            .iter()
            .filter(|&&s| s > schedule.rank_tol * smax && s > 0.0)
            .count(),
    };
    (rep, lam2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spatial::axis_angle;

    /// Uniform numbers in [−1, 1) from a 64-bit LCG seeded with `seed`.
    fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    #[test]
    fn damped_inv3_matches_the_svd_path() {
        let sched = DampingSchedule::default();
        let mut rnd = uniform(3);
        for k in 0..200 {
            let mut a = nalgebra::Matrix3::from_fn(|_, _| rnd());
            if k % 4 == 0 {
                // Nearly singular: the damped branch.
                let c = a.column(0) * 0.999 + a.column(1) * 0.001;
                a.set_column(2, &c);
            }
            let (fast, rf) = damped_inv3(&a, &sched);
            let (slow, rs) = damped_pinv(&a, &sched);
            assert!((fast - slow).amax() < 1e-9 * (1.0 + slow.amax()), "{a}");
            assert!((rf.sigma_min - rs.sigma_min).abs() < 1e-9 * (1.0 + rs.sigma_max));
            assert!((rf.sigma_max - rs.sigma_max).abs() < 1e-9 * rs.sigma_max);
            assert_eq!(rf.rank, rs.rank);
            assert!((rf.lambda - rs.lambda).abs() < 1e-12);
        }
    }

    #[test]
    fn jacobi_svd_matches_nalgebra_and_stops_on_rank_deficient_input() {
        let mut rnd = uniform(11);
        let mut worst_sweeps = 0;
        for k in 0..300 {
            // 6×6 of rank 6, 5, 3 or 1 (a product of random 6×r and r×6 factors), or with
            // three zero rows (the generic law's matrix on the position features), scaled.
            let rank = [6, 5, 3, 1, 3][k % 5];
            let l = SMatrix::<f64, 6, 6>::from_fn(|_, c| if c < rank { rnd() } else { 0.0 });
            let r = SMatrix::<f64, 6, 6>::from_fn(|_, _| rnd());
            let mut a = l * r * 10f64.powi((k % 7) as i32 - 3);
            if k % 5 == 4 {
                a = SMatrix::<f64, 6, 6>::from_fn(|row, _| if row < 3 { rnd() } else { 0.0 });
            }
            let (us, v, sweeps) = jacobi(&a);
            worst_sweeps = worst_sweeps.max(sweeps);
            let mut ours = [0.0f64; 6];
            for (m, o) in ours.iter_mut().enumerate() {
                *o = us.column(m).norm();
            }
            ours.sort_unstable_by(|x, y| y.total_cmp(x));
            let sv = a.svd(false, false).singular_values;
            let mut theirs = [0.0f64; 6];
            for (m, t) in theirs.iter_mut().enumerate() {
                *t = sv[m];
            }
            theirs.sort_unstable_by(|x, y| y.total_cmp(x));
            let scale = theirs[0].max(f64::MIN_POSITIVE);
            for (x, y) in ours.iter().zip(&theirs) {
                assert!(
                    (x - y).abs() <= 1e-11 * scale,
                    "rank {rank}: {ours:?} vs {theirs:?}"
                );
            }
            // A V = U Σ and V orthogonal.
            assert!((a * v - us).amax() <= 1e-11 * scale);
            assert!((v.transpose() * v - SMatrix::<f64, 6, 6>::identity()).amax() < 1e-12);
            assert!(sweeps < MAX_SWEEPS, "rank {rank}: {sweeps} sweeps");
        }
        assert!(worst_sweeps <= 12, "worst {worst_sweeps} sweeps");
    }

    fn twist(v: [f64; 6]) -> SVector<f64, 6> {
        SVector::<f64, 6>::from_row_slice(&v)
    }

    /// Camera pose after moving with body twist `vc` (camera axes) for time `h`.
    fn move_camera(t_bc: &Transform, vc: &SVector<f64, 6>, h: f64) -> Transform {
        let v = Vector3::new(vc[0], vc[1], vc[2]);
        let w = Vector3::new(vc[3], vc[4], vc[5]);
        Transform::new(
            t_bc.rot * rotation_exp(&(w * h)),
            t_bc.trans + t_bc.rot * v * h,
        )
    }

    #[test]
    fn log_exp_round_trip_including_near_pi() {
        for (axis, th) in [
            (Vector3::new(0.0, 0.6, 0.8), 0.9),
            (Vector3::new(1.0, 0.0, 0.0), 1e-8),
            (Vector3::new(0.36, 0.48, 0.8), 3.1),
            (Vector3::new(0.0, 0.0, 1.0), core::f64::consts::PI - 1e-9),
        ] {
            let r = axis_angle(&axis, th);
            let back = rotation_exp(&rotation_log(&r));
            assert!((back - r).norm() < 1e-8, "{axis:?} {th}");
        }
    }

    #[test]
    fn projection_and_interaction_match_finite_differences() {
        let cam = Pinhole::vga(1.0).unwrap();
        let p = Vector3::new(0.12, -0.07, 0.9);
        let j = projection_jacobian(&cam, &p);
        let h = 1e-6;
        for k in 0..3 {
            let mut dp = Vector3::zeros();
            dp[k] = h;
            let a = cam.project_unclipped(&(p + dp)).unwrap();
            let b = cam.project_unclipped(&(p - dp)).unwrap();
            for r in 0..2 {
                let fd = (a[r] - b[r]) / (2.0 * h);
                assert!(
                    (fd - j[(r, k)]).abs() < 1e-4 * (1.0 + fd.abs()),
                    "{fd} {}",
                    j[(r, k)]
                );
            }
        }
        // Still point, moving camera: pixel rate from two camera poses vs L V_c.
        let t_bc = Transform::new(
            axis_angle(&Vector3::new(0.0, 0.6, 0.8), 0.4),
            Vector3::new(0.3, 0.1, 0.5),
        );
        let p_b = t_bc.transform_point(&p);
        let vc = twist([0.2, -0.1, 0.3, 0.4, -0.5, 0.25]);
        let l = pixel_interaction(&cam, &p);
        let lp = position_interaction(&p);
        let h = 1e-6;
        let (a, b) = (move_camera(&t_bc, &vc, h), move_camera(&t_bc, &vc, -h));
        let pa = a.inverse().transform_point(&p_b);
        let pb = b.inverse().transform_point(&p_b);
        let ua = cam.project_unclipped(&pa).unwrap();
        let ub = cam.project_unclipped(&pb).unwrap();
        let pred = l * vc;
        let pred3 = lp * vc;
        for r in 0..2 {
            let fd = (ua[r] - ub[r]) / (2.0 * h);
            assert!(
                (fd - pred[r]).abs() < 1e-5 * (1.0 + fd.abs()),
                "pixel {r}: {fd} vs {}",
                pred[r]
            );
        }
        let fd3 = (pa - pb) / (2.0 * h);
        for r in 0..3 {
            assert!((fd3[r] - pred3[r]).abs() < 1e-7, "pos {r}");
        }
    }

    #[test]
    fn feature_rate_splits_into_camera_and_target_parts() {
        // Camera and target both move; the measured ṡ (finite differences of the pose feature)
        // equals L V_c + ∂s/∂t, and each part alone matches freezing the other motion.
        let t_bc0 = Transform::new(
            axis_angle(&Vector3::new(0.2, 0.9, 0.3).normalize(), 0.7),
            Vector3::new(0.8, 0.0, 1.2),
        );
        let t_bt0 = Transform::new(
            axis_angle(&Vector3::new(0.9, 0.1, 0.4).normalize(), 1.1),
            Vector3::new(1.1, 0.2, 1.0),
        );
        let vc = twist([0.3, -0.2, 0.1, 0.5, 0.2, -0.4]);
        let (vt_b, wt_b) = (Vector3::new(-0.4, 0.7, 0.2), Vector3::new(0.1, -0.6, 0.3));
        let target_at = |h: f64| {
            Transform::new(
                rotation_exp(&(wt_b * h)) * t_bt0.rot,
                t_bt0.trans + vt_b * h,
            )
        };
        let feature = |t_bc: &Transform, t_bt: &Transform| {
            let t_ct = t_bc.inverse().compose(t_bt);
            let r = rotation_log(&t_ct.rot);
            SVector::<f64, 6>::new(t_ct.trans.x, t_ct.trans.y, t_ct.trans.z, r.x, r.y, r.z)
        };
        let h = 1e-6;
        let t_ct0 = t_bc0.inverse().compose(&t_bt0);
        let l = pose_interaction(&t_ct0);
        let r_cb = t_bc0.rot.transpose();
        // The target origin's velocity relative to a still camera, in camera axes.
        let dsdt = pose_target_rate(&t_ct0, &(r_cb * vt_b), &(r_cb * wt_b));
        let both = (feature(&move_camera(&t_bc0, &vc, h), &target_at(h))
            - feature(&move_camera(&t_bc0, &vc, -h), &target_at(-h)))
            / (2.0 * h);
        let cam_only = (feature(&move_camera(&t_bc0, &vc, h), &t_bt0)
            - feature(&move_camera(&t_bc0, &vc, -h), &t_bt0))
            / (2.0 * h);
        let tgt_only =
            (feature(&t_bc0, &target_at(h)) - feature(&t_bc0, &target_at(-h))) / (2.0 * h);
        assert!(
            (cam_only - l * vc).norm() < 1e-6,
            "{cam_only} vs {}",
            l * vc
        );
        assert!((tgt_only - dsdt).norm() < 1e-6, "{tgt_only} vs {dsdt}");
        assert!((both - (l * vc + dsdt)).norm() < 1e-6);
        assert!((target_part(&both, &l, &vc) - dsdt).norm() < 1e-6);
    }

    #[test]
    fn damped_pinv_is_moore_penrose_when_well_conditioned_and_bounded_at_rank_loss() {
        let a = SMatrix::<f64, 3, 4>::from_row_slice(&[
            1.0, 2.0, 0.5, -1.0, 0.3, -0.7, 2.0, 0.1, -1.2, 0.4, 0.9, 1.5,
        ]);
        let sched = DampingSchedule::default();
        let (p, rep) = damped_pinv(&a, &sched);
        assert_eq!(rep.lambda, 0.0);
        assert_eq!(rep.rank, 3);
        // Moore–Penrose for full row rank: Aᵀ (A Aᵀ)⁻¹.
        let mp = a.transpose() * (a * a.transpose()).try_inverse().unwrap();
        assert!((p - mp).norm() < 1e-12, "{}", (p - mp).norm());
        let (pt, _) = damped_pinv(&a.transpose(), &sched);
        assert!((pt - mp.transpose()).norm() < 1e-12);
        // Penrose identities.
        assert!((a * p * a - a).norm() < 1e-12 && (p * a * p - p).norm() < 1e-12);
        // Rank-deficient: third row = first + second.
        let mut b = a;
        for c in 0..4 {
            b[(2, c)] = a[(0, c)] + a[(1, c)];
        }
        let (pb, rb) = damped_pinv(&b, &sched);
        assert_eq!(rb.rank, 2);
        assert!(rb.sigma_min < 1e-12);
        assert!((rb.lambda - sched.lambda_max).abs() < 1e-9);
        assert!(pb.norm() < 2.0 * (1.0 / (2.0 * sched.lambda_max)));
        assert!(pb.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn the_null_projector_is_i_minus_pinv_times_a_and_agrees_with_damped_pinv() {
        let a = SMatrix::<f64, 3, 4>::from_row_slice(&[
            1.0, 2.0, 0.5, -1.0, 0.3, -0.7, 2.0, 0.1, -1.2, 0.4, 0.9, 1.5,
        ]);
        let sched = DampingSchedule::default();
        let eye = SMatrix::<f64, 4, 4>::identity();
        for m in [a, a * 1e-3] {
            // Scaled down, the matrix is damped: the pseudo-inverse differs from A⁺, the
            // projector (from the rank) does not.
            let (p, rep) = damped_pinv(&m, &sched);
            let (p2, rep2, null) = damped_pinv_null(&m, &sched);
            assert_eq!(rep, rep2);
            assert!((p - p2).norm() < 1e-12 * p.norm());
            let mp = m.transpose() * (m * m.transpose()).try_inverse().unwrap();
            assert!((null - (eye - mp * m)).norm() < 1e-10, "{}", null);
            assert!((m * null).norm() < 1e-12 * m.norm());
        }
        // Tall: full column rank has no null space; a rank-2 4×3 has a 1-D one.
        let (_, _, n0) = damped_pinv_null(&a.transpose(), &sched);
        assert!(n0.norm() < 1e-12);
        let mut b = a.transpose();
        for r in 0..4 {
            b[(r, 2)] = b[(r, 0)] - 2.0 * b[(r, 1)];
        }
        let (_, rb, nb) = damped_pinv_null(&b, &sched);
        assert_eq!(rb.rank, 2);
        assert!(
            (nb.trace() - 1.0).abs() < 1e-9 && (b * nb).norm() < 1e-11 * b.norm(),
            "trace {} residual {:e}",
            nb.trace(),
            (b * nb).norm()
        );
    }

    #[test]
    fn camera_jacobian_matches_moving_frame() {
        let t_bf = Transform::new(
            axis_angle(&Vector3::new(0.0, 1.0, 0.0), 0.5),
            Vector3::new(1.0, 0.2, 1.1),
        );
        let t_fc = Transform::new(
            axis_angle(&Vector3::new(1.0, 0.0, 0.0), -0.3),
            Vector3::new(0.05, 0.0, 0.08),
        );
        // One "joint" that is a pure base-frame twist: linear (0.1, 0.2, −0.3), angular (0.4, 0, 0.2).
        let j = SMatrix::<f64, 6, 1>::from_column_slice(&[0.1, 0.2, -0.3, 0.4, 0.0, 0.2]);
        let jc = camera_jacobian(&j, &t_bf, &t_fc);
        let h = 1e-6;
        let w = Vector3::new(0.4, 0.0, 0.2);
        let v = Vector3::new(0.1, 0.2, -0.3);
        let flange_at =
            |s: f64| Transform::new(rotation_exp(&(w * s)) * t_bf.rot, t_bf.trans + v * s);
        let ca = flange_at(h).compose(&t_fc);
        let cb = flange_at(-h).compose(&t_fc);
        let c0 = t_bf.compose(&t_fc);
        let vel = c0.rot.transpose() * (ca.trans - cb.trans) / (2.0 * h);
        let dr = rotation_log(&(cb.rot.transpose() * ca.rot)) / (2.0 * h);
        for k in 0..3 {
            assert!((vel[k] - jc[(k, 0)]).abs() < 1e-7);
            assert!((dr[k] - jc[(k + 3, 0)]).abs() < 1e-7);
        }
    }
}
