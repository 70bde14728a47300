//! `kvs.Model`: kinematics, dynamics and the spherical-wrist solution on numpy arrays.

use std::any::Any;
use std::cell::RefCell;

use kvs_core::dynamics;
use kvs_core::kinematics;
use kvs_core::nalgebra::{Matrix3, SVector};
use kvs_core::urdf::{self, UrdfError, UrdfOptions};
use kvs_core::wrist::ArmWrist;
use kvs_core::{presets, Data, FrameId, Model, ModelError};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{
    items, mat3_out, output, same_batch, transform, transform_rows, vec3, vec_out, vector, vectors,
    DETACH_BATCH,
};
use crate::errors::{kvs_err, value_err, Kind};

pub(crate) use kvs_core::dof::AnyModel;

pub(crate) fn model_err(e: ModelError) -> PyErr {
    kvs_err(Kind::Model, e.to_string())
}

fn urdf_err(e: UrdfError) -> PyErr {
    kvs_err(Kind::Urdf, e.to_string())
}

fn load_any(xml: &str, opts: &UrdfOptions<'_>) -> PyResult<(AnyModel, urdf::UrdfReport)> {
    AnyModel::from_urdf_str_with_report(xml, opts).map_err(urdf_err)
}

fn frame_of<const N: usize>(m: &Model<N>, frame: &str) -> PyResult<FrameId> {
    m.frame_id(frame).ok_or_else(|| {
        let links: Vec<&str> = m.links().iter().map(|l| l.name.as_str()).collect();
        let extra: Vec<&str> = m.frames().iter().map(|f| f.name.as_str()).collect();
        value_err(format!(
            "frame {frame:?} not found: use \"tool\", a link name {links:?} or an extra frame {extra:?}"
        ))
    })
}

/// Maps every joint state of a batch through `f`, writing `k` numbers per state; releases the
/// GIL for long batches.
fn map_states<const N: usize, const A: usize>(
    py: Python<'_>,
    m: &Model<N>,
    args: [Vec<SVector<f64, N>>; A],
    k: usize,
    f: impl Fn(&Model<N>, &mut Data<N>, [&SVector<f64, N>; A], &mut [f64]) + Send + Sync,
) -> Vec<f64> {
    let n = args[0].len();
    let run = || {
        let mut data = Data::new(m);
        let mut out = vec![0.0; n * k];
        for (i, o) in out.chunks_exact_mut(k.max(1)).enumerate() {
            let a: [&SVector<f64, N>; A] = core::array::from_fn(|j| &args[j][i]);
            f(m, &mut data, a, o);
        }
        out
    };
    if n >= DETACH_BATCH {
        py.detach(run)
    } else {
        run()
    }
}

/// The single-state fast path: `A` arguments that are each a contiguous float64 array of shape
/// `(N,)` with finite values, copied straight out (no borrow bookkeeping, no conversion, no
/// batch). Anything else returns `None` and takes the general path ([`collect`]), which also
/// gives the errors. Single calls are where the binding's overhead shows (a 6-DOF RNEA is
/// ~0.5 µs of work); this path keeps them below Pinocchio's own Python calls
/// (`benches/python/overhead.py`).
fn single_states<const N: usize, const A: usize>(
    objs: [&Bound<'_, PyAny>; A],
) -> Option<[SVector<f64, N>; A]> {
    let mut out = [SVector::<f64, N>::zeros(); A];
    for (o, obj) in out.iter_mut().zip(objs) {
        *o = crate::arrays::float64_vector::<N>(obj).filter(|v| v.iter().all(|x| x.is_finite()))?;
    }
    Some(out)
}

thread_local! {
    /// One workspace per joint count for this thread's single-state calls: zeroing a fresh
    /// `Data` costs about as much as the rest of the binding's call overhead.
    static SCRATCH: RefCell<Vec<Box<dyn Any>>> = const { RefCell::new(Vec::new()) };
}

/// Runs `f` with this thread's `Data<N>` (a fresh one if it is in use).
fn with_scratch<const N: usize, R>(f: impl FnOnce(&mut Data<N>) -> R) -> R {
    SCRATCH.with(|s| match s.try_borrow_mut() {
        Ok(mut all) => {
            let i = match all.iter().position(|b| b.is::<Data<N>>()) {
                Some(i) => i,
                None => {
                    all.push(Box::new(Data::<N>::new_empty()));
                    all.len() - 1
                }
            };
            match all[i].downcast_mut::<Data<N>>() {
                Some(d) => f(d),
                None => f(&mut Data::new_empty()),
            }
        }
        Err(_) => f(&mut Data::new_empty()),
    })
}

/// A joint vector out as a new 1-D numpy array (numpy owns the memory: no base object).
fn vector_out<'py, const N: usize>(
    py: Python<'py>,
    v: &SVector<f64, N>,
) -> Bound<'py, PyArrayDyn<f64>> {
    PyArray1::from_slice(py, v.as_slice()).to_dyn().clone()
}

