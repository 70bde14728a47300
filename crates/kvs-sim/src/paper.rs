//! The paper's simulation studies of the Jacobian-based cascade as presets on
//! [`Scenario::m16ib_swinging`] (flexible joints on), and what each figure measures:
//!
//! - **Fig. 6** ([`fig6_config`]): approach and track the swinging workpiece.
//! - **Fig. 7** ([`fig7_configs`]): equal KVS gains against a reduced gain along the approach axis
//!   (the grasp frame's z), compared by the tool's path relative to the workpiece
//!   ([`relative_path`], [`approach_stats`]) and the minimum tool–workpiece clearance.
//! - **Fig. 8** ([`fig8_config`]): a blindly set high gain that saturates the motors
//!   ([`saturation_stats`]).
//! - **Fig. 10** and **Fig. 12** (feature `qp`): the constrained-optimal law on the planar arm
//!   and at the Fig. 8 settings.
//!
//! The measurements behind the presets' values are in `docs/results.md`.

#[cfg(feature = "plot")]
use std::path::Path;

use kvs_core::controller::{ControllerConfig, Telemetry};
use kvs_core::kvs::{GainFrame, KvsGains, Switching};
use kvs_core::nalgebra::Vector3;

use crate::controller::KvsController;
#[cfg(feature = "plot")]
use crate::plot::{draw_panels, Panel, Series};
use crate::scenario::{RunLog, Scenario};
use crate::SimError;

/// Fig. 6: the tuned defaults — the sliding law with a boundary layer (0.35 m/s at most,
/// ≈ 17 1/s within 2 cm), the spherical-wrist tracking at 40 1/s, DSC τ = 15 ms with a 16 ms
/// velocity-feedforward lead, a 0.8 s engagement ramp, VSDC with the hanging-pendulum model —
/// and RDC's PID variant ([`FIG6_RDC_PID`]) instead of the robust term: the robust term acts on
/// the velocity error only, so an unknown payload or heavier links leave a joint position
/// error the outer loop sees as a 5–8 mm bias; the PID's position and integral terms remove it
/// (the robustness suite's `payload_3kg` and `link_mass_plus20`, `docs/results.md`).
pub fn fig6_config() -> ControllerConfig {
    let mut cfg = ControllerConfig::default();
    cfg.rdc.law = FIG6_RDC_PID;
    cfg
}

/// RDC of [`fig6_config`]: `k_d` = 40 1/s, `k_p` = 400 1/s², `k_i` = 2000 1/s³, the integral
/// bounded to 0.05 rad·s.
pub const FIG6_RDC_PID: kvs_core::rdc::RdcLaw = kvs_core::rdc::RdcLaw::Pid {
    kp: 400.0,
    kd: 40.0,
    ki: 2000.0,
    integral_limit: 0.05,
};

