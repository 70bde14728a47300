//! The optimal law's side of the tick: the plans it requests and follows, the state feedback
//! (13) around them, and the torque bound on the joints the QP does not drive.

use nalgebra::SVector;

use super::targets::{arm_dynamics, arm_targets, full_targets, planar_targets, whole_dynamics};
use super::{
    plan_matrix, OptimalConfig, PlanLayout, PlanMatrix, PlanModel, PlanRejection, PlanReply,
    PlanRequest, PlanState, PlanVector, MAX_HORIZON, MAX_PLANNED,
};
use crate::dsc::{Dsc, DscConfig};
use crate::dynamics::{crba, gravity, rnea, rnea_rigid};
use crate::kvs::TailoredGeometry;
use crate::rdc::RdcConfig;
use crate::vsdc::{Estimate, Event, TargetEstimator, TargetSample};
use crate::{Data, Model};

type V<const N: usize> = SVector<f64, N>;
type VJ = PlanVector;

/// The plan's reference for the planned joints this tick: what the DSC takes for them instead
/// of filtering the law's command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanReference {
    /// Planned joints (the first `joints` entries are used).
    pub joints: usize,
    /// `q_d,b` (rad).
    pub q: VJ,
    /// `q̇_d,b` (rad/s).
    pub qd: VJ,
    /// `q̈_d,b` plus the state feedback (13): `q̈_d,b + k_p (q_d,b − q) + k_d (q̇_d,b − q̇)`.
    pub qdd: VJ,
    /// `q̈_d,b` alone: RDC's feedforward.
    pub qdd_ff: VJ,
}

/// What the tick tells the optimal law about the controller around it.
#[derive(Clone, Copy, Debug)]
pub struct TickContext<'a, const N: usize> {
    /// The model.
    pub model: &'a Model<N>,
    /// RDC's settings (its torque fraction and whether it adds friction).
    pub rdc: &'a RdcConfig,
    /// The DSC's settings.
    pub dsc: &'a DscConfig,
    /// Link-side torque limits (N·m).
    pub torque_limits: &'a [f64; N],
    /// Joint velocity limits (rad/s).
    pub velocity_limits: &'a [f64; N],
    /// The fraction of them the plans may use ([`crate::controller::LimitConfig`]'s
    /// `velocity_fraction`, the bound every law's command is clamped to).
    pub velocity_fraction: f64,
    /// How far inside each position limit the plans must end (rad)
    /// ([`crate::controller::LimitConfig`]'s `position_margin`).
    pub position_margin: f64,
    /// The plans' step: the nominal control period (s). Plans are laid out on this grid,
    /// whatever the measured tick interval.
    pub plan_dt: f64,
    /// The engagement ramp (s) ([`crate::controller::ModeConfig::engage_ramp`]).
    pub engage_ramp: f64,
    /// The ramp of a plan taking the joints back (after a hold, a fallback or a pending
    /// restart; not the engagement's first plan) (s)
    /// ([`crate::controller::ModeConfig::reacquire_ramp`]).
    pub takeover_ramp: f64,
    /// The fade of the estimate's last jump ([`crate::controller::Handover`]), applied to the
    /// predicted targets so that a plan does not step where the estimate did.
    pub fade: &'a crate::controller::Handover,
    /// The eye-in-hand camera (frame, mount), for the field-of-view rows; `None`: a fixed one.
    pub camera: Option<(crate::FrameId, crate::spatial::Transform)>,
}

