//! The anthropomorphic-arm + spherical-wrist partition of a 6-DOF arm (paper section II.B).
//!
//! - The **wrist point** W, where the J4, J5, J6 axes meet, depends on J1..J3 only; its position
//!   and 3×3 Jacobian `J_rbt,p` come from the first three joints ([`ArmWrist::wrist_point`],
//!   [`ArmWrist::wrist_jacobian`]).
//! - **Closed-form inverse kinematics** of W for J1..J3 for arms whose J1 axis is perpendicular to
//!   the parallel J2, J3 axes (shoulder and lateral offsets allowed), with the shoulder
//!   (front/back) and elbow (up/down) branch chosen ([`ArmWrist::inverse_position`]).
//! - The **spherical-wrist solution**: given the arm rotation `Q1` (link 3 at the current J1..J3)
//!   and a desired tool rotation `Q2`, the J4..J6 angles with `Q1 R4 R5 R6 C = Q2`. For the
//!   M-16iB (axes x, y, x) this is a proper Euler (1-2-1) decomposition; wrists with three mutually
//!   perpendicular axes give the paper's 1-2-3 sequence. Both are solved by the same Paden–Kahan
//!   subproblems for any two non-parallel intersecting axes, with the branch nearest the current
//!   angles chosen and a defined behaviour at the singularity ([`ArmWrist::wrist_angles`]).

use core::f64::consts::PI;
use core::fmt;

use nalgebra::{ComplexField, Matrix3, SVector, Vector3};

use crate::data::Data;
use crate::model::{JointKind, Model};
use crate::spatial::{axis_angle, Transform};

/// Why an [`ArmWrist`] cannot be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WristError {
    /// J4..J6 must be revolute.
    NotRevolute {
        /// Offending joint (0-based).
        joint: usize,
    },
    /// The J4, J5 and J6 axes do not meet in one point; `distance` (m) is the miss.
    AxesDoNotIntersect {
        /// Distance between the axes (m).
        distance: f64,
    },
    /// Two consecutive wrist axes are parallel.
    ParallelAxes,
    /// The arm/wrist partition needs exactly six joints.
    NotSixAxis {
        /// Joints of the model.
        dof: usize,
    },
}

impl fmt::Display for WristError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WristError::NotRevolute { joint } => {
                write!(f, "joint {joint} of the wrist is not revolute")
            }
            WristError::AxesDoNotIntersect { distance } => {
                write!(f, "wrist axes J4..J6 do not intersect (miss {distance:e} m): not a spherical wrist")
            }
            WristError::ParallelAxes => write!(f, "consecutive wrist axes are parallel"),
            WristError::NotSixAxis { dof } => {
                write!(
                    f,
                    "the arm/spherical-wrist partition needs 6 joints, the model has {dof}"
                )
            }
        }
    }
}

impl core::error::Error for WristError {}

/// Why wrist-point inverse kinematics has no answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IkError {
    /// The model's J1..J3 do not have the structure the closed form needs
    /// (J1 ⟂ J2, J2 ∥ J3, all revolute).
    NoClosedForm,
    /// The point is out of reach; `margin` (m) is how far (positive = outside).
    Unreachable {
        /// Distance outside the reachable set (m).
        margin: f64,
    },
    /// A solution exists but violates a joint position limit.
    JointLimit {
        /// Offending joint (0-based).
        joint: usize,
    },
    /// The target is not finite.
    NonFinite,
}

impl fmt::Display for IkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IkError::NoClosedForm => write!(
                f,
                "J1..J3 have no closed-form wrist-point inverse kinematics"
            ),
            IkError::Unreachable { margin } => {
                write!(f, "wrist point out of reach by {margin:.4} m")
            }
            IkError::JointLimit { joint } => {
                write!(f, "solution violates the limits of joint {joint}")
            }
            IkError::NonFinite => write!(f, "target is not finite"),
        }
    }
}

impl core::error::Error for IkError {}

/// Shoulder branch of the wrist-point inverse kinematics.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shoulder {
    /// Wrist point in front of the J1 axis (the usual working posture).
    Front,
    /// Reaching back over the J1 axis.
    Back,
}

/// Elbow branch of the wrist-point inverse kinematics.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Elbow {
    /// Elbow (J3 axis) above the line from shoulder to wrist point.
    Up,
    /// Elbow below it.
    Down,
}