/// Fig. 7: the linear law (9) at 3 1/s in the workpiece frame, equal on all axes ("equal") and
/// with the approach-axis gain reduced to 1 1/s ("reduced approach gain").
pub fn fig7_configs() -> [(&'static str, ControllerConfig); 2] {
    let with = |k: [f64; 3]| ControllerConfig {
        gains: KvsGains {
            position: k,
            frame: GainFrame::Target,
            switching: Switching::Linear,
            ..KvsGains::default()
        },
        ..ControllerConfig::default()
    };
    [
        ("equal gains", with([3.0; 3])),
        ("reduced approach gain", with([3.0, 3.0, 1.0])),
    ]
}

/// Fig. 8: a blindly set high linear gain (25 1/s), engaged without the ramp: the commanded
/// accelerations exceed what the 4, 4, 2, 2, 1, 1 N·m motors can give. The paper's controller
/// asks for them regardless, so the references' torque share
/// ([`kvs_core::controller::LimitConfig::reference_torque_fraction`]) is off here; with it on
/// (the default) the same gains stay within the limits (saturated 0.015 s on seed 1 against
/// more than 0.3 s: `tests/cascade.rs` prints both).
pub fn fig8_config() -> ControllerConfig {
    let mut cfg = ControllerConfig {
        gains: KvsGains::linear(25.0),
        ..ControllerConfig::default()
    };
    cfg.modes.engage_ramp = 0.0;
    cfg.limits.reference_torque_fraction = 0.0;
    cfg
}

/// Runs the cascade with `cfg` on `sc`; returns the log and the controller's telemetry per tick.
pub fn run_cascade(
    sc: &Scenario<6>,
    cfg: &ControllerConfig,
    name: &str,
) -> Result<(RunLog<6>, Vec<Telemetry<6>>), SimError> {
    let mut ctl = KvsController::new(&sc.model, sc.camera.mount, cfg)
        .map_err(|_| SimError::config("controller", "invalid controller configuration"))?
        .with_name(name);
    let log = sc.run(&mut ctl)?;
    Ok((log, std::mem::take(&mut ctl.telemetry)))
}

/// One sample of a relative path: time (s) and the tool position in the grasp frame (m).
pub type PathSample = (f64, Vector3<f64>);

/// The tool (TCP) position in the workpiece's grasp frame over the run: `(t, p)` (m). The grasp
/// is at the origin; the approach axis is z, so a tool approaching along it has `x, y → 0`
/// before `z → 0`.
pub fn relative_path(log: &RunLog<6>) -> Vec<PathSample> {
    log.records
        .iter()
        .map(|r| (r.t, r.target.pose.inverse().transform_point(&r.tool.trans)))
        .collect()
}

/// How the tool approached along the grasp frame's z axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ApproachStats {
    /// Lateral distance `√(x² + y²)` (m) when the axial distance `|z|` first fell below
    /// `axial` (the tool is then "in front of" the workpiece; small means on-axis).
    pub lateral_at: f64,
    /// The axial distance used (m).
    pub axial: f64,
    /// Time it happened (s) (`NaN` if it never did).
    pub t: f64,
    /// Largest lateral distance at an axial distance below `axial` (m).
    pub max_lateral_inside: f64,
}

/// [`ApproachStats`] of a relative path for the axial distance `axial` (m).
pub fn approach_stats(path: &[PathSample], axial: f64) -> ApproachStats {
    let mut out = ApproachStats {
        lateral_at: f64::NAN,
        axial,
        t: f64::NAN,
        max_lateral_inside: 0.0,
    };
    for (t, p) in path {
        let lat = (p.x * p.x + p.y * p.y).sqrt();
        if p.z.abs() < axial {
            if out.t.is_nan() {
                out.t = *t;
                out.lateral_at = lat;
            }
            out.max_lateral_inside = out.max_lateral_inside.max(lat);
        }
    }
    out
}

/// Torque saturation and its effect on the response.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SaturationStats {
    /// Time with at least one joint's command clipped at its limit (s).
    pub time_saturated: f64,
    /// Time each joint's command was clipped (s).
    pub per_joint: [f64; 6],
    /// Largest torque the law asked for relative to the limit, per joint.
    pub peak_requested: [f64; 6],
    /// Largest position error after the error first fell below 20 mm (m): the overshoot and
    /// ringing that saturation causes.
    pub overshoot: f64,
    /// Largest joint-velocity excess over the limits (rad/s, 0 if none).
    pub velocity_excess: f64,
}

