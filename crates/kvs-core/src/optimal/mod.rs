//! The constrained-optimal KVS law (feature `qp`). On a 6-DOF arm with a spherical wrist J1..J3
//! follow a plan of the QP (10)–(12) with the state feedback (13); J4..J6 keep the tailored law's
//! direct tracking of the target orientation.
//!
//! The same law drives other arms ([`PlanLayout`], [`planned_joints`]): a planar 2-DOF arm has
//! both joints planned, the targets from the tool point's inverse kinematics onto the predicted
//! target point and the generic law (3) on the position features as the fallback; any other 6-
//! or 7-joint arm (an offset wrist, a redundant arm) has every joint planned on its full
//! dynamics, the targets from the tool frame's inverse kinematics onto the predicted target
//! frame at every step, and the pose law as the fallback.
//!
//! **The tick never waits on the solver.** At each tick that fuses a measurement the controller
//! writes a [`PlanRequest`] starting now — from the running plan's reference (or the measured
//! state without one), with the VSDC prediction of the target over the next period in joint
//! coordinates (wrist-point IK, velocities through `J_p⁻¹`) and `M, C, G` of the simplified
//! J1..J3 model (wrist frozen) at that state. Whoever owns the solver (a worker thread in a real
//! controller, the simulator's adapter here) solves it with a [`PlanSolver`] and hands the
//! [`PlanReply`] back; meanwhile the running plan, which lasts a whole period, covers the solve
//! time. If the next plan is late or failed, the previous one runs on past its end with its last
//! velocity (shifted, zero acceleration) for at most one more period, and after that the
//! tailored Jacobian law takes over; [`PlanState`] in the telemetry says which. Until the first
//! plan of an engagement arrives, J1..J3 come to rest ([`PlanState::Pending`]) instead of
//! starting on the Jacobian law, whose un-ramped first command is a torque spike. The wrist
//! (J4..J6, outside the QP) has its accelerations bounded by a torque budget
//! ([`OptimalConfig::wrist_torque_fraction`]).
//!
//! A worker thread for a real controller: the tick `take`s the request (a `Copy` value) and
//! pushes it into a one-slot mailbox (e.g. crossbeam's `ArrayQueue` of capacity 1 with `force_push`, so a newer
//! request replaces one the worker has not started), the worker owns the [`PlanSolver`] and
//! pushes the reply into a second one-slot mailbox that the tick polls before calling
//! [`crate::Controller::submit_plan`]. Neither side blocks; a reply older than the current
//! request is harmless (it takes effect at its own start time and the next one replaces it).
//! The simulator and the Python binding solve right after the tick instead, which is the same
//! timing with a zero solve time (the plan applies from the next tick).
//!
//! Around the plan: the plans start once the estimate has settled
//! ([`OptimalConfig::settle_measurements`]); `M, C, G` are re-linearised along each plan
//! ([`OptimalConfig::relinearize`]); the QP's `C` and `G` carry the model's friction when RDC
//! adds it; RDC scales its feedback into the torque the plan leaves
//! (`RdcConfig::feedback_headroom`); the wrist's feedforward is taken against the plan's J1..J3
//! rates, not the tailored law's J1..J3 command. What the law achieves, and the measurements
//! behind its defaults: `docs/results.md` in the repository.
//! Nothing here allocates; the request and the reply are fixed-size (`MAX_HORIZON`).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

mod approach;
mod law;
mod targets;
mod view;

pub use approach::ApproachConfig;
pub use law::{OptimalLaw, PlanReference, TickContext};
pub use view::ViewConfig;

use crate::dynamics::{coriolis_matrix, crba, gravity, rnea, rnea_rigid};
use crate::qp::{QpConfig, QpData, QpError, QpPlanner, SoftRow, StepDynamics};
use crate::{Data, Model};

/// Soft rows of one kind a request can carry (the field of view's, the approach cone's: one
/// per checkpoint, [`ViewConfig::checkpoints`], [`ApproachConfig::checkpoints`]).
pub const MAX_SOFT_ROWS: usize = 8;

/// A request's rows of one kind when it has none (their count 0).
pub const NO_SOFT_ROWS: [SoftRow<MAX_PLANNED>; MAX_SOFT_ROWS] = [SoftRow {
    end: 1,
    g: [0.0; MAX_PLANNED],
    h: 0.0,
    penalty: 1.0,
}; MAX_SOFT_ROWS];

