//! `kvs.Vsdc`, `kvs.Rdc`, `kvs.JacobianKvs`, `kvs.OptimalKvs`: the cascade's stages on their own.

use kvs_core::dsc::Dsc;
use kvs_core::kinematics::forward_kinematics;
use kvs_core::kvs::{
    jacobian_law, tailored_law, CameraGeometry, JacobianConfig, KvsGains, TailoredConfig,
    TailoredGeometry, TargetMotion,
};
use kvs_core::nalgebra::{SMatrix, SVector, Vector3};
use kvs_core::qp::{QpData, QpPlanner, SoftRow};
use kvs_core::rdc::{Rdc, RdcConfig};
use kvs_core::vsdc::{TargetSample, Vsdc};
use kvs_core::{Data, Model, Transform};
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{items, output, transform, vec3, vec_out, vector};
use crate::config;
use crate::control::{clipping_dict, estimate_dict, mount_of, report_dict, PyObservation};
use crate::errors::{kvs_err, value_err, Kind};
use crate::model::PyModel;

/// The estimator with the model it moves measurements to the base frame with.
struct VsdcState<const N: usize> {
    vsdc: Vsdc<N>,
    model: Model<N>,
    data: Data<N>,
}

state_per_dof!(enum AnyVsdc<VsdcState>);

/// VSDC: the target estimator with the camera's latency compensated; see ``kvs.Vsdc``.
#[pyclass(name = "Vsdc", module = "kvs._kvs")]
pub struct PyVsdc {
    inner: AnyVsdc,
}

#[pymethods]
impl PyVsdc {
    #[new]
    #[pyo3(signature = (model, config_json, camera=None, camera_frame=Some("tool".to_owned())))]
    fn new(
        model: &PyModel,
        config_json: &str,
        camera: Option<&Bound<'_, PyAny>>,
        camera_frame: Option<String>,
    ) -> PyResult<Self> {
        let cfg = config::vsdc(config_json)?;
        let inner = state_from_model!(AnyVsdc, &model.inner, m => {
            let mount = mount_of(m, camera, camera_frame.as_deref())?;
            VsdcState {
                vsdc: Vsdc::new(cfg, mount).map_err(|e| kvs_err(Kind::Estimator, e.to_string()))?,
                model: *m,
                data: Data::new(m),
            }
        });
        Ok(Self { inner })
    }

    /// One tick at time ``t`` (s) with the measured joints ``q`` and, if one arrived, a
    /// :class:`kvs.Observation`. Returns the estimate at ``t`` (a dict). Raises ``ValueError``
    /// for wrong shapes or non-finite ``t``/``q``.
    #[pyo3(signature = (t, q, observation=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        q: &Bound<'py, PyAny>,
        observation: Option<PyRef<'py, PyObservation>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        if !t.is_finite() {
            return Err(value_err("t: not finite"));
        }
        let obs = observation.as_deref().map(|o| o.inner);
        let est = with_state!(AnyVsdc, &mut self.inner, v => {
            let q = vector(q, "q")?;
            v.vsdc.step(&v.model, &mut v.data, t, &q, obs.as_ref())
        });
        estimate_dict(py, &est)
    }

    /// The current estimate (a dict).
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let e = with_state!(AnyVsdc, &self.inner, v => v.vsdc.estimator().estimate());
        estimate_dict(py, &e)
    }

    /// The mean prediction at ``now + i·dt``, ``i = 0..n-1`` (the blind reckoning the optimal
    /// law plans against): a dict of arrays ``t`` (n,), ``position``, ``velocity``,
    /// ``acceleration``, ``angular_velocity`` (n, 3), ``rotation`` (n, 3, 3). Empty before the
    /// first measurement.
    fn predict<'py>(&self, py: Python<'py>, dt: f64, n: usize) -> PyResult<Bound<'py, PyDict>> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(value_err("dt: must be finite and > 0"));
        }
        if n > 100_000 {
            return Err(value_err("n: at most 100000 samples"));
        }
        let mut samples = vec![
            TargetSample {
                t: f64::NAN,
                position: Vector3::zeros(),
                velocity: Vector3::zeros(),
                acceleration: Vector3::zeros(),
                rotation: kvs_core::nalgebra::Matrix3::identity(),
                angular_velocity: Vector3::zeros(),
            };
            n
        ];
        with_state!(AnyVsdc, &self.inner, v => v.vsdc.estimator().predict_trajectory(dt, &mut samples));
        let filled = samples.iter().take_while(|s| s.t.is_finite()).count();
        let s = &samples[..filled];
        let d = PyDict::new(py);
        let flat3 = |f: &dyn Fn(&TargetSample) -> Vector3<f64>| -> Vec<f64> {
            s.iter().flat_map(|x| f(x).as_slice().to_vec()).collect()
        };
        d.set_item(
            "t",
            output(py, None, &[filled], s.iter().map(|x| x.t).collect()),
        )?;
        d.set_item(
            "position",
            output(py, Some(filled), &[3], flat3(&|x| x.position)),
        )?;
        d.set_item(
            "velocity",
            output(py, Some(filled), &[3], flat3(&|x| x.velocity)),
        )?;
        d.set_item(
            "acceleration",
            output(py, Some(filled), &[3], flat3(&|x| x.acceleration)),
        )?;
        d.set_item(
            "angular_velocity",
            output(py, Some(filled), &[3], flat3(&|x| x.angular_velocity)),
        )?;
        let rot: Vec<f64> = s
            .iter()
            .flat_map(|x| {
                let r = x.rotation;
                (0..9).map(move |k| r[(k / 3, k % 3)])
            })
            .collect();
        d.set_item("rotation", output(py, Some(filled), &[3, 3], rot))?;
        Ok(d)
    }

    /// Forgets all measurements.
    fn reset(&mut self) {
        with_state!(AnyVsdc, &mut self.inner, v => v.vsdc.reset())
    }
}