/// [`SaturationStats`] of a run with its telemetry.
pub fn saturation_stats(log: &RunLog<6>, telemetry: &[Telemetry<6>]) -> SaturationStats {
    let dt = log.dt;
    let mut s = SaturationStats {
        time_saturated: 0.0,
        per_joint: [0.0; 6],
        peak_requested: [0.0; 6],
        overshoot: 0.0,
        velocity_excess: 0.0,
    };
    for tel in telemetry {
        if tel.clipping.joints_clipped > 0 {
            s.time_saturated += dt;
        }
        for i in 0..6 {
            if tel.clipping.clipped[i] != 0.0 {
                s.per_joint[i] += dt;
            }
            let lim = log.torque_limits[i];
            s.peak_requested[i] = s.peak_requested[i].max(tel.clipping.requested[i].abs() / lim);
        }
    }
    let mut reached = false;
    for r in &log.records {
        let e = r.pos_error.norm();
        if reached {
            s.overshoot = s.overshoot.max(e);
        } else if e < 0.02 {
            reached = true;
        }
        for i in 0..6 {
            s.velocity_excess = s
                .velocity_excess
                .max(r.qd[i].abs() - log.velocity_limits[i]);
        }
    }
    s.velocity_excess = s.velocity_excess.max(0.0);
    s
}

#[cfg(feature = "plot")]
/// Fig. 7 plot: the tool's path relative to the workpiece (lateral x and y against the axial z,
/// in the grasp frame, mm) for each labelled run.
pub fn plot_relative_paths(path: &Path, runs: &[(&str, &[PathSample])]) -> Result<(), SimError> {
    let colors = [
        plotters::style::RGBColor(31, 119, 180),
        plotters::style::RGBColor(214, 39, 40),
        plotters::style::RGBColor(44, 160, 44),
    ];
    let panel = |title: &str, f: fn(&Vector3<f64>) -> f64, y: &str| Panel {
        title: title.into(),
        x_label: "axial distance −z in the grasp frame (mm)".into(),
        y_label: y.into(),
        series: runs
            .iter()
            .enumerate()
            .map(|(k, (label, p))| Series {
                label: (*label).to_string(),
                color: colors[k % colors.len()],
                points: p.iter().map(|(_, v)| (-v.z * 1e3, f(v) * 1e3)).collect(),
                dashed: false,
            })
            .collect(),
    };
    draw_panels(
        path,
        "Relative approach path (Fig. 7)",
        &[
            panel("Tool x in the grasp frame", |v| v.x, "x (mm)"),
            panel("Tool y in the grasp frame", |v| v.y, "y (mm)"),
        ],
        2,
    )
}

/// The Fig. 6 targets, measured from engagement (the first tick the controller left Idle).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EngagementStats {
    /// Engagement time (s) (`NaN` if never engaged).
    pub engaged_at: f64,
    /// Time from engagement until the position error first fell below `threshold` (s).
    pub time_to_threshold: f64,
    /// The threshold (m).
    pub threshold: f64,
    /// Fraction of the ticks from `engaged_at + settle` on with the error below the threshold.
    pub fraction_within: f64,
    /// Steady-state window start after engagement (s).
    pub settle: f64,
    /// RMS position error over the steady-state window (m).
    pub rms_position: f64,
    /// Largest position error over the window (m).
    pub max_position: f64,
    /// RMS orientation error over the window (rad).
    pub rms_orientation: f64,
}

/// [`EngagementStats`] with the steady-state window starting `settle` s after engagement.
pub fn engagement_stats<const N: usize>(
    log: &RunLog<N>,
    threshold: f64,
    settle: f64,
) -> EngagementStats {
    let r = &log.records;
    let engaged_at = r
        .iter()
        .find(|x| x.mode != "idle")
        .map_or(f64::NAN, |x| x.t);
    let time_to_threshold = r
        .iter()
        .find(|x| x.t >= engaged_at && x.pos_error.norm() < threshold)
        .map_or(f64::NAN, |x| x.t - engaged_at);
    let (mut n, mut within, mut sp, mut so, mut mx) = (0usize, 0usize, 0.0, 0.0, 0.0f64);
    for x in r.iter().filter(|x| x.t >= engaged_at + settle) {
        let e = x.pos_error.norm();
        n += 1;
        if e < threshold {
            within += 1;
        }
        sp += e * e;
        so += x.rot_error * x.rot_error;
        mx = mx.max(e);
    }
    let nf = n.max(1) as f64;
    EngagementStats {
        engaged_at,
        time_to_threshold,
        threshold,
        fraction_within: within as f64 / nf,
        settle,
        rms_position: (sp / nf).sqrt(),
        max_position: mx,
        rms_orientation: (so / nf).sqrt(),
    }
}