/// Largest horizon a request can carry (steps): 128, e.g. a 7.5 Hz camera at 1 kHz. A longer
/// one is a configuration error ([`OptimalConfig::validate`], [`PlanSolver::new`]).
pub const MAX_HORIZON: usize = 128;

type V3 = SVector<f64, 3>;

/// The most joints a plan can carry: 7 (every joint of a 6- or 7-joint arm without a
/// spherical wrist; J1..J3 of one with it, and a planar arm's two, use the first entries).
pub const MAX_PLANNED: usize = 7;

/// A planned joints' vector (the first [`PlanRequest::joints`] entries used, the rest zero).
pub type PlanVector = SVector<f64, MAX_PLANNED>;

/// A planned joints' matrix (the leading `joints × joints` block used).
pub type PlanMatrix = SMatrix<f64, MAX_PLANNED, MAX_PLANNED>;

/// `v`'s entries first, zero beyond (at most [`MAX_PLANNED`] are taken).
pub fn plan_vector(v: &[f64]) -> PlanVector {
    PlanVector::from_fn(|j, _| v.get(j).copied().unwrap_or(0.0))
}

/// `m` in the leading block, the identity beyond (the unused joints: unit mass, nothing
/// else; at most [`MAX_PLANNED`] rows are taken).
pub fn plan_matrix<const M: usize>(m: &SMatrix<f64, M, M>) -> PlanMatrix {
    PlanMatrix::from_fn(|i, j| {
        if i < M && j < M {
            m[(i, j)]
        } else {
            f64::from(u8::from(i == j))
        }
    })
}

/// Per-joint bounds: `v`'s entries first, `fill` beyond.
pub fn plan_bounds(v: &[f64], fill: f64) -> [f64; MAX_PLANNED] {
    core::array::from_fn(|j| v.get(j).copied().unwrap_or(fill))
}