/// `A` joint-vector arguments sharing one batch length.
type Args<const N: usize, const A: usize> = (Option<usize>, [Vec<SVector<f64, N>>; A]);

fn collect<const N: usize, const A: usize>(
    parts: [(&Bound<'_, PyAny>, &str); A],
) -> PyResult<Args<N, A>> {
    let mut batches = Vec::with_capacity(A);
    let mut vals: Vec<Vec<SVector<f64, N>>> = Vec::with_capacity(A);
    for (obj, name) in parts {
        let (b, v) = vectors::<N>(obj, name)?;
        batches.push((name, b));
        vals.push(v);
    }
    let b = same_batch(&batches)?;
    let arr: [Vec<SVector<f64, N>>; A] = vals
        .try_into()
        .map_err(|_| value_err("internal: argument count"))?;
    Ok((b, arr))
}

fn write_vec<const N: usize>(v: &SVector<f64, N>, out: &mut [f64]) {
    out.copy_from_slice(v.as_slice());
}

fn write_mat_rows<const R: usize, const C: usize>(
    m: &kvs_core::nalgebra::SMatrix<f64, R, C>,
    out: &mut [f64],
) {
    for r in 0..R {
        for c in 0..C {
            out[r * C + c] = m[(r, c)];
        }
    }
}

/// A robot model: a serial chain of revolute/prismatic joints with inertias, limits, drives
/// (gear ratio, motor torque limit, friction) and a tool frame.
///
/// Arrays: a joint vector is shape ``(N,)``; every function also takes a batch of shape
/// ``(n, N)`` and returns the results stacked along the first axis. Units: SI (m, rad, s, kg,
/// N·m); torques are link side.
#[pyclass(name = "Model", module = "kvs._kvs", frozen)]
#[derive(Clone)]
pub struct PyModel {
    pub(crate) inner: AnyModel,
    /// What the URDF loader did (`None` for a preset).
    report: Option<urdf::UrdfReport>,
}

impl PyModel {
    pub(crate) fn dof(&self) -> usize {
        kvs_core::with_dof!(&self.inner, m => m.links().len())
    }
}

#[pymethods]
impl PyModel {
    /// The FANUC M-16iB-like 6-DOF arm of the paper (spherical wrist, indirect drives).
    #[staticmethod]
    fn m16ib() -> Self {
        Self {
            inner: AnyModel::D6(presets::m16ib()),
            report: None,
        }
    }

    /// The 2-DOF planar arm of the paper's Fig. 10 (vertical plane).
    #[staticmethod]
    fn planar2() -> Self {
        Self {
            inner: AnyModel::D2(presets::planar2()),
            report: None,
        }
    }

    /// Loads a URDF file. ``tool`` names the link to use as the tool frame: the controlled
    /// chain is the path to it, every other moving joint locked (see ``urdf_report``);
    /// ``locked`` maps joint names to positions at which they are treated as fixed (e.g.
    /// gripper fingers); ``transmissions`` is ``"strict"`` (read and checked) or ``"ignore"``;
    /// ``base`` names the link the chain starts at (default the URDF's root; the joints above
    /// it held at their ``locked`` values or 0, which places gravity in its frame).
    /// 1 to 12 moving joints (an arm on a torso loads whole). Raises ``kvs.UrdfError``.
    #[staticmethod]
    #[pyo3(signature = (path, tool=None, locked=None, transmissions="strict", base=None))]
    fn from_urdf(
        py: Python<'_>,
        path: std::path::PathBuf,
        tool: Option<String>,
        locked: Option<Bound<'_, PyDict>>,
        transmissions: &str,
        base: Option<String>,
    ) -> PyResult<Self> {
        let xml = std::fs::read_to_string(&path).map_err(|e| {
            urdf_err(UrdfError::Io {
                path: path.display().to_string(),
                message: e.to_string(),
            })
        })?;
        Self::from_urdf_string(py, &xml, tool, locked, transmissions, base)
    }

    /// Loads a model from URDF text; see :meth:`from_urdf`.
    #[staticmethod]
    #[pyo3(signature = (xml, tool=None, locked=None, transmissions="strict", base=None))]
    fn from_urdf_string(
        py: Python<'_>,
        xml: &str,
        tool: Option<String>,
        locked: Option<Bound<'_, PyDict>>,
        transmissions: &str,
        base: Option<String>,
    ) -> PyResult<Self> {
        let transmissions = match transmissions {
            "strict" => urdf::Transmissions::Strict,
            "ignore" => urdf::Transmissions::Ignore,
            other => {
                return Err(value_err(format!(
                    "transmissions: {other:?} is not \"strict\" or \"ignore\""
                )))
            }
        };
        let mut lock: Vec<(String, f64)> = Vec::new();
        if let Some(d) = locked {
            for (k, v) in d.iter() {
                let name: String = k
                    .extract()
                    .map_err(|_| value_err("locked: keys must be joint names (str)"))?;
                let val: f64 = v
                    .extract()
                    .map_err(|_| value_err(format!("locked[{name:?}]: must be a number")))?;
                if !val.is_finite() {
                    return Err(value_err(format!("locked[{name:?}]: not finite")));
                }
                lock.push((name, val));
            }
        }
        let lock_refs: Vec<(&str, f64)> = lock.iter().map(|(n, v)| (n.as_str(), *v)).collect();
        let opts = UrdfOptions {
            tool_frame: tool.as_deref(),
            locked_joints: &lock_refs,
            transmissions,
            base: base.as_deref(),
        };
        let (inner, report) = py.detach(|| load_any(xml, &opts))?;
        Ok(Self {
            inner,
            report: Some(report),
        })
    }

    /// The model as URDF text (the tool frame becomes a fixed link named ``tool_name``).
    #[pyo3(signature = (tool_name="tool"))]
    fn to_urdf(&self, tool_name: &str) -> String {
        kvs_core::with_dof!(&self.inner, m => urdf::to_urdf_string(m, tool_name, "written by kvs"))
    }

    /// A copy with the tool frame at ``placement`` (4×4, in the last link's frame).
    fn with_tool(&self, placement: &Bound<'_, PyAny>) -> PyResult<Self> {
        let x = transform(placement, "placement")?;
        let inner = match &self.inner {
            AnyModel::D1(m) => AnyModel::D1((*m).with_tool(x).map_err(model_err)?),
            AnyModel::D2(m) => AnyModel::D2((*m).with_tool(x).map_err(model_err)?),
            AnyModel::D3(m) => AnyModel::D3((*m).with_tool(x).map_err(model_err)?),
            AnyModel::D4(m) => AnyModel::D4((*m).with_tool(x).map_err(model_err)?),
            AnyModel::D5(m) => AnyModel::D5((*m).with_tool(x).map_err(model_err)?),
            AnyModel::D6(m) => AnyModel::D6((*m).with_tool(x).map_err(model_err)?),
            AnyModel::D7(m) => AnyModel::D7((*m).with_tool(x).map_err(model_err)?),
            AnyModel::D8(m) => AnyModel::D8((*m).with_tool(x).map_err(model_err)?),
            AnyModel::D9(m) => AnyModel::D9((*m).with_tool(x).map_err(model_err)?),
            AnyModel::D10(m) => AnyModel::D10((*m).with_tool(x).map_err(model_err)?),
            AnyModel::D11(m) => AnyModel::D11((*m).with_tool(x).map_err(model_err)?),
            AnyModel::D12(m) => AnyModel::D12((*m).with_tool(x).map_err(model_err)?),
        };
        Ok(Self {
            inner,
            report: self.report.clone(),
        })
    }

    /// What the URDF loader did: ``locked`` (``(joint, value)`` of the moving joints off the
    /// chain to ``tool``, locked automatically), ``merged_links`` (merged through fixed or
    /// locked joints),
    /// ``dropped_frames``, ``warnings``, ``reversed_motors`` (negative ``mechanicalReduction``);
    /// ``None`` for a preset model.
    #[getter]
    fn urdf_report<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(r) = &self.report else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("merged_links", r.merged_links.clone())?;
        d.set_item("dropped_frames", r.dropped_frames.clone())?;
        d.set_item("warnings", r.warnings.clone())?;
        d.set_item("reversed_motors", r.reversed_motors.clone())?;
        d.set_item("locked", r.locked.clone())?;
        Ok(Some(d))
    }

    /// Number of joints N.
    #[getter(dof)]
    fn get_dof(&self) -> usize {
        self.dof()
    }

    /// Model name.
    #[getter]
    fn name(&self) -> String {
        kvs_core::with_dof!(&self.inner, m => m.name().to_owned())
    }

    /// Joint names, base to tip.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        kvs_core::with_dof!(&self.inner, m => m.links().iter().map(|l| l.joint.name.as_str().to_owned()).collect())
    }

    /// Link names, base to tip (usable as ``frame`` arguments).
    #[getter]
    fn link_names(&self) -> Vec<String> {
        kvs_core::with_dof!(&self.inner, m => m.links().iter().map(|l| l.name.as_str().to_owned()).collect())
    }

    /// Names of the extra frames (usable as ``frame`` arguments, besides ``"tool"``).
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        kvs_core::with_dof!(&self.inner, m => m.frames().iter().map(|f| f.name.as_str().to_owned()).collect())
    }

    /// Lower position limits (rad or m), shape (N,); ``-inf`` for continuous joints.
    #[getter]
    fn lower_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let v: Vec<f64> = kvs_core::with_dof!(&self.inner, m => m.links().iter().map(|l| l.joint.limits.lower).collect());
        vec_out(py, &v)
    }

    /// Upper position limits (rad or m), shape (N,).
    #[getter]
    fn upper_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let v: Vec<f64> = kvs_core::with_dof!(&self.inner, m => m.links().iter().map(|l| l.joint.limits.upper).collect());
        vec_out(py, &v)
    }

    /// Velocity limits (rad/s or m/s, link side), shape (N,).
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let v: Vec<f64> = kvs_core::with_dof!(&self.inner, m => m.velocity_limits().to_vec());
        vec_out(py, &v)
    }

    /// Link-side torque limits r·τ_max,motor (N·m), shape (N,).
    #[getter]
    fn torque_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let v: Vec<f64> = kvs_core::with_dof!(&self.inner, m => m.link_torque_limits().to_vec());
        vec_out(py, &v)
    }

    /// Motor-side torque limits (N·m), shape (N,).
    #[getter]
    fn motor_torque_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let v: Vec<f64> = kvs_core::with_dof!(&self.inner, m => m.motor_torque_limits().to_vec());
        vec_out(py, &v)
    }

    /// Rotor inertia reflected to the link side (kg·m²), shape (N,): the diagonal the mass
    /// matrix adds to the rigid-body one.
    #[getter]
    fn armature<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let v: Vec<f64> = kvs_core::with_dof!(&self.inner, m => m.armature().to_vec());
        vec_out(py, &v)
    }

    /// Gear ratios (motor turns per joint turn), shape (N,).
    #[getter]
    fn gear_ratios<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let v: Vec<f64> = kvs_core::with_dof!(&self.inner, m => m.links().iter().map(|l| l.joint.drive.gear_ratio).collect());
        vec_out(py, &v)
    }

    /// Gravity acceleration in the base frame (m/s²), shape (3,).
    #[getter]
    fn gravity_vector<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let g = kvs_core::with_dof!(&self.inner, m => *m.gravity());
        vec_out(py, g.as_slice())
    }

    /// Total link mass (kg).
    #[getter]
    fn total_mass(&self) -> f64 {
        kvs_core::with_dof!(&self.inner, m => m.total_mass())
    }

    /// Tool frame placement in the last link's frame, 4×4.
    #[getter]
    fn tool<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let x = kvs_core::with_dof!(&self.inner, m => *m.tool());
        crate::arrays::transform_out(py, &x)
    }

    /// Pose of ``frame`` in the base frame at ``q``: 4×4, or (n, 4, 4) for a batch.
    #[pyo3(signature = (q, frame="tool"))]
    fn fk<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        frame: &str,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        kvs_core::with_dof!(&self.inner, m => {
            let f = frame_of(m, frame)?;
            let (b, [qs]) = collect([(q, "q")])?;
            let out = map_states(py, m, [qs], 16, |m, d, [q], o| {
                kinematics::forward_kinematics(m, d, q);
                transform_rows(&kinematics::frame_pose(m, d, f), o);
            });
            Ok(output(py, b, &[4, 4], out))
        })
    }

    /// Geometric Jacobian of ``frame`` at ``q``, base-frame components, rows (v, ω): shape
    /// (6, N), or (n, 6, N).
    #[pyo3(signature = (q, frame="tool"))]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        frame: &str,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        kvs_core::with_dof!(&self.inner, m => {
            let n = m.links().len();
            let f = frame_of(m, frame)?;
            let (b, [qs]) = collect([(q, "q")])?;
            let out = map_states(py, m, [qs], 6 * n, |m, d, [q], o| {
                kinematics::forward_kinematics(m, d, q);
                write_mat_rows(&kinematics::jacobian(m, d, f), o);
            });
            Ok(output(py, b, &[6, n], out))
        })
    }

    /// Inverse dynamics τ = M q̈ + C q̇ + F(q̇) + G (recursive Newton–Euler, with the model's
    /// friction unless ``friction=False``): shape (N,) or (n, N).
    #[pyo3(signature = (q, qd, qdd, friction=true))]
    fn rnea<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
        friction: bool,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        kvs_core::with_dof!(&self.inner, m => {
            if let Some([q, qd, qdd]) = single_states([q, qd, qdd]) {
                let tau = with_scratch(|d| {
                    if friction {
                        *dynamics::rnea(m, d, &q, &qd, &qdd)
                    } else {
                        *dynamics::rnea_rigid(m, d, &q, &qd, &qdd)
                    }
                });
                return Ok(vector_out(py, &tau));
            }
            let n = m.links().len();
            let (b, args) = collect([(q, "q"), (qd, "qd"), (qdd, "qdd")])?;
            let out = map_states(py, m, args, n, |m, d, [q, qd, qdd], o| {
                if friction {
                    write_vec(dynamics::rnea(m, d, q, qd, qdd), o)
                } else {
                    write_vec(dynamics::rnea_rigid(m, d, q, qd, qdd), o)
                }
            });
            Ok(output(py, b, &[n], out))
        })
    }

    /// Joint-space mass matrix M(q) including rotor inertia (composite rigid body): (N, N) or
    /// (n, N, N).
    fn mass_matrix<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        kvs_core::with_dof!(&self.inner, m => {
            let n = m.links().len();
            if let Some([q]) = single_states::<_, 1>([q]) {
                let mass = with_scratch(|d| *dynamics::crba(m, d, &q));
                return Ok(crate::arrays::matrix_out(py, n, n, |o| write_mat_rows(&mass, o)));
            }
            let (b, [qs]) = collect([(q, "q")])?;
            let out = map_states(py, m, [qs], n * n, |m, d, [q], o| {
                write_mat_rows(dynamics::crba(m, d, q), o)
            });
            Ok(output(py, b, &[n, n], out))
        })
    }

    /// Gravity torque G(q): (N,) or (n, N).
    fn gravity<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        kvs_core::with_dof!(&self.inner, m => {
            if let Some([q]) = single_states([q]) {
                let g = with_scratch(|d| *dynamics::gravity(m, d, &q));
                return Ok(vector_out(py, &g));
            }
            let n = m.links().len();
            let (b, [qs]) = collect([(q, "q")])?;
            let out = map_states(py, m, [qs], n, |m, d, [q], o| {
                write_vec(dynamics::gravity(m, d, q), o)
            });
            Ok(output(py, b, &[n], out))
        })
    }

    /// Coriolis/centrifugal matrix C(q, q̇) with Ṁ − 2C skew-symmetric: (N, N) or (n, N, N).
    fn coriolis<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        kvs_core::with_dof!(&self.inner, m => {
            let n = m.links().len();
            let (b, args) = collect([(q, "q"), (qd, "qd")])?;
            let out = map_states(py, m, args, n * n, |m, d, [q, qd], o| {
                write_mat_rows(dynamics::coriolis_matrix(m, d, q, qd), o)
            });
            Ok(output(py, b, &[n, n], out))
        })
    }

    /// Nonlinear effects C(q, q̇) q̇ + G(q) (no friction): (N,) or (n, N).
    fn nonlinear_effects<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        kvs_core::with_dof!(&self.inner, m => {
            let n = m.links().len();
            let (b, args) = collect([(q, "q"), (qd, "qd")])?;
            let out = map_states(py, m, args, n, |m, d, [q, qd], o| {
                write_vec(dynamics::nonlinear_effects(m, d, q, qd), o)
            });
            Ok(output(py, b, &[n], out))
        })
    }

    /// Forward dynamics q̈ = M⁻¹ (τ − C q̇ − F(q̇) − G) by the articulated-body algorithm:
    /// (N,) or (n, N).
    fn forward_dynamics<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        kvs_core::with_dof!(&self.inner, m => {
            if let Some([q, qd, tau]) = single_states([q, qd, tau]) {
                let a = with_scratch(|d| *dynamics::aba(m, d, &q, &qd, &tau));
                return Ok(vector_out(py, &a));
            }
            let n = m.links().len();
            let (b, args) = collect([(q, "q"), (qd, "qd"), (tau, "tau")])?;
            let out = map_states(py, m, args, n, |m, d, [q, qd, tau], o| {
                write_vec(dynamics::aba(m, d, q, qd, tau), o)
            });
            Ok(output(py, b, &[n], out))
        })
    }

    /// Wrist point (intersection of the J4..J6 axes) in the base frame for arm joints
    /// ``q_arm`` = J1..J3: shape (3,) or (n, 3). 6-DOF spherical-wrist arms only.
    fn wrist_point<'py>(
        &self,
        py: Python<'py>,
        q_arm: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (aw, m) = self.wrist()?;
        let (b, d) = items(q_arm, "q_arm", &[3])?;
        let mut out = Vec::with_capacity(d.len());
        for q in d.chunks_exact(3) {
            out.extend_from_slice(aw.wrist_point(m, &[q[0], q[1], q[2]]).as_slice());
        }
        Ok(output(py, b, &[3], out))
    }

    /// Jacobian of the wrist point with respect to J1..J3 (3×3, base frame).
    fn wrist_jacobian<'py>(
        &self,
        py: Python<'py>,
        q_arm: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (aw, m) = self.wrist()?;
        let q = vector::<3>(q_arm, "q_arm")?;
        Ok(mat3_out(py, &aw.wrist_jacobian(m, &[q[0], q[1], q[2]])))
    }

    /// Closed-form J1..J3 placing the wrist point at ``p`` (base frame, m): of the four
    /// shoulder/elbow branches, the solution nearest ``current`` (J1..J3, default zeros).
    /// Raises ``kvs.KinematicsError`` if ``p`` is out of reach.
    #[pyo3(signature = (p, current=None))]
    fn inverse_position<'py>(
        &self,
        py: Python<'py>,
        p: &Bound<'py, PyAny>,
        current: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (aw, m) = self.wrist()?;
        let p = vec3(p, "p")?;
        let cur = match current {
            Some(c) => vector::<3>(c, "current")?,
            None => SVector::zeros(),
        };
        let q = aw
            .inverse_position_nearest(m, &p, &[cur[0], cur[1], cur[2]])
            .map_err(|e| kvs_err(Kind::Kinematics, e.to_string()))?;
        Ok(vec_out(py, &q))
    }

    /// J4..J6 giving the tool rotation ``rotation`` (3×3, base frame) with the arm at
    /// ``q_arm`` (J1..J3), nearest ``current`` (J4..J6, default zeros). Returns
    /// ``(q_wrist, info)`` with ``info`` = {singular, within_limits, residual (rad)}.
    #[pyo3(signature = (rotation, q_arm, current=None))]
    fn wrist_angles<'py>(
        &self,
        py: Python<'py>,
        rotation: &Bound<'py, PyAny>,
        q_arm: &Bound<'py, PyAny>,
        current: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyArrayDyn<f64>>, Bound<'py, PyDict>)> {
        let (aw, m) = self.wrist()?;
        let r = crate::arrays::rotation(rotation, "rotation")?;
        let qa = vector::<3>(q_arm, "q_arm")?;
        let cur = match current {
            Some(c) => vector::<3>(c, "current")?,
            None => SVector::zeros(),
        };
        let r1: Matrix3<f64> = aw.arm_rotation(m, &[qa[0], qa[1], qa[2]]);
        let s = aw.wrist_angles(&r1, &r, &[cur[0], cur[1], cur[2]]);
        let info = PyDict::new(py);
        info.set_item("singular", s.singular)?;
        info.set_item("within_limits", s.within_limits)?;
        info.set_item("residual", s.residual)?;
        Ok((vec_out(py, &s.q), info))
    }

    fn __repr__(&self) -> String {
        format!("kvs.Model({:?}, dof={})", self.name(), self.dof())
    }
}

impl PyModel {
    fn wrist(&self) -> PyResult<(ArmWrist, &Model<6>)> {
        match &self.inner {
            AnyModel::D6(m) => {
                let aw = ArmWrist::new(m)
                    .map_err(|e| kvs_err(Kind::Kinematics, format!("no spherical wrist: {e}")))?;
                Ok((aw, m))
            }
            _ => Err(kvs_err(
                Kind::Kinematics,
                format!(
                    "the wrist-point solution needs a 6-joint arm with a spherical wrist; this model has {} joints",
                    self.dof()
                ),
            )),
        }
    }
}
