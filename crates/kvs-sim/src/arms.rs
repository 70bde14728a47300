//! The main task on the arms people buy: the swinging workpiece of [`Scenario::m16ib_swinging`]
//! tracked by a Universal Robots UR10 (offset wrist) and a Franka Panda (7 joints), each with an
//! eye-in-hand camera, placed in the arm's own workspace.
//!
//! The workpiece is the same pendulum (1.0 m rope, 0.3 rad, 0.5 Hz, the grasp 0.1 m below the
//! rope's end, approach axis forward and 45° down) with its rest point moved into reach:
//! 0.80 m in front of the UR10 at 0.50 m height, 0.55 m in front of the Panda at 0.40 m. The
//! arm starts at rest 0.35 m behind the grasp along the approach axis, 8 cm to the side and
//! turned 10° about the vertical, as on the M-16iB. The start comes from [`inverse_kinematics`]
//! (any arm; damped Newton with the redundant arm's null-space posture).
//!
//! Both arms drive every joint through a harmonic drive (ratio 101 on the UR10, 100 on the
//! Panda), which example-robot-data's URDFs leave out (no gear, rotor or friction), and whose
//! rotor inertia dominates a light wrist's: without it an unknown 3 kg payload is 20× the
//! UR10's modelled J5 inertia and no fixed-gain computed-torque loop stays stable on it. The
//! scenarios add drives ([`with_drives`]) sized like the M-16iB preset's, from its figures: the
//! rotor alone accelerates at [`ROTOR_ACCELERATION`] at the joint's torque limit, viscous
//! friction is 2 % and Coulomb friction 3 % of the torque limit per rad/s and at any speed
//! (the M-16iB's 1–6 % band); the link torque limits stay the URDF's. These values are chosen,
//! not identified: the vendors publish neither.
//!
//! The plant is the paper's ([`PlantConfig::paper`]: 5 % heavier links, friction 1.3×/0.8× of
//! the model's, saturation, one tick of actuation delay, a 17-bit encoder) with the gear
//! flexibility at 15 Hz (the window-up floor of 0.05 rad) as on the M-16iB.

use kvs_core::imaging::{damped_pinv_null, DampingSchedule};
use kvs_core::kinematics::{forward_kinematics, frame_pose, jacobian};
use kvs_core::kvs::{null_space_task, PoseConfig};
use kvs_core::nalgebra::{SMatrix, SVector, Vector3};
use kvs_core::spatial::{pose_error, rpy_to_matrix};
use kvs_core::{presets, Data, FrameId, Model, Transform};

use crate::camera::CameraConfig;
use crate::plant::PlantConfig;
use crate::scenario::Scenario;
use crate::target::{Pendulum, PendulumConfig, Target};
use crate::SimError;

/// Joint acceleration (rad/s²) the reflected rotor inertia alone gets from the joint's
/// torque limit: the M-16iB preset's span 170 (J1) to 500 (J6) rad/s².
pub const ROTOR_ACCELERATION: f64 = 250.0;

/// `model` with harmonic drives of ratio `gear` on every joint: rotor inertia for
/// [`ROTOR_ACCELERATION`], friction 2 % (viscous, per rad/s) and 3 % (Coulomb) of each joint's
/// torque limit, the motor torque limit the link limit over the ratio.
pub fn with_drives<const N: usize>(model: Model<N>, gear: f64) -> Result<Model<N>, SimError> {
    let limits = model.link_torque_limits();
    let mut m = model;
    for (i, &tau) in limits.iter().enumerate() {
        let d = kvs_core::model::Drive {
            gear_ratio: gear,
            rotor_inertia: tau / ROTOR_ACCELERATION / (gear * gear),
            viscous: 0.02 * tau,
            coulomb: 0.03 * tau,
            motor_torque_limit: tau / gear,
        };
        m = m.with_drive(i, d)?;
    }
    Ok(m)
}

/// Where an arm meets the workpiece: the pieces of its scenario that depend on the arm.
#[derive(Clone, Copy, Debug)]
pub struct ArmSetup<const N: usize> {
    /// Name for logs (`ur10`, `panda`).
    pub name: &'static str,
    /// The controller's model with the gripper's TCP as its tool frame.
    pub model: Model<N>,
    /// The camera in the tool frame.
    pub camera_mount: Transform,
    /// The grasp point at rest (base frame, m).
    pub rest: Vector3<f64>,
    /// The grasp's approach axis: forward, this far (°) from pointing straight down.
    pub approach_from_vertical: f64,
    /// The farthest start behind the grasp the arm reaches (m): a case that asks for more
    /// ([`crate::suite::Case::Offset0p6m`]'s 0.6 m) starts here.
    pub max_back: f64,
    /// A configuration near the start, for the inverse kinematics to begin from (rad).
    pub hint: [f64; N],
}

/// A camera `behind` (m) the TCP along the tool z axis and `off_axis` (m) along tool x, tilted
/// to look at the point `aim` (m) beyond the TCP on the tool axis.
pub fn camera_mount(behind: f64, off_axis: f64, aim: f64) -> Transform {
    let c = Vector3::<f64>::new(off_axis, 0.0, -behind);
    let d = Vector3::new(0.0, 0.0, aim) - c;
    Transform {
        rot: rpy_to_matrix([0.0, d.x.atan2(d.z), 0.0]),
        trans: c,
    }
}

