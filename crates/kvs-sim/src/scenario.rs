//! Scenarios: robot + plant options + target + camera + duration, run against any
//! [`Controller`](crate::Controller) (`Scenario::run`, in [`crate::episode`]), returning per-tick
//! logs. No files, no Python, no threads.

use kvs_core::nalgebra::{Rotation3, SVector, Vector3};
use kvs_core::presets;
use kvs_core::spatial::rpy_to_matrix;
use kvs_core::wrist::ArmWrist;
use kvs_core::{Model, Transform};

use crate::camera::{CameraConfig, CameraStats, CaptureOutcome, Features};
use crate::controller::TargetEstimate;
use crate::plant::PlantConfig;
use crate::target::{PendulumConfig, Target, TargetState};
use crate::SimError;

type V<const N: usize> = SVector<f64, N>;

/// Everything logged at one control tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickRecord<const N: usize> {
    /// Time (s).
    pub t: f64,
    /// True link angles (rad).
    pub q: V<N>,
    /// True link velocities (rad/s).
    pub qd: V<N>,
    /// True motor angles, link side (rad) (= `q` with rigid joints).
    pub theta: V<N>,
    /// Measured joint angles as the controller saw them (link side, rad).
    pub q_meas: V<N>,
    /// Measured joint velocities (link side, rad/s).
    pub qd_meas: V<N>,
    /// Commanded torque (link side, N·m).
    pub tau_cmd: V<N>,
    /// Torque the plant applied during this tick (after delay and saturation).
    pub tau_applied: V<N>,
    /// Controller's position reference (rad).
    pub q_ref: V<N>,
    /// Controller's velocity reference (rad/s).
    pub qd_ref: V<N>,
    /// Controller's acceleration reference (rad/s²).
    pub qdd_ref: V<N>,
    /// True tool pose, base frame.
    pub tool: Transform,
    /// Target ground truth.
    pub target: TargetState,
    /// Controller's target estimate.
    pub estimate: Option<TargetEstimate>,
    /// Position error, target − tool, base frame (m).
    pub pos_error: Vector3<f64>,
    /// Orientation error: angle of `R_toolᵀ R_target` (rad).
    pub rot_error: f64,
    /// Target inside the camera's field of view and range now.
    pub in_view: bool,
    /// What the camera did at this tick.
    pub capture: CaptureOutcome,
    /// Sequence number of the vision measurement delivered at this tick.
    pub vision_seq: Option<u64>,
    /// Capture time of that measurement (s).
    pub vision_capture_time: Option<f64>,
    /// Controller mode.
    pub mode: &'static str,
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RunOutcome {
    /// All ticks ran.
    Completed,
    /// The plant state became non-finite at `t`; the log stops there.
    Diverged {
        /// Time of the failing tick (s).
        t: f64,
    },
    /// The controller returned a non-finite torque at `t` (zero torque was applied instead).
    BadCommand {
        /// Time of the first bad command (s).
        t: f64,
    },
}

/// The result of [`Scenario::run`].
#[derive(Clone, Debug)]
pub struct RunLog<const N: usize> {
    /// Scenario name.
    pub scenario: String,
    /// Controller name.
    pub controller: String,
    /// Control period (s).
    pub dt: f64,
    /// The controller's model (kinematics of the log, limits).
    pub model: Model<N>,
    /// Link-side torque limits (N·m).
    pub torque_limits: [f64; N],
    /// Joint velocity limits (rad/s).
    pub velocity_limits: [f64; N],
    /// One record per tick.
    pub records: Vec<TickRecord<N>>,
    /// Camera counters.
    pub camera: CameraStats,
    /// The rendered camera's counters and timings ([`CameraConfig::imaging`]; `None` without).
    pub vision: Option<crate::rendered::VisionStats>,
    /// The rendered camera's frames with their detections, when it keeps them
    /// ([`crate::rendered::RenderedCamera::log_frames`]).
    pub frames: Vec<crate::rendered::LoggedFrame>,
    /// The camera frame in the tool frame (for the log's transform tree).
    pub camera_mount: Transform,
    /// How the run ended.
    pub outcome: RunOutcome,
    /// When the target's motion changed during the run, from its start to its end (s;
    /// [`crate::target::Target::change_window`]).
    pub target_change: Option<(f64, f64)>,
}

/// A complete simulation setup.
#[derive(Clone, Debug)]
pub struct Scenario<const N: usize> {
    /// Name for logs and plots.
    pub name: String,
    /// The controller's model of the robot (the plant derives its truth from it).
    pub model: Model<N>,
    /// How the simulated robot differs from the model.
    pub plant: PlantConfig<N>,
    /// The target.
    pub target: Target,
    /// The camera on the tool.
    pub camera: CameraConfig,
    /// Initial joint angles, at rest (rad).
    pub q0: [f64; N],
    /// Control period (s).
    pub dt: f64,
    /// Duration (s).
    pub duration: f64,
}