/// A configuration branch for [`ArmWrist::inverse_position`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArmBranch {
    /// Shoulder branch.
    pub shoulder: Shoulder,
    /// Elbow branch.
    pub elbow: Elbow,
}

impl ArmBranch {
    /// Front shoulder, elbow up: the M-16iB's normal posture.
    pub const FRONT_UP: Self = Self {
        shoulder: Shoulder::Front,
        elbow: Elbow::Up,
    };
}

/// Result of [`ArmWrist::wrist_angles`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WristSolution {
    /// J4, J5, J6 (rad).
    pub q: [f64; 3],
    /// The wrist was within the singular band (J4 held at its current value; J6 takes the
    /// combined J4 + J6 rotation).
    pub singular: bool,
    /// All three angles are within the position limits.
    pub within_limits: bool,
    /// Angle (rad) of the rotation between the achieved and the desired tool rotation (≈ 0 except
    /// in the singular band).
    pub residual: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Planar {
    o1: Vector3<f64>,
    u0: Vector3<f64>,
    y0: Vector3<f64>,
    z0: Vector3<f64>,
    lateral: f64,
    shoulder: [f64; 2],
    l2: f64,
    l3: f64,
    phi2: f64,
    phi3: f64,
    s2: f64,
    s3: f64,
}

/// Arm/wrist partition of a 6-DOF model with a spherical wrist. Build once from the model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmWrist {
    /// Wrist point in the frame of link 3 (index 2) (m).
    wrist_local: Vector3<f64>,
    /// Wrist axes in the link-3 frame at zero wrist angles.
    b: [Vector3<f64>; 3],
    /// Link-3 frame → tool frame rotation at zero wrist angles.
    c: Matrix3<f64>,
    limits: [(f64, f64); 3],
    planar: Option<Planar>,
    /// Singular band: `sin` of the angle between J4 and J6 below which J4 is held (default 1e-3).
    pub singular_threshold: f64,
}

fn wrap(a: f64) -> f64 {
    let mut x = a % (2.0 * PI);
    if x > PI {
        x -= 2.0 * PI;
    } else if x <= -PI {
        x += 2.0 * PI;
    }
    x
}

/// Angle (rad) about unit `k` that rotates `x` onto `y` (Paden–Kahan subproblem 1, projected).
fn angle_about(k: &Vector3<f64>, x: &Vector3<f64>, y: &Vector3<f64>) -> f64 {
    let xp = x - k * k.dot(x);
    let yp = y - k * k.dot(y);
    crate::math::atan2(k.dot(&xp.cross(&yp)), xp.dot(&yp))
}

fn any_perpendicular(k: &Vector3<f64>) -> Vector3<f64> {
    let t = if k.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let p = k.cross(&t);
    p / p.norm()
}

/// Rotation angle of `r` (rad), accurate near zero (atan2 of the skew and symmetric parts).
fn rotation_angle(r: &Matrix3<f64>) -> f64 {
    let s = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    )
    .norm()
        * 0.5;
    let c = (r.trace() - 1.0) * 0.5;
    crate::math::atan2(s, c)
}