struct RdcState<const N: usize> {
    rdc: Rdc<N>,
    model: Model<N>,
}

state_per_dof!(enum AnyRdc<RdcState>);

/// RDC: computed torque by RNEA plus the robust term or a PID; see ``kvs.Rdc``.
#[pyclass(name = "Rdc", module = "kvs._kvs")]
pub struct PyRdc {
    inner: AnyRdc,
    cfg: RdcConfig,
}

#[pymethods]
impl PyRdc {
    #[new]
    fn new(model: &PyModel, config_json: &str) -> PyResult<Self> {
        let cfg = config::rdc(config_json)?;
        let inner = state_from_model!(AnyRdc, &model.inner, m => RdcState { rdc: Rdc::default(), model: *m });
        Ok(Self { inner, cfg })
    }

    /// Torque for the measured ``q``, ``qd`` and the references ``q_d``, ``qd_d``, ``qdd_d``
    /// (all (N,)), clipped to the link-side limits × ``torque_fraction``. Returns
    /// ``(tau, clipping)``. ``dt`` is the control period (s) for the PID integral.
    #[pyo3(signature = (q, qd, q_d, qd_d, qdd_d, dt=0.001))]
    fn compute<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        q_d: &Bound<'py, PyAny>,
        qd_d: &Bound<'py, PyAny>,
        qdd_d: &Bound<'py, PyAny>,
        dt: f64,
    ) -> PyResult<(Bound<'py, PyArrayDyn<f64>>, Bound<'py, PyDict>)> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(value_err("dt: must be finite and > 0"));
        }
        let cfg = self.cfg;
        with_state!(AnyRdc, &mut self.inner, s => {
            let q = vector(q, "q")?;
            let qd = vector(qd, "qd")?;
            let r = Dsc { q: vector(q_d, "q_d")?, qd: vector(qd_d, "qd_d")?, qdd: vector(qdd_d, "qdd_d")? };
            let mut data = Data::new(&s.model);
            let mut tau = SVector::zeros();
            let limits = s.model.link_torque_limits();
            let c = s.rdc.compute(&s.model, &mut data, &cfg, dt, &q, &qd, &r, &limits, &mut tau);
            Ok((vec_out(py, tau.as_slice()), clipping_dict(py, &c)?))
        })
    }

    /// Clears the PID integral.
    fn reset(&mut self) {
        with_state!(AnyRdc, &mut self.inner, s => s.rdc.reset())
    }
}

#[allow(clippy::large_enum_variant)]
enum KvsLaw {
    Tailored(TailoredGeometry, TailoredConfig),
    Jacobian(JacobianConfig),
    Pose(kvs_core::kvs::PoseConfig),
}

struct KvsState<const N: usize> {
    model: Model<N>,
    camera: CameraGeometry,
    law: KvsLaw,
}

