//! `kvs.Controller`, `kvs.Vsdc`, `kvs.Rdc`, `kvs.JacobianKvs`, `kvs.OptimalKvs`.

use kvs_core::controller::{Input, Output, Telemetry, Vision, MAX_VISION};
use kvs_core::kvs::LawReport;
use kvs_core::nalgebra::SVector;
use kvs_core::optimal::PlanSolver;
use kvs_core::rdc::Clipping;
use kvs_core::vsdc::{CameraMount, CameraObservation, Estimate, Event};
use kvs_core::{Controller, Model, Transform};
use numpy::{PyArrayDyn, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{floats, mat3_out, transform, vec3, vec_out};
use crate::config;
use crate::errors::{kvs_err, value_err, Kind};
use crate::model::PyModel;

fn snake(debug: String) -> String {
    let mut s = String::with_capacity(debug.len() + 4);
    for (i, ch) in debug.chars().enumerate() {
        if ch.is_ascii_uppercase() {
            if i > 0 {
                s.push('_');
            }
            s.push(ch.to_ascii_lowercase());
        } else if ch == '(' || ch == ')' {
            if ch == '(' {
                s.push(':');
            }
        } else {
            s.push(ch);
        }
    }
    s.replace(":_", ":")
}

fn event_name(e: &Event) -> String {
    snake(format!("{e:?}"))
}

/// The camera mount from a 4×4 pose and the frame it is fixed to (`None`: fixed in the base).
pub(crate) fn mount_of<const N: usize>(
    m: &Model<N>,
    camera: Option<&Bound<'_, PyAny>>,
    frame: Option<&str>,
) -> PyResult<CameraMount> {
    let x = match camera {
        Some(c) => transform(c, "camera")?,
        None => Transform::IDENTITY,
    };
    Ok(match frame {
        None => CameraMount::Fixed(x),
        Some(f) => {
            let id = m.frame_id(f).ok_or_else(|| {
                value_err(format!("camera_frame {f:?} is not a frame of the model"))
            })?;
            CameraMount::EyeInHand {
                frame: id,
                mount: x,
            }
        }
    })
}

/// A camera measurement: the target pose in the camera frame at its capture time.
#[pyclass(name = "Observation", module = "kvs._kvs", frozen)]
#[derive(Clone, Copy)]
pub struct PyObservation {
    pub(crate) inner: CameraObservation,
}

#[pymethods]
impl PyObservation {
    /// ``seq``: capture number (increasing); ``capture_time`` (s, the controller's clock);
    /// ``position``: target position in the camera frame (m, (3,)); ``rotation``: target
    /// orientation in the camera frame (3×3) or ``None`` for position-only sensors; ``source``:
    /// the camera it came from (sequence numbers are per source). Raises ``ValueError`` for
    /// non-finite values or a non-rotation matrix.
    #[new]
    #[pyo3(signature = (seq, capture_time, position, rotation=None, source=None, position_cov=None))]
    fn new(
        seq: &Bound<'_, PyAny>,
        capture_time: f64,
        position: &Bound<'_, PyAny>,
        rotation: Option<&Bound<'_, PyAny>>,
        source: Option<&Bound<'_, PyAny>>,
        position_cov: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let seq: u64 = seq.extract().map_err(|_| {
            value_err("seq: expected an integer >= 0 (the frame's sequence number)")
        })?;
        let source: u32 = match source {
            None => 0,
            Some(s) => s.extract().map_err(|_| {
                value_err("source: expected an integer in [0, 2^32) (the camera's id)")
            })?,
        };
        if !capture_time.is_finite() {
            return Err(value_err("capture_time: not finite"));
        }
        let position = vec3(position, "position")?;
        let rotation = match rotation {
            Some(r) => Some(crate::arrays::rotation(r, "rotation")?),
            None => None,
        };
        let position_cov = match position_cov {
            Some(c) => Some(crate::arrays::covariance(c, "position_cov")?),
            None => None,
        };
        Ok(Self {
            inner: CameraObservation {
                source,
                seq,
                capture_time,
                position,
                position_cov,
                rotation,
            },
        })
    }

    /// Capture number.
    #[getter]
    fn seq(&self) -> u64 {
        self.inner.seq
    }

    /// The camera (source) it came from.
    #[getter]
    fn source(&self) -> u32 {
        self.inner.source
    }

    /// Capture time (s).
    #[getter]
    fn capture_time(&self) -> f64 {
        self.inner.capture_time
    }

    /// Target position in the camera frame (m).
    #[getter]
    fn position<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        vec_out(py, self.inner.position.as_slice())
    }

    /// The measurement's position covariance in the camera frame (m², 3×3), or ``None`` (the
    /// configured ``vsdc.meas_pos_std``).
    #[getter]
    fn position_cov<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArrayDyn<f64>>> {
        self.inner.position_cov.map(|c| mat3_out(py, &c))
    }

    /// Target orientation in the camera frame, or ``None``.
    #[getter]
    fn rotation<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArrayDyn<f64>>> {
        self.inner.rotation.map(|r| mat3_out(py, &r))
    }

    fn __repr__(&self) -> String {
        format!(
            "kvs.Observation(seq={}, capture_time={}, position={:?})",
            self.inner.seq,
            self.inner.capture_time,
            self.inner.position.as_slice()
        )
    }
}