impl ArmWrist {
    /// Derives the partition from a 6-DOF model (J4..J6 must form a spherical wrist). Generic in
    /// `N` so generic code can ask; any `N` other than 6 is [`WristError::NotSixAxis`].
    pub fn new<const N: usize>(model: &Model<N>) -> Result<Self, WristError> {
        if N != 6 {
            return Err(WristError::NotSixAxis { dof: N });
        }
        for j in 3..6 {
            if model.joint(j).kind != JointKind::Revolute {
                return Err(WristError::NotRevolute { joint: j });
            }
        }
        // Wrist chain at zero wrist angles, in the link-3 frame.
        let t34 = model.joint(3).origin;
        let t35 = t34.compose(&model.joint(4).origin);
        let t36 = t35.compose(&model.joint(5).origin);
        let b4 = t34.rot * model.joint(3).axis;
        let b5 = t35.rot * model.joint(4).axis;
        let b6 = t36.rot * model.joint(5).axis;
        if b4.cross(&b5).norm() < 1e-9 || b5.cross(&b6).norm() < 1e-9 {
            return Err(WristError::ParallelAxes);
        }
        // Closest point of the J4 and J5 lines.
        let (p4, p5) = (t34.trans, t35.trans);
        let n = b4.cross(&b5);
        let w0 = p5 - p4;
        let s = w0.cross(&b5).dot(&n) / n.norm_squared();
        let t = w0.cross(&b4).dot(&n) / n.norm_squared();
        let c4 = p4 + b4 * s;
        let c5 = p5 + b5 * t;
        let w = (c4 + c5) * 0.5;
        let miss45 = (c4 - c5).norm();
        let miss6 = (w - t36.trans).cross(&b6).norm();
        let miss = miss45.max(miss6);
        if miss > 1e-6 {
            return Err(WristError::AxesDoNotIntersect { distance: miss });
        }
        let c = (t36.compose(model.tool())).rot;
        let limits = core::array::from_fn(|k| {
            let l = model.joint(3 + k).limits;
            (l.lower, l.upper)
        });
        let mut aw = Self {
            wrist_local: w,
            b: [b4, b5, b6],
            c,
            limits,
            planar: None,
            singular_threshold: 1e-3,
        };
        aw.planar = aw.planar_geometry(model);
        Ok(aw)
    }

    fn planar_geometry<const N: usize>(&self, model: &Model<N>) -> Option<Planar> {
        if (0..3).any(|j| model.joint(j).kind != JointKind::Revolute) {
            return None;
        }
        let mut d = Data::<N>::new_empty();
        crate::kinematics::forward_kinematics(model, &mut d, &SVector::zeros());
        let z = |j: usize| d.x_world[j].rot * model.joint(j).axis;
        let (z1, z2, z3) = (z(0), z(1), z(2));
        if z1.dot(&z2).abs() > 1e-9 || z2.cross(&z3).norm() > 1e-9 {
            return None;
        }
        let o1 = d.x_world[0].trans;
        let y0 = z2;
        let z0 = z1;
        let u0 = y0.cross(&z0);
        let pl = |p: Vector3<f64>| {
            let r = p - o1;
            [r.dot(&u0), r.dot(&z0), r.dot(&y0)]
        };
        let s = pl(d.x_world[1].trans);
        let e = pl(d.x_world[2].trans);
        let w = pl(d.x_world[2].transform_point(&self.wrist_local));
        let l2 = ((e[0] - s[0]).powi(2) + (e[1] - s[1]).powi(2)).sqrt();
        let l3 = ((w[0] - e[0]).powi(2) + (w[1] - e[1]).powi(2)).sqrt();
        if l2 < 1e-9 || l3 < 1e-9 {
            return None;
        }
        Some(Planar {
            o1,
            u0,
            y0,
            z0,
            lateral: w[2],
            shoulder: [s[0], s[1]],
            l2,
            l3,
            phi2: crate::math::atan2(e[1] - s[1], e[0] - s[0]),
            phi3: crate::math::atan2(w[1] - e[1], w[0] - e[0]),
            s2: 1.0,
            s3: z3.dot(&y0).signum(),
        })
    }

    /// The wrist point in the frame of link 3 (m).
    pub fn wrist_point_local(&self) -> &Vector3<f64> {
        &self.wrist_local
    }

    /// The wrist point in the tool frame (m): constant for a spherical wrist, so the wrist point
    /// that puts the tool on a pose `T` is `T · wrist_in_tool`.
    pub fn wrist_in_tool<const N: usize>(&self, model: &Model<N>) -> Vector3<f64> {
        let mut d = Data::<N>::new_empty();
        crate::kinematics::forward_kinematics(model, &mut d, &SVector::zeros());
        let tool = crate::kinematics::frame_pose(model, &d, crate::model::FrameId::Tool);
        let w = d.x_world[2].transform_point(&self.wrist_local);
        tool.inverse().transform_point(&w)
    }

    /// Whether the closed-form wrist-point IK is available for this model.
    pub fn has_closed_form_ik(&self) -> bool {
        self.planar.is_some()
    }

    /// Pose of link 3 from J1..J3 only (the other entries of `q` are ignored).
    pub fn arm_pose<const N: usize>(&self, model: &Model<N>, q: &[f64; 3]) -> Transform {
        arm_poses(model, q)[2]
    }