/// Settings of the optimal law.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct OptimalConfig {
    /// The QP.
    pub qp: QpConfig,
    /// State feedback (13) around the plan: position gain (1/s²) and velocity gain (1/s).
    pub feedback: [f64; 2],
    /// The share of RDC's torque bound ([`crate::rdc::RdcConfig::torque_fraction`] of the
    /// limits) the plans may use, in (0, 1]: the rest is the state feedback's headroom. (The
    /// plans' velocity bound is the controller's own, [`crate::controller::LimitConfig`]'s
    /// `velocity_fraction`: one knob each.)
    pub torque_share: f64,
    /// The wrist's torque budget, a fraction of J4..J6's limits in (0, 1]: the tailored law
    /// drives the wrist outside the QP, so its commanded accelerations are bounded per joint by
    /// `(f τ̄_j − |G_j|) / M_jj` (full model at the measured state) before the DSC. Without it,
    /// the wrist's direct tracking jerks at engagement, and through `M`'s coupling blocks also
    /// loads J1..J3 beyond what their plan allowed.
    pub wrist_torque_fraction: f64,
    /// The largest change per tick of the torque the law lets the joints it bounds ask for
    /// (the wrist; the planned joints while the fallback drives them), a fraction of each
    /// one's limit, ≥ 0 (0: off): their DSC acceleration stays within
    /// `wrist_torque_step · τ̄_j / M_jj` of last tick's. An estimator restart or a re-acquisition
    /// otherwise swings the wrist's command from rest to its whole budget within one tick (J6
    /// stepped by 0.73 of its limit on `target_stops` with the detector in the loop). 0.4: under
    /// the half of the limit a drive's current loop takes as a step (the suite's criterion), with
    /// 0.1 left for the coupling through `M`; the planned joints' `torque_rate` (0.1 per tick)
    /// applied to the wrist lags its tracking of a noisy camera (`position_noise_3mm` 45 → 43 of
    /// 48 on seeds 1001–1048).
    pub wrist_torque_step: f64,
    /// Regularise the plan toward the target's accelerations, `ε ‖q̈_d − q̈_tgt‖²` (the
    /// target's joint accelerations from its predicted joint velocities), instead of toward
    /// zero, `ε ‖q̈_d‖²`, which makes the plan lag an accelerating target.
    pub track_target_acceleration: bool,
    /// Re-linearisation passes (0: `M, C, G` frozen at the period start, as in (12)). Each
    /// pass evaluates `M, C, G` of the planned joints' model at every step of the plan just
    /// made (one evaluation per step) and solves the QP again with them, so the torque bounds
    /// hold along the trajectory actually planned. Each pass costs one more solve.
    pub relinearize: u32,
    /// The fewest measurements the estimator must have fused since its last (re)start before
    /// plans are requested (J1..J3 rest until then, [`PlanState::Pending`]). With
    /// `settle_std` it is a floor: the covariance of a track just restarted on a slowing
    /// target vouches after a handful of measurements, while the target is still changing its
    /// motion, and plans started a measurement or two earlier excite a flexible arm
    /// (`docs/results.md`). On a restarted track (plans ran before it) they also wait for its
    /// innovations to pass the estimator's χ² test ([`crate::vsdc::TargetEstimator::innovations_consistent`]), the
    /// statistical form of "no longer changing its motion"; with it the floor could be the
    /// test's own window, but it stays at the measured 15 (`docs/estimator.md`).
    pub settle_measurements: u32,
    /// Plans are requested once the estimator vouches for its prediction over one horizon:
    /// the position's standard deviation predicted `T_h` ahead
    /// ([`crate::vsdc::TargetEstimator::predicted_position_std`], the covariance propagated
    /// through the motion model, its parameters' uncertainty included), at most `settle_std`
    /// (m) on every axis, `T_h` the horizon's duration. An oscillator fitted to a handful of
    /// measurements can be tens of centimetres off, and a plan acting on it at full torque
    /// moves the camera away from the target; the covariance says when it no longer is. 0: the
    /// count alone decides.
    pub settle_std: f64,
    /// While the first plan is pending (the estimate settling), J1..J3 approach with the
    /// fallback (tailored) law under the same per-joint and coupled torque bound as the wrist,
    /// instead of resting — only when an engagement ramp is configured. The QP then takes over
    /// near the target, so it no longer does the approach the paper's Fig. 12 is about. Off by
    /// default.
    pub approach_while_settling: bool,
    /// The torque rate (fraction of the limit per second, ≥ 0; 0: off). The planned joints:
    /// the plan's acceleration (the feedforward) moves from last tick's toward the plan's by
    /// one common fraction, the largest with every joint's change within
    /// `torque_rate · T · τ̄_j / M_jj`, so the torque does not step where the plan switches from
    /// full acceleration to full deceleration or a new plan starts where the last one was
    /// decelerating, and stays within the torque bounds (a convex combination of two
    /// accelerations within them). The joints the law bounds instead have their own limit,
    /// [`Self::wrist_torque_step`]. The default, 100, is measured on the 6-DOF arm; the planar
    /// arm's hand-moved paths (`kvs_sim::paper::fig10_config`) track worse with it and run
    /// without.
    pub torque_rate: f64,
    /// The first plans of each estimator track plan to a smaller torque bound: the QP's
    /// torque fraction times `track_ramp_start` at the track's first plan, rising linearly to
    /// the whole fraction over `track_ramp` s (0: off). The eye-in-hand camera sees the target
    /// through the arm's deflection, which a start at the whole budget makes largest while the
    /// track is youngest: on the flexible arm (`flex_8hz`) such a start biased the
    /// measurements enough for the estimator to switch to a wrong rope hypothesis, reject
    /// what followed as outliers and lose the target (`docs/results.md`).
    pub track_ramp: f64,
    /// The fraction of the torque bound the track's first plan gets, in (0, 1]
    /// ([`Self::track_ramp`]).
    pub track_ramp_start: f64,
    /// The field of view as soft rows of the QP (off by default; `view.rs`).
    pub view: ViewConfig,
    /// The approach cone as soft rows of the QP (off by default; `approach.rs`).
    pub approach: ApproachConfig,
}