/// TCP of the gripper on the M-16iB flange (tool z), in the scenarios (m).
pub const M16IB_TCP_OFFSET: f64 = 0.15;

/// Camera mount of the M-16iB scenarios: 0.15 m behind the TCP and 0.10 m off-axis, tilted to
/// look at a point 0.10 m beyond the TCP.
pub fn m16ib_camera_mount() -> Transform {
    let c = Vector3::<f64>::new(0.10, 0.0, -0.15);
    let aim = Vector3::new(0.0, 0.0, 0.10) - c;
    Transform {
        rot: rpy_to_matrix([0.0, aim.x.atan2(aim.z), 0.0]),
        trans: c,
    }
}

impl Scenario<6> {
    /// A joint PD (bandwidth `hz`, damping `zeta`) tracking the inverse kinematics of the **true**
    /// target pose: an oracle that needs no vision, to move the robot while something else (an
    /// estimator, a recording) is under test. Velocity and acceleration references are central
    /// differences of the IK over ±1 ms.
    pub fn oracle_controller(&self, hz: f64, zeta: f64) -> crate::JointPd<6> {
        let model = self.model;
        let mut target: Target = self.target.clone();
        let mut near = self.q0;
        let mut ik = move |t: f64| {
            let q = inverse_kinematics_6(&model, &target.state(t).pose, &near).unwrap_or(near);
            near = q;
            SVector::<f64, 6>::from_column_slice(&q)
        };
        let h = 1e-3;
        crate::JointPd::new(&self.model, &self.q0, hz, zeta).with_reference(Box::new(move |t| {
            let q1 = ik(t + h);
            let q0 = ik(t);
            let qm = ik(t - h);
            (q0, (q1 - qm) / (2.0 * h), (q1 - q0 * 2.0 + qm) / (h * h))
        }))
    }

    /// The paper's main task (Fig. 6): the M-16iB-like arm with a gripper TCP, the swinging
    /// workpiece ([`PendulumConfig::default`]), the eye-in-hand camera at 30 Hz / 33 ms, the
    /// high-fidelity plant ([`PlantConfig::paper`]), 8 s. The grasp approach axis points forward
    /// and 45° down; the robot starts at rest about 0.35 m from the workpiece with it in view:
    /// [`Scenario::m16ib_swinging_from`]`(0.35, (0, −0.08, 0), 10°)`.
    pub fn m16ib_swinging() -> Result<Self, SimError> {
        Self::m16ib_swinging_from(0.35, Vector3::new(0.0, -0.08, 0.0), 10.0)
    }

    /// [`Scenario::m16ib_swinging`] starting at rest `back` (m) behind the grasp along the
    /// approach axis, displaced by `side` (m, grasp-frame axes) and turned `yaw_deg` (°) about
    /// the base z axis, relative to where the workpiece is at t = 0.
    pub fn m16ib_swinging_from(
        back: f64,
        side: Vector3<f64>,
        yaw_deg: f64,
    ) -> Result<Self, SimError> {
        Self::m16ib_swinging_with(Self::m16ib_pendulum(), back, side, yaw_deg)
    }

    /// The main task's workpiece: [`PendulumConfig::default`] with the grasp's approach axis
    /// forward and 45° down, 0.1 m below the rope's end.
    pub fn m16ib_pendulum() -> PendulumConfig {
        // Approach axis forward and 45° down, so J5 stays far from its singularity at 0
        // (approaching horizontally along +x puts J4 and J6 on one axis).
        let approach = rpy_to_matrix([0.0, 0.75 * core::f64::consts::PI, 0.0]);
        PendulumConfig {
            grasp: Transform {
                rot: approach,
                trans: Vector3::new(0.0, 0.0, -0.1),
            },
            ..PendulumConfig::default()
        }
    }

    /// [`Scenario::m16ib_swinging_from`] with the workpiece on the pendulum `pendulum`.
    pub fn m16ib_swinging_with(
        pendulum: PendulumConfig,
        back: f64,
        side: Vector3<f64>,
        yaw_deg: f64,
    ) -> Result<Self, SimError> {
        let flange = *presets::m16ib().tool();
        let tcp = flange.compose(&Transform::from_translation(Vector3::new(
            0.0,
            0.0,
            M16IB_TCP_OFFSET,
        )));
        let model = presets::m16ib().with_tool(tcp)?;
        let mut target = Target::Pendulum(crate::target::Pendulum::new(pendulum)?);
        let g0 = target.state(0.0).pose;
        let start = start_pose(&g0, back, side, yaw_deg);
        let q0 = inverse_kinematics_6(&model, &start, &[0.0; 6])?;
        Ok(Self {
            name: "m16ib_swinging".into(),
            plant: PlantConfig::paper(&model, &q0),
            model,
            target,
            camera: CameraConfig {
                mount: m16ib_camera_mount(),
                ..CameraConfig::default()
            },
            q0,
            dt: 1e-3,
            duration: 8.0,
        })
    }
}