/// The optimal law's state in the controller: its requests and replies, the running and the
/// next plan, and the counters the telemetry reports.
#[derive(Clone, Debug)]
pub struct OptimalLaw<const N: usize> {
    cfg: OptimalConfig,
    request: Option<PlanRequest>,
    active: Option<PlanReply>,
    next: Option<PlanReply>,
    next_id: u64,
    samples: [TargetSample; MAX_HORIZON + 1],
    /// How the arm is planned (`None`: not at all).
    layout: Option<PlanLayout>,
    data3: Data<3>,
    data_n: Data<N>,
    requested: u64,
    /// Replies refused.
    rejected: u64,
    applied: u64,
    /// A plan has run since the law last took over.
    started: bool,
    /// Measurements fused since the estimator last (re)started.
    fused_in_track: u32,
    /// The estimate met `settle_std` since the track's (re)start.
    vouched_in_track: bool,
    /// The track's innovations passed the estimator's χ² test since its (re)start
    /// ([`crate::vsdc::TargetEstimator::innovations_consistent`]); asked of a restarted track
    /// only.
    consistent_in_track: bool,
    /// The predicted position std the gate last tested (m).
    gate_std: f64,
    /// Request failures: the target's wrist point out of reach (IK), or a singular `J_p`.
    ik_failures: u64,
    /// When the last plan was requested (s).
    last_request_t: f64,
    /// A plan has run since construction or reset (the first one is not ramped).
    ever_planned: bool,
    /// When the running plan took the joints back from another law (s).
    takeover_t: f64,
    /// `M` at the measured state (kg·m²; its leading block, the identity beyond): its planned
    /// joints' block for the torque rate, and the plan's feedforward last tick (`None`: no plan drove).
    mass_block: PlanMatrix,
    ff_prev: Option<VJ>,
    /// The planned joints' reference acceleration before this tick's DSC step (rad/s²).
    last_qdd: VJ,
    /// A plan drove the planned joints last tick, and when a plan last handed them to the
    /// fallback law (s).
    plan_drove: bool,
    fallback_t: f64,
    /// When the estimator track's first plan was requested (s; `None` before it).
    track_plan_t: Option<f64>,
}

impl OptimalConfig {
    /// The fraction of the planned joints' torque limits the QP plans to: `torque_share` of
    /// RDC's `torque_fraction`.
    pub fn planned_torque_fraction(&self, rdc: &RdcConfig) -> f64 {
        self.torque_share * rdc.torque_fraction
    }
}

impl<const N: usize> OptimalLaw<N> {
    /// The law's state for `model`, with no plan.
    pub fn new(cfg: OptimalConfig, model: &Model<N>) -> Self {
        Self {
            cfg,
            request: None,
            active: None,
            next: None,
            next_id: 0,
            samples: [TargetSample::default(); MAX_HORIZON + 1],
            layout: PlanLayout::of(model),
            data3: Data::new_empty(),
            data_n: Data::new(model),
            requested: 0,
            rejected: 0,
            applied: 0,
            started: false,
            fused_in_track: 0,
            vouched_in_track: false,
            consistent_in_track: false,
            gate_std: f64::INFINITY,
            ik_failures: 0,
            last_request_t: f64::NEG_INFINITY,
            ever_planned: false,
            takeover_t: f64::NEG_INFINITY,
            mass_block: PlanMatrix::identity(),
            ff_prev: None,
            last_qdd: VJ::zeros(),
            plan_drove: false,
            fallback_t: f64::NEG_INFINITY,
            track_plan_t: None,
        }
    }

    /// Forgets the plans (the counters are kept).
    pub fn reset(&mut self) {
        self.active = None;
        self.next = None;
        self.request = None;
        self.started = false;
        self.fused_in_track = 0;
        self.vouched_in_track = false;
        self.consistent_in_track = false;
        self.gate_std = f64::INFINITY;
        self.last_request_t = f64::NEG_INFINITY;
        self.ever_planned = false;
        self.takeover_t = f64::NEG_INFINITY;
        self.last_qdd = VJ::zeros();
        self.ff_prev = None;
        self.plan_drove = false;
        self.fallback_t = f64::NEG_INFINITY;
        self.track_plan_t = None;
    }

    /// Takes the request the last ticks made, if any.
    pub fn take_request(&mut self) -> Option<PlanRequest> {
        self.request.take()
    }

