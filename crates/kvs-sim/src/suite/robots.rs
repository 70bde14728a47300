//! The suite on other arms: the same cases and criteria with the workpiece placed in the arm's
//! workspace ([`crate::arms`]) and the law for that arm.

use kvs_core::controller::{ControllerConfig, Law as CoreLaw};
use kvs_core::kvs::PoseConfig;

use super::{Case, Job, Law, RunRecord, SuiteRun, Vision};
use crate::arms::{self, ArmSetup};
use crate::scenario::Scenario;
use crate::SimError;

/// The arm a suite run servos.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Robot {
    /// The paper's FANUC M-16iB-like arm (spherical wrist, flexible indirect drives).
    #[default]
    M16ib,
    /// Universal Robots UR10 (offset wrist).
    Ur10,
    /// Franka Emika Panda (7 joints).
    Panda,
}

impl Robot {
    /// Every arm.
    pub const ALL: [Robot; 3] = [Robot::M16ib, Robot::Ur10, Robot::Panda];

    /// The arm's name on the command line and in records.
    pub fn name(&self) -> &'static str {
        match self {
            Robot::M16ib => "m16ib",
            Robot::Ur10 => "ur10",
            Robot::Panda => "panda",
        }
    }

    /// The arm called `name`.
    pub fn from_name(name: &str) -> Option<Robot> {
        Robot::ALL.into_iter().find(|r| r.name() == name)
    }

    /// Whether `case` applies to this arm: the random family's feasibility judge needs the
    /// spherical-wrist inverse kinematics along the path, so it runs on the M-16iB only; a
    /// case file that names its arm runs on that arm only.
    pub fn has_case(&self, case: Case) -> bool {
        (*self == Robot::M16ib || !case.is_random())
            && case
                .spec()
                .robot
                .as_deref()
                .is_none_or(|r| r == self.name())
    }

    /// The law presets on this arm: the M-16iB's as they are; on the others the tailored law
    /// needs a spherical wrist, [`Law::Jacobian`] is the pose law for any arm
    /// ([`CoreLaw::Pose`]) with the look-at task and the search on, Fig. 8's linear gains and
    /// the optimal preset's RDC ([`crate::paper::fig12_rdc`]), the Fig. 6 settings otherwise,
    /// and [`Law::Optimal`] plans every joint.
    pub fn config(&self, law: Law) -> Result<ControllerConfig, SimError> {
        match (self, law) {
            (Robot::M16ib, _) => law.config(),
            // The look-at task on (as in the M-16iB's tailored and optimal presets): the pose
            // law turns the whole tool toward the target's orientation from the start, and the
            // camera turns with it.
            (_, Law::Jacobian) => {
                let mut cfg = super::search(super::look_at(ControllerConfig {
                    law: CoreLaw::Pose(PoseConfig::default()),
                    ..crate::paper::fig6_config()
                }));
                // Both arms approach at Fig. 8's (and the optimal preset's) linear 25 1/s
                // instead of the sliding law's 0.35 m/s and 1 rad/s caps: behind a 20° lens
                // the capped approach lost the workpiece in the first 0.25 s (UR10 1/24) and
                // the 0.7 Hz swing out-ran it (UR10 15/24, Panda 8/24). RDC is the optimal
                // preset's: the robust term, each joint's feedback scaled into the headroom the
                // references leave, and the disturbance observer. With Fig. 6's PID the Panda's
                // rated 3 kg payload, unknown to the model, had the feedback ask J6 for up to
                // 1.26 of its limit (0/24), and with the headroom rule alone J6 rang at 2 Hz
                // against its limit after a fast approach (3/24).
                cfg.gains = crate::paper::fig8_config().gains;
                cfg.rdc = crate::paper::fig12_rdc();
                Ok(cfg)
            }
            // The M-16iB's optimal preset (the QP, its feedback, RDC's observer, the look-at
            // task and the search): on these arms it plans every joint. With no wrist outside
            // the plan to keep the camera on the workpiece, resting the arm while the first
            // plan is pending loses the view (UR10 nominal: out of view 1.3 s, 7/12 seeds
            // converged by 2.5 s): the torque-bounded pose law approaches while the estimate
            // settles, which needs an engagement ramp (Fig. 6's 0.8 s).
            #[cfg(feature = "qp")]
            (_, Law::Optimal) => law.config().map(|mut cfg| {
                if let CoreLaw::Optimal { optimal, .. } = &mut cfg.law {
                    optimal.approach_while_settling = true;
                }
                cfg.modes.engage_ramp = crate::paper::fig6_config().modes.engage_ramp;
                cfg
            }),
            _ => Err(SimError::config(
                "law",
                "the tailored law needs a spherical wrist: use `jacobian` (the pose law) or `optimal` on this arm",
            )),
        }
    }
}

