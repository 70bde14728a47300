//! What a suite run measured and whether it passed: the criteria of the robustness suite, applied
//! to a run's log and telemetry.

use kvs_core::controller::Telemetry;

use super::{Case, Robot};
use crate::scenario::{RunLog, RunOutcome};

/// The pass criteria shared by every case (the case sets the deadlines and bounds:
/// [`Case::converge_deadline`], [`Case::steady_bounds`], [`Case::disturbance`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Criteria {
    /// Convergence threshold on `|e_p|` (m).
    pub threshold: f64,
    /// The steady-state window starts this long after engagement (s).
    pub settle: f64,
    /// Time after a disturbance's end to be back under the threshold (s).
    pub recovery: f64,
    /// How long the error must then stay under the threshold to count as back (s).
    pub hold: f64,
    /// Largest fraction of ticks with the requested torque over a limit.
    pub max_over_limit: f64,
    /// Largest 1 ms change of the commanded torque from engagement on (the approach included),
    /// over the limit.
    pub max_step: f64,
}

impl Default for Criteria {
    /// 5 mm; steady state from 3 s after engagement; recovery within 1.5 s, back meaning under
    /// 5 mm for the next 1 s (half the nominal 0.5 Hz swing's period: an excursion at the next
    /// extreme of the swing is seen); over the limit on ≤ 1 % of the ticks; no torque step over
    /// 0.5× the limit from engagement on.
    fn default() -> Self {
        Self {
            threshold: 5e-3,
            settle: 3.0,
            recovery: 1.5,
            hold: 1.0,
            max_over_limit: 0.01,
            max_step: 0.5,
        }
    }
}

/// One run of the suite, measured and judged.
#[derive(Clone, Debug, PartialEq)]
pub struct RunRecord {
    /// The arm.
    pub robot: Robot,
    /// The case.
    pub case: Case,
    /// The law.
    pub law: String,
    /// The seed.
    pub seed: u64,
    /// Every criterion held (and the run was judged).
    pub ok: bool,
    /// The run was long enough to be judged: its steady window (and the hold after a
    /// disturbance's recovery) fits in it. A run that is not is neither a pass nor a failure.
    pub judged: bool,
    /// A drawn case ([`Case::Random`]) that a rigid arm following the true path could not
    /// follow within its limits ([`super::random::feasibility`]): not judged.
    pub infeasible: bool,
    /// What that rigid arm would need: peak torque and velocity over the limits (NaN for the
    /// fixed cases).
    pub path_ratios: [f64; 2],
    /// A drawn change's [`super::random::Feasibility::change_divergence`] and
    /// [`super::random::Feasibility::view_margin`] (m; NaN for the fixed cases).
    pub change_visibility: [f64; 2],
    /// The draw of a [`Case::Random`] run.
    pub draw: Option<super::random::Draw>,
    /// The optimal law's plans that did not solve, or whose reply the controller refused
    /// (0 for the other laws).
    pub failed_plans: u64,
    /// The largest field-of-view slack of a running plan ([`Telemetry::plan_view_excess`]:
    /// how far a plan had to leave the view; 0 without the view rows).
    pub plan_view_excess: f64,
    /// The criteria that failed: `diverged`, `no_engage`, `converge`, `steady_position`,
    /// `steady_orientation`, `view_lost`, `recovery`, `torque_over_limit`, `torque_step`.
    pub failed: Vec<&'static str>,
    /// Time from the disturbance's actual end (the target's own event time where it has one) to
    /// the error's being back under 5 mm for [`Criteria::hold`] (s; NaN if never or none).
    pub recovery_s: f64,
    /// Engagement time (s; NaN if never).
    pub engaged_at: f64,
    /// Time from engagement to the first `|e_p| <` 5 mm (s; NaN if never).
    pub time_to_5mm: f64,
    /// Steady-state RMS position error (mm).
    pub rms_mm: f64,
    /// Steady-state RMS orientation error (°).
    pub rms_deg: f64,
    /// Largest position error in the steady-state window (mm).
    pub max_mm: f64,
    /// The estimator's own error in the steady-state window: RMS and largest distance of the
    /// controller's current estimate from the true grasp position (mm; NaN without an estimate).
    /// It tells an estimator's failure from the arm's: the tracking error above cannot be
    /// smaller than this for long.
    pub estimate_mm: [f64; 2],
    /// Largest requested `|τ|/τ̄` over joints and ticks (before the limits).
    pub peak_requested: f64,
    /// Largest applied `|τ|/τ̄` (what the plant got).
    pub peak_applied: f64,
    /// Ticks with any joint's requested torque over its limit (% of the run).
    pub over_limit_pct: f64,
    /// Ticks with RDC's feedback scaled down to fit the headroom (% of the run).
    pub throttled_pct: f64,
    /// Largest 1 ms change of the commanded torque from engagement on (the approach included),
    /// over the limit.
    pub max_step: f64,
    /// When (s) and on which joint (0-based) that step happened (NaN, 0 if none).
    pub max_step_at: (f64, usize),
    /// Time the target was outside the camera's view (s, whole run).
    pub time_out_of_view: f64,
    /// Of it, after engagement (s; NaN without one): the time the camera lost the target while
    /// the law ran.
    pub out_of_view_engaged: f64,
    /// Estimator (re)starts (the first start included).
    pub restarts: u64,
    /// Hold → Approach transitions (the target lost and found again).
    pub reacquisitions: u64,
    /// Ticks with any joint's velocity over its limit (whole run; reported, not a criterion).
    pub velocity_over_ticks: u64,
    /// The rendered camera's counters and timings (`--vision rendered`).
    pub vision: Option<crate::rendered::VisionStats>,
    /// The smallest distance of any joint to a position limit over the run, as a fraction of
    /// its range (negative: a limit was crossed, which fails the run; infinite without limits).
    pub limit_margin: f64,
}