/// Fig. 10: the constrained-optimal law on the planar arm ([`Scenario::planar2_hand`]): both
/// joints planned with 80 % of the torque limits (the rest is the feedback's headroom), RDC's
/// robust term at 20 rad/s² (the default 60 rad/s², acting on tracking errors of a plan that
/// already uses the budget, drove the requested torque to 2× the limits), the VSDC with a Singer
/// model (a hand's motion has no oscillator to find), no engagement ramp. The Jacobian
/// position law at a linear 8 1/s is the fallback; the QP as in
/// [`kvs_core::optimal::OptimalConfig::default`] (11-step blocks, one re-linearisation pass).
/// What it measures: `docs/results.md`, Fig. 10.
#[cfg(feature = "qp")]
pub fn fig10_config() -> ControllerConfig {
    let mut cfg = fig10_jacobian_config();
    cfg.law = kvs_core::controller::Law::Optimal {
        tailored: Default::default(),
        optimal: kvs_core::optimal::OptimalConfig {
            torque_share: 0.8,
            // The Singer estimate of a hand's motion needs no settling time.
            settle_measurements: 1,
            settle_std: 0.0,
            // The preset's torque rate (100 1/s) lags the planar arm's plans on the hand-moved
            // paths (60 mm RMS on seed 1; at 300, 1000 some seeds still fail the 10 mm bound):
            // Fig. 10 is measured without it.
            torque_rate: 0.0,
            ..kvs_core::optimal::OptimalConfig::default()
        },
    };
    cfg
}

/// Fig. 10's comparison: the generic law (3) on the position features at the same aggressive
/// linear gain (8 1/s, no ramp) and the same RDC and VSDC settings as [`fig10_config`].
pub fn fig10_jacobian_config() -> ControllerConfig {
    let mut cfg = ControllerConfig {
        law: kvs_core::controller::Law::Jacobian(kvs_core::kvs::JacobianConfig {
            features: kvs_core::kvs::FeatureSet::Position,
            ..Default::default()
        }),
        gains: KvsGains::linear(8.0),
        ..ControllerConfig::default()
    };
    cfg.modes.engage_ramp = 0.0;
    // The paper's Jacobian law asks for the accelerations regardless (what Fig. 10 compares
    // the optimal law with): kvs's references' torque share off.
    cfg.limits.reference_torque_fraction = 0.0;
    cfg.rdc.law = kvs_core::rdc::RdcLaw::Robust {
        gain: 20.0,
        width: 2.0,
    };
    cfg.vsdc.model = kvs_core::vsdc::MotionModel::Singer {
        accel_std: 1.0,
        tau: 0.3,
    };
    // The point sensor sits at the tool point, on the target at the end: what bends the
    // camera pose of an eye-in-hand camera a link away (the default cascade's 5 mm) does not
    // reach it; its own 1 mm is the noise.
    cfg.vsdc.meas_pos_std = [1e-3; 3];
    cfg
}

/// The requested (pre-clipping) torque of a run against the limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorqueStats<const N: usize> {
    /// Peak `|τ_requested| / τ̄` per joint.
    pub peak: [f64; N],
    /// Ticks where any joint's request exceeds its limit.
    pub ticks_over: usize,
    /// Ticks in the run.
    pub ticks: usize,
    /// RMS position error (m) after `from` seconds.
    pub rms_after: f64,
    /// Largest position error (m) after `from` seconds.
    pub max_after: f64,
}