    /// Arm rotation `Q1` (link 3 frame in the base) from J1..J3.
    pub fn arm_rotation<const N: usize>(&self, model: &Model<N>, q: &[f64; 3]) -> Matrix3<f64> {
        self.arm_pose(model, q).rot
    }

    /// Wrist-point position in the base frame (m) from J1..J3.
    pub fn wrist_point<const N: usize>(&self, model: &Model<N>, q: &[f64; 3]) -> Vector3<f64> {
        self.arm_pose(model, q).transform_point(&self.wrist_local)
    }

    /// The 3×3 wrist-point Jacobian `J_rbt,p` (`ṗ_W = J q̇_{1..3}`), base axes.
    pub fn wrist_jacobian<const N: usize>(&self, model: &Model<N>, q: &[f64; 3]) -> Matrix3<f64> {
        let poses = arm_poses(model, q);
        let p = poses[2].transform_point(&self.wrist_local);
        point_jacobian(model, &poses, &p)
    }

    /// Closed-form J1..J3 placing the wrist point at `p` (base frame, m) on `branch`.
    /// Angles are wrapped into the joint limits where possible.
    pub fn inverse_position<const N: usize>(
        &self,
        model: &Model<N>,
        p: &Vector3<f64>,
        branch: ArmBranch,
    ) -> Result<[f64; 3], IkError> {
        if !p.iter().all(|x| x.is_finite()) {
            return Err(IkError::NonFinite);
        }
        let g = self.planar.as_ref().ok_or(IkError::NoClosedForm)?;
        let r = p - g.o1;
        let (px, py, h) = (r.dot(&g.u0), r.dot(&g.y0), r.dot(&g.z0));
        let rh2 = px * px + py * py;
        let d = g.lateral;
        if rh2 < d * d {
            return Err(IkError::Unreachable {
                margin: d.abs() - rh2.sqrt(),
            });
        }
        let rho_abs = (rh2 - d * d).sqrt();
        let rho = match branch.shoulder {
            Shoulder::Front => rho_abs,
            Shoulder::Back => -rho_abs,
        };
        let q1 = crate::math::atan2(py, px) - crate::math::atan2(d, rho);
        let dx = rho - g.shoulder[0];
        let dz = h - g.shoulder[1];
        let dist2 = dx * dx + dz * dz;
        let cos_d = (dist2 - g.l2 * g.l2 - g.l3 * g.l3) / (2.0 * g.l2 * g.l3);
        if !(-1.0..=1.0).contains(&cos_d) {
            let dist = dist2.sqrt();
            let margin = if cos_d > 1.0 {
                dist - (g.l2 + g.l3)
            } else {
                (g.l2 - g.l3).abs() - dist
            };
            return Err(IkError::Unreachable { margin });
        }
        let delta_abs = crate::math::acos(cos_d);
        let solve = |delta: f64| {
            let psi2 = crate::math::atan2(dz, dx)
                - crate::math::atan2(g.l3 * delta.sin(), g.l2 + g.l3 * delta.cos());
            let psi3 = psi2 + delta;
            let q2 = g.s2 * (g.phi2 - psi2);
            let q3 = g.s3 * (g.phi3 - g.s2 * q2 - psi3);
            // Elbow height above the shoulder-wrist line (sign), in the arm plane.
            let ex = g.l2 * psi2.cos();
            let ez = g.l2 * psi2.sin();
            let side = dx * ez - dz * ex; // > 0: elbow to the left of S→W
            (q2, q3, side)
        };
        let (a2, a3, side_a) = solve(delta_abs);
        let (b2, b3, _) = solve(-delta_abs);
        // "Up" = elbow on the upper side of the shoulder→wrist line, seen with the arm reaching
        // forward (for the back branch the plane is mirrored).
        let left_is_up = rho >= 0.0;
        let a_is_up = (side_a > 0.0) == left_is_up;
        let (q2, q3) = match (branch.elbow, a_is_up) {
            (Elbow::Up, true) | (Elbow::Down, false) => (a2, a3),
            _ => (b2, b3),
        };
        let mut q = [q1, q2, q3];
        for j in 0..3 {
            let l = model.joint(j).limits;
            q[j] = fit_limits(q[j], l.lower, l.upper).ok_or(IkError::JointLimit { joint: j })?;
        }
        Ok(q)
    }