pub(crate) fn estimate_dict<'py>(py: Python<'py>, e: &Estimate) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("t", e.t)?;
    d.set_item("status", snake(format!("{:?}", e.status)))?;
    d.set_item("valid", e.is_valid())?;
    d.set_item("position", vec_out(py, e.position.as_slice()))?;
    d.set_item("velocity", vec_out(py, e.velocity.as_slice()))?;
    d.set_item("acceleration", vec_out(py, e.acceleration.as_slice()))?;
    d.set_item("rotation", mat3_out(py, &e.rotation))?;
    d.set_item(
        "angular_velocity",
        vec_out(py, e.angular_velocity.as_slice()),
    )?;
    d.set_item("position_var", vec_out(py, e.position_var.as_slice()))?;
    d.set_item("velocity_var", vec_out(py, e.velocity_var.as_slice()))?;
    d.set_item("orientation_var", vec_out(py, e.orientation_var.as_slice()))?;
    d.set_item("staleness", e.staleness)?;
    d.set_item("event", event_name(&e.event))?;
    let c = &e.counters;
    let cd = PyDict::new(py);
    cd.set_item("fused", c.fused)?;
    cd.set_item("restarts", c.restarts)?;
    cd.set_item("rejected", c.rejected.iter().sum::<u64>())?;
    let by = PyDict::new(py);
    let reasons = [
        "non_finite",
        "future",
        "duplicate",
        "out_of_order",
        "too_old",
        "outlier",
        "bad_rotation",
        "out_of_range",
    ];
    for (name, n) in reasons.iter().zip(c.rejected.iter()) {
        by.set_item(*name, *n)?;
    }
    cd.set_item("rejected_by", by)?;
    cd.set_item("orientation_outliers", c.orientation_outliers)?;
    cd.set_item("swing_fits", c.swing_fits)?;
    d.set_item("counters", cd)?;
    Ok(d)
}

pub(crate) fn report_dict<'py>(py: Python<'py>, r: &LawReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("position_error", vec_out(py, r.position_error.as_slice()))?;
    d.set_item("rotation_error", vec_out(py, r.rotation_error.as_slice()))?;
    d.set_item("sigma_max", r.damping.sigma_max)?;
    d.set_item("sigma_min", r.damping.sigma_min)?;
    d.set_item("damping", r.damping.lambda)?;
    d.set_item("rank", r.damping.rank)?;
    d.set_item("wrist_singular", r.wrist_singular)?;
    d.set_item("wrist_out_of_limits", r.wrist_out_of_limits)?;
    Ok(d)
}

pub(crate) fn clipping_dict<'py, const N: usize>(
    py: Python<'py>,
    c: &Clipping<N>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("requested", vec_out(py, c.requested.as_slice()))?;
    d.set_item("clipped", vec_out(py, c.clipped.as_slice()))?;
    d.set_item("margin", vec_out(py, c.margin.as_slice()))?;
    d.set_item("peak_ratio", c.peak_ratio)?;
    d.set_item("joints_clipped", c.joints_clipped)?;
    Ok(d)
}