impl Default for OptimalConfig {
    /// The QP with a terminal weight λ = 100 and an acceleration penalty ε = 1e-6 s⁴ toward the
    /// target's accelerations, move blocking over 11 steps (3 blocks per period: the same
    /// closed loop as 3-step blocks, at a quarter of the solve time); one re-linearisation
    /// pass; feedback 25 1/s², 10 1/s; 90 % of the velocity and 95 % of the torque limits, 80 %
    /// for the wrist; plans once the predicted position is known to 6.5 mm over the horizon
    /// (and at least 15 measurements fused); a torque rate of 100 1/s; each track's first
    /// plans from 70 % of the torque bound, the whole bound 0.3 s later.
    /// `kvs_sim::paper::fig12_config` plans to 85 % of the torque limits instead (the margin for
    /// the wrist coupling the J1..J3 model lacks).
    fn default() -> Self {
        Self {
            qp: QpConfig {
                lambda: 100.0,
                regularization: 1e-6,
                block: 11,
                ..QpConfig::default()
            },
            feedback: [25.0, 10.0],
            torque_share: 0.95,
            wrist_torque_fraction: 0.8,
            wrist_torque_step: 0.4,
            track_target_acceleration: true,
            relinearize: 1,
            settle_measurements: 15,
            settle_std: 0.0065,
            approach_while_settling: false,
            torque_rate: 100.0,
            track_ramp: 0.3,
            track_ramp_start: 0.7,
            view: ViewConfig::default(),
            approach: ApproachConfig::default(),
        }
    }
}

impl OptimalConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), QpError> {
        self.qp.validate()?;
        if self.relinearize > 5 {
            return Err(QpError::Config(crate::FieldError {
                field: "optimal.relinearize",
                reason: "at most 5 passes",
            }));
        }
        if self.qp.horizon > MAX_HORIZON {
            return Err(QpError::Config(crate::FieldError {
                field: "optimal.qp.horizon",
                reason: "at most MAX_HORIZON (128) steps",
            }));
        }
        if !(self.settle_std.is_finite() && self.settle_std >= 0.0) {
            return Err(QpError::Config(crate::FieldError {
                field: "optimal.settle_std",
                reason: "must be finite and >= 0 (m; 0: off)",
            }));
        }
        if !(self.wrist_torque_step.is_finite() && self.wrist_torque_step >= 0.0) {
            return Err(QpError::Config(crate::FieldError {
                field: "optimal.wrist_torque_step",
                reason: "must be finite and >= 0 (fraction of the limit per tick; 0: off)",
            }));
        }
        if !(self.torque_rate.is_finite() && self.torque_rate >= 0.0) {
            return Err(QpError::Config(crate::FieldError {
                field: "optimal.torque_rate",
                reason: "must be finite and >= 0 (1/s; 0: off)",
            }));
        }
        if !(self.track_ramp.is_finite() && self.track_ramp >= 0.0) {
            return Err(QpError::Config(crate::FieldError {
                field: "optimal.track_ramp",
                reason: "must be finite and >= 0 (s; 0: off)",
            }));
        }
        if !self.feedback.iter().all(|g| g.is_finite() && *g >= 0.0) {
            return Err(QpError::Config(crate::FieldError {
                field: "optimal.feedback",
                reason: "must be finite and >= 0",
            }));
        }
        self.view.validate().map_err(QpError::Config)?;
        self.approach.validate().map_err(QpError::Config)?;
        for (v, f) in [
            (self.torque_share, "optimal.torque_share"),
            (self.wrist_torque_fraction, "optimal.wrist_torque_fraction"),
            (self.track_ramp_start, "optimal.track_ramp_start"),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                return Err(QpError::Config(crate::FieldError {
                    field: f,
                    reason: "must be in (0, 1]",
                }));
            }
        }
        Ok(())
    }
}

