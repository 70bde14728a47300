//! Kinematic visual servoing (KVS): the Jacobian-based laws that turn the target estimate and the
//! measured joint state into a desired joint velocity `q̇_d`.
//!
//! - [`jacobian_law`], the generic sliding law (3):
//!   `q̇_d = −(J_img J_rbt)⁺ (∂s/∂t + K φ(S₁))`, `S₁ = s − s*`, on the stereo pose feature
//!   `s = (p_ct, θu(R_ct))` (or its position part only, [`FeatureSet::Position`]) of the target in
//!   the camera frame. The product `J_img J_rbt` is inverted as one 6×N matrix by the damped SVD
//!   inverse of [`crate::imaging::damped_pinv`] (rather than the product of two inverses: one
//!   SVD, and the damping acts on the singular values of the map that is actually inverted).
//!   Exactly `ṡ = −K φ(S₁)` wherever that map has full row rank.
//! - [`tailored_law`], the 6-DOF form (9) for arms with a spherical wrist: J1..J3 from the 3×3
//!   wrist-point Jacobian, `q̇_{d,123} = J_p⁻¹ (ṗ_{W,tgt} + K φ(p_{W,tgt} − p_W))`, and J4..J6 by
//!   direct tracking of the estimated target orientation through the spherical-wrist solution
//!   ([`crate::wrist::ArmWrist::wrist_angles`]) with the target's angular velocity as
//!   feedforward.
//! - [`pose_law`], the same sliding law on the tool's 6-D pose error through the damped inverse
//!   of the manipulator Jacobian, with a null-space posture and joint-limit task on redundant
//!   arms: the law for any arm (offset wrists, 7 joints).
//! - `φ` is the identity (the linear law `K s`, gains in 1/s), or `sat(·/Φ)` (the sliding law with
//!   a boundary layer Φ, gains in m/s and rad/s; Φ = 0 is the pure `sign` law of (3)).
//! - [`KvsGains`] are diagonal in a chosen frame: in [`GainFrame::Target`] a smaller gain along the
//!   approach axis makes the hand first move with the target across it, then close in along it
//!   (the paper's Fig. 7).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

mod pose;
pub use pose::{null_space_task, pose_law, pose_law_about, tool_twist, PoseConfig};

use crate::data::Data;
use crate::imaging::{
    camera_jacobian, damped_inv3, damped_pinv, pose_interaction, pose_target_rate, rotation_log,
    Damping, DampingSchedule,
};
use crate::kinematics::{frame_pose, jacobian};
use crate::model::{FrameId, JointKind, Model};
use crate::spatial::Transform;
use crate::wrist::{ArmWrist, WristSolution};
use crate::FieldError;

/// The frame the diagonal gains are expressed in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(rename_all = "snake_case"))]
pub enum GainFrame {
    /// The robot base frame.
    #[default]
    Base,
    /// The (estimated) target frame: for a grasp frame whose z axis is the approach axis, the
    /// third gain acts along the approach.
    Target,
}

/// The convergence function `φ` of the law.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "std",
    serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)
)]
pub enum Switching {
    /// `K s`, as in (9): gains in 1/s.
    Linear,
    /// `K sat(s/Φ)`, the sliding law (3) with a boundary layer: gains in m/s (position) and
    /// rad/s (rotation); a width of 0 is the pure `sign` law (it chatters).
    BoundaryLayer {
        /// Φ of the position components (m), ≥ 0.
        position_width: f64,
        /// Φ of the rotation components (rad), ≥ 0.
        rotation_width: f64,
    },
}

/// Diagonal KVS gains `K_kvs` (units depend on [`Switching`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct KvsGains {
    /// Position gains along the three axes of `frame` (1/s, or m/s with a boundary layer).
    pub position: [f64; 3],
    /// Rotation gains (generic law only; 1/s, or rad/s with a boundary layer).
    pub rotation: [f64; 3],
    /// Frame of the diagonal.
    pub frame: GainFrame,
    /// Convergence function.
    pub switching: Switching,
}