    /// The full inverse kinematics of the tool pose `tool` (base frame): the closed-form J1..J3
    /// placing the wrist point (nearest `near`'s J1..J3, or the front/up branch when `near` is
    /// all zeros), then the spherical-wrist solution nearest `near`'s J4..J6.
    pub fn inverse_kinematics<const N: usize>(
        &self,
        model: &Model<N>,
        tool: &Transform,
        near: &[f64; 6],
    ) -> Result<[f64; 6], IkError> {
        // Wrist point = tool origin minus the wrist→tool offset, which is fixed in the tool frame.
        let w = tool.transform_point(&self.wrist_in_tool(model));
        let q3 = if near.iter().all(|x| *x == 0.0) {
            self.inverse_position(model, &w, ArmBranch::FRONT_UP)
        } else {
            self.inverse_position_nearest(model, &w, &[near[0], near[1], near[2]])
        }?;
        let s = self.wrist_angles(
            &self.arm_rotation(model, &q3),
            &tool.rot,
            &[near[3], near[4], near[5]],
        );
        Ok([q3[0], q3[1], q3[2], s.q[0], s.q[1], s.q[2]])
    }

    /// Of the four branches, the valid solution nearest `current` (Euclidean in joint space).
    pub fn inverse_position_nearest<const N: usize>(
        &self,
        model: &Model<N>,
        p: &Vector3<f64>,
        current: &[f64; 3],
    ) -> Result<[f64; 3], IkError> {
        let mut best: Option<([f64; 3], f64)> = None;
        let mut last_err = IkError::NoClosedForm;
        for shoulder in [Shoulder::Front, Shoulder::Back] {
            for elbow in [Elbow::Up, Elbow::Down] {
                match self.inverse_position(model, p, ArmBranch { shoulder, elbow }) {
                    Ok(mut q) => {
                        for j in 0..3 {
                            let l = model.joint(j).limits;
                            q[j] =
                                nearest_within(q[j], current[j], l.lower, l.upper).unwrap_or(q[j]);
                        }
                        let d: f64 = (0..3).map(|j| (q[j] - current[j]).powi(2)).sum();
                        if best.is_none_or(|(_, bd)| d < bd) {
                            best = Some((q, d));
                        }
                    }
                    Err(e) => last_err = e,
                }
            }
        }
        best.map(|(q, _)| q).ok_or(last_err)
    }

    /// J4..J6 that give the tool rotation `q2` (base frame) with the arm rotation `q1`
    /// ([`Self::arm_rotation`]), nearest to `current` (rad).
    ///
    /// Two wrist branches exist (J5 flipped); each angle is unwrapped by multiples of 2π toward
    /// `current` inside the limits, and the branch with the smaller joint-space distance wins.
    /// In the singular band (J4 and J6 axes within [`Self::singular_threshold`] of parallel) J4 is
    /// held at `current[0]` and J5, J6 solved from it: the result is continuous and bounded, and
    /// `singular` is set.
    pub fn wrist_angles(
        &self,
        q1: &Matrix3<f64>,
        q2: &Matrix3<f64>,
        current: &[f64; 3],
    ) -> WristSolution {
        let [b4, b5, b6] = self.b;
        let rd = q1.transpose() * q2 * self.c.transpose();
        let v = rd * b6;
        let c = b4.dot(&b5);
        let n = b4.cross(&b5);
        let a4v = b4.dot(&v);
        let a5p = b5.dot(&b6);
        let den = 1.0 - c * c;
        let alpha = (a4v - c * a5p) / den;
        let beta = (a5p - c * a4v) / den;
        let g2 = ((1.0 - alpha * alpha - beta * beta - 2.0 * alpha * beta * c) / n.norm_squared())
            .max(0.0);
        let gamma = g2.sqrt();
        let mut best: Option<(WristSolution, f64)> = None;
        for sgn in [1.0, -1.0] {
            let z = b4 * alpha + b5 * beta + n * (gamma * sgn);
            let sing = z.cross(&b4).norm() < self.singular_threshold;
            let (q4, q5) = if sing {
                let q4 = current[0];
                let target = axis_angle(&b4, -q4) * v;
                (q4, angle_about(&b5, &b6, &target))
            } else {
                (angle_about(&b4, &z, &v), angle_about(&b5, &b6, &z))
            };
            let rest = axis_angle(&b5, -q5) * axis_angle(&b4, -q4) * rd;
            let w = any_perpendicular(&b6);
            let q6 = angle_about(&b6, &w, &(rest * w));
            let raw = [q4, q5, q6];
            let mut q = [0.0; 3];
            let mut within = true;
            for k in 0..3 {
                let (lo, hi) = self.limits[k];
                match nearest_within(raw[k], current[k], lo, hi) {
                    Some(x) => q[k] = x,
                    None => {
                        within = false;
                        q[k] = current[k] + wrap(raw[k] - current[k]);
                    }
                }
            }
            let achieved = axis_angle(&b4, q[0]) * axis_angle(&b5, q[1]) * axis_angle(&b6, q[2]);
            let residual = rotation_angle(&(achieved.transpose() * rd));
            let dist: f64 = (0..3).map(|k| (q[k] - current[k]).powi(2)).sum::<f64>()
                + if within { 0.0 } else { 1e6 };
            let sol = WristSolution {
                q,
                singular: sing,
                within_limits: within,
                residual,
            };
            if best.is_none_or(|(_, bd)| dist < bd) {
                best = Some((sol, dist));
            }
        }
        // Both candidates are always produced, so `best` is set.
        best.map(|(s, _)| s).unwrap_or(WristSolution {
            q: *current,
            singular: true,
            within_limits: false,
            residual: PI,
        })
    }