/// [`TorqueStats`] of a run and its telemetry; the error statistics start at `from` (s).
pub fn torque_stats<const N: usize>(
    log: &RunLog<N>,
    telemetry: &[Telemetry<N>],
    from: f64,
) -> TorqueStats<N> {
    let mut s = TorqueStats {
        peak: [0.0; N],
        ticks_over: 0,
        ticks: telemetry.len(),
        rms_after: 0.0,
        max_after: 0.0,
    };
    for tel in telemetry {
        let mut over = false;
        for j in 0..N {
            let r = tel.clipping.requested[j].abs() / log.torque_limits[j];
            s.peak[j] = s.peak[j].max(r);
            over |= r > 1.0;
        }
        s.ticks_over += usize::from(over);
    }
    let (mut sum, mut n) = (0.0, 0usize);
    for r in log.records.iter().filter(|r| r.t >= from) {
        let e = r.pos_error.norm();
        sum += e * e;
        n += 1;
        s.max_after = s.max_after.max(e);
    }
    s.rms_after = if n > 0 { (sum / n as f64).sqrt() } else { 0.0 };
    s
}

/// The VSDC position noise of the Fig. 12 presets (m, per camera axis): since the robustness
/// suite, the default cascade's ([`kvs_core::controller::EYE_IN_HAND_POS_STD`]) — the camera's
/// 1 mm plus the error of the camera pose the controller computes from its joint measurements,
/// which the gear flexibility of the indirect drives bends away from what the motor encoders
/// say. With the camera's 1 mm alone the estimator gates most measurements after each (re)start
/// and restarts while the arm moves.
pub const FIG12_MEAS_POS_STD: f64 = kvs_core::controller::EYE_IN_HAND_POS_STD;

/// Fig. 12: the constrained-optimal law on [`Scenario::m16ib_swinging`] (flexible plant) with
/// the aggressive settings of [`fig8_config`] (linear gain 25 1/s, no engagement ramp) and the
/// VSDC noise of [`FIG12_MEAS_POS_STD`]: the optimal law ([`kvs_core::optimal::OptimalConfig::default`]: one re-linearisation pass, plans
/// once the estimate has settled) planning J1..J3 to 85 % of the torque limits, the wrist
/// tracking as in the tailored law, and RDC's feedback scaled into the torque headroom the plan
/// leaves. The gain only acts in the fallback (no usable plan). The 15 % are the margin for
/// what the wrist-frozen J1..J3 model lacks (the moving wrist's coupling); `docs/results.md`
/// has the measurements behind it and behind μ.
/// Compare [`fig12_frozen_config`] (M, C, G frozen at each period's start, as in the paper),
/// the tailored law of [`fig8_config`] (it saturates) and
/// [`fig12_tailored_baseline_config`] (tuned to just avoid saturation).
#[cfg(feature = "qp")]
pub fn fig12_config() -> ControllerConfig {
    let mut cfg = fig8_config();
    // kvs's law, not the paper's saturating demonstration: the references' torque share is on
    // (it acts where no plan drives: the wrist, and J1..J3 before the first plan).
    cfg.limits.reference_torque_fraction =
        kvs_core::controller::LimitConfig::default().reference_torque_fraction;
    cfg.vsdc.meas_pos_std = [FIG12_MEAS_POS_STD; 3];
    cfg.law = kvs_core::controller::Law::Optimal {
        tailored: Default::default(),
        optimal: kvs_core::optimal::OptimalConfig {
            torque_share: 0.85,
            feedback: FIG12_FEEDBACK,
            // A lighter velocity-error weight μ: the plans close the position error faster.
            qp: kvs_core::qp::QpConfig {
                mu: 0.003,
                ..kvs_core::optimal::OptimalConfig::default().qp
            },
            ..kvs_core::optimal::OptimalConfig::default()
        },
    };
    cfg.rdc = fig12_rdc();
    cfg
}