impl Default for KvsGains {
    /// The sliding law with a boundary layer in the base frame: at most 0.35 m/s per axis,
    /// linear at 0.35/0.02 ≈ 17 1/s within 2 cm; rotation at most 1 rad/s, linear at 10 1/s
    /// within 0.1 rad. Fast where the error is small (the steady-state error is the velocity-estimate
    /// error over the gain), bounded where it is large (no torque burst on engagement).
    fn default() -> Self {
        Self {
            position: [0.35; 3],
            rotation: [1.0; 3],
            frame: GainFrame::Base,
            switching: Switching::BoundaryLayer {
                position_width: 0.02,
                rotation_width: 0.1,
            },
        }
    }
}

impl KvsGains {
    /// The linear law `K s` with `k` (1/s) on every position and rotation axis, base frame.
    pub fn linear(k: f64) -> Self {
        Self {
            position: [k; 3],
            rotation: [k; 3],
            frame: GainFrame::Base,
            switching: Switching::Linear,
        }
    }
}

fn check(ok: bool, field: &'static str, reason: &'static str) -> Result<(), FieldError> {
    if ok {
        Ok(())
    } else {
        Err(FieldError { field, reason })
    }
}

fn finite_nonneg(x: &[f64]) -> bool {
    x.iter().all(|v| v.is_finite() && *v >= 0.0)
}

impl KvsGains {
    /// Gains finite and ≥ 0, widths finite and ≥ 0.
    pub fn validate(&self) -> Result<(), FieldError> {
        check(
            finite_nonneg(&self.position),
            "gains.position",
            "must be finite and >= 0",
        )?;
        check(
            finite_nonneg(&self.rotation),
            "gains.rotation",
            "must be finite and >= 0",
        )?;
        if let Switching::BoundaryLayer {
            position_width,
            rotation_width,
        } = self.switching
        {
            check(
                finite_nonneg(&[position_width, rotation_width]),
                "gains.switching",
                "boundary-layer widths must be finite and >= 0",
            )?;
        }
        Ok(())
    }

    fn widths(&self) -> Option<(f64, f64)> {
        match self.switching {
            Switching::Linear => None,
            Switching::BoundaryLayer {
                position_width,
                rotation_width,
            } => Some((position_width, rotation_width)),
        }
    }

    /// `R diag(k) φ(Rᵀ e)` for the position part, with `r` the gain frame's axes in the axes `e`
    /// is expressed in.
    pub fn position_term(&self, r: &Matrix3<f64>, e: &Vector3<f64>) -> Vector3<f64> {
        shaped(&self.position, self.widths().map(|w| w.0), r, e)
    }

    /// The same for the rotation part.
    pub fn rotation_term(&self, r: &Matrix3<f64>, e: &Vector3<f64>) -> Vector3<f64> {
        shaped(&self.rotation, self.widths().map(|w| w.1), r, e)
    }
}

/// `φ(x)`: identity, `sat(x/Φ)`, or `sign(x)` for Φ = 0.
fn phi(x: f64, width: Option<f64>) -> f64 {
    match width {
        None => x,
        Some(w) if w > 0.0 => (x / w).clamp(-1.0, 1.0),
        Some(_) => {
            if x > 0.0 {
                1.0
            } else if x < 0.0 {
                -1.0
            } else {
                0.0
            }
        }
    }
}

fn shaped(k: &[f64; 3], width: Option<f64>, r: &Matrix3<f64>, e: &Vector3<f64>) -> Vector3<f64> {
    let ef = r.transpose() * e;
    let out = Vector3::new(
        k[0] * phi(ef.x, width),
        k[1] * phi(ef.y, width),
        k[2] * phi(ef.z, width),
    );
    r * out
}

/// The target as the laws see it: the VSDC estimate, base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetMotion {
    /// Target (grasp) pose `T_bt`.
    pub pose: Transform,
    /// Velocity of the target origin (m/s), base axes.
    pub velocity: Vector3<f64>,
    /// Angular velocity (rad/s), base axes.
    pub angular_velocity: Vector3<f64>,
    /// Acceleration of the target origin (m/s²), base axes (zero if the model has none).
    pub acceleration: Vector3<f64>,
}

