//! Judging target estimators on the simulator: a [`Controller`] wrapper that runs VSDC and two
//! baselines on the vision measurements the scenario delivers, while an inner controller moves
//! the robot, and the RMS comparison against ground truth of issue [3/7 vsdc].
//!
//! The baselines are what a user of a generic visual-servoing stack gets:
//!
//! - **zero-order hold**: the latest delayed measurement (moved to the base frame with the camera
//!   pose at its capture time, i.e. the best a hold can do) held until the next one;
//! - **vision-rate Kalman filter**: a constant-velocity Kalman filter updated at each arrival as if
//!   the measurement were taken at its arrival time (no latency compensation), and predicted
//!   forward at the control rate between arrivals (what a filter that ignores the latency gives
//!   a 1 kHz loop; holding its output instead would make it a zero-order hold).

use kvs_core::nalgebra::{Matrix3, Vector3};
use kvs_core::vsdc::{
    BaseObservation, CameraMount, CameraObservation, Estimate, MotionModel, TargetEstimator, Vsdc,
    VsdcConfig,
};
use kvs_core::{Data, FrameId, Model};

use crate::camera::VisionMeasurement;
use crate::controller::{ControlInput, ControlOutput, Controller, TargetEstimate};
use crate::plant::JointMeasurement;
use crate::scenario::{RunLog, Scenario};
use crate::SimError;

impl VisionMeasurement {
    /// The measurement as kvs-core's estimator takes it (pose in the camera frame).
    pub fn to_observation(&self) -> CameraObservation {
        CameraObservation {
            source: 0,
            seq: self.seq,
            capture_time: self.capture_time,
            position: self.pose.trans,
            position_cov: self.position_cov,
            rotation: Some(self.pose.rot),
        }
    }
}

/// One tick of the estimators' outputs (base frame positions, m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeSample {
    /// Time (s).
    pub t: f64,
    /// VSDC estimate (after this tick's measurement), if valid.
    pub vsdc: Option<Estimate>,
    /// Zero-order hold of the latest delayed measurement.
    pub zoh: Option<Vector3<f64>>,
    /// Constant-velocity Kalman filter updated at the vision rate, predicted at the tick.
    pub vision_rate_kf: Option<Vector3<f64>>,
}

/// Runs VSDC and the baselines beside an inner controller; see the module docs.
pub struct EstimatorProbe<C, const N: usize> {
    inner: C,
    model: Model<N>,
    data: Data<N>,
    vsdc: Vsdc<N>,
    baseline_cfg: VsdcConfig,
    kf: TargetEstimator,
    kf_out: Option<Vector3<f64>>,
    zoh: Option<Vector3<f64>>,
    /// Per-tick outputs.
    pub samples: Vec<ProbeSample>,
    /// Every delivered measurement moved to the base frame at its capture time (the log that
    /// [`kvs_core::vsdc::tuning::fit`] takes).
    pub observations: Vec<BaseObservation>,
    name: String,
}

impl<C: Controller<N>, const N: usize> EstimatorProbe<C, N> {
    /// Wraps `inner`. The VSDC camera is eye-in-hand on the tool frame with `mount` (the
    /// scenario's camera mount).
    pub fn new(
        inner: C,
        model: &Model<N>,
        mount: kvs_core::Transform,
        cfg: VsdcConfig,
    ) -> Result<Self, SimError> {
        let map = |e: kvs_core::FieldError| SimError::config(e.field, e.reason);
        let baseline_cfg = VsdcConfig {
            model: MotionModel::ConstantVelocity { accel_psd: 2.0 },
            orientation: None,
            ..cfg
        };
        let name = format!("{} + VSDC probe", inner.name());
        Ok(Self {
            inner,
            model: *model,
            data: Data::new(model),
            vsdc: Vsdc::new(
                cfg,
                CameraMount::EyeInHand {
                    frame: FrameId::Tool,
                    mount,
                },
            )
            .map_err(map)?,
            baseline_cfg,
            kf: TargetEstimator::new(baseline_cfg).map_err(map)?,
            kf_out: None,
            zoh: None,
            samples: Vec::new(),
            observations: Vec::new(),
            name,
        })
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &C {
        &self.inner
    }
}

impl<C: Controller<N>, const N: usize> Controller<N> for EstimatorProbe<C, N> {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self, t: f64, joints: &JointMeasurement<N>) {
        self.inner.reset(t, joints);
        self.vsdc.reset();
        self.kf = TargetEstimator::new(self.baseline_cfg).expect("validated in new");
        self.kf_out = None;
        self.zoh = None;
        self.samples.clear();
        self.observations.clear();
    }