    /// Hands a plan back; an unsolved or empty plan is ignored.
    pub fn submit(&mut self, reply: &PlanReply) -> Result<(), PlanRejection> {
        let r = self.check(reply);
        match r {
            Ok(()) => self.next = Some(*reply),
            Err(_) => self.rejected += 1,
        }
        r
    }

    /// Whether `reply` may be followed: solved, 1..=`MAX_HORIZON` steps, answering a request
    /// this law made and no older than the plan it would replace, every number finite. A reply
    /// comes from another thread or process; one that fails any of these is refused whole.
    fn check(&self, reply: &PlanReply) -> Result<(), PlanRejection> {
        if !reply.solved {
            return Err(PlanRejection::Unsolved);
        }
        let n = reply.n;
        if n == 0 || n > super::MAX_HORIZON {
            return Err(PlanRejection::Steps);
        }
        let newest = self.next.or(self.active).map(|p| p.id);
        if reply.id >= self.next_id || newest.is_some_and(|id| reply.id < id) {
            return Err(PlanRejection::Id);
        }
        let finite = |v: &[VJ]| v.iter().all(|x| x.iter().all(|c| c.is_finite()));
        if !reply.t0.is_finite()
            || !finite(&reply.acc[..n])
            || !finite(&reply.q[..=n])
            || !finite(&reply.qd[..=n])
        {
            return Err(PlanRejection::NonFinite);
        }
        Ok(())
    }

    /// Plan replies refused by [`Self::submit`].
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Plans requested and plans applied so far.
    pub fn counts(&self) -> [u64; 2] {
        [self.requested, self.applied]
    }

    /// Fused measurements that made no request (the target out of reach, or singular).
    pub fn skipped(&self) -> u64 {
        self.ik_failures
    }

    /// The plan gate's predicted position std at the last fused measurement (m; infinite
    /// before one, 0 when `settle_std` is off).
    pub fn gate_std(&self) -> f64 {
        self.gate_std
    }

    /// The running plan's field-of-view slack ([`PlanReply::view_excess`]; 0 without a plan).
    pub fn view_excess(&self) -> f64 {
        self.active.as_ref().map_or(0.0, |a| a.view_excess)
    }

    /// The running plan's approach-cone slack ([`PlanReply::approach_excess`]; 0 without a
    /// plan).
    pub fn approach_excess(&self) -> f64 {
        self.active.as_ref().map_or(0.0, |a| a.approach_excess)
    }

    /// Whether the approach uses the fallback law while the estimate settles.
    fn approach_while_settling(&self, engage_ramp: f64) -> bool {
        self.cfg.approach_while_settling && engage_ramp > 0.0
    }

    /// Whether the planned joints follow a plan at `t` (as [`Self::step`] will decide) or rest
    /// while the first plan is pending, rather than follow the fallback law.
    pub fn drives_arm(&self, t: f64, plan_dt: f64, engage_ramp: f64) -> bool {
        if !self.started {
            return !self.approach_while_settling(engage_ramp);
        }
        let plan = match self.next {
            Some(nx) if nx.t0 <= t + 0.5 * plan_dt => Some(nx),
            _ => self.active,
        };
        plan.is_some_and(|a| t <= a.t0 + 2.0 * a.n as f64 * plan_dt)
    }