impl TargetMotion {
    /// The same target with its velocity feedforward led by `lead` seconds (`v + lead · a`):
    /// the robot's velocity follows the command through the DSC filter and the actuation about
    /// `lead` late, so commanding the velocity the target will have then cancels the tracking
    /// error that lag causes (`≈ lead · a / K`). Only the feedforward is led: leading the pose
    /// too would add `K · lead · v` and put the robot ahead of the target.
    pub fn ahead(&self, lead: f64) -> Self {
        Self {
            velocity: self.velocity + self.acceleration * lead,
            ..*self
        }
    }

    /// Velocity (base axes) of a point fixed in the target frame at `local` (target axes).
    pub fn point_velocity(&self, local: &Vector3<f64>) -> Vector3<f64> {
        self.velocity + self.angular_velocity.cross(&(self.pose.rot * local))
    }
}

/// The feature vector of the generic law.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(rename_all = "snake_case"))]
pub enum FeatureSet {
    /// Stereo pose `(p_ct, θu(R_ct))`: 6 features.
    #[default]
    Pose,
    /// Position `p_ct` only: 3 features (arms with fewer than 6 joints, point sensors).
    Position,
}

/// What a law reports each tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LawReport {
    /// Position error the law regulates (m): `S₁`'s position part (camera axes) for the generic
    /// law, `p_{W,tgt} − p_W` (base axes) for the tailored one.
    pub position_error: Vector3<f64>,
    /// Rotation error (rad): `S₁`'s rotation part for the generic law; the angle-axis vector
    /// `log(R_tgt R_toolᵀ)` (base axes) for the tailored one.
    pub rotation_error: Vector3<f64>,
    /// How the inverse treated the Jacobian (the 6×N feature Jacobian, or the 3×3 wrist-point
    /// Jacobian).
    pub damping: Damping,
    /// Tailored law: the wrist solution was in its singular band.
    pub wrist_singular: bool,
    /// Tailored law: the wrist solution is outside the joint limits.
    pub wrist_out_of_limits: bool,
}

/// Settings of the generic law (3).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct JacobianConfig {
    /// The features.
    pub features: FeatureSet,
    /// Damping of the generalised inverse (units of the feature Jacobian: m/rad and 1).
    pub damping: DampingSchedule,
}

impl Default for JacobianConfig {
    fn default() -> Self {
        Self {
            features: FeatureSet::Pose,
            damping: DampingSchedule::default(),
        }
    }
}

/// The camera geometry the generic law needs, evaluated at the measured joints.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraGeometry {
    /// Frame the camera is fixed to.
    pub frame: FrameId,
    /// Camera pose in that frame.
    pub mount: Transform,
}

/// The generic Jacobian law (3). `data` must hold the forward kinematics at the measured `q`
/// ([`crate::kinematics::forward_kinematics`]). The goal is the robot's tool frame on the target
/// frame, i.e. `s* = features((T_tool,c)⁻¹)`. Writes `q̇_d` into `qd` and returns the report.
pub fn jacobian_law<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    camera: &CameraGeometry,
    cfg: &JacobianConfig,
    gains: &KvsGains,
    target: &TargetMotion,
    qd: &mut SVector<f64, N>,
) -> LawReport {
    let t_bf = frame_pose(model, data, camera.frame);
    let t_bc = t_bf.compose(&camera.mount);
    let t_tool = frame_pose(model, data, FrameId::Tool);
    let t_cb = t_bc.inverse();
    let t_ct = t_cb.compose(&target.pose);
    // Goal: tool on target ⇒ target in camera = (T_tool,c)⁻¹.
    let t_ct_goal = t_tool.inverse().compose(&t_bc).inverse();
    let s = features(&t_ct);
    let s_goal = features(&t_ct_goal);
    let e = s - s_goal;
    let l = pose_interaction(&t_ct);
    let jf = jacobian(model, data, camera.frame);
    let jc = camera_jacobian(&jf, &t_bf, &camera.mount);
    let mut a: SMatrix<f64, 6, N> = l * jc;
    let v_c = t_cb.rot * target.velocity;
    let w_c = t_cb.rot * target.angular_velocity;
    let mut rhs = pose_target_rate(&t_ct, &v_c, &w_c);
    // Gains in the target frame are target axes seen from the camera.
    let r = match gains.frame {
        GainFrame::Base => t_cb.rot,
        GainFrame::Target => t_ct.rot,
    };
    let ep = Vector3::new(e[0], e[1], e[2]);
    let er = Vector3::new(e[3], e[4], e[5]);
    let kp = gains.position_term(&r, &ep);
    let kr = gains.rotation_term(&r, &er);
    for k in 0..3 {
        rhs[k] += kp[k];
        rhs[k + 3] += kr[k];
    }
    if cfg.features == FeatureSet::Position {
        for k in 3..6 {
            rhs[k] = 0.0;
            for c in 0..N {
                a[(k, c)] = 0.0;
            }
        }
    }
    let (pinv, damping) = damped_pinv(&a, &cfg.damping);
    *qd = -(pinv * rhs);
    LawReport {
        position_error: ep,
        rotation_error: if cfg.features == FeatureSet::Pose {
            er
        } else {
            Vector3::zeros()
        },
        damping,
        wrist_singular: false,
        wrist_out_of_limits: false,
    }
}