/// RDC of `fig12_config` (the optimal preset): the default robust term, each joint's feedback
/// scaled into the torque headroom its references leave
/// ([`kvs_core::rdc::RdcConfig::feedback_headroom`]), and the disturbance observer at
/// [`FIG12_OBSERVER_GAIN`]. The plans start each period from the measured state, so an arm that
/// lags them (an unknown payload, heavier links) re-injects its lag every period: the
/// observer's estimate of the unmodelled torque removes the lag (`docs/results.md`, robustness
/// suite).
pub fn fig12_rdc() -> kvs_core::rdc::RdcConfig {
    kvs_core::rdc::RdcConfig {
        feedback_headroom: true,
        disturbance_observer: FIG12_OBSERVER_GAIN,
        ..Default::default()
    }
}

/// The state feedback (13) of [`fig12_config`] (1/s², 1/s): critically damped at 10 rad/s —
/// above the fastest swing the `random` family draws (1.2 Hz, 7.5 rad/s), so what the arm lags
/// of its plan after a fast approach is taken back within a swing, and a fifth of the softest
/// gear mode the suite gives this arm (`flex_8hz`, 50 rad/s). With the default's 5 rad/s
/// ([`kvs_core::optimal::OptimalConfig::default`], 25 and 10) the arm that fell behind crept back
/// over seconds: the family 7001–7200 passed 60/198 against 94/198 (`docs/estimator.md`). The
/// planar arm of Fig. 10 keeps the default: at 10 rad/s its requested torque peaks at 1.4 τ̄.
pub const FIG12_FEEDBACK: [f64; 2] = [100.0, 20.0];

/// Bandwidth of the disturbance observer in [`fig12_config`] (1/s): 5–20 1/s all take the
/// suite's payload and heavier-link cases from 0/12 to 12/12; 10 is the middle.
pub const FIG12_OBSERVER_GAIN: f64 = 10.0;

/// [`fig12_config`] with `M, C, G` frozen at each period's start (no re-linearisation).
#[cfg(feature = "qp")]
pub fn fig12_frozen_config() -> ControllerConfig {
    let mut cfg = fig12_config();
    if let kvs_core::controller::Law::Optimal { optimal, .. } = &mut cfg.law {
        optimal.relinearize = 0;
    }
    cfg
}

/// [`fig12_config`] approaching with the torque-bounded tailored law while the estimate
/// settles, the QP tracking after
/// ([`kvs_core::optimal::OptimalConfig::approach_while_settling`]). That approach needs an
/// engagement ramp: Fig. 6's 0.8 s and sliding gains.
#[cfg(feature = "qp")]
pub fn fig12_bounded_approach_config() -> ControllerConfig {
    let mut cfg = fig12_config();
    let f6 = fig6_config();
    cfg.gains = f6.gains;
    cfg.modes.engage_ramp = f6.modes.engage_ramp;
    if let kvs_core::controller::Law::Optimal { optimal, .. } = &mut cfg.law {
        optimal.approach_while_settling = true;
    }
    cfg
}

/// Fig. 12's baseline: the tailored law of [`fig6_config`] with Fig. 12's VSDC noise
/// ([`FIG12_MEAS_POS_STD`]), hand-tuned to just avoid saturation: the engagement ramp
/// lengthened from 0.8 s to 1.2 s (the sweep that chose it: `docs/results.md`, Fig. 12).
pub fn fig12_tailored_baseline_config() -> ControllerConfig {
    let mut cfg = fig6_config();
    cfg.vsdc.meas_pos_std = [FIG12_MEAS_POS_STD; 3];
    cfg.modes.engage_ramp = 1.2;
    cfg
}

/// A copy of `sc` with camera noise seed `seed` and plant (encoder) seed `seed + 100`: the
/// variations the paper figures' statistics run over.
pub fn with_seed<const N: usize>(sc: &Scenario<N>, seed: u64) -> Scenario<N> {
    let mut s = sc.clone();
    s.camera.seed = seed;
    s.plant.seed = seed + 100;
    s
}