    /// Before the DSC: the planned joints come to rest while the first plan is pending; every
    /// joint the QP is not driving this tick (the wrist always, the planned joints while the
    /// fallback law drives them) has its velocity command limited so the DSC's acceleration
    /// `(q̇_cmd − q̇_d) a / T` stays within a per-joint torque budget `(f τ̄_j − |G_j|) / M_jj`
    /// (full model at the measured state), and then within every joint's budget through the
    /// coupled `M q̈ + C q̇ + G` (one common factor): `f` is
    /// [`OptimalConfig::wrist_torque_fraction`] for the wrist and the QP's torque fraction for
    /// the planned joints. Without it the handover to the fallback law is a velocity step,
    /// which the DSC turns into a torque spike. `plan_drives`: [`Self::drives_arm`] this tick;
    /// `dsc`: the references before this tick's DSC step; `dt`: the tick's interval (s).
    /// When a plan hands the planned joints to the fallback law, their acceleration bound is
    /// ramped up from zero over [`TickContext::takeover_ramp`] (the fallback's first command is
    /// a catch-up that would otherwise step the torque within one tick).
    pub fn bound_accelerations(
        &mut self,
        ctx: &TickContext<'_, N>,
        data: &mut Data<N>,
        dsc: &Dsc<N>,
        plan_drives: bool,
        t: f64,
        dt: f64,
        q: &V<N>,
        qd: &V<N>,
        qd_cmd: &mut V<N>,
    ) {
        if self.plan_drove && !plan_drives {
            self.fallback_t = t;
        }
        self.plan_drove = plan_drives;
        let planned = self.planned().unwrap_or(0);
        self.last_qdd = VJ::from_fn(|j, _| if j < planned { dsc.qdd[j] } else { 0.0 });
        let since = t - self.fallback_t;
        let handover = if ctx.takeover_ramp > 0.0 && since < ctx.takeover_ramp {
            let x = (since / ctx.takeover_ramp).clamp(0.0, 1.0);
            x * x * (3.0 - 2.0 * x)
        } else {
            1.0
        };
        // While the first plan is pending: rest, or approach with the fallback law under the
        // torque bound below (`approach_while_settling`, with an engagement ramp only).
        if !self.started && !self.approach_while_settling(ctx.engage_ramp) {
            for j in 0..planned {
                qd_cmd[j] = 0.0;
            }
        }
        let first = if plan_drives { planned } else { 0 };
        let model = ctx.model;
        if first >= N {
            // Every joint planned (a planar arm, a whole arm): the mass matrix only for the
            // torque rate.
            if self.cfg.torque_rate > 0.0 {
                self.mass_block = plan_matrix(crba(model, data, q));
            }
            return;
        }
        let g = *gravity(model, data, q);
        let mass = *crba(model, data, q);
        self.mass_block = plan_matrix(&mass);
        // C q̇ + G, and the friction RDC adds.
        let h = if ctx.rdc.friction {
            *rnea(model, data, q, qd, &V::zeros())
        } else {
            *rnea_rigid(model, data, q, qd, &V::zeros())
        };
        let a = 1.0 - crate::math::exp(-dt / ctx.dsc.time_constant);
        let arm_frac = self.cfg.planned_torque_fraction(ctx.rdc);
        let frac = |j: usize| {
            if j < planned {
                arm_frac
            } else {
                self.cfg.wrist_torque_fraction
            }
        };
        // Per joint first: the torque step (the acceleration within `wrist_torque_step ·
        // τ̄_j / M_jj` of last tick's), then the joint's own inertia and gravity (the budget
        // wins where the two disagree).
        let step = self.cfg.wrist_torque_step;
        for j in first..N {
            let m = mass[(j, j)].max(1e-9);
            if step > 0.0 {
                let da = step * ctx.torque_limits[j] / m;
                let (lo, hi) = (dsc.qdd[j] - da, dsc.qdd[j] + da);
                let acc = ((qd_cmd[j] - dsc.qd[j]) * a / dt).clamp(lo, hi);
                qd_cmd[j] = dsc.qd[j] + acc * dt / a;
            }
            let budget = (frac(j) * ctx.torque_limits[j] - g[j].abs()).max(0.0);
            let ramp = if j < planned { handover } else { 1.0 };
            let acc = ramp * budget / m;
            let dv = acc * dt / a;
            qd_cmd[j] = qd_cmd[j].clamp(dsc.qd[j] - dv, dsc.qd[j] + dv);
        }
        // Then together, through the coupled inertia: the bounded joints' DSC accelerations
        // scaled by one factor so that `M q̈ + C q̇ + G` stays within every joint's budget
        // (the other joints at their last accelerations). A joint over its budget without
        // them only limits them if they would push it further.
        let acc_b = V::<N>::from_fn(|j, _| {
            if j >= first {
                (qd_cmd[j] - dsc.qd[j]) * a / dt
            } else {
                0.0
            }
        });
        let acc_a = V::<N>::from_fn(|j, _| if j < first { dsc.qdd[j] } else { 0.0 });
        let c = mass * acc_a + h;
        let d = mass * acc_b;
        // The rows of the bounded joints only: a plan's joints are the QP's (and RDC's
        // headroom's) business, and letting them veto the wrist would freeze it whenever the
        // plan uses its torque, and the camera on it would lose the target.
        let scale =
            crate::rdc::headroom_scale(&c, &d, first..N, |j| frac(j) * ctx.torque_limits[j]);
        if scale < 1.0 {
            for j in first..N {
                qd_cmd[j] = dsc.qd[j] + (qd_cmd[j] - dsc.qd[j]) * scale;
            }
        }
    }