state_per_dof!(enum AnyKvs<KvsState>);

/// The Jacobian-based KVS laws: (9) tailored to a spherical wrist, or the generic (3); see
/// ``kvs.JacobianKvs``.
#[pyclass(name = "JacobianKvs", module = "kvs._kvs")]
pub struct PyJacobianKvs {
    inner: AnyKvs,
    gains: KvsGains,
}

#[pymethods]
impl PyJacobianKvs {
    #[new]
    #[pyo3(signature = (model, law_json, gains_json, camera=None, camera_frame="tool".to_owned()))]
    fn new(
        model: &PyModel,
        law_json: &str,
        gains_json: &str,
        camera: Option<&Bound<'_, PyAny>>,
        camera_frame: String,
    ) -> PyResult<Self> {
        let law: kvs_core::controller::Law = serde_json::from_str(law_json)
            .map_err(|e| kvs_err(Kind::Config, format!("law: {e}")))?;
        let gains = config::gains(gains_json)?;
        let inner = state_from_model!(AnyKvs, &model.inner, m => {
            let mount = match camera {
                Some(c) => transform(c, "camera")?,
                None => Transform::IDENTITY,
            };
            let frame = m.frame_id(&camera_frame).ok_or_else(|| value_err(format!("camera_frame {camera_frame:?} is not a frame of the model")))?;
            let kl = match law {
                kvs_core::controller::Law::Jacobian(j) => KvsLaw::Jacobian(j),
                kvs_core::controller::Law::Pose(p) => KvsLaw::Pose(p),
                kvs_core::controller::Law::Tailored(t) | kvs_core::controller::Law::Optimal { tailored: t, .. } => {
                    let g = TailoredGeometry::new(m).map_err(|e| kvs_err(Kind::Controller, format!("tailored law: {e}")))?;
                    KvsLaw::Tailored(g, t)
                }
                _ => return Err(value_err("law: not a KVS law this stage runs")),
            };
            KvsState { model: *m, camera: CameraGeometry { frame, mount }, law: kl }
        });
        Ok(Self { inner, gains })
    }

    /// Joint velocity command q̇_d for the measured ``q`` and the target ``pose`` (4×4, base
    /// frame) moving at ``velocity`` (m/s) and ``angular_velocity`` (rad/s). Returns
    /// ``(qd_d, report)``; ``report`` holds the regulated errors and the damping.
    #[pyo3(signature = (q, pose, velocity=None, angular_velocity=None))]
    fn velocity<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        pose: &Bound<'py, PyAny>,
        velocity: Option<&Bound<'py, PyAny>>,
        angular_velocity: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyArrayDyn<f64>>, Bound<'py, PyDict>)> {
        let target = TargetMotion {
            pose: transform(pose, "pose")?,
            velocity: velocity
                .map(|v| vec3(v, "velocity"))
                .transpose()?
                .unwrap_or_default(),
            angular_velocity: angular_velocity
                .map(|v| vec3(v, "angular_velocity"))
                .transpose()?
                .unwrap_or_default(),
            acceleration: Vector3::zeros(),
        };
        let gains = self.gains;
        with_state!(AnyKvs, &self.inner, s => {
            let q = vector(q, "q")?;
            let mut data = Data::new(&s.model);
            forward_kinematics(&s.model, &mut data, &q);
            let mut qd = SVector::zeros();
            let rep = match &s.law {
                KvsLaw::Tailored(g, c) => tailored_law(&s.model, &data, g, c, &gains, &target, &q, &mut qd),
                KvsLaw::Jacobian(c) => jacobian_law(&s.model, &data, &s.camera, c, &gains, &target, &mut qd),
                KvsLaw::Pose(c) => kvs_core::kvs::pose_law(&s.model, &data, c, &gains, &target, &q, &mut qd),
            };
            Ok((vec_out(py, qd.as_slice()), report_dict(py, &rep)?))
        })
    }
}

enum AnyPlanner {
    P1(Box<QpPlanner<1>>),
    P2(Box<QpPlanner<2>>),
    P3(Box<QpPlanner<3>>),
}

/// The constrained-optimal KVS planner (10)–(12) with Clarabel; see ``kvs.OptimalKvs``.
#[pyclass(name = "OptimalKvs", module = "kvs._kvs")]
pub struct PyOptimalKvs {
    inner: AnyPlanner,
    joints: usize,
}