fn features(t: &Transform) -> SVector<f64, 6> {
    let r = rotation_log(&t.rot);
    SVector::<f64, 6>::new(t.trans.x, t.trans.y, t.trans.z, r.x, r.y, r.z)
}

/// Settings of the tailored 6-DOF law (9).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct TailoredConfig {
    /// Convergence rate of J4..J6 onto the spherical-wrist solution (1/s). Large values approach
    /// direct tracking (`q_{456} = solution`); the target's angular velocity is fed forward.
    pub wrist_gain: f64,
    /// Damping of the 3×3 wrist-point Jacobian inverse (m) (exact inverse in the regular
    /// workspace, where `σ_min` is well above it).
    pub arm_damping: DampingSchedule,
    /// Damping of the wrist's angular Jacobian in the feedforward (1; J5 = 0 is its singularity).
    pub wrist_damping: DampingSchedule,
}

impl Default for TailoredConfig {
    fn default() -> Self {
        Self {
            wrist_gain: 40.0,
            arm_damping: DampingSchedule {
                epsilon: 0.02,
                lambda_max: 0.02,
                rank_tol: 1e-9,
            },
            wrist_damping: DampingSchedule {
                epsilon: 0.1,
                lambda_max: 0.1,
                rank_tol: 1e-9,
            },
        }
    }
}

impl TailoredConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), FieldError> {
        check(
            self.wrist_gain.is_finite() && self.wrist_gain >= 0.0,
            "tailored.wrist_gain",
            "must be finite and >= 0 (1/s)",
        )?;
        for (d, f) in [
            (&self.arm_damping, "tailored.arm_damping"),
            (&self.wrist_damping, "tailored.wrist_damping"),
        ] {
            check(
                finite_nonneg(&[d.epsilon, d.lambda_max, d.rank_tol]),
                f,
                "epsilon, lambda_max and rank_tol must be finite and >= 0",
            )?;
        }
        Ok(())
    }
}

/// The arm/wrist geometry the tailored law needs, derived once from the model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TailoredGeometry {
    /// The partition.
    pub arm_wrist: ArmWrist,
    /// The wrist point in the tool frame (constant for a spherical wrist) (m).
    pub wrist_in_tool: Vector3<f64>,
}

impl TailoredGeometry {
    /// From a 6-DOF model with a spherical wrist.
    pub fn new<const N: usize>(model: &Model<N>) -> Result<Self, crate::wrist::WristError> {
        let aw = ArmWrist::new(model)?;
        Ok(Self {
            arm_wrist: aw,
            wrist_in_tool: aw.wrist_in_tool(model),
        })
    }

    /// Wrist point of the robot (base frame) from the forward kinematics in `data`.
    pub fn wrist_point<const N: usize>(&self, data: &Data<N>) -> Vector3<f64> {
        data.x_world[2].transform_point(self.arm_wrist.wrist_point_local())
    }