/// Judges a run of `law` on `case` with the default [`Criteria`]; `restarts` is the estimator's
/// counter at the end of the run.
pub fn evaluate(
    case: Case,
    law: &str,
    seed: u64,
    log: &RunLog<6>,
    telemetry: Option<&[Telemetry<6>]>,
    restarts: u64,
) -> RunRecord {
    evaluate_on(Robot::M16ib, case, law, seed, log, telemetry, restarts)
}

/// [`evaluate`] for a run on `robot` (any number of joints). The random family's feasibility is
/// computed for the M-16iB only (it needs the spherical-wrist inverse kinematics along the path).
pub fn evaluate_on<const N: usize>(
    robot: Robot,
    case: Case,
    law: &str,
    seed: u64,
    log: &RunLog<N>,
    telemetry: Option<&[Telemetry<N>]>,
    restarts: u64,
) -> RunRecord {
    // A controller without kvs's telemetry (a user's policy): what it requested is what it
    // commanded, and nothing throttled it.
    let own;
    let telemetry = match telemetry {
        Some(t) => t,
        None => {
            own = log
                .records
                .iter()
                .map(|x| {
                    let mut tel = Telemetry::<N>::default();
                    tel.clipping.requested = x.tau_cmd;
                    tel.clipping.feedback_scale = 1.0;
                    tel
                })
                .collect::<Vec<_>>();
            &own[..]
        }
    };
    let c = Criteria::default();
    let r = &log.records;
    let dt = log.dt;
    let lim = &log.torque_limits;
    let mut failed = Vec::new();
    if !matches!(log.outcome, RunOutcome::Completed) {
        failed.push("diverged");
    }
    let e = crate::paper::engagement_stats(log, c.threshold, c.settle);
    let (engaged_at, time_to_5mm) = (e.engaged_at, e.time_to_threshold);
    if engaged_at.is_nan() {
        failed.push("no_engage");
    }
    let conv = r
        .iter()
        .position(|x| x.t >= engaged_at && x.pos_error.norm() < c.threshold);
    // NaN (never converged) fails too.
    if time_to_5mm.is_nan() || time_to_5mm > case.converge_deadline() {
        failed.push("converge");
    }
    // The disturbance window: the target's own change of motion when it had one (a stop
    // happens at the first turning point after the case's time, within half a swing; a drawn
    // catch, push or release when it was drawn), else the case's (a blackout).
    let dist = log.target_change.or(case.disturbance());
    let end = r.last().map_or(f64::NEG_INFINITY, |x| x.t);
    // The steady-state window: from `settle` after engagement, without the disturbance and
    // its recovery time.
    let excluded = |t: f64| dist.is_some_and(|(a, b)| t >= a && t < b + c.recovery);
    let (mut n, mut sp, mut so, mut mx) = (0usize, 0.0, 0.0, 0.0f64);
    let (mut ne, mut se, mut me) = (0usize, 0.0, 0.0f64);
    for x in r
        .iter()
        .filter(|x| x.t >= engaged_at + c.settle && !excluded(x.t))
    {
        let e = x.pos_error.norm();
        n += 1;
        sp += e * e;
        so += x.rot_error * x.rot_error;
        mx = mx.max(e);
        if let Some(est) = &x.estimate {
            let d = (est.pose.trans - x.target.pose.trans).norm();
            ne += 1;
            se += d * d;
            me = me.max(d);
        }
    }
    let estimate_mm = if ne > 0 {
        [(se / ne as f64).sqrt() * 1e3, me * 1e3]
    } else {
        [f64::NAN; 2]
    };
    // Too short to judge by design: shorter than a steady window of `hold` from the first
    // tick, or than a disturbance's recovery and hold. (A run that engages too late for its
    // steady window is judged: it fails it.) A run that diverged is judged: it failed.
    let start = r.first().map_or(0.0, |x| x.t);
    // A drawn case a rigid arm could not follow is not judged either: it is infeasible.
    let feasibility = (case.is_random() && robot == Robot::M16ib)
        .then(|| {
            case.scenario(seed)
                .ok()
                .map(|sc| super::random::feasibility(&sc))
        })
        .flatten();
    let infeasible = feasibility.is_some_and(|f| !f.feasible());
    let judged = !infeasible
        && (!matches!(log.outcome, RunOutcome::Completed)
            || (end - start >= c.settle + c.hold
                && dist.is_none_or(|(_, b)| end >= b + c.recovery + c.hold)));
    let nf = n.max(1) as f64;
    let (rms_p, rms_r) = if n > 0 {
        ((sp / nf).sqrt(), (so / nf).sqrt())
    } else {
        (f64::NAN, f64::NAN)
    };
    let (bound_p, bound_r) = case.steady_bounds();
    if judged && (rms_p.is_nan() || rms_p > bound_p) {
        failed.push("steady_position");
    }
    if judged && (rms_r.is_nan() || rms_r > bound_r) {
        failed.push("steady_orientation");
    }
    // In view from convergence on (the disturbance window excepted).
    if let Some(k) = conv {
        if r[k..].iter().any(|x| !x.in_view && !excluded(x.t)) {
            failed.push("view_lost");
        }
    }
    // Recovery: from the disturbance's end, the first tick from which the error stays under
    // the threshold for `hold` — not a tick before the event, nor a dip on the way through.
    let recovery_s = dist.map_or(f64::NAN, |(_, b)| {
        recovered_after(
            r.iter().map(|x| (x.t, x.pos_error.norm())),
            b,
            c.threshold,
            c.hold,
        ) - b
    });
    // NaN (never back) fails too.
    if judged && dist.is_some() && (recovery_s.is_nan() || recovery_s > c.recovery) {
        failed.push("recovery");
    }
    // Torque: requested against the limits, applied, throttled feedback, 1 ms steps.
    let ts = crate::paper::torque_stats(log, telemetry, 0.0);
    let peak_req = ts.peak.iter().copied().fold(0.0, f64::max);
    let ticks = ts.ticks.max(1) as f64;
    let over = ts.ticks_over;
    let throttled = telemetry
        .iter()
        .filter(|tel| tel.clipping.feedback_scale < 1.0)
        .count();
    if over as f64 / ticks > c.max_over_limit {
        failed.push("torque_over_limit");
    }
    let mut peak_applied = 0.0f64;
    let (mut max_step, mut max_step_at) = (0.0f64, (f64::NAN, 0));
    for (k, x) in r.iter().enumerate() {
        for j in 0..N {
            peak_applied = peak_applied.max(x.tau_applied[j].abs() / lim[j]);
            if k > 0 && r[k - 1].t >= engaged_at {
                let step = (x.tau_cmd[j] - r[k - 1].tau_cmd[j]).abs() / lim[j];
                if step > max_step {
                    (max_step, max_step_at) = (step, (x.t, j));
                }
            }
        }
    }
    if max_step > c.max_step {
        failed.push("torque_step");
    }
    let time_out_of_view = r.iter().filter(|x| !x.in_view).count() as f64 * dt;
    let out_of_view_engaged =
        r.iter().filter(|x| x.t >= engaged_at && !x.in_view).count() as f64 * dt;
    let reacquisitions = r
        .windows(2)
        .filter(|w| w[0].mode == "hold" && w[1].mode != "hold" && w[1].mode != "idle")
        .count() as u64;
    // The true joints against the model's position limits, as a fraction of each range.
    let limit_margin = r
        .iter()
        .flat_map(|x| {
            (0..N).map(|j| {
                let l = log.model.joint(j).limits;
                let range = l.upper - l.lower;
                if range.is_finite() && range > 0.0 {
                    (x.q[j] - l.lower).min(l.upper - x.q[j]) / range
                } else {
                    f64::INFINITY
                }
            })
        })
        .fold(f64::INFINITY, f64::min);
    if limit_margin < 0.0 {
        failed.push("joint_limit");
    }
    if infeasible {
        // Not a failure: the draw asks more than the arm has.
        failed.clear();
    }
    RunRecord {
        robot,
        case,
        law: law.to_string(),
        seed,
        ok: judged && failed.is_empty(),
        judged,
        infeasible,
        path_ratios: feasibility.map_or([f64::NAN; 2], |f| [f.torque_ratio, f.velocity_ratio]),
        change_visibility: feasibility
            .map_or([f64::NAN; 2], |f| [f.change_divergence, f.view_margin]),
        draw: case.is_random().then(|| super::random::draw(seed)),
        failed_plans: 0,
        plan_view_excess: plan_view_excess(telemetry),
        failed,
        recovery_s,
        engaged_at,
        time_to_5mm,
        rms_mm: rms_p * 1e3,
        rms_deg: rms_r.to_degrees(),
        max_mm: mx * 1e3,
        estimate_mm,
        peak_requested: peak_req,
        peak_applied,
        over_limit_pct: 100.0 * over as f64 / ticks,
        throttled_pct: 100.0 * throttled as f64 / ticks,
        max_step,
        max_step_at,
        time_out_of_view,
        out_of_view_engaged: if engaged_at.is_nan() {
            f64::NAN
        } else {
            out_of_view_engaged
        },
        restarts,
        reacquisitions,
        velocity_over_ticks: r
            .iter()
            .filter(|x| (0..N).any(|j| x.qd[j].abs() > log.velocity_limits[j]))
            .count() as u64,
        vision: log.vision,
        limit_margin,
    }
}