#[pymethods]
impl PyOptimalKvs {
    #[new]
    fn new(joints: usize, qp_json: &str) -> PyResult<Self> {
        let cfg = config::qp(qp_json)?;
        let e = |e: kvs_core::qp::QpError| kvs_err(Kind::Config, e.to_string());
        let inner = match joints {
            1 => AnyPlanner::P1(Box::new(QpPlanner::new(cfg).map_err(e)?)),
            2 => AnyPlanner::P2(Box::new(QpPlanner::new(cfg).map_err(e)?)),
            3 => AnyPlanner::P3(Box::new(QpPlanner::new(cfg).map_err(e)?)),
            _ => return Err(value_err("joints: the planner handles 1 to 3 joints")),
        };
        Ok(Self { inner, joints })
    }

    /// Solves one period's QP; see ``kvs.OptimalKvs.solve``.
    #[pyo3(signature = (dt, q0, qd0, q_tgt, qd_tgt, mass, coriolis, gravity, v_max, tau_max, q_lower=None, q_upper=None, soft=None))]
    #[allow(clippy::too_many_arguments)]
    fn solve<'py>(
        &mut self,
        py: Python<'py>,
        dt: f64,
        q0: &Bound<'py, PyAny>,
        qd0: &Bound<'py, PyAny>,
        q_tgt: &Bound<'py, PyAny>,
        qd_tgt: &Bound<'py, PyAny>,
        mass: &Bound<'py, PyAny>,
        coriolis: &Bound<'py, PyAny>,
        gravity: &Bound<'py, PyAny>,
        v_max: &Bound<'py, PyAny>,
        tau_max: &Bound<'py, PyAny>,
        q_lower: Option<&Bound<'py, PyAny>>,
        q_upper: Option<&Bound<'py, PyAny>>,
        soft: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let a = [
            q0, qd0, q_tgt, qd_tgt, mass, coriolis, gravity, v_max, tau_max,
        ];
        let a = (a, [q_lower, q_upper, soft]);
        match &mut self.inner {
            AnyPlanner::P1(p) => solve_m::<1>(py, p, dt, a),
            AnyPlanner::P2(p) => solve_m::<2>(py, p, dt, a),
            AnyPlanner::P3(p) => solve_m::<3>(py, p, dt, a),
        }
    }

    /// The period's problem in dense condensed form; see ``kvs.OptimalKvs.problem``.
    #[pyo3(signature = (dt, q0, qd0, q_tgt, qd_tgt, mass, coriolis, gravity, v_max, tau_max, q_lower=None, q_upper=None, soft=None))]
    #[allow(clippy::too_many_arguments)]
    fn problem<'py>(
        &mut self,
        py: Python<'py>,
        dt: f64,
        q0: &Bound<'py, PyAny>,
        qd0: &Bound<'py, PyAny>,
        q_tgt: &Bound<'py, PyAny>,
        qd_tgt: &Bound<'py, PyAny>,
        mass: &Bound<'py, PyAny>,
        coriolis: &Bound<'py, PyAny>,
        gravity: &Bound<'py, PyAny>,
        v_max: &Bound<'py, PyAny>,
        tau_max: &Bound<'py, PyAny>,
        q_lower: Option<&Bound<'py, PyAny>>,
        q_upper: Option<&Bound<'py, PyAny>>,
        soft: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let a = [
            q0, qd0, q_tgt, qd_tgt, mass, coriolis, gravity, v_max, tau_max,
        ];
        let a = (a, [q_lower, q_upper, soft]);
        match &mut self.inner {
            AnyPlanner::P1(p) => problem_m::<1>(py, p, dt, a),
            AnyPlanner::P2(p) => problem_m::<2>(py, p, dt, a),
            AnyPlanner::P3(p) => problem_m::<3>(py, p, dt, a),
        }
    }

    /// Joints the planner was built for.
    #[getter]
    fn joints(&self) -> usize {
        self.joints
    }
}

/// One period's data from Python, owned (a [`QpData`] borrows it).
struct Period<const M: usize> {
    dt: f64,
    q0: SVector<f64, M>,
    qd0: SVector<f64, M>,
    q_tgt: Vec<SVector<f64, M>>,
    qd_tgt: Vec<SVector<f64, M>>,
    mass: SMatrix<f64, M, M>,
    coriolis: SMatrix<f64, M, M>,
    gravity: SVector<f64, M>,
    v_max: [f64; M],
    tau_max: [f64; M],
    q_lower: [f64; M],
    q_upper: [f64; M],
    soft: Vec<SoftRow<M>>,
}