fn telemetry_dict<'py, const N: usize>(
    py: Python<'py>,
    t: &Telemetry<N>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mode", t.mode.name())?;
    d.set_item("law", snake(format!("{:?}", t.law)))?;
    d.set_item("engaged", t.engaged)?;
    d.set_item("position_error", vec_out(py, t.position_error.as_slice()))?;
    d.set_item("orientation_error", t.orientation_error)?;
    d.set_item("qd_kvs", vec_out(py, t.qd_kvs.as_slice()))?;
    d.set_item("velocity_scale", t.velocity_scale)?;
    d.set_item("reference_scale", t.reference_scale)?;
    d.set_item("position_limited", t.position_limited)?;
    d.set_item("clipping", clipping_dict(py, &t.clipping)?)?;
    d.set_item("estimator", snake(format!("{:?}", t.estimator)))?;
    d.set_item("staleness", t.staleness)?;
    d.set_item("vision_event", event_name(&t.vision_event))?;
    d.set_item("joint_age", t.joint_age)?;
    d.set_item("bad_joint_ticks", t.bad_joint_ticks)?;
    d.set_item("fault", t.fault.map(|f| snake(format!("{f:?}"))))?;
    let f = &t.faults;
    let faults = PyDict::new(py);
    faults.set_item("stale_joints", f.stale_joints)?;
    faults.set_item("non_finite_joints", f.non_finite_joints)?;
    faults.set_item("time_backwards", f.time_backwards)?;
    faults.set_item("implausible_joints", f.implausible_joints)?;
    faults.set_item("non_finite_torque", f.non_finite_torque)?;
    faults.set_item("stale_ridden", f.stale_ridden)?;
    d.set_item("faults", faults)?;
    d.set_item("vision_superseded", t.vision_superseded)?;
    d.set_item("ticks", t.ticks)?;
    d.set_item("plan", snake(format!("{:?}", t.plan)))?;
    d.set_item("plans_requested", t.plans[0])?;
    d.set_item("plans_applied", t.plans[1])?;
    d.set_item("plans_skipped", t.plans_skipped)?;
    d.set_item("plan_gate_std", t.plan_gate_std)?;
    d.set_item("plan_view_excess", t.plan_view_excess)?;
    d.set_item("plan_approach_excess", t.plan_approach_excess)?;
    d.set_item("kvs", report_dict(py, &t.kvs)?)?;
    Ok(d)
}

struct ControllerState<const N: usize> {
    ctl: Controller<N>,
    out: Output<N>,
    planner: Option<PlanSolver>,
    failed_plans: u64,
}

state_per_dof!(enum AnyController<ControllerState>);

/// The 1 kHz cascade VSDC → KVS → DSC → RDC (``kvs_core::Controller``); see the Python
/// wrapper ``kvs.Controller`` for the documentation.
#[pyclass(name = "Controller", module = "kvs._kvs")]
pub struct PyController {
    inner: AnyController,
    dof: usize,
}

/// A tick's measurements from Python: none, one :class:`Observation`, or a sequence of up to
/// `MAX_VISION` of them (several cameras); anything else is a ``TypeError``, too many a
/// ``ValueError``.
fn vision_arg(v: Option<&Bound<'_, PyAny>>) -> PyResult<Vision> {
    let mut out = Vision::NONE;
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(out);
    };
    if let Ok(o) = v.extract::<PyRef<'_, PyObservation>>() {
        out.push(o.inner);
        return Ok(out);
    }
    let items = v.try_iter().map_err(|_| {
        pyo3::exceptions::PyTypeError::new_err(
            "vision: an Observation, a sequence of them, or None",
        )
    })?;
    for item in items {
        let o = item?.extract::<PyRef<'_, PyObservation>>().map_err(|_| {
            pyo3::exceptions::PyTypeError::new_err("vision: every item must be an Observation")
        })?;
        if out.len() == MAX_VISION {
            return Err(value_err(format!(
                "vision: at most {MAX_VISION} measurements per tick"
            )));
        }
        out.push(o.inner);
    }
    Ok(out)
}

impl<const N: usize> ControllerState<N> {
    /// One tick; the output stays in `self.out` (see [`ControllerState::output`]).
    fn step(
        &mut self,
        py: Python<'_>,
        t: f64,
        q: &Bound<'_, PyAny>,
        qd: &Bound<'_, PyAny>,
        vision: Vision,
        joint_stamp: Option<f64>,
    ) -> PyResult<()> {
        // Shapes and dtypes are the caller's contract (ValueError); non-finite joint values are
        // a sensor fault the controller itself handles (SafeStop, counted in the telemetry).
        let q = joint_vector::<N>(q, "q")?;
        let qd = joint_vector::<N>(qd, "qd")?;
        let inp = Input {
            t,
            q,
            qd,
            joint_stamp: joint_stamp.unwrap_or(t),
            vision,
        };
        self.ctl.update(&inp, &mut self.out);
        if let Some(req) = self.ctl.take_plan_request() {
            if let Some(planner) = self.planner.as_mut() {
                match py.detach(|| planner.solve(&req)) {
                    Ok(reply) => {
                        if self.ctl.submit_plan(&reply).is_err() {
                            self.failed_plans += 1;
                        }
                    }
                    Err(_) => self.failed_plans += 1,
                }
            }
        }
        Ok(())
    }