/// One period's problem, written by the tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanRequest {
    /// Request number.
    pub id: u64,
    /// Time the plan starts (s).
    pub t0: f64,
    /// Control period (s).
    pub dt: f64,
    /// Steps.
    pub n: usize,
    /// Joints planned: 3 (J1..J3 of a 6-DOF arm with a spherical wrist), 2 (a planar arm), or
    /// every joint of a 6- or 7-joint arm without one ([`planned_joints`]); the entries beyond
    /// are unused and zero.
    pub joints: usize,
    /// Regularise toward the target's accelerations
    /// ([`OptimalConfig::track_target_acceleration`]).
    pub track_acceleration: bool,
    /// Re-linearisation passes ([`OptimalConfig::relinearize`]).
    pub relinearize: u32,
    /// The planned joints' model (J1..J3 with the wrist frozen, the planar arm, or the whole
    /// arm): for the re-linearisation and to check the plan's torques step by step.
    pub model: PlanModel,
    /// `coriolis` and `gravity` include the model's friction (viscous in `C`, Coulomb at the
    /// start's velocity in `G`), as RDC adds it; the re-linearisation and the step-by-step
    /// check then include it too.
    pub friction: bool,
    /// The planned joints at `t0` (rad, rad/s).
    pub q0: PlanVector,
    /// Their velocities at `t0`.
    pub qd0: PlanVector,
    /// Their accelerations applied just before `t0` (the feedforward): where the plan's
    /// acceleration changes start from ([`crate::qp::QpConfig::rate_weight`]).
    pub qdd0: PlanVector,
    /// Targets at steps 1..=n (first `n` entries used).
    pub q_tgt: [PlanVector; MAX_HORIZON],
    /// Target velocities.
    pub qd_tgt: [PlanVector; MAX_HORIZON],
    /// Frozen `M`, `C`, `G` of the planned joints' model (12) at `t0`.
    pub mass: PlanMatrix,
    /// Coriolis matrix.
    pub coriolis: PlanMatrix,
    /// Gravity.
    pub gravity: PlanVector,
    /// Velocity limits (rad/s).
    pub v_max: [f64; MAX_PLANNED],
    /// Torque limits (N·m).
    pub tau_max: [f64; MAX_PLANNED],
    /// Bounds on the plan's terminal joint positions (rad; `±∞`: none): the joint limits
    /// less the controller's position margin.
    pub q_lower: [f64; MAX_PLANNED],
    /// Upper bounds (rad).
    pub q_upper: [f64; MAX_PLANNED],
    /// The field-of-view rows ([`ViewConfig`]; the first `view_count` used).
    pub view: [SoftRow<MAX_PLANNED>; MAX_SOFT_ROWS],
    /// How many.
    pub view_count: usize,
    /// The approach cone's rows ([`ApproachConfig`]; the first `approach_count` used).
    pub approach: [SoftRow<MAX_PLANNED>; MAX_SOFT_ROWS],
    /// How many.
    pub approach_count: usize,
}

/// The model a request carries.
#[derive(Clone, Copy, Debug, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum PlanModel {
    /// None: no re-linearisation, no step-by-step check.
    None,
    /// J1..J3 of a 6-DOF arm with the wrist frozen.
    Arm(Model<3>),
    /// A planar 2-DOF arm.
    Planar(Model<2>),
    /// A whole 6-joint arm (no spherical wrist).
    Full6(Model<6>),
    /// A whole 7-joint arm.
    Full7(Model<7>),
}

/// A solved plan, handed back to the controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanReply {
    /// The request it answers.
    pub id: u64,
    /// Start time (s).
    pub t0: f64,
    /// Steps.
    pub n: usize,
    /// `q̈_d,b(i)`, `i = 0..n`.
    pub acc: [PlanVector; MAX_HORIZON],
    /// `q_d,b(i)`, `i = 0..=n`.
    pub q: [PlanVector; MAX_HORIZON + 1],
    /// `q̇_d,b(i)`, `i = 0..=n`.
    pub qd: [PlanVector; MAX_HORIZON + 1],
    /// Solved to tolerance.
    pub solved: bool,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Largest `|τ̃|/τ̄` along the plan (the QP's torque model: frozen, or re-linearised).
    pub peak_torque_ratio: f64,
    /// Largest `|τ|/τ̄` along the plan by the request's model evaluated at every step (NaN
    /// without a model): above 1 where freezing `M, C, G` let the plan exceed the limits.
    pub model_torque_ratio: f64,
    /// How far the plan leaves the field of view at its checkpoints, the largest excess of
    /// `‖s‖` over the view's bound (normalised image units, linearised; 0: in view, or no
    /// view rows): the slack the exact penalty needed.
    pub view_excess: f64,
    /// How far the plan leaves the approach cone at its checkpoints (m, linearised; 0: inside,
    /// or no cone rows).
    pub approach_excess: f64,
}

/// Why [`OptimalLaw::submit`] refused a plan reply.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanRejection {
    /// Not solved to tolerance.
    Unsolved,
    /// No steps, or more than [`MAX_HORIZON`].
    Steps,
    /// Answers no request this law made, or an older one than the plan it would replace.
    Id,
    /// A non-finite start time, state or acceleration.
    NonFinite,
}

impl core::fmt::Display for PlanRejection {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Unsolved => "plan reply: not solved",
            Self::Steps => "plan reply: steps outside 1..=MAX_HORIZON",
            Self::Id => "plan reply: answers no outstanding request",
            Self::NonFinite => "plan reply: non-finite values",
        })
    }
}