/// `case` on `arm`, seeded with `seed`.
pub fn arm_scenario<const N: usize>(
    arm: &ArmSetup<N>,
    case: Case,
    seed: u64,
) -> Result<Scenario<N>, SimError> {
    let (back, side, yaw) = case.start();
    // A start the arm cannot reach moves toward the grasp, 5 cm at a time, to the first one
    // it reaches (the Panda's 0.6 m behind is 0.97 m up).
    let mut back = back.min(arm.max_back);
    let sc = loop {
        match Scenario::arm_swinging(
            arm,
            arms::pendulum_at(arm.rest, arm.approach_from_vertical),
            back,
            side,
            yaw,
        ) {
            Err(SimError::Unreachable) if back > 0.2 => back -= 0.05,
            r => break r?,
        }
    };
    case.changed(sc, seed)
}

/// `case` with `law` configured as `cfg` on `arm` (the UR10's or the Panda's setup; `robot`
/// names it in the record), with the log and telemetry; `log_frames` keeps the rendered
/// frames for the MCAP.
#[allow(clippy::too_many_arguments)]
pub fn run_arm<const N: usize>(
    robot: Robot,
    arm: &ArmSetup<N>,
    case: Case,
    law: Law,
    seed: u64,
    cfg: &ControllerConfig,
    duration: Option<f64>,
    vision: Vision,
    log_frames: bool,
) -> Result<SuiteRun<N>, SimError> {
    let job = Job {
        robot,
        case,
        law,
        seed,
    };
    super::run_scenario(
        arm_scenario(arm, case, seed)?,
        job,
        cfg,
        duration,
        vision,
        log_frames,
    )
}

/// One judged run of `case` with `law` (or `cfg` instead of the arm's preset) on `robot`.
pub fn run_robot(
    robot: Robot,
    case: Case,
    law: Law,
    seed: u64,
    cfg: Option<&ControllerConfig>,
    duration: Option<f64>,
    vision: Vision,
) -> Result<RunRecord, SimError> {
    if !robot.has_case(case) {
        return Err(SimError::config(
            "case",
            "not defined on this arm (random runs on the M-16iB only)",
        ));
    }
    let cfg = match cfg {
        Some(c) => *c,
        None => robot.config(law)?,
    };
    let cfg = super::with_settings(&cfg, &case.spec().settings)
        .map_err(|_| SimError::config("settings", "a case file's setting is not valid"))?;
    match robot {
        Robot::M16ib => {
            super::run_with(case, law, seed, Some(&cfg), duration, vision, false).map(|r| r.record)
        }
        Robot::Ur10 => run_arm(
            robot,
            &arms::ur10()?,
            case,
            law,
            seed,
            &cfg,
            duration,
            vision,
            false,
        )
        .map(|r| r.record),
        Robot::Panda => run_arm(
            robot,
            &arms::panda()?,
            case,
            law,
            seed,
            &cfg,
            duration,
            vision,
            false,
        )
        .map(|r| r.record),
    }
}