/// The period's arguments from Python: the nine arrays of (12), the optional terminal
/// position bounds and the optional soft rows.
type PeriodArgs<'a, 'py> = (
    [&'a Bound<'py, PyAny>; 9],
    [Option<&'a Bound<'py, PyAny>>; 3],
);

impl<const M: usize> Period<M> {
    fn data(&self) -> QpData<'_, M> {
        QpData {
            dt: self.dt,
            q0: self.q0,
            qd0: self.qd0,
            q_tgt: &self.q_tgt,
            qd_tgt: &self.qd_tgt,
            qdd_tgt: None,
            qdd_prev: None,
            per_step: None,
            mass: self.mass,
            coriolis: self.coriolis,
            gravity: self.gravity,
            v_max: self.v_max,
            tau_max: self.tau_max,
            q_lower: self.q_lower,
            q_upper: self.q_upper,
            soft: &self.soft,
        }
    }
}

fn period<'py, const M: usize>(
    n: usize,
    blocks: usize,
    dt: f64,
    (a, bounds): PeriodArgs<'_, 'py>,
) -> PyResult<Period<M>> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(value_err("dt: must be finite and > 0"));
    }
    let q0 = vector::<M>(a[0], "q0")?;
    let qd0 = vector::<M>(a[1], "qd0")?;
    let steps = |obj: &Bound<'py, PyAny>, name: &str| -> PyResult<Vec<SVector<f64, M>>> {
        let (b, d) = items(obj, name, &[M])?;
        if b != Some(n) {
            return Err(value_err(format!(
                "{name}: expected shape ({n}, {M}) (the horizon), got {}",
                match b {
                    Some(k) => format!("({k}, {M})"),
                    None => format!("({M},)"),
                }
            )));
        }
        Ok(d.chunks_exact(M).map(SVector::from_column_slice).collect())
    };
    let q_tgt = steps(a[2], "q_tgt")?;
    let qd_tgt = steps(a[3], "qd_tgt")?;
    let mat = |obj: &Bound<'py, PyAny>, name: &str| -> PyResult<SMatrix<f64, M, M>> {
        let (b, d) = items(obj, name, &[M, M])?;
        if b.is_some() {
            return Err(value_err(format!("{name}: expected shape ({M}, {M})")));
        }
        Ok(SMatrix::from_row_slice(&d))
    };
    let mass = mat(a[4], "mass")?;
    let coriolis = mat(a[5], "coriolis")?;
    let gravity = vector::<M>(a[6], "gravity")?;
    let lim = |obj: &Bound<'py, PyAny>, name: &str| -> PyResult<[f64; M]> {
        let v = vector::<M>(obj, name)?;
        if v.iter().any(|x| *x <= 0.0) {
            return Err(value_err(format!("{name}: limits must be > 0")));
        }
        Ok(core::array::from_fn(|i| v[i]))
    };
    let v_max = lim(a[7], "v_max")?;
    let tau_max = lim(a[8], "tau_max")?;
    // The terminal position bounds: finite, or None for none.
    let bound = |obj: Option<&Bound<'py, PyAny>>, name: &str, none: f64| -> PyResult<[f64; M]> {
        match obj.filter(|o| !o.is_none()) {
            Some(o) => Ok(vector::<M>(o, name)?.into()),
            None => Ok([none; M]),
        }
    };
    let q_lower = bound(bounds[0], "q_lower", f64::NEG_INFINITY)?;
    let q_upper = bound(bounds[1], "q_upper", f64::INFINITY)?;
    if let Some(j) = (0..M).find(|&j| q_lower[j] > q_upper[j]) {
        return Err(value_err(format!(
            "q_lower: element {j} ({}) is above q_upper's ({})",
            q_lower[j], q_upper[j]
        )));
    }
    let soft = match bounds[2].filter(|o| !o.is_none()) {
        Some(o) => soft_rows::<M>(o, blocks)?,
        None => Vec::new(),
    };
    Ok(Period {
        dt,
        q0,
        qd0,
        q_tgt,
        qd_tgt,
        mass,
        coriolis,
        gravity,
        v_max,
        tau_max,
        q_lower,
        q_upper,
        soft,
    })
}