    /// The law's part of a tick at `t` with the measured `q`, `q̇`: promote a plan whose time
    /// has come, request the next period's plan on a fused measurement, and return the plan's
    /// reference with the feedback (13) for the planned joints, if a plan drives them.
    /// `active_law`: the optimal law produced this tick's command (otherwise the plans are
    /// dropped).
    pub fn step(
        &mut self,
        ctx: &TickContext<'_, N>,
        estimator: &TargetEstimator,
        geom: Option<&TailoredGeometry>,
        t: f64,
        q: &V<N>,
        qd: &V<N>,
        est: &Estimate,
        active_law: bool,
    ) -> (PlanState, Option<PlanReference>) {
        let dt = ctx.plan_dt;
        let Some(nj) = self.planned() else {
            return (PlanState::None, None);
        };
        if !active_law {
            self.ff_prev = None;
            self.active = None;
            self.next = None;
            self.started = false;
            self.track_plan_t = None;
            return (PlanState::None, None);
        }
        if let Some(nx) = self.next {
            if nx.t0 <= t + 0.5 * dt {
                // Ramped in when it takes the joints from another law: a hold, a fallback, a
                // pending restart, or the approach while the estimate settled.
                let from_approach =
                    !self.ever_planned && self.approach_while_settling(ctx.engage_ramp);
                if self.active.is_none() && (self.ever_planned || from_approach) {
                    self.takeover_t = t;
                }
                self.ever_planned = true;
                self.active = Some(nx);
                self.next = None;
                self.applied += 1;
                self.started = true;
            }
        }
        // A plan per fused measurement, and while the estimator coasts (a lost frame, a
        // blackout) one per horizon from its prediction as long as the estimate is valid: the
        // plans stay continuous instead of handing the planned joints to the fallback law,
        // whose first command differs from the plan's by a torque step.
        // Plans start once the estimate has settled on this track: an oscillator fitted to a
        // handful of measurements can be tens of centimetres off, and a plan that acts on it
        // at full torque moves the camera away from the target.
        match est.event {
            Event::Initialized => {
                self.fused_in_track = 1;
                self.track_plan_t = None;
            }
            Event::Fused => self.fused_in_track += 1,
            _ => {}
        }
        let horizon = self.cfg.qp.horizon as f64 * dt;
        // The covariance test, on the measurements that change it: a restart clears it, a
        // fuse that meets `settle_std` sets it for the rest of the track.
        if matches!(est.event, Event::Fused | Event::Initialized) {
            self.gate_std = if self.cfg.settle_std > 0.0 {
                estimator.predicted_position_std(horizon).max()
            } else {
                0.0
            };
            let vouched = self.cfg.settle_std > 0.0 && self.gate_std <= self.cfg.settle_std;
            if est.event == Event::Initialized {
                self.vouched_in_track = false;
                self.consistent_in_track = false;
            }
            self.vouched_in_track |= vouched;
            self.consistent_in_track |= estimator.innovations_consistent();
        }
        // A restarted track (plans ran before it) also waits for its innovations' χ² test: the
        // target may still be changing the motion that restarted it.
        let settled = self.fused_in_track >= self.cfg.settle_measurements.max(1)
            && (self.cfg.settle_std <= 0.0 || self.vouched_in_track)
            && (self.consistent_in_track || !self.ever_planned);
        let coasting_due = est.is_valid() && t - self.last_request_t >= horizon - 0.5 * dt;
        if settled && (matches!(est.event, Event::Fused | Event::Initialized) || coasting_due) {
            self.last_request_t = t;
            self.request_plan(ctx, estimator, geom, t, q, qd, nj);
        }
        let Some(a) = self.active else {
            self.ff_prev = None;
            let state = if self.started {
                PlanState::Fallback
            } else {
                PlanState::Pending
            };
            return (state, None);
        };
        if t > a.t0 + 2.0 * a.n as f64 * dt {
            // More than a period past its end: the next plan is lost; the fallback law drives.
            self.active = None;
            self.ff_prev = None;
            return (PlanState::Fallback, None);
        }
        let (qb, qdb, qddb, past) = a.reference(t, dt);
        let [kp, kd] = self.cfg.feedback;
        let mut r = PlanReference {
            joints: nj,
            q: qb,
            qd: qdb,
            qdd: VJ::zeros(),
            qdd_ff: qddb,
        };
        for j in 0..nj {
            r.qdd[j] = qddb[j] + kp * (qb[j] - q[j]) + kd * (qdb[j] - qd[j]);
        }
        // Taking the joints back from another law, the plan's accelerations are ramped in
        // (smoothstep): its first plan asks for a catch-up at the torque budget, which would
        // step the torque from what the other law was giving.
        let ramp = ctx.takeover_ramp;
        let since = t - self.takeover_t;
        if ramp > 0.0 && since < ramp {
            let x = (since / ramp).clamp(0.0, 1.0);
            let b = x * x * (3.0 - 2.0 * x);
            r.qdd *= b;
            r.qdd_ff *= b;
        }
        // The torque rate: a receding-horizon plan is bang-bang where its torque bounds bind
        // (full acceleration one way, then the other, at a block boundary), and each new plan
        // starts afresh where the last one was decelerating to its terminal state; followed
        // as is, the torque steps by up to twice its limit within a tick. The plan's
        // acceleration (the feedforward) moves from last tick's — or from the other law's at
        // a takeover — toward the plan's by one common fraction, the largest that keeps every
        // joint's torque change `(M Δq̈)_j` within `torque_rate · T · τ̄_j` (`M` the planned
        // joints' block: their coupling counts, which on a light forearm joint is most of its
        // torque change): the result is a convex combination of two accelerations within the
        // (affine) torque bounds, so it is within them too, which a per-joint clamp would not
        // be (it breaks the plan's coupling through M). The state feedback (13) on top
        // corrects what the lag leaves.
        let rate = self.cfg.torque_rate;
        if rate > 0.0 {
            let prev = self.applied_acceleration();
            // A whole arm's block is all of `M`. J1..J3 of a spherical-wrist arm take their
            // diagonal alone (`|Δq̈_j| ≤ torque_rate · T · τ̄_j / M_jj`): their block leaves out
            // the wrist's coupling, and with it the M-16iB's `flex_8hz` fell from 47 to 36 of
            // 48 and `side_60deg` from 48 to 14 (seeds 1001–1048).
            let full = self.layout == Some(PlanLayout::Full);
            let torque_change = if full {
                self.mass_block * (r.qdd_ff - prev)
            } else {
                VJ::zeros()
            };
            let mut frac = 1.0f64;
            for j in 0..nj {
                let dt = ctx.plan_dt.max(0.0);
                let (change, step) = if full {
                    (torque_change[j].abs(), rate * dt * ctx.torque_limits[j])
                } else {
                    let m = self.mass_block[(j, j)].max(1e-9);
                    (
                        (r.qdd_ff[j] - prev[j]).abs(),
                        rate * dt * ctx.torque_limits[j] / m,
                    )
                };
                if change > step {
                    frac = frac.min(step / change);
                }
            }
            for j in 0..nj {
                let feedback = r.qdd[j] - r.qdd_ff[j];
                r.qdd_ff[j] = prev[j] + frac * (r.qdd_ff[j] - prev[j]);
                r.qdd[j] = r.qdd_ff[j] + feedback;
            }
        }
        self.ff_prev = Some(r.qdd_ff);
        let state = if past {
            PlanState::Shifted
        } else {
            PlanState::Fresh
        };
        (state, Some(r))
    }