    /// The last tick's output as a dict (references, estimate, telemetry).
    fn output<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let o = &self.out;
        let d = PyDict::new(py);
        d.set_item("tau", vec_out(py, o.tau.as_slice()))?;
        d.set_item("q_d", vec_out(py, o.q_d.as_slice()))?;
        d.set_item("qd_d", vec_out(py, o.qd_d.as_slice()))?;
        d.set_item("qdd_d", vec_out(py, o.qdd_d.as_slice()))?;
        match &o.estimate {
            Some(e) => d.set_item("estimate", estimate_dict(py, e)?)?,
            None => d.set_item("estimate", py.None())?,
        }
        let tel = telemetry_dict(py, &o.telemetry)?;
        tel.set_item("failed_plans", self.failed_plans)?;
        d.set_item("telemetry", tel)?;
        Ok(d)
    }
}

/// A joint vector of exactly `N` entries: shape and dtype checked, values passed as they are.
fn joint_vector<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<SVector<f64, N>> {
    if let Some(v) = crate::arrays::float64_vector::<N>(obj) {
        return Ok(v);
    }
    let a = floats(obj, name)?;
    if a.shape() != [N] {
        return Err(value_err(format!(
            "{name}: expected shape ({N},), got {:?}",
            a.shape()
        )));
    }
    Ok(SVector::from_iterator(a.iter().copied()))
}

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (model, config_json, camera=None, camera_frame=Some("tool".to_owned())))]
    fn new(
        model: &PyModel,
        config_json: &str,
        camera: Option<&Bound<'_, PyAny>>,
        camera_frame: Option<String>,
    ) -> PyResult<Self> {
        let cfg = config::controller(config_json)?;
        let opt_cfg = match cfg.law {
            kvs_core::controller::Law::Optimal { optimal, .. } => Some(optimal),
            _ => None,
        };
        let inner = state_from_model!(AnyController, &model.inner, m => {
            let mount = mount_of(m, camera, camera_frame.as_deref())?;
            let ctl = Controller::new(m, mount, &cfg)
                .map_err(|e| kvs_err(Kind::Controller, e.to_string()))?;
            let planner = match (opt_cfg, kvs_core::optimal::planned_joints(m)) {
                (Some(o), Some(j)) => Some(PlanSolver::new(&o, j).map_err(|e| kvs_err(Kind::Config, e.to_string()))?),
                _ => None,
            };
            ControllerState { ctl, out: Output::default(), planner, failed_plans: 0 }
        });
        Ok(Self {
            inner,
            dof: model.dof(),
        })
    }

    /// Number of joints.
    #[getter]
    fn dof(&self) -> usize {
        self.dof
    }

    /// Current mode: ``idle``, ``approach``, ``track``, ``hold`` or ``safe_stop``.
    #[getter]
    fn mode(&self) -> &'static str {
        with_state!(AnyController, &self.inner, c => c.ctl.mode().name())
    }

    /// One control tick; see ``kvs.Controller.update``.
    #[pyo3(signature = (t, q, qd, vision=None, joint_stamp=None))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        vision: Option<&Bound<'py, PyAny>>,
        joint_stamp: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let v = vision_arg(vision)?;
        with_state!(AnyController, &mut self.inner, c => {
            c.step(py, t, q, qd, v, joint_stamp)?;
            c.output(py)
        })
    }

    /// One control tick returning only the torque (N·m); the rest of the output is
    /// :meth:`output`'s. The per-tick call of a 1 kHz loop; see ``kvs.Controller.tick``.
    #[pyo3(signature = (t, q, qd, vision=None, joint_stamp=None))]
    fn tick<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        vision: Option<&Bound<'py, PyAny>>,
        joint_stamp: Option<f64>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let v = vision_arg(vision)?;
        with_state!(AnyController, &mut self.inner, c => {
            c.step(py, t, q, qd, v, joint_stamp)?;
            Ok(numpy::PyArray1::from_slice(py, c.out.tau.as_slice()).to_dyn().clone())
        })
    }

    /// The last tick's output: the dict ``update`` returns.
    fn output<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        with_state!(AnyController, &self.inner, c => c.output(py))
    }

    /// Engages (or re-engages after a SafeStop) the law.
    fn engage(&mut self) {
        with_state!(AnyController, &mut self.inner, c => c.ctl.engage())
    }

    /// Back to the hold law.
    fn disengage(&mut self) {
        with_state!(AnyController, &mut self.inner, c => c.ctl.disengage())
    }

    /// Forgets all state (estimator, references, mode).
    fn reset(&mut self) {
        with_state!(AnyController, &mut self.inner, c => c.ctl.reset())
    }

    /// Replaces the KVS gains (JSON of ``kvs.KvsGains``-shaped dict); raises ``ConfigError``.
    fn set_gains_json(&mut self, json: &str) -> PyResult<()> {
        let g = config::gains(json)?;
        with_state!(AnyController, &mut self.inner, c => c.ctl.set_gains(g))
            .map_err(|e| kvs_err(Kind::Config, e.to_string()))
    }
}