/// The soft rows from Python: shape `(k, M + 3)`, each row `[end, g_1..g_M, h, penalty]`
/// (`kvs.OptimalKvs.solve`); the planner checks `g`, `h` and the penalty, this the end.
fn soft_rows<const M: usize>(obj: &Bound<'_, PyAny>, blocks: usize) -> PyResult<Vec<SoftRow<M>>> {
    let (k, d) = items(obj, "soft", &[M + 3])?;
    let rows: Vec<&[f64]> = match k {
        Some(_) => d.chunks_exact(M + 3).collect(),
        None => vec![&d[..]],
    };
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            let end = r[0];
            if end.fract() != 0.0 || !(1.0..=blocks as f64).contains(&end) {
                return Err(value_err(format!(
                    "soft: row {i}'s end ({end}) must be a whole block end in 1..={blocks}"
                )));
            }
            let (g, h, penalty) = (&r[1..=M], r[1 + M], r[2 + M]);
            if g.iter().all(|x| *x == 0.0) || penalty <= 0.0 {
                return Err(value_err(format!(
                    "soft: row {i} needs a nonzero g and a penalty > 0 (got {penalty})"
                )));
            }
            Ok(SoftRow {
                end: end as usize,
                g: core::array::from_fn(|j| g[j]),
                h,
                penalty,
            })
        })
        .collect()
}

fn solve_m<'py, const M: usize>(
    py: Python<'py>,
    p: &mut QpPlanner<M>,
    dt: f64,
    a: PeriodArgs<'_, 'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let blocks = p.config().horizon / p.config().block;
    let period = period::<M>(p.config().horizon, blocks, dt, a)?;
    let data = period.data();
    let plan = py
        .detach(|| p.solve(&data).cloned())
        .map_err(|e| kvs_err(Kind::Controller, format!("QP: {e}")))?;
    let d = PyDict::new(py);
    d.set_item("status", format!("{:?}", plan.status))?;
    d.set_item("solved", plan.is_solved())?;
    d.set_item("path", format!("{:?}", plan.path).to_lowercase())?;
    d.set_item("iterations", plan.iterations)?;
    d.set_item("solve_time", plan.solve_time)?;
    d.set_item("soft_excess", plan.soft_excess)?;
    let flat = |v: &[SVector<f64, M>]| -> Vec<f64> {
        v.iter().flat_map(|x| x.as_slice().to_vec()).collect()
    };
    d.set_item(
        "acc",
        output(py, Some(plan.acc.len()), &[M], flat(&plan.acc)),
    )?;
    d.set_item("q", output(py, Some(plan.q.len()), &[M], flat(&plan.q)))?;
    d.set_item("qd", output(py, Some(plan.qd.len()), &[M], flat(&plan.qd)))?;
    d.set_item(
        "torque",
        output(py, Some(plan.torque.len()), &[M], flat(&plan.torque)),
    )?;
    Ok(d)
}

fn problem_m<'py, const M: usize>(
    py: Python<'py>,
    p: &mut QpPlanner<M>,
    dt: f64,
    a: PeriodArgs<'_, 'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let blocks = p.config().horizon / p.config().block;
    let period = period::<M>(p.config().horizon, blocks, dt, a)?;
    let qp = p
        .dense_problem(&period.data())
        .map_err(|e| kvs_err(Kind::Controller, format!("QP: {e}")))?;
    let (n, rows) = (qp.vars, qp.lower.len());
    let d = PyDict::new(py);
    d.set_item("H", output(py, Some(n), &[n], qp.h))?;
    d.set_item("f", output(py, None, &[n], qp.f))?;
    d.set_item("A", output(py, Some(rows), &[n], qp.a))?;
    d.set_item("lower", output(py, None, &[rows], qp.lower))?;
    d.set_item("upper", output(py, None, &[rows], qp.upper))?;
    let k = qp.soft_upper.len();
    d.set_item("soft_A", output(py, Some(k), &[n], qp.soft_a))?;
    d.set_item("soft_upper", output(py, None, &[k], qp.soft_upper))?;
    d.set_item("soft_weight", output(py, None, &[k], qp.soft_weight))?;
    d.set_item("block", p.config().block)?;
    Ok(d)
}