impl PlanReply {
    /// The plan's reference at time `t`: `(q, q̇, q̈)` and whether `t` is past its end (then the
    /// last state is extrapolated with its velocity and zero acceleration).
    pub fn reference(&self, t: f64, dt: f64) -> (PlanVector, PlanVector, PlanVector, bool) {
        let k = ((t - self.t0) / dt).round();
        let n = self.n;
        if k < 0.0 {
            return (self.q[0], self.qd[0], self.acc[0], false);
        }
        let k = k as usize;
        if k < n {
            (self.q[k], self.qd[k], self.acc[k], false)
        } else {
            let extra = (k - n) as f64 * dt;
            (
                self.q[n] + self.qd[n] * extra,
                self.qd[n],
                PlanVector::zeros(),
                true,
            )
        }
    }
}

/// The largest `gᵀq − h` of `rows` along `plan` (0 when none is broken).
fn soft_excess<const M: usize>(
    plan: &crate::qp::QpPlan<M>,
    rows: &[SoftRow<M>],
    block: usize,
) -> f64 {
    rows.iter()
        .map(|r| {
            let q = &plan.q[r.end * block];
            (0..M).map(|j| r.g[j] * q[j]).sum::<f64>() - r.h
        })
        .fold(0.0, f64::max)
}

/// Solves a request (the solver owner's side) with a planner for `M` joints (`M` must be the
/// request's `joints`). Allocation-free after the planner's first solve, apart from what
/// Clarabel does internally.
pub fn solve_request<const M: usize>(
    planner: &mut QpPlanner<M>,
    req: &PlanRequest,
) -> Result<PlanReply, QpError> {
    let n = req.n;
    if n == 0 || n > MAX_HORIZON {
        return Err(QpError::BadData(
            "request horizon must be in 1..=MAX_HORIZON (128)",
        ));
    }
    if n != planner.config().horizon {
        return Err(QpError::BadData(
            "request horizon differs from the planner's",
        ));
    }
    if req.joints != M || M > MAX_PLANNED {
        return Err(QpError::BadData(
            "request joint count differs from the planner's",
        ));
    }
    let cut = |v: &PlanVector| SVector::<f64, M>::from_fn(|j, _| v[j]);
    let mut q_tgt = [SVector::<f64, M>::zeros(); MAX_HORIZON];
    let mut qd_tgt = [SVector::<f64, M>::zeros(); MAX_HORIZON];
    for i in 0..n {
        q_tgt[i] = cut(&req.q_tgt[i]);
        qd_tgt[i] = cut(&req.qd_tgt[i]);
    }
    // Target accelerations from the target velocities' differences (step 0 takes step 1's).
    let mut qdd_tgt = [SVector::<f64, M>::zeros(); MAX_HORIZON];
    if req.track_acceleration {
        for i in 1..n {
            qdd_tgt[i] = (qd_tgt[i] - qd_tgt[i - 1]) / req.dt;
        }
        if n > 1 {
            qdd_tgt[0] = qdd_tgt[1];
        }
    }
    let data = QpData {
        dt: req.dt,
        q0: cut(&req.q0),
        qd0: cut(&req.qd0),
        q_tgt: &q_tgt[..n],
        qd_tgt: &qd_tgt[..n],
        qdd_tgt: req.track_acceleration.then_some(&qdd_tgt[..n]),
        qdd_prev: Some(cut(&req.qdd0)),
        per_step: None,
        mass: SMatrix::<f64, M, M>::from_fn(|i, j| req.mass[(i, j)]),
        coriolis: SMatrix::<f64, M, M>::from_fn(|i, j| req.coriolis[(i, j)]),
        gravity: cut(&req.gravity),
        v_max: core::array::from_fn(|j| req.v_max[j]),
        tau_max: core::array::from_fn(|j| req.tau_max[j]),
        q_lower: core::array::from_fn(|j| req.q_lower[j]),
        q_upper: core::array::from_fn(|j| req.q_upper[j]),
        soft: &[],
    };
    // The view and approach rows, cut to the planned joints (a row out of the horizon is the
    // planner's error to report).
    if req.view_count > MAX_SOFT_ROWS || req.approach_count > MAX_SOFT_ROWS {
        return Err(QpError::BadData(
            "request has more view or approach rows than MAX_SOFT_ROWS",
        ));
    }
    let mut soft = [SoftRow::<M> {
        end: 1,
        g: [0.0; M],
        h: 0.0,
        penalty: 1.0,
    }; 2 * MAX_SOFT_ROWS];
    let (views, cone) = (req.view_count, req.approach_count);
    let given = req.view[..views].iter().chain(&req.approach[..cone]);
    for (r, v) in soft.iter_mut().zip(given) {
        *r = SoftRow {
            end: v.end,
            g: core::array::from_fn(|j| v.g[j]),
            h: v.h,
            penalty: v.penalty,
        };
    }
    let data = QpData {
        soft: &soft[..views + cone],
        ..data
    };
    let model = match &req.model {
        PlanModel::Arm(m) => (m as &dyn core::any::Any).downcast_ref::<Model<M>>(),
        PlanModel::Planar(m) => (m as &dyn core::any::Any).downcast_ref::<Model<M>>(),
        PlanModel::Full6(m) => (m as &dyn core::any::Any).downcast_ref::<Model<M>>(),
        PlanModel::Full7(m) => (m as &dyn core::any::Any).downcast_ref::<Model<M>>(),
        PlanModel::None => None,
    };
    if req.relinearize > 0 && model.is_none() {
        return Err(QpError::BadData(
            "re-linearisation needs the request's model",
        ));
    }
    let mut iterations = planner.solve(&data)?.iterations;
    // Re-linearisation: M, C, G at every step of the last plan, and solve again.
    let mut dyn_data = model.map(Data::new);
    let mut mass = [SMatrix::<f64, M, M>::zeros(); MAX_HORIZON];
    let mut cor = [SMatrix::<f64, M, M>::zeros(); MAX_HORIZON];
    let mut grav = [SVector::<f64, M>::zeros(); MAX_HORIZON];
    for _ in 0..req.relinearize {
        let (Some(m), Some(dd)) = (model, dyn_data.as_mut()) else {
            break;
        };
        let plan = planner.plan();
        if !plan.is_solved() {
            break;
        }
        for i in 0..n {
            mass[i] = *crba(m, dd, &plan.q[i]);
            cor[i] = *coriolis_matrix(m, dd, &plan.q[i], &plan.qd[i]);
            grav[i] = *gravity(m, dd, &plan.q[i]);
            if req.friction {
                for j in 0..M {
                    let dr = m.joint(j).drive;
                    cor[i][(j, j)] += dr.viscous;
                    grav[i][j] += dr.friction(plan.qd[i][j]) - dr.viscous * plan.qd[i][j];
                }
            }
        }
        let relin = QpData {
            per_step: Some(StepDynamics {
                mass: &mass[..n],
                coriolis: &cor[..n],
                gravity: &grav[..n],
            }),
            ..data
        };
        iterations += planner.solve(&relin)?.iterations;
    }
    let plan = planner.plan();
    let mut r = PlanReply {
        id: req.id,
        t0: req.t0,
        n,
        acc: [PlanVector::zeros(); MAX_HORIZON],
        q: [PlanVector::zeros(); MAX_HORIZON + 1],
        qd: [PlanVector::zeros(); MAX_HORIZON + 1],
        solved: plan.is_solved(),
        iterations,
        peak_torque_ratio: 0.0,
        model_torque_ratio: f64::NAN,
        view_excess: soft_excess(plan, &soft[..views], planner.config().block),
        approach_excess: soft_excess(plan, &soft[views..views + cone], planner.config().block),
    };
    if let (Some(m), Some(dd)) = (model, dyn_data.as_mut()) {
        // The request's model along the plan, step by step: what freezing M, C, G misses.
        let mut peak = 0.0f64;
        for i in 0..n {
            let tau = if req.friction {
                *rnea(m, dd, &plan.q[i], &plan.qd[i], &plan.acc[i])
            } else {
                *rnea_rigid(m, dd, &plan.q[i], &plan.qd[i], &plan.acc[i])
            };
            for j in 0..M {
                peak = peak.max(tau[j].abs() / req.tau_max[j]);
            }
        }
        r.model_torque_ratio = peak;
    }
    let pad = |v: &SVector<f64, M>| PlanVector::from_fn(|j, _| if j < M { v[j] } else { 0.0 });
    for i in 0..n {
        r.acc[i] = pad(&plan.acc[i]);
        for j in 0..M {
            r.peak_torque_ratio = r
                .peak_torque_ratio
                .max(plan.torque[i][j].abs() / req.tau_max[j]);
        }
    }
    for i in 0..=n {
        r.q[i] = pad(&plan.q[i]);
        r.qd[i] = pad(&plan.qd[i]);
    }
    let finite = r.acc[..n].iter().all(|a| a.iter().all(|x| x.is_finite()));
    r.solved &= finite;
    Ok(r)
}