    /// The planned joints' acceleration last applied: the plan's feedforward, or the other
    /// law's before this tick's DSC step when no plan drove.
    fn applied_acceleration(&self) -> VJ {
        self.ff_prev.unwrap_or(self.last_qdd)
    }

    /// The joints the law plans (`None`: an arm it does not plan).
    fn planned(&self) -> Option<usize> {
        self.layout.map(|l| l.joints(N))
    }

    /// Writes the request for a plan from `t`: continuing the running plan's reference (or
    /// from the measured state without one), the reply arriving a solve time later while the
    /// running plan, which lasts a whole period, covers the gap. The targets are the VSDC's
    /// prediction in joint coordinates; `M`, `C`, `G` are the planned joints' model (12) at
    /// the plan's start.
    fn request_plan(
        &mut self,
        ctx: &TickContext<'_, N>,
        estimator: &TargetEstimator,
        geom: Option<&TailoredGeometry>,
        t: f64,
        q: &V<N>,
        qd: &V<N>,
        nj: usize,
    ) {
        let dt = ctx.plan_dt;
        let model = ctx.model;
        let n = self.cfg.qp.horizon;
        let t0 = t;
        let (q0, qd0) = match &self.active {
            Some(a) if a.t0 + a.n as f64 * dt > t => {
                let (q, qd, _, _) = a.reference(t0, dt);
                (q, qd)
            }
            _ => (
                VJ::from_fn(|j, _| if j < nj { q[j] } else { 0.0 }),
                VJ::from_fn(|j, _| if j < nj { qd[j] } else { 0.0 }),
            ),
        };
        // Where the plan's changes start ([`crate::qp::QpConfig::rate_weight`]).
        let prev = self.applied_acceleration();
        let qdd0 = VJ::from_fn(|j, _| if j < nj { prev[j] } else { 0.0 });
        let offset = ((t0 - t) / dt).round().max(0.0) as usize;
        let m = (offset + n + 1).min(self.samples.len());
        estimator.predict_trajectory(dt, &mut self.samples[..m]);
        for smp in &mut self.samples[..m] {
            ctx.fade.apply_sample(smp);
        }
        let mut req = PlanRequest {
            id: self.next_id,
            t0,
            dt,
            n,
            joints: nj,
            track_acceleration: self.cfg.track_target_acceleration,
            relinearize: self.cfg.relinearize,
            model: PlanModel::None,
            friction: false,
            q0,
            qd0,
            qdd0,
            q_tgt: [VJ::zeros(); MAX_HORIZON],
            qd_tgt: [VJ::zeros(); MAX_HORIZON],
            mass: PlanMatrix::zeros(),
            coriolis: PlanMatrix::zeros(),
            gravity: VJ::zeros(),
            v_max: [0.0; MAX_PLANNED],
            tau_max: [0.0; MAX_PLANNED],
            q_lower: [f64::NEG_INFINITY; MAX_PLANNED],
            q_upper: [f64::INFINITY; MAX_PLANNED],
            view: super::NO_SOFT_ROWS,
            view_count: 0,
            approach: super::NO_SOFT_ROWS,
            approach_count: 0,
        };
        let samples = &self.samples[offset..];
        let layout = self.layout;
        let ok = offset + n < m
            && match (layout, geom) {
                (Some(PlanLayout::Wrist), Some(g)) => arm_targets(model, g, samples, &q0, &mut req),
                (Some(PlanLayout::Planar), _) => {
                    planar_targets(model, &mut self.data_n, samples, &q0, &mut req)
                }
                (Some(PlanLayout::Full), _) => {
                    full_targets(model, &mut self.data_n, samples, &q0, &mut req)
                }
                _ => false,
            };
        let dynamics = match (ok, layout) {
            (true, Some(PlanLayout::Wrist)) => {
                arm_dynamics(&mut self.data3, model, q, &q0, &qd0, &mut req)
            }
            (true, Some(_)) => Some(whole_dynamics(&mut self.data_n, model, &q0, &qd0, &mut req)),
            _ => None,
        };
        let Some((mass, coriolis, grav)) = dynamics else {
            self.ik_failures += 1;
            return;
        };
        req.mass = mass;
        req.coriolis = coriolis;
        req.gravity = grav;
        if ctx.rdc.friction {
            // RDC adds the model's friction: viscous into C (exact along the plan), Coulomb at
            // the start's velocity sign into G.
            req.friction = true;
            for j in 0..nj {
                let d = model.joint(j).drive;
                req.coriolis[(j, j)] += d.viscous;
                req.gravity[j] += d.friction(qd0[j]) - d.viscous * qd0[j];
            }
        }
        // A young track's first plans get part of the torque bound, ramped to the whole.
        let since = t - *self.track_plan_t.get_or_insert(t);
        let ramp = if self.cfg.track_ramp > 0.0 {
            let x = (since / self.cfg.track_ramp).clamp(0.0, 1.0);
            self.cfg.track_ramp_start + (1.0 - self.cfg.track_ramp_start) * x
        } else {
            1.0
        };
        let frac = self.cfg.planned_torque_fraction(ctx.rdc) * ramp;
        for j in 0..nj {
            req.v_max[j] = ctx.velocity_limits[j] * ctx.velocity_fraction;
            req.tau_max[j] = ctx.torque_limits[j] * frac;
            let l = model.joint(j).limits;
            if l.lower.is_finite() && l.upper.is_finite() {
                // Inside the limits less the margin, widened to the start where that is
                // outside already (the plan may then only come back).
                let (lo, hi) = (l.lower + ctx.position_margin, l.upper - ctx.position_margin);
                if lo < hi {
                    req.q_lower[j] = lo.min(q0[j]);
                    req.q_upper[j] = hi.max(q0[j]);
                }
            }
        }
        // The field of view along the plan (the planned joints from the plan's start, the
        // others — a wrist — as measured).
        let wrist = layout == Some(PlanLayout::Wrist);
        if let (true, Some(camera), true) = (self.cfg.view.enabled, ctx.camera, N >= 6) {
            let qv = V::<N>::from_fn(|j, _| if j < nj { q0[j] } else { q[j] });
            let bs = self.cfg.qp.block;
            req.view_count = super::view::view_rows(
                &self.cfg.view,
                model,
                &mut self.data_n,
                camera,
                &qv,
                &self.samples[offset..],
                nj,
                n / bs,
                bs,
                &mut req.view,
            );
        }
        // The approach cone (an arm's wrist point against the predicted grasp frames).
        if let (true, Some(g), true) = (self.cfg.approach.enabled, geom, wrist) {
            let bs = self.cfg.qp.block;
            req.approach_count = super::approach::approach_rows(
                &self.cfg.approach,
                model,
                g,
                &q0,
                &self.samples[offset..],
                n / bs,
                bs,
                &mut req.approach,
            );
        }
        self.request = Some(req);
        self.next_id += 1;
        self.requested += 1;
    }
}