/// The largest field-of-view slack of the running plans (0 without the `qp` feature).
fn plan_view_excess<const N: usize>(telemetry: &[Telemetry<N>]) -> f64 {
    #[cfg(feature = "qp")]
    return telemetry
        .iter()
        .map(|t| t.plan_view_excess)
        .fold(0.0, f64::max);
    #[cfg(not(feature = "qp"))]
    {
        let _ = telemetry;
        0.0
    }
}

/// The first time `t ≥ from` from which the error stays under `threshold` on every sample of
/// `[t, t + hold]` (NaN if none: never back, or the run ends first). `samples`: (time, |e_p|).
fn recovered_after(
    samples: impl Iterator<Item = (f64, f64)>,
    from: f64,
    threshold: f64,
    hold: f64,
) -> f64 {
    let mut since: Option<f64> = None;
    for (t, e) in samples.filter(|&(t, _)| t >= from) {
        if e < threshold {
            let t0 = *since.get_or_insert(t);
            if t - t0 >= hold {
                return t0;
            }
        } else {
            since = None;
        }
    }
    f64::NAN
}

#[cfg(feature = "mcap")]
impl RunRecord {
    /// The record as JSON (`kvs-sim sweep --json`, Python's `kvs.sweep`): names with units;
    /// non-finite values (never converged) are null.
    pub fn to_json(&self) -> serde_json::Value {
        let r = self;
        let f = |x: f64| x.is_finite().then_some(x);
        serde_json::json!({
            "robot": r.robot.name(),
            "case": r.case.name(),
            "law": r.law,
            "seed": r.seed,
            "ok": r.ok,
            "judged": r.judged,
            "infeasible": r.infeasible,
            "path_torque_ratio": f(r.path_ratios[0]),
            "path_velocity_ratio": f(r.path_ratios[1]),
            "change_divergence_m": f(r.change_visibility[0]),
            "view_margin_m": f(r.change_visibility[1]),
            "draw": r.draw.map(|d| d.to_json()),
            "failed_plans": r.failed_plans,
            "plan_view_excess": r.plan_view_excess,
            "failed": r.failed,
            "recovery_s": f(r.recovery_s),
            "engaged_at_s": f(r.engaged_at),
            "time_to_5mm_s": f(r.time_to_5mm),
            "steady_rms_mm": f(r.rms_mm),
            "steady_rms_deg": f(r.rms_deg),
            "steady_max_mm": f(r.max_mm),
            "estimate_rms_mm": f(r.estimate_mm[0]),
            "estimate_max_mm": f(r.estimate_mm[1]),
            "peak_requested_torque_ratio": f(r.peak_requested),
            "peak_applied_torque_ratio": f(r.peak_applied),
            "over_limit_pct": f(r.over_limit_pct),
            "feedback_throttled_pct": f(r.throttled_pct),
            "max_torque_step_ratio": f(r.max_step),
            "max_torque_step_at_s": f(r.max_step_at.0),
            "max_torque_step_joint": r.max_step_at.1 + 1,
            "time_out_of_view_s": f(r.time_out_of_view),
            "out_of_view_after_engagement_s": f(r.out_of_view_engaged),
            "estimator_restarts": r.restarts,
            "reacquisitions": r.reacquisitions,
            "velocity_over_ticks": r.velocity_over_ticks,
            "vision": r.vision.map(|v| v.to_json()),
            "joint_limit_margin": f(r.limit_margin),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::recovered_after;

    /// The loophole this closes: a tick under the threshold before the event or on the way
    /// through an excursion does not count as back.
    #[test]
    fn recovery_needs_the_error_to_stay_under_the_threshold() {
        // 1 ms ticks over 4 s: under 5 mm until 1.0 s, a 0.3 m excursion from 1.0 to 2.0 s with
        // one dip under at 1.5 s, back under from 2.0 s on.
        let e = |t: f64| match t {
            t if t < 1.0 => 1e-3,
            t if (t - 1.5).abs() < 5e-4 => 4e-3,
            t if t < 2.0 => 0.3,
            _ => 2e-3,
        };
        let samples = || (0..4000).map(|k| k as f64 * 1e-3).map(|t| (t, e(t)));
        assert!((recovered_after(samples(), 0.9, 5e-3, 1.0) - 2.0).abs() < 1e-9);
        assert!((recovered_after(samples(), 0.0, 5e-3, 0.5) - 0.0).abs() < 1e-9);
        // Not back for a whole second before the run ends: never.
        assert!(recovered_after(samples(), 0.9, 5e-3, 2.5).is_nan());
        assert!(recovered_after(samples(), 0.9, 1e-3, 0.1).is_nan());
    }
}