/// The solver side of the optimal law for any arm it plans: J1..J3 of a 6-DOF arm with a
/// spherical wrist, both joints of a planar one, or every joint of a 6- or 7-joint arm, built
/// once.
pub enum PlanSolver {
    /// A planar arm's two joints.
    Planar(QpPlanner<2>),
    /// J1..J3.
    Arm(QpPlanner<3>),
    /// A whole 6-joint arm.
    Full6(QpPlanner<6>),
    /// A whole 7-joint arm.
    Full7(QpPlanner<7>),
}

impl PlanSolver {
    /// A solver for `joints` (2, 3, 6 or 7) planned joints with the law's QP settings
    /// (checked: [`OptimalConfig::validate`]).
    pub fn new(cfg: &OptimalConfig, joints: usize) -> Result<Self, QpError> {
        cfg.validate()?;
        match joints {
            2 => Ok(Self::Planar(QpPlanner::new(cfg.qp)?)),
            3 => Ok(Self::Arm(QpPlanner::new(cfg.qp)?)),
            6 => Ok(Self::Full6(QpPlanner::new(cfg.qp)?)),
            7 => Ok(Self::Full7(QpPlanner::new(cfg.qp)?)),
            _ => Err(QpError::Config(crate::FieldError {
                field: "optimal",
                reason: "plans 2 (planar arm), 3 (J1..J3), 6 or 7 (a whole arm) joints",
            })),
        }
    }