/// The UR10: the flange (`tool0`) with a gripper TCP 0.15 m beyond it, the camera 0.15 m behind
/// the TCP and 0.10 m off-axis (the M-16iB's mount).
pub fn ur10() -> Result<ArmSetup<6>, SimError> {
    let flange = *presets::ur10().tool();
    let tcp = flange.compose(&Transform::from_translation(Vector3::new(0.0, 0.0, 0.15)));
    Ok(ArmSetup {
        name: "ur10",
        model: with_drives(presets::ur10().with_tool(tcp)?, 101.0)?,
        camera_mount: camera_mount(0.15, 0.10, 0.10),
        rest: Vector3::new(0.80, 0.0, 0.50),
        approach_from_vertical: 45.0,
        max_back: 0.6,
        hint: [0.0, -1.6, 1.6, -1.6, -1.57, 0.0],
    })
}

/// The Panda: the hand's TCP between the fingertips (`panda_hand_tcp`), the camera where it is
/// on the other arms (0.15 m behind the TCP, 0.10 m off-axis, looking 0.10 m beyond it). A
/// camera closer to the TCP sees less of the swing from the start: 0.10 m behind and 0.06 m
/// off-axis loses the workpiece during the approach on a third of the seeds with 66 ms latency.
pub fn panda() -> Result<ArmSetup<7>, SimError> {
    Ok(ArmSetup {
        name: "panda",
        model: with_drives(presets::panda(), 100.0)?,
        camera_mount: camera_mount(0.15, 0.10, 0.10),
        rest: Vector3::new(0.55, 0.0, 0.45),
        approach_from_vertical: 30.0,
        // 0.6 m behind the grasp is 0.97 m up, out of the Panda's reach (0.45 m is too).
        max_back: 0.40,
        hint: [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785],
    })
}

/// The main task's workpiece ([`Scenario::m16ib_pendulum`]: approach axis forward and 45°
/// down) with its rest point at `rest`, the grasp turned half a turn about its approach axis
/// so the flange's x axis (the camera's side) points up, as in these arms' usual top-down
/// poses.
pub fn pendulum_at(rest: Vector3<f64>, down_deg: f64) -> PendulumConfig {
    let mut p = Scenario::m16ib_pendulum();
    p.grasp.rot = rpy_to_matrix([0.0, core::f64::consts::PI - down_deg.to_radians(), 0.0])
        * rpy_to_matrix([0.0, 0.0, core::f64::consts::PI]);
    let grasp_rest = p.pivot + Vector3::new(0.0, 0.0, -p.length) + p.grasp.trans;
    p.pivot += rest - grasp_rest;
    p
}

impl<const N: usize> Scenario<N> {
    /// The swinging-workpiece task on `arm` with the workpiece `pendulum`, the arm at rest
    /// `back` (m) behind the grasp along the approach axis, displaced by `side` (grasp axes) and
    /// turned `yaw_deg` about the vertical, relative to the grasp at t = 0; 30 Hz / 33 ms camera,
    /// 8 s.
    pub fn arm_swinging(
        arm: &ArmSetup<N>,
        pendulum: PendulumConfig,
        back: f64,
        side: Vector3<f64>,
        yaw_deg: f64,
    ) -> Result<Self, SimError> {
        let mut target = Target::Pendulum(Pendulum::new(pendulum)?);
        let g0 = target.state(0.0).pose;
        let start = crate::scenario::start_pose(&g0, back, side, yaw_deg);
        let q0 = inverse_kinematics(&arm.model, &start, &arm.hint)?;
        Ok(Self {
            name: format!("{}_swinging", arm.name),
            plant: PlantConfig::paper(&arm.model, &q0),
            model: arm.model,
            target,
            camera: CameraConfig {
                mount: arm.camera_mount,
                ..CameraConfig::default()
            },
            q0,
            dt: 1e-3,
            duration: 8.0,
        })
    }
}

/// Inverse kinematics for any arm: damped Newton steps `q ← q + J⁺_λ e` on the pose error,
/// with the null-space posture of [`PoseConfig`] on a redundant arm (so of the many solutions
/// it picks one near the middle of the ranges), each step clamped into the joint limits; from
/// `near`. Converges to 1e-10 m / rad or fails with [`SimError::Unreachable`].
pub fn inverse_kinematics<const N: usize>(
    model: &Model<N>,
    tool: &Transform,
    near: &[f64; N],
) -> Result<[f64; N], SimError> {
    let cfg = PoseConfig {
        damping: DampingSchedule {
            epsilon: 0.02,
            lambda_max: 0.02,
            rank_tol: 1e-9,
        },
        ..PoseConfig::default()
    };
    let mut q = SVector::<f64, N>::from_column_slice(near);
    let mut data = Data::new(model);
    for _ in 0..2000 {
        forward_kinematics(model, &mut data, &q);
        let (ep, er) = pose_error(&frame_pose(model, &data, FrameId::Tool), tool);
        if ep.norm() < 1e-10 && er.norm() < 1e-10 {
            let mut out = [0.0; N];
            out.copy_from_slice(q.as_slice());
            return Ok(out);
        }
        let e = SVector::<f64, 6>::new(ep.x, ep.y, ep.z, er.x, er.y, er.z);
        // At most 0.1 m / 0.1 rad per step: Newton's linearisation holds.
        let e = e * (0.1 / ep.norm().max(er.norm()).max(0.1));
        let j: SMatrix<f64, 6, N> = jacobian(model, &data, FrameId::Tool);
        let (pinv, _, null) = damped_pinv_null(&j, &cfg.damping);
        let mut dq = pinv * e;
        if N > 6 {
            dq += null * null_space_task(model, &cfg, &q) * 0.1;
        }
        q += dq;
        for i in 0..N {
            let l = model.joint(i).limits;
            q[i] = q[i].clamp(l.lower, l.upper);
        }
    }
    Err(SimError::Unreachable)
}
