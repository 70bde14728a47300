//! The 1 kHz cascade: VSDC → KVS → DSC → RDC, one [`Controller::update`] per tick.
//!
//! ```text
//! Input {t, q, q̇, joint stamp, vision?} ─► joint-data check ─► VSDC (predict / fuse at capture)
//!   ─► mode machine ─► KVS law (3), (9) or the optimal law's fallback, or the hold law
//!   ─► velocity and position limits ─► (optimal: torque bound, plan + feedback (13))
//!   ─► DSC (q_d, q̇_d, q̈_d) ─► RDC (RNEA + robust/PID) ─► torque limits ─► Output {τ, refs, telemetry}
//! ```
//!
//! Modes ([`Mode`]): **Idle** (holding where it was, until [`Controller::engage`] or
//! `auto_engage`), **Approach** (the law runs, error above `track_enter`), **Track** (error below
//! it; back to Approach above `track_exit`), **Hold** (the estimate is not valid — vision lost
//! for longer than the estimator's `restart_after` — the arm stops and holds, and resumes when
//! the target is seen again; with [`SearchConfig`] on, an eye-in-hand camera meanwhile turns
//! toward where the target was last seen, as it does in Idle toward a configured watch point),
//! **SafeStop** (a [`Fault`]: the joint data was stale, non-finite, went back in time or was
//! implausible — beyond a limit, faster than the drives can move, a jump no joint can make —
//! or the computed torque was not finite; latched until
//! [`Controller::engage`] is called again, because resuming motion by itself after a fault is
//! what a cell's safety case forbids). While the estimate only coasts, the law
//! runs on the prediction.
//!
//! In Idle, Hold and SafeStop the KVS law is replaced by `q̇_d = k_hold (q_hold − q)`, with the
//! hold point placed `stop_time · q̇` ahead of the arm when the mode is entered, so the arm
//! decelerates instead of reversing; DSC and RDC run as always. In SafeStop on stale data there is
//! no feedback to use: the torque is the gravity torque at the last good joint state, clipped to
//! [`ControllerConfig::safe_torque_fraction`] of the limits.
//!
//! **The output contract.** Every field of [`Output`] is written on every tick, whatever the
//! mode, so what is logged does not depend on the caller's buffer. A vision measurement is never
//! dropped silently: it is fused or rejected with a reason ([`Telemetry::vision_event`], the
//! estimator's counters), or, on a tick whose joint data is bad, kept for the next good tick
//! ([`crate::vsdc::Event::Deferred`]; a newer one replaces it and is counted in
//! [`Telemetry::vision_superseded`]).
//!
//! **Time.** The tick's interval `dt` is the measured one, clamped to `[dt/2, 2 dt]` of the
//! nominal [`ControllerConfig::dt`]; the DSC, RDC and the optimal law's torque bound use it. The
//! optimal law's plans are laid out on the nominal period (their own grid, fixed when requested).
//!
//! Joint coordinates and torques are link side (the model's), in rad and N·m.
//! Nothing here allocates; the controller is `Clone` and held by value: 178 kB for 6 joints
//! (280 kB with the `qp` feature, whose plans carry up to 7 joints), most of it the
//! estimator's reorder history (six whole estimator states) and the optimal law's plans; box
//! it or keep it in a `static` rather than on a small stack (`tests/controller.rs` guards the
//! size).

mod command;
mod config;
mod handover;
mod io;
mod joints;
mod law;
mod limits;
mod look_at;
mod modes;
mod search;

#[cfg(feature = "std")]
pub use config::ConfigError;
pub use config::{
    ControllerConfig, ControllerError, Law, LimitConfig, ModeConfig, EYE_IN_HAND_POSE_STD,
    EYE_IN_HAND_POS_STD, EYE_IN_HAND_ROT_STD,
};
pub use handover::Handover;
pub use io::{Fault, FaultCounts, Input, Output, Telemetry, Vision, MAX_VISION};
pub use look_at::{look_at, LookAtConfig};
pub use modes::{ActiveLaw, Mode};
pub use search::SearchConfig;

use nalgebra::{SVector, Vector3};

use config::check;
use law::LawState;

use crate::data::Data;
use crate::dsc::{Dsc, GivenReference};
use crate::dynamics::gravity;
use crate::kinematics::{forward_kinematics, frame_pose};
use crate::kvs::{KvsGains, LawReport};
use crate::model::{FrameId, Model};
use crate::rdc::{clip_torque, Clipping, Rdc};
use crate::vsdc::{CameraMount, Estimate, Event, Vsdc};