    /// Solves one request.
    pub fn solve(&mut self, req: &PlanRequest) -> Result<PlanReply, QpError> {
        match self {
            Self::Planar(p) => solve_request(p, req),
            Self::Arm(p) => solve_request(p, req),
            Self::Full6(p) => solve_request(p, req),
            Self::Full7(p) => solve_request(p, req),
        }
    }
}

/// How the optimal law plans an arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanLayout {
    /// J1..J3 of a 6-DOF arm with a spherical wrist, planned with the wrist frozen (12); the
    /// tailored law drives the wrist.
    Wrist,
    /// Both joints of a planar 2-DOF arm.
    Planar,
    /// Every joint of a 6- or 7-joint arm without a spherical wrist, on its full dynamics; the
    /// pose law is the fallback.
    Full,
}

impl PlanLayout {
    /// The layout for `model`: `None` for an arm the law does not plan.
    pub fn of<const N: usize>(model: &Model<N>) -> Option<Self> {
        match N {
            2 => Some(Self::Planar),
            6 if crate::kvs::TailoredGeometry::new(model).is_ok() => Some(Self::Wrist),
            6 | 7 => Some(Self::Full),
            _ => None,
        }
    }

    /// The planned joints of an `n`-joint arm.
    pub const fn joints(&self, n: usize) -> usize {
        match self {
            Self::Wrist => 3,
            Self::Planar => 2,
            Self::Full => n,
        }
    }
}

/// The joints the optimal law plans for `model`: J1..J3 of a 6-DOF arm with a spherical wrist,
/// both joints of a planar 2-DOF arm, every joint of any other 6- or 7-joint arm; `None` for
/// any other arm.
pub fn planned_joints<const N: usize>(model: &Model<N>) -> Option<usize> {
    PlanLayout::of(model).map(|l| l.joints(N))
}

/// Where the optimal law stands this tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PlanState {
    /// Not the optimal law.
    #[default]
    None,
    /// The law just took over and its first plan has not arrived: J1..J3 come to rest on their
    /// references (falling back to the Jacobian law here would kick the arm at engagement).
    Pending,
    /// Following a plan within its period.
    Fresh,
    /// Past the plan's end (the next one is late): its last state extrapolated.
    Shifted,
    /// No usable plan: the tailored Jacobian law drives J1..J3.
    Fallback,
}

/// Velocity of the target's wrist point → J1..J3 rates through `J_p⁻¹` (undamped solve; `None`
/// when singular).
pub(crate) fn joint_rates(jp: &Matrix3<f64>, v: &Vector3<f64>) -> Option<V3> {
    jp.try_inverse().map(|inv| inv * v)
}