    /// Tool rotation (base frame) for arm rotation `q1` and wrist angles `q_wrist`: the forward map
    /// that [`Self::wrist_angles`] inverts.
    pub fn tool_rotation(&self, q1: &Matrix3<f64>, q_wrist: &[f64; 3]) -> Matrix3<f64> {
        q1 * axis_angle(&self.b[0], q_wrist[0])
            * axis_angle(&self.b[1], q_wrist[1])
            * axis_angle(&self.b[2], q_wrist[2])
            * self.c
    }
}

/// World poses of links 1..3 from J1..J3 alone.
fn arm_poses<const N: usize>(model: &Model<N>, q: &[f64; 3]) -> [Transform; 3] {
    let mut poses = [Transform::IDENTITY; 3];
    let mut x = Transform::IDENTITY;
    for j in 0..3 {
        x = x.compose(&model.joint(j).transform(q[j]));
        poses[j] = x;
    }
    poses
}

/// The 3×3 Jacobian of the base-frame point `p` carried by the first three joints, from
/// their world poses (`poses[j]`: joint `j`'s frame after its motion): column `j` is
/// `z_j × (p − o_j)` for a revolute joint and `z_j` for a prismatic one (`z_j` the joint axis in
/// the base frame). The wrist-point Jacobian `J_p` of (9).
pub fn point_jacobian<const N: usize>(
    model: &Model<N>,
    poses: &[Transform],
    p: &Vector3<f64>,
) -> Matrix3<f64> {
    let mut jac = Matrix3::zeros();
    for (j, x) in poses.iter().enumerate().take(3.min(N)) {
        let z = x.rot * model.joint(j).axis;
        let col = match model.joint(j).kind {
            JointKind::Revolute => z.cross(&(p - x.trans)),
            JointKind::Prismatic => z,
        };
        jac.set_column(j, &col);
    }
    jac
}

/// `x + 2πk` inside `[lo, hi]` nearest to zero-offset `x` itself, or `None`.
fn fit_limits(x: f64, lo: f64, hi: f64) -> Option<f64> {
    let w = wrap(x);
    nearest_within(w, 0.0, lo, hi)
}

/// The value `x + 2πk` nearest `reference` within `[lo, hi]`, or `None` if no shift fits.
fn nearest_within(x: f64, reference: f64, lo: f64, hi: f64) -> Option<f64> {
    let base = reference + wrap(x - reference);
    let mut best: Option<f64> = None;
    for k in -2i32..=2 {
        let c = base + 2.0 * PI * k as f64;
        if c >= lo - 1e-12
            && c <= hi + 1e-12
            && best.is_none_or(|b| (c - reference).abs() < (b - reference).abs())
        {
            best = Some(c);
        }
    }
    best
}