type V<const N: usize> = SVector<f64, N>;

/// The cascade controller. Build once; call [`Controller::update`] every tick.
#[derive(Clone, Debug)]
pub struct Controller<const N: usize> {
    model: Model<N>,
    data: Data<N>,
    cfg: ControllerConfig,
    vsdc: Vsdc<N>,
    law: LawState<N>,
    dsc: Dsc<N>,
    rdc: Rdc<N>,
    torque_limits: [f64; N],
    velocity_limits: [f64; N],
    mode: Mode,
    engaged: bool,
    started: bool,
    q_hold: V<N>,
    /// When the running laws handed over to a hold (target lost, disengaged) and the velocity
    /// references then: the hold is blended in from them ([`modes::hold_blend`]).
    hold_entry: Option<(f64, V<N>)>,
    last_t: f64,
    last_stamp: f64,
    good_q: V<N>,
    good_qd: V<N>,
    bad_joint_ticks: u64,
    ticks: u64,
    engaged_at: f64,
    /// The ramp of the current engagement (s): the engagement's or the re-acquisition's.
    ramp: f64,
    /// A measurement that arrived on a tick with bad joint data, for the next good tick.
    pending_vision: Vision,
    vision_superseded: u64,
    faults: FaultCounts,
    /// The controller time of the last good tick (s), and its output (what a stale tick ridden
    /// through repeats).
    last_good_t: f64,
    last_out: Output<N>,
    /// The last tick's joint-sample age (s).
    joint_age: f64,
    /// The estimate the laws follow, with its jumps faded ([`ModeConfig::handover`]).
    follower: handover::Follower,
    /// The eye-in-hand camera (frame, mount) the look-at task points; `None` with a fixed one.
    camera: Option<(FrameId, crate::spatial::Transform)>,
    /// The search while engaged without an estimate.
    search: search::Search,
}

/// The joint-data check of one tick.
#[derive(Clone, Copy, Debug)]
struct JointCheck {
    /// Finite, in time order, within the timeout and plausible.
    fresh: bool,
    /// Why not.
    fault: Option<Fault>,
    /// Age of the sample (s; infinite when not finite).
    age: f64,
    /// The tick's interval (s): measured, clamped to `[dt/2, 2 dt]`.
    dt: f64,
}

