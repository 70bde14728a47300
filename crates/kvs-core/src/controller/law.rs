//! The active KVS law as one value: which law runs, with the geometry it was built for and,
//! for the optimal law, its planning state.

use nalgebra::SVector;

use super::config::{ControllerError, Law};
use super::modes::ActiveLaw;
use crate::kvs::{
    jacobian_law, pose_law_about, tailored_law_with_arm_rates, CameraGeometry, JacobianConfig,
    KvsGains, LawReport, PoseConfig, TailoredConfig, TailoredGeometry, TargetMotion,
};
use crate::model::Model;
use crate::vsdc::CameraMount;
use crate::Data;

/// The law the controller runs, with what it needs beyond its configuration.
// The optimal law's state holds its plans and target samples in place (no allocation in the
// core); it is the controller's largest part whichever way it is stored.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub(super) enum LawState<const N: usize> {
    /// The generic law (3) on an eye-in-hand camera.
    Jacobian {
        cfg: JacobianConfig,
        camera: CameraGeometry,
    },
    /// The tailored law (9).
    Tailored {
        cfg: TailoredConfig,
        geom: TailoredGeometry,
    },
    /// The pose law for any arm.
    Pose { cfg: PoseConfig },
    /// The constrained-optimal law: the plan drives the planned joints; the fallback law drives
    /// the rest, and the planned joints whenever no plan is usable.
    #[cfg(feature = "qp")]
    Optimal {
        tailored: TailoredConfig,
        fallback: Fallback,
        law: crate::optimal::OptimalLaw<N>,
    },
}

/// The optimal law's fallback.
#[cfg(feature = "qp")]
#[allow(clippy::large_enum_variant)] // Copy, built once; boxing would need an allocator.
#[derive(Clone, Copy, Debug)]
pub(super) enum Fallback {
    /// A 6-DOF arm with a spherical wrist: the tailored law (the wrist always).
    Tailored(TailoredGeometry),
    /// A planar 2-DOF arm: the generic law on the position features.
    PlanarJacobian(CameraGeometry),
    /// Any other 6- or 7-joint arm: the pose law.
    Pose(PoseConfig),
}

fn eye_in_hand(mount: &CameraMount, what: &'static str) -> Result<CameraGeometry, ControllerError> {
    match mount {
        CameraMount::EyeInHand { frame, mount } => Ok(CameraGeometry {
            frame: *frame,
            mount: *mount,
        }),
        CameraMount::Fixed(_) => Err(ControllerError::Config(crate::FieldError {
            field: "law",
            reason: what,
        })),
    }
}

impl<const N: usize> LawState<N> {
    /// The law's state for `model` with the camera at `mount`; the error says why the law
    /// cannot run on this arm.
    pub(super) fn new(
        law: &Law,
        model: &Model<N>,
        mount: &CameraMount,
    ) -> Result<Self, ControllerError> {
        match law {
            Law::Tailored(cfg) => Ok(Self::Tailored {
                cfg: *cfg,
                geom: TailoredGeometry::new(model).map_err(ControllerError::Wrist)?,
            }),
            Law::Pose(cfg) => Ok(Self::Pose { cfg: *cfg }),
            Law::Jacobian(cfg) => Ok(Self::Jacobian {
                cfg: *cfg,
                camera: eye_in_hand(
                    mount,
                    "the generic Jacobian law needs an eye-in-hand camera",
                )?,
            }),
            #[cfg(feature = "qp")]
            Law::Optimal { tailored, optimal } => {
                // A 6-DOF arm with a spherical wrist plans J1..J3 (the tailored law drives the
                // wrist); a planar 2-DOF arm plans both joints and falls back to the generic
                // law on the position features; any other 6- or 7-joint arm plans every joint
                // and falls back to the pose law.
                use crate::optimal::PlanLayout;
                let fallback = match PlanLayout::of(model) {
                    Some(PlanLayout::Wrist) => Fallback::Tailored(
                        TailoredGeometry::new(model).map_err(ControllerError::Wrist)?,
                    ),
                    Some(PlanLayout::Planar) => Fallback::PlanarJacobian(eye_in_hand(
                        mount,
                        "the optimal law on a planar arm needs an eye-in-hand sensor",
                    )?),
                    Some(PlanLayout::Full) => Fallback::Pose(PoseConfig::default()),
                    None => {
                        return Err(ControllerError::Config(crate::FieldError {
                            field: "law",
                            reason: "the optimal law plans a 6- or 7-joint arm or a planar \
                                     2-DOF arm",
                        }))
                    }
                };
                Ok(Self::Optimal {
                    tailored: *tailored,
                    fallback,
                    law: crate::optimal::OptimalLaw::new(*optimal, model),
                })
            }
        }
    }