    fn update(&mut self, input: &ControlInput<'_, N>, out: &mut ControlOutput<N>) {
        self.inner.update(input, out);
        let q = input.joints.q;
        let obs = input.vision.map(VisionMeasurement::to_observation);
        let est = self
            .vsdc
            .step(&self.model, &mut self.data, input.t, &q, obs.as_ref());
        if let Some(o) = &obs {
            if let Ok(b) = self.vsdc.to_base(&self.model, &mut self.data, o) {
                self.observations.push(b);
                self.zoh = Some(b.position);
                // No latency compensation: treat the capture as happening now.
                let now = BaseObservation {
                    capture_time: input.t,
                    ..b
                };
                self.kf.predict(input.t);
                self.kf.update(&now);
            }
        }
        // Predicted forward at the control rate between arrivals (not held).
        self.kf.predict(input.t);
        let e = self.kf.estimate();
        self.kf_out = e.is_valid().then_some(e.position);
        let valid = est.is_valid().then_some(est);
        if let Some(e) = TargetEstimate::of(&est) {
            out.estimate = Some(e);
        }
        self.samples.push(ProbeSample {
            t: input.t,
            vsdc: valid,
            zoh: self.zoh,
            vision_rate_kf: self.kf_out,
        });
    }
}

/// RMS and worst errors of one estimator over the evaluation window.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorStats {
    /// RMS position error (m).
    pub rms: f64,
    /// Largest position error (m).
    pub max: f64,
    /// Ticks evaluated.
    pub n: usize,
}

impl ErrorStats {
    fn from_errors(e: impl Iterator<Item = f64>) -> Self {
        let (mut s, mut m, mut n) = (0.0, 0.0f64, 0usize);
        for x in e {
            s += x * x;
            m = m.max(x);
            n += 1;
        }
        Self {
            rms: if n > 0 {
                (s / n as f64).sqrt()
            } else {
                f64::NAN
            },
            max: m,
            n,
        }
    }
}

/// The comparison of issue [3/7 vsdc] on one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorComparison {
    /// VSDC position error.
    pub vsdc: ErrorStats,
    /// VSDC orientation error (rad; `rms`, `max`).
    pub vsdc_orientation: ErrorStats,
    /// VSDC velocity error (m/s).
    pub vsdc_velocity: ErrorStats,
    /// Zero-order hold of the delayed measurement.
    pub zoh: ErrorStats,
    /// Vision-rate constant-velocity Kalman filter without latency compensation.
    pub vision_rate_kf: ErrorStats,
    /// Evaluation window start (s).
    pub from: f64,
    /// Last estimated ω and ζ per axis.
    pub oscillator: [[f64; 2]; 3],
    /// Measurements fused and rejected (by reason, see [`kvs_core::vsdc::Counters`]).
    pub counters: kvs_core::vsdc::Counters,
}

impl EstimatorComparison {
    /// `ZOH RMS / VSDC RMS`.
    pub fn gain_over_zoh(&self) -> f64 {
        self.zoh.rms / self.vsdc.rms
    }

    /// `vision-rate KF RMS / VSDC RMS`.
    pub fn gain_over_kf(&self) -> f64 {
        self.vision_rate_kf.rms / self.vsdc.rms
    }

    /// Computes the comparison from a run and the probe's samples over ticks with `t ≥ from` where
    /// all three estimators have an output.
    pub fn compute<const N: usize>(log: &RunLog<N>, samples: &[ProbeSample], from: f64) -> Self {
        let rows = || {
            log.records.iter().zip(samples).filter(|(r, s)| {
                r.t >= from && s.vsdc.is_some() && s.zoh.is_some() && s.vision_rate_kf.is_some()
            })
        };
        let pos_err =
            |p: &Vector3<f64>, r: &crate::scenario::TickRecord<N>| (p - r.target.pose.trans).norm();
        let last = samples.iter().rev().find_map(|s| s.vsdc);
        Self {
            vsdc: ErrorStats::from_errors(
                rows().map(|(r, s)| pos_err(&s.vsdc.unwrap().position, r)),
            ),
            vsdc_orientation: ErrorStats::from_errors(rows().map(|(r, s)| {
                let e: Matrix3<f64> = s.vsdc.unwrap().rotation * r.target.pose.rot.transpose();
                kvs_core::imaging::rotation_log(&e).norm()
            })),
            vsdc_velocity: ErrorStats::from_errors(
                rows().map(|(r, s)| (s.vsdc.unwrap().velocity - r.target.lin_vel).norm()),
            ),
            zoh: ErrorStats::from_errors(rows().map(|(r, s)| pos_err(&s.zoh.unwrap(), r))),
            vision_rate_kf: ErrorStats::from_errors(
                rows().map(|(r, s)| pos_err(&s.vision_rate_kf.unwrap(), r)),
            ),
            from,
            oscillator: last.map_or([[0.0; 2]; 3], |e| e.oscillator),
            counters: last.map_or_else(Default::default, |e| e.counters),
        }
    }
}

/// Runs `scenario` with `inner` moving the robot and `cfg` in VSDC, and compares the estimators
/// from `from` seconds on.
/// Also returns the base-frame measurement log ([`EstimatorProbe::observations`]).
pub fn compare_estimators<C: Controller<6>>(
    scenario: &Scenario<6>,
    inner: C,
    cfg: VsdcConfig,
    from: f64,
) -> Result<(EstimatorComparison, RunLog<6>, Vec<BaseObservation>), SimError> {
    let mut probe = EstimatorProbe::new(inner, &scenario.model, scenario.camera.mount, cfg)?;
    let log = scenario.run(&mut probe)?;
    let cmp = EstimatorComparison::compute(&log, &probe.samples, from);
    Ok((cmp, log, probe.observations))
}