impl<const N: usize> Controller<N> {
    /// Builds the controller for `model` with the camera at `mount`.
    pub fn new(
        model: &Model<N>,
        mount: CameraMount,
        cfg: &ControllerConfig,
    ) -> Result<Self, ControllerError> {
        cfg.validate()?;
        check(N <= 32, "model", "at most 32 joints")?;
        let law = LawState::new(&cfg.law, model, &mount)?;
        Ok(Self {
            model: *model,
            data: Data::new(model),
            cfg: *cfg,
            vsdc: Vsdc::new(cfg.vsdc, mount).map_err(ControllerError::Vsdc)?,
            law,
            dsc: Dsc::default(),
            rdc: Rdc::default(),
            torque_limits: model.link_torque_limits(),
            velocity_limits: model.velocity_limits(),
            mode: Mode::Idle,
            engaged: false,
            started: false,
            q_hold: V::zeros(),
            hold_entry: None,
            last_t: f64::NEG_INFINITY,
            last_stamp: f64::NEG_INFINITY,
            good_q: V::zeros(),
            good_qd: V::zeros(),
            bad_joint_ticks: 0,
            ticks: 0,
            engaged_at: f64::NEG_INFINITY,
            ramp: cfg.modes.engage_ramp,
            pending_vision: Vision::NONE,
            vision_superseded: 0,
            faults: FaultCounts::default(),
            last_good_t: f64::NEG_INFINITY,
            last_out: Output::default(),
            joint_age: f64::INFINITY,
            follower: handover::Follower::default(),
            camera: match mount {
                CameraMount::EyeInHand { frame, mount } => Some((frame, mount)),
                CameraMount::Fixed(_) => None,
            },
            search: search::Search::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// The model.
    pub fn model(&self) -> &Model<N> {
        &self.model
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The VSDC.
    pub fn vsdc(&self) -> &Vsdc<N> {
        &self.vsdc
    }

    /// Replaces the KVS gains (e.g. from a tuning UI) after checking them.
    pub fn set_gains(&mut self, gains: KvsGains) -> Result<(), ControllerError> {
        gains.validate()?;
        self.cfg.gains = gains;
        Ok(())
    }

    /// Engages: the law starts as soon as the estimate is valid. Also clears a SafeStop.
    pub fn engage(&mut self) {
        self.engaged = true;
        if self.mode == Mode::SafeStop {
            self.mode = Mode::Idle;
            self.rdc.reset();
            if self.started {
                self.dsc.anchor(&self.good_q, &self.good_qd);
            }
        }
    }

    /// Disengages: back to Idle, holding (a running arm is brought to its hold point smoothly,
    /// the hold blend of `controller/modes.rs`).
    pub fn disengage(&mut self) {
        self.engaged = false;
        if self.mode != Mode::SafeStop {
            self.enter_hold(Mode::Idle);
        }
    }

    /// Forgets everything (estimator, references, mode, a kept measurement); the next tick
    /// starts afresh.
    pub fn reset(&mut self) {
        self.vsdc.reset();
        self.dsc = Dsc::default();
        self.rdc.reset();
        self.mode = Mode::Idle;
        self.engaged = false;
        self.started = false;
        self.last_t = f64::NEG_INFINITY;
        self.last_stamp = f64::NEG_INFINITY;
        self.pending_vision = Vision::NONE;
        self.last_good_t = f64::NEG_INFINITY;
        self.follower.clear();
        self.search.clear();
        #[cfg(feature = "qp")]
        if let LawState::Optimal { law, .. } = &mut self.law {
            law.reset();
        }
    }

    /// Places the hold point ahead of the last good joint state ([`modes::hold_point`]).
    fn place_hold(&mut self) {
        self.q_hold = modes::hold_point(
            &self.model,
            &self.cfg.modes,
            &self.cfg.limits,
            &self.good_q,
            &self.good_qd,
        );
    }

    fn enter_hold(&mut self, mode: Mode) {
        self.place_hold();
        // Handed over from the running laws (not a safe stop): blended in from the last
        // tick's velocity references.
        let running = matches!(self.mode, Mode::Approach | Mode::Track);
        self.hold_entry = (running && mode != Mode::SafeStop && self.last_t.is_finite())
            .then_some((self.last_t, self.dsc.qd));
        self.mode = mode;
    }

    /// One control tick: joint-data check → VSDC → modes → law → limits → DSC → RDC → output.
    pub fn update(&mut self, inp: &Input<N>, out: &mut Output<N>) {
        self.ticks += 1;
        let joints = self.check_joints(inp);
        self.joint_age = joints.age;
        if !joints.fresh {
            if self.rides_through(inp, &joints) {
                self.ride_through(inp, &joints, out);
            } else {
                self.stale_tick(inp, &joints, out);
            }
            return;
        }
        self.accept_joints(inp);
        let est = self.estimate(inp);
        self.search.observe(&est);
        forward_kinematics(&self.model, &mut self.data, &inp.q);
        let tool = frame_pose(&self.model, &self.data, FrameId::Tool);
        let valid = est.is_valid();
        let (pos_err, rot_err) = if valid {
            let (p, r) = crate::spatial::pose_error(&tool, &est.pose());
            (p, r.norm())
        } else {
            (Vector3::zeros(), 0.0)
        };
        self.step_mode(inp.t, valid, pos_err.norm());
        let running = matches!(self.mode, Mode::Approach | Mode::Track);
        let mut target = self
            .follower
            .follow(inp.t, &est, running, &self.cfg.modes)
            .ahead(self.cfg.lead);
        let pivot = self.aim(&mut target, &tool);
        let plan_drives = self.plan_drives_arm(inp.t);
        let mut cmd = self.command(inp, &target, pivot.as_ref(), plan_drives);
        let qd_kvs = cmd.qd;
        let limited = limits::apply(
            &self.model,
            &self.velocity_limits,
            &self.cfg.limits,
            &inp.q,
            &mut cmd.qd,
        );
        let (plan, mut plan_ref) = self.plan(inp, &est, &joints, cmd.law, plan_drives, &mut cmd.qd);
        let plan_limited = plan_ref.as_mut().map_or(0, |g| {
            limits::guard_plan(
                &self.model,
                &self.velocity_limits,
                &self.cfg.limits,
                self.cfg.dsc.max_deviation,
                &inp.q,
                g,
            )
        });
        let mut ff = V::<N>::zeros();
        let reference_scale = self.references(inp, &joints, &cmd.qd, plan_ref.as_ref(), &mut ff);
        self.rdc
            .set_planned_joints(plan_ref.as_ref().map_or(0, |r| r.joints));
        self.rdc.set_clock(inp.t);
        let mut clipping = self.rdc.compute_with_feedforward(
            &self.model,
            &mut self.data,
            &self.cfg.rdc,
            joints.dt,
            &inp.q,
            &inp.qd,
            &self.dsc,
            &ff,
            &self.torque_limits,
            &mut out.tau,
        );
        if clipping.non_finite > 0 {
            // A torque that is not finite never leaves: safe stop, latched.
            self.faults.count(Fault::NonFiniteTorque);
            self.enter_hold(Mode::SafeStop);
            self.write_safe_stop(&est, joints.age, est.event, out);
            out.telemetry.fault = Some(Fault::NonFiniteTorque);
            return;
        }
        if self.mode == Mode::SafeStop {
            // Fresh data again but latched: hold with the safe torque budget.
            let frac = self.cfg.safe_torque_fraction();
            clipping = clip_torque(&mut out.tau, &self.torque_limits, frac);
        }
        out.q_d = self.dsc.q;
        out.qd_d = self.dsc.qd;
        out.qdd_d = self.dsc.qdd;
        out.estimate = Some(est);
        out.telemetry = Telemetry {
            law: cmd.law,
            position_error: pos_err,
            orientation_error: rot_err,
            kvs: cmd.report,
            qd_kvs,
            velocity_scale: limited.scale,
            reference_scale,
            position_limited: limited.position_limited | plan_limited,
            ..self.telemetry(&est, joints.age, clipping, plan)
        };
        self.last_good_t = inp.t;
        if self.cfg.modes.stale_tolerance > 0.0 {
            // Kept only when a stale tick may repeat it.
            self.last_out = *out;
        }
    }

    /// Stops now, from outside the tick (e.g. a host ending its loop): latches SafeStop (until
    /// [`Self::engage`]) and writes the safe-stop command into `out` — gravity at the last good
    /// joint state (zero before any), clipped to [`ControllerConfig::safe_torque_fraction`],
    /// the references at the hold point and at rest — with the estimate and telemetry as of
    /// the last tick. A tick with bad joint data sends the same command.
    pub fn safe_stop(&mut self, out: &mut Output<N>) {
        if self.mode != Mode::SafeStop {
            self.enter_hold(Mode::SafeStop);
        }
        let est = self.vsdc.estimator().estimate();
        self.write_safe_stop(&est, self.joint_age, Event::None, out);
    }

    fn write_safe_stop(
        &mut self,
        est: &Estimate,
        joint_age: f64,
        event: Event,
        out: &mut Output<N>,
    ) {
        out.tau = if self.started {
            *gravity(&self.model, &mut self.data, &self.good_q)
        } else {
            V::zeros()
        };
        let clipping = clip_torque(
            &mut out.tau,
            &self.torque_limits,
            self.cfg.safe_torque_fraction(),
        );
        out.q_d = self.q_hold;
        out.qd_d = V::zeros();
        out.qdd_d = V::zeros();
        out.estimate = Some(*est);
        let mut tel = self.telemetry(est, joint_age, clipping, Default::default());
        tel.law = ActiveLaw::Gravity;
        tel.vision_event = event;
        out.telemetry = tel;
    }

    /// Keeps a bad tick's measurements for the next good one (the oldest dropped beyond
    /// [`MAX_VISION`], counted in `vision_superseded`).
    fn defer(&mut self, vision: &Vision) {
        let dropped = vision
            .iter()
            .filter(|v| self.pending_vision.push(**v).is_some());
        self.vision_superseded += dropped.count() as u64;
    }

    /// VSDC: this tick's joint sample and measurements (those kept from bad ticks first). The
    /// estimate's event is the last measurement's.
    fn estimate(&mut self, inp: &Input<N>) -> Estimate {
        let pending = core::mem::take(&mut self.pending_vision);
        let mut all = pending.iter().chain(inp.vision.iter());
        let (model, data) = (&self.model, &mut self.data);
        let mut est = self.vsdc.step(model, data, inp.t, &inp.q, all.next());
        for v in all {
            est = self.vsdc.observe(&self.model, &mut self.data, v);
        }
        est
    }

    /// The mode machine on this tick's estimate validity and tool-to-target distance (m).
    fn step_mode(&mut self, t: f64, valid: bool, dist: f64) {
        let from = self.mode;
        let Some(next) = modes::transition(from, self.engaged, valid, dist, &self.cfg.modes) else {
            return;
        };
        if matches!(from, Mode::Approach | Mode::Track) && modes::starts_hold(next) {
            self.enter_hold(next);
        } else {
            if next == Mode::Approach && matches!(from, Mode::Idle | Mode::Hold) {
                self.engaged_at = t;
                if self.search.searched() {
                    // The engagement ramp blends in from a hold where the search left the arm.
                    self.place_hold();
                }
                // Re-acquiring after a hold ramps in at least as gently as a re-engagement
                // ([`ModeConfig::reacquire_ramp`]).
                self.ramp = if from == Mode::Hold {
                    self.cfg
                        .modes
                        .engage_ramp
                        .max(self.cfg.modes.reacquire_ramp)
                } else {
                    self.cfg.modes.engage_ramp
                };
            }
            self.mode = next;
        }
    }

    /// Whether the optimal law's plan drives J1..J3 this tick (or they rest for it).
    fn plan_drives_arm(&self, t: f64) -> bool {
        match &self.law {
            #[cfg(feature = "qp")]
            LawState::Optimal { law, .. } => {
                law.drives_arm(t, self.cfg.dt, self.cfg.modes.engage_ramp)
            }
            _ => {
                let _ = t;
                false
            }
        }
    }

    /// The optimal law's stage (nothing for the other laws): the torque bound on the joints
    /// the QP does not drive, then the plan's reference for those it does.
    #[cfg(feature = "qp")]
    fn plan(
        &mut self,
        inp: &Input<N>,
        est: &Estimate,
        joints: &JointCheck,
        active: ActiveLaw,
        plan_drives: bool,
        qd_cmd: &mut V<N>,
    ) -> (PlanTelemetry, Option<GivenPlan>) {
        let geom = self.law.tailored_geometry().copied();
        let LawState::Optimal { law, .. } = &mut self.law else {
            return (crate::optimal::PlanState::None, None);
        };
        let ctx = crate::optimal::TickContext {
            model: &self.model,
            rdc: &self.cfg.rdc,
            dsc: &self.cfg.dsc,
            torque_limits: &self.torque_limits,
            velocity_limits: &self.velocity_limits,
            velocity_fraction: self.cfg.limits.velocity_fraction,
            position_margin: self.cfg.limits.position_margin,
            plan_dt: self.cfg.dt,
            engage_ramp: self.cfg.modes.engage_ramp,
            takeover_ramp: self.cfg.modes.reacquire_ramp,
            fade: &self.follower.fade,
            camera: self.camera,
        };
        let active = active == ActiveLaw::Optimal;
        if active {
            law.bound_accelerations(
                &ctx,
                &mut self.data,
                &self.dsc,
                plan_drives,
                inp.t,
                joints.dt,
                &inp.q,
                &inp.qd,
                qd_cmd,
            );
        }
        let (state, r) = law.step(
            &ctx,
            self.vsdc.estimator(),
            geom.as_ref(),
            inp.t,
            &inp.q,
            &inp.qd,
            est,
            active,
        );
        let given = r.map(|r| GivenPlan {
            joints: r.joints,
            q: r.q.into(),
            qd: r.qd.into(),
            qdd: r.qdd.into(),
            qdd_ff: r.qdd_ff.into(),
        });
        (state, given)
    }

    #[cfg(not(feature = "qp"))]
    fn plan(
        &mut self,
        _inp: &Input<N>,
        _est: &Estimate,
        _joints: &JointCheck,
        _active: ActiveLaw,
        _plan_drives: bool,
        _qd_cmd: &mut V<N>,
    ) -> (PlanTelemetry, Option<GivenPlan>) {
        (NoPlan, None)
    }

    /// DSC: the references from the limited command (a plan's, with its feedback, for the
    /// joints it drives), and RDC's feedforward `ff` (the plan's acceleration alone there).
    /// Without a plan the tick's change of `q̇_d` is scaled to keep the references' torque
    /// within [`LimitConfig::reference_torque_fraction`]; returns the factor.
    fn references(
        &mut self,
        inp: &Input<N>,
        joints: &JointCheck,
        qd_cmd: &V<N>,
        plan: Option<&GivenPlan>,
        ff: &mut V<N>,
    ) -> f64 {
        let given = plan.map(|r| GivenReference {
            q: &r.q[..r.joints],
            qd: &r.qd[..r.joints],
            qdd: &r.qdd[..r.joints],
        });
        let before = self.dsc;
        self.dsc
            .step_with(&self.cfg.dsc, joints.dt, qd_cmd, &inp.q, given);
        let mut scale = 1.0;
        if plan.is_none() {
            scale = limits::reference_torque_scale(
                &self.model,
                &mut self.data,
                &self.cfg.limits,
                &self.torque_limits,
                &inp.q,
                &inp.qd,
                &self.dsc.qdd,
            );
            if scale < 1.0 {
                // The filter's change of q̇_d is linear in the command's offset from it: the
                // step again with the offset scaled gives q̈_d scaled by the same factor.
                self.dsc = before;
                let scaled = before.qd + (qd_cmd - before.qd) * scale;
                self.dsc
                    .step_with(&self.cfg.dsc, joints.dt, &scaled, &inp.q, None);
            }
        }
        *ff = self.dsc.qdd;
        if let Some(r) = plan {
            for j in 0..r.joints.min(N) {
                ff[j] = r.qdd_ff[j];
            }
        }
        scale
    }

    /// The telemetry every tick reports, with the law's part at its "no law" values.
    fn telemetry(
        &self,
        est: &Estimate,
        joint_age: f64,
        clipping: Clipping<N>,
        plan: PlanTelemetry,
    ) -> Telemetry<N> {
        #[cfg(not(feature = "qp"))]
        let _ = plan;
        Telemetry {
            mode: self.mode,
            law: ActiveLaw::Hold,
            engaged: self.engaged,
            position_error: Vector3::zeros(),
            orientation_error: 0.0,
            kvs: LawReport::default(),
            qd_kvs: V::zeros(),
            velocity_scale: 1.0,
            reference_scale: 1.0,
            position_limited: 0,
            clipping,
            estimator: est.status,
            staleness: est.staleness,
            vision_event: est.event,
            joint_age,
            bad_joint_ticks: self.bad_joint_ticks,
            fault: None,
            faults: self.faults,
            ticks: self.ticks,
            vision_superseded: self.vision_superseded,
            #[cfg(feature = "qp")]
            plan,
            #[cfg(feature = "qp")]
            plans: match &self.law {
                LawState::Optimal { law, .. } => law.counts(),
                _ => [0; 2],
            },
            #[cfg(feature = "qp")]
            plans_skipped: match &self.law {
                LawState::Optimal { law, .. } => law.skipped(),
                _ => 0,
            },
            #[cfg(feature = "qp")]
            plan_gate_std: match &self.law {
                LawState::Optimal { law, .. } => law.gate_std(),
                _ => f64::INFINITY,
            },
            #[cfg(feature = "qp")]
            plan_view_excess: match &self.law {
                LawState::Optimal { law, .. } => law.view_excess(),
                _ => 0.0,
            },
            #[cfg(feature = "qp")]
            plan_approach_excess: match &self.law {
                LawState::Optimal { law, .. } => law.approach_excess(),
                _ => 0.0,
            },
        }
    }
}

/// The most joints a plan drives ([`crate::optimal::MAX_PLANNED`]; none without the optimal
/// law).
#[cfg(feature = "qp")]
const PLANNED: usize = crate::optimal::MAX_PLANNED;
#[cfg(not(feature = "qp"))]
const PLANNED: usize = 0;

/// The plan's reference for the joints it drives (the first `joints`), as the DSC takes it.
#[derive(Clone, Copy, Debug)]
struct GivenPlan {
    joints: usize,
    q: [f64; PLANNED],
    qd: [f64; PLANNED],
    /// With the feedback (13).
    qdd: [f64; PLANNED],
    /// Without it: RDC's feedforward.
    qdd_ff: [f64; PLANNED],
}

#[cfg(feature = "qp")]
type PlanTelemetry = crate::optimal::PlanState;

/// Without the optimal law there is no plan.
#[cfg(not(feature = "qp"))]
#[derive(Clone, Copy, Debug, Default)]
struct NoPlan;
#[cfg(not(feature = "qp"))]
type PlanTelemetry = NoPlan;