    /// The target's wrist-point reference: where the wrist point is when the tool is on the
    /// target (base frame).
    pub fn target_wrist_point(&self, target: &Transform) -> Vector3<f64> {
        target.transform_point(&self.wrist_in_tool)
    }
}

/// The tailored law (9) for a 6-DOF arm with a spherical wrist (`N` must be 6; for any other `N`
/// the output is zero). `data` must hold the forward kinematics at the measured `q`. Writes
/// `q̇_d` into `qd`.
pub fn tailored_law<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    geom: &TailoredGeometry,
    cfg: &TailoredConfig,
    gains: &KvsGains,
    target: &TargetMotion,
    q: &SVector<f64, N>,
    qd: &mut SVector<f64, N>,
) -> LawReport {
    tailored_law_with_arm_rates(model, data, geom, cfg, gains, target, q, None, qd)
}

/// [`tailored_law`] with the wrist's feedforward taken against the J1..J3 rates `arm_rates`
/// (rad/s) instead of the law's own J1..J3 command: for when something else drives J1..J3
/// (the optimal law's plan, or rest while it is pending). The wrist cancels the angular
/// velocity the arm gives the tool, `J_w⁻¹ (ω_tgt − ω_arm(q̇₁₂₃))`; against a J1..J3 command
/// that is not applied it spins by the difference (with a large position gain and the first,
/// far-off estimate, away from the target). `qd[0..3]` is still the law's own J1..J3 command.
#[allow(clippy::too_many_arguments)]
pub fn tailored_law_with_arm_rates<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    geom: &TailoredGeometry,
    cfg: &TailoredConfig,
    gains: &KvsGains,
    target: &TargetMotion,
    q: &SVector<f64, N>,
    arm_rates: Option<&Vector3<f64>>,
    qd: &mut SVector<f64, N>,
) -> LawReport {
    *qd = SVector::zeros();
    if N != 6 {
        return LawReport::default();
    }
    // J1..J3: the wrist point.
    let w = geom.wrist_point(data);
    let w_tgt = geom.target_wrist_point(&target.pose);
    let v_tgt = target.point_velocity(&geom.wrist_in_tool);
    let e = w_tgt - w;
    let r = match gains.frame {
        GainFrame::Base => Matrix3::identity(),
        GainFrame::Target => target.pose.rot,
    };
    let v_cmd = v_tgt + gains.position_term(&r, &e);
    let jp = crate::wrist::point_jacobian(model, &data.x_world[..3], &w);
    let mut w_arm = Vector3::zeros();
    let (jp_inv, damping) = damped_inv3(&jp, &cfg.arm_damping);
    let qd123 = jp_inv * v_cmd;
    let applied = arm_rates.unwrap_or(&qd123);
    for j in 0..3 {
        qd[j] = qd123[j];
        if model.joint(j).kind == JointKind::Revolute {
            w_arm += data.x_world[j].rot * model.joint(j).axis * applied[j];
        }
    }
    // J4..J6: the spherical-wrist solution for the target rotation, tracked at `wrist_gain` with
    // the angular velocity the target demands of the wrist as feedforward.
    let q1 = data.x_world[2].rot;
    let current = [q[3], q[4], q[5]];
    let sol: WristSolution = geom.arm_wrist.wrist_angles(&q1, &target.pose.rot, &current);
    let mut jw = Matrix3::zeros();
    for k in 0..3 {
        jw.set_column(k, &(data.x_world[3 + k].rot * model.joint(3 + k).axis));
    }
    let (jw_inv, _) = damped_inv3(&jw, &cfg.wrist_damping);
    let ff = jw_inv * (target.angular_velocity - w_arm);
    for k in 0..3 {
        qd[3 + k] = ff[k] + cfg.wrist_gain * (sol.q[k] - current[k]);
    }
    let tool = frame_pose(model, data, FrameId::Tool);
    LawReport {
        position_error: e,
        rotation_error: crate::spatial::pose_error(&tool, &target.pose).1,
        damping,
        wrist_singular: sol.singular,
        wrist_out_of_limits: !sol.within_limits,
    }
}