impl Scenario<2> {
    /// The 2-DOF planar arm (Fig. 10 setting) with a PSD point sensor looking along the second
    /// link, a target moving in the plane on a slow conveyor, the high-fidelity plant, 5 s.
    pub fn planar2_conveyor() -> Result<Self, SimError> {
        let model = presets::planar2();
        let q0 = [0.3, 1.2];
        // The sensor looks along the tool x axis (the link direction) in the plane: camera z = tool x.
        let mount = Transform {
            rot: rpy_to_matrix([0.0, core::f64::consts::FRAC_PI_2, 0.0]),
            trans: Vector3::zeros(),
        };
        Ok(Self {
            name: "planar2_conveyor".into(),
            plant: PlantConfig::paper(&model, &q0),
            model,
            target: Target::Conveyor {
                start: Transform::from_translation(Vector3::new(0.35, 0.25, 0.0)),
                velocity: Vector3::new(0.0, 0.03, 0.0),
            },
            camera: CameraConfig {
                mount,
                orientation_noise: 0.0,
                features: Features::PointSensor { half_width: 0.3 },
                // The sensor sits at the tool point, which is to end on the target: no minimum
                // range (the camera's default 5 cm would blind it for the last 5 cm).
                range: (0.0, 3.0),
                ..CameraConfig::default()
            },
            q0,
            dt: 1e-3,
            duration: 5.0,
        })
    }
}

impl Scenario<2> {
    /// Fig. 10: the 2-DOF planar arm with its point sensor following a target moved by hand
    /// (a smooth random path of ±8 cm per axis below 0.5 Hz, at most 0.25 m/s per axis,
    /// seed `seed`), the high-fidelity plant, 8 s.
    pub fn planar2_hand(seed: u64) -> Result<Self, SimError> {
        let mut sc = Self::planar2_conveyor()?;
        let centre = Transform::from_translation(Vector3::new(0.35, 0.25, 0.0));
        sc.name = "planar2_hand".into();
        sc.target = Target::HandHeld(crate::target::HandHeld::random(
            centre,
            Vector3::new(0.08, 0.08, 0.0),
            0.5,
            0.25,
            seed,
        )?);
        sc.duration = 8.0;
        Ok(sc)
    }
}

/// Where an arm starts relative to the grasp `g0`: `back` (m) behind it along its approach
/// axis (z), displaced by `side` (m, grasp axes), turned `yaw_deg` (°) about the base's
/// vertical.
pub fn start_pose(g0: &Transform, back: f64, side: Vector3<f64>, yaw_deg: f64) -> Transform {
    Transform {
        rot: Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians()).into_inner()
            * g0.rot,
        trans: g0.trans - g0.rot.column(2) * back + g0.rot * side,
    }
}

/// Full 6-DOF inverse kinematics for an arm with a spherical wrist
/// ([`ArmWrist::inverse_kinematics`]), with the simulator's error.
pub fn inverse_kinematics_6(
    model: &Model<6>,
    tool: &Transform,
    near: &[f64; 6],
) -> Result<[f64; 6], SimError> {
    let aw = ArmWrist::new(model).map_err(|_| SimError::Config {
        field: "model",
        reason: "not an arm with a spherical wrist",
        index: None,
    })?;
    aw.inverse_kinematics(model, tool, near)
        .map_err(|_| SimError::Unreachable)
}

impl<const N: usize> Scenario<N> {
    /// Checks the fields the run depends on.
    pub fn validate(&self) -> Result<(), SimError> {
        self.plant.validate()?;
        self.camera.validate()?;
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.1) {
            return Err(SimError::Config {
                field: "dt",
                reason: "must be in (0, 0.1] s",
                index: None,
            });
        }
        if !(self.duration.is_finite() && self.duration >= 0.0 && self.duration / self.dt < 1e8) {
            return Err(SimError::Config {
                field: "duration",
                reason: "must be finite, >= 0 and below 1e8 ticks",
                index: None,
            });
        }
        Ok(())
    }

    /// Number of ticks a run logs (`duration / dt + 1`, t = 0 included).
    pub fn ticks(&self) -> usize {
        (self.duration / self.dt).round() as usize + 1
    }
}