    /// The name the telemetry reports for this law.
    pub(super) fn active(&self) -> ActiveLaw {
        match self {
            Self::Jacobian { .. } => ActiveLaw::Jacobian,
            Self::Tailored { .. } => ActiveLaw::Tailored,
            Self::Pose { .. } => ActiveLaw::Pose,
            #[cfg(feature = "qp")]
            Self::Optimal { .. } => ActiveLaw::Optimal,
        }
    }

    /// The tailored geometry, where the law has one.
    #[cfg(feature = "qp")]
    pub(super) fn tailored_geometry(&self) -> Option<&TailoredGeometry> {
        match self {
            Self::Tailored { geom, .. } => Some(geom),
            #[cfg(feature = "qp")]
            Self::Optimal {
                fallback: Fallback::Tailored(geom),
                ..
            } => Some(geom),
            _ => None,
        }
    }

    /// The law's command `q̇_d` (rad/s) toward `target` at the measured `q` (forward kinematics
    /// already in `data`). `plan_rates`: the velocity references (last tick's) when a plan
    /// drives the planned joints; the tailored wrist's feedforward is then taken against J1..J3's
    /// (not against the tailored J1..J3 command, which is not applied then). `pivot`: the
    /// point the pose law turns the tool about ([`crate::kvs::pose_law_about`]; the other laws
    /// turn the wrist about its own centre).
    pub(super) fn command(
        &self,
        model: &Model<N>,
        data: &Data<N>,
        gains: &KvsGains,
        target: &TargetMotion,
        q: &SVector<f64, N>,
        plan_rates: Option<&SVector<f64, N>>,
        pivot: Option<&nalgebra::Vector3<f64>>,
        qd_cmd: &mut SVector<f64, N>,
    ) -> LawReport {
        #[cfg(not(feature = "qp"))]
        let _ = plan_rates;
        match self {
            Self::Jacobian { cfg, camera } => {
                jacobian_law(model, data, camera, cfg, gains, target, qd_cmd)
            }
            Self::Tailored { cfg, geom } => {
                tailored_law_with_arm_rates(model, data, geom, cfg, gains, target, q, None, qd_cmd)
            }
            Self::Pose { cfg } => pose_law_about(model, data, cfg, gains, target, q, pivot, qd_cmd),
            #[cfg(feature = "qp")]
            Self::Optimal {
                tailored, fallback, ..
            } => match fallback {
                Fallback::Tailored(geom) => {
                    let arm = plan_rates.map(|r| nalgebra::Vector3::new(r[0], r[1], r[2]));
                    tailored_law_with_arm_rates(
                        model,
                        data,
                        geom,
                        tailored,
                        gains,
                        target,
                        q,
                        arm.as_ref(),
                        qd_cmd,
                    )
                }
                Fallback::PlanarJacobian(camera) => {
                    let jc = JacobianConfig {
                        features: crate::kvs::FeatureSet::Position,
                        ..Default::default()
                    };
                    jacobian_law(model, data, camera, &jc, gains, target, qd_cmd)
                }
                Fallback::Pose(cfg) => {
                    pose_law_about(model, data, cfg, gains, target, q, pivot, qd_cmd)
                }
            },
        }
    }
}

// The optimal law's plans in and out (a solver runs outside the tick).
#[cfg(feature = "qp")]
impl<const N: usize> super::Controller<N> {
    /// The plan request the last ticks made, if any (the optimal law; one per vision period).
    /// Take it to a solver ([`crate::optimal::solve_request`]) and hand the reply back with
    /// [`Controller::submit_plan`](super::Controller::submit_plan); the tick itself never solves.
    pub fn take_plan_request(&mut self) -> Option<crate::optimal::PlanRequest> {
        match &mut self.law {
            LawState::Optimal { law, .. } => law.take_request(),
            _ => None,
        }
    }

    /// Hands a plan back. It takes effect at its start time; a reply that is unsolved,
    /// malformed, non-finite or answers no outstanding request is refused (the previous plan
    /// runs on, shifted, then the fallback law). `Ok` without the optimal law.
    pub fn submit_plan(
        &mut self,
        reply: &crate::optimal::PlanReply,
    ) -> Result<(), crate::optimal::PlanRejection> {
        match &mut self.law {
            LawState::Optimal { law, .. } => law.submit(reply),
            _ => Ok(()),
        }
    }
}
