//! `kvs.ipc`: the kvs services from Python — publish vision measurements to a running
//! `kvs-controller`, read its status, monitor the vision stream.

use kvs_ipc::msg::{mode_from_code, ControllerStatus, VisionMeasurement};
use kvs_ipc::{monotonic_ns, node, Names, Ports, Receiver, Sender, SeqTracker};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{vec3, vec_out};
use crate::errors::{kvs_err, value_err, Kind};

fn ipc_err(e: kvs_ipc::IpcError) -> PyErr {
    kvs_err(Kind::Ipc, e.to_string())
}

/// The current time on the monotonic clock every kvs message uses (ns).
#[pyfunction]
pub(crate) fn monotonic_time_ns() -> u64 {
    monotonic_ns()
}

/// Publishes `kvs::VisionMeasurement`s on `<prefix>/vision`; see ``kvs.ipc.VisionPublisher``.
#[pyclass(name = "VisionPublisher", module = "kvs._kvs", unsendable)]
pub struct PyVisionPublisher {
    // The node must outlive its ports: declared last, dropped last.
    tx: Sender<VisionMeasurement>,
    _node: Box<iceoryx2::node::Node<kvs_ipc::Svc>>,
}

#[pymethods]
impl PyVisionPublisher {
    #[new]
    #[pyo3(signature = (prefix, source=2))]
    fn new(prefix: &str, source: u32) -> PyResult<Self> {
        let names = Names::new(prefix).map_err(ipc_err)?;
        let node =
            Box::new(node(&format!("kvs-py-vision-{}", std::process::id())).map_err(ipc_err)?);
        let tx = Ports::new(&node, names)
            .sender("vision", source)
            .map_err(ipc_err)?;
        Ok(Self { tx, _node: node })
    }

    /// Publishes one measurement; returns its sequence number.
    #[pyo3(signature = (position, rotation=None, capture_time_ns=None, quality=1.0, variance=None))]
    fn publish(
        &mut self,
        position: &Bound<'_, PyAny>,
        rotation: Option<&Bound<'_, PyAny>>,
        capture_time_ns: Option<u64>,
        quality: f64,
        variance: Option<Vec<f64>>,
    ) -> PyResult<u64> {
        let p = vec3(position, "position")?;
        let mut rot = [0.0; 9];
        let has = match rotation {
            Some(r) => {
                let m = crate::arrays::rotation(r, "rotation")?;
                for k in 0..9 {
                    rot[k] = m[(k / 3, k % 3)];
                }
                1
            }
            None => 0,
        };
        if !(quality.is_finite() && (0.0..=1.0).contains(&quality)) {
            return Err(value_err("quality: must be in [0, 1]"));
        }
        let mut var = [0.0; 6];
        if let Some(v) = variance {
            if v.len() != 6 || v.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(value_err(
                    "variance: 6 finite values >= 0 (position m², orientation rad²)",
                ));
            }
            var.copy_from_slice(&v);
        }
        let now = monotonic_ns();
        let stamp = capture_time_ns.unwrap_or(now);
        if stamp > now + 1_000_000 {
            return Err(value_err(
                "capture_time_ns: in the future (use kvs.ipc.monotonic_time_ns())",
            ));
        }
        let msg = VisionMeasurement {
            header: kvs_ipc::msg::Header {
                stamp_ns: stamp,
                ..Default::default()
            },
            position: p.into(),
            rotation: rot,
            has_rotation: has,
            reserved: 0,
            quality,
            variance: var,
        };
        self.tx.send(msg).map_err(ipc_err)
    }
}

/// Reads a stream with sequence tracking.
#[pyclass(name = "VisionReader", module = "kvs._kvs", unsendable)]
pub struct PyVisionReader {
    rx: Receiver<VisionMeasurement>,
    seq: SeqTracker,
    _node: Box<iceoryx2::node::Node<kvs_ipc::Svc>>,
}

#[pymethods]
impl PyVisionReader {
    #[new]
    fn new(prefix: &str) -> PyResult<Self> {
        let names = Names::new(prefix).map_err(ipc_err)?;
        let node =
            Box::new(node(&format!("kvs-py-vreader-{}", std::process::id())).map_err(ipc_err)?);
        let rx = Ports::new(&node, names)
            .receiver("vision")
            .map_err(ipc_err)?;
        Ok(Self {
            rx,
            seq: SeqTracker::default(),
            _node: node,
        })
    }

    /// The next measurement (oldest first) as a dict, or ``None``; out-of-order ones are
    /// skipped and counted in ``reordered``.
    fn receive<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        while let Some(v) = self.rx.try_recv().map_err(ipc_err)? {
            if !self.seq.accept(v.header.seq) {
                continue;
            }
            let d = PyDict::new(py);
            d.set_item("seq", v.header.seq)?;
            d.set_item("source", v.header.source)?;
            d.set_item("capture_time_ns", v.header.stamp_ns)?;
            d.set_item("send_time_ns", v.header.send_ns)?;
            d.set_item("position", vec_out(py, &v.position))?;
            if v.has_rotation != 0 {
                d.set_item(
                    "rotation",
                    crate::arrays::output(py, None, &[3, 3], v.rotation.to_vec()),
                )?;
            } else {
                d.set_item("rotation", py.None())?;
            }
            d.set_item("quality", v.quality)?;
            return Ok(Some(d));
        }
        Ok(None)
    }

    /// Sequence gaps seen.
    #[getter]
    fn gaps(&self) -> u64 {
        self.seq.gaps
    }

    /// Messages dropped as out of order or duplicate.
    #[getter]
    fn reordered(&self) -> u64 {
        self.seq.reordered
    }
}

/// Reads `kvs::ControllerStatus` from `<prefix>/status`.
#[pyclass(name = "StatusReader", module = "kvs._kvs", unsendable)]
pub struct PyStatusReader {
    rx: Receiver<ControllerStatus>,
    _node: Box<iceoryx2::node::Node<kvs_ipc::Svc>>,
}

#[pymethods]
impl PyStatusReader {
    #[new]
    fn new(prefix: &str) -> PyResult<Self> {
        let names = Names::new(prefix).map_err(ipc_err)?;
        let node =
            Box::new(node(&format!("kvs-py-status-{}", std::process::id())).map_err(ipc_err)?);
        let rx = Ports::new(&node, names)
            .receiver("status")
            .map_err(ipc_err)?;
        Ok(Self { rx, _node: node })
    }

    /// The newest status (older pending ones are skipped) as a dict, or ``None``.
    fn latest<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let mut last = None;
        while let Some(s) = self.rx.try_recv().map_err(ipc_err)? {
            last = Some(s);
        }
        let Some(s) = last else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("seq", s.header.seq)?;
        d.set_item("time_ns", s.header.stamp_ns)?;
        d.set_item("mode", mode_from_code(s.mode).name())?;
        d.set_item("final", s.final_status != 0)?;
        d.set_item("position_error", vec_out(py, &s.position_error))?;
        d.set_item("orientation_error", s.orientation_error)?;
        d.set_item("peak_torque_ratio", s.peak_torque_ratio)?;
        d.set_item("staleness", s.staleness)?;
        d.set_item("tick_ns", s.tick_ns)?;
        d.set_item("overruns", s.overruns)?;
        d.set_item("ticks", s.ticks)?;
        d.set_item("joint_gaps", s.joint_gaps)?;
        d.set_item("deadline_ticks", s.deadline_ticks)?;
        d.set_item("vision_gaps", s.vision_gaps)?;
        d.set_item("vision_reordered", s.vision_reordered)?;
        d.set_item("vision_second_writer", s.vision_second_writer)?;
        d.set_item("vision_accepted", s.vision_accepted)?;
        d.set_item("bad_joint_ticks", s.bad_joint_ticks)?;
        d.set_item("vision_fused", s.vision_fused)?;
        d.set_item("vision_rejected", s.vision_rejected.to_vec())?;
        d.set_item("fault", s.fault)?;
        Ok(Some(d))
    }
}

/// Engages, disengages or resets a running ``kvs-controller`` over ``<prefix>/operator``.
#[pyclass(name = "Operator", module = "kvs._kvs", unsendable)]
pub struct PyOperator {
    inner: kvs_ipc::operator::Operator,
}

#[pymethods]
impl PyOperator {
    #[new]
    fn new(prefix: &str) -> PyResult<Self> {
        Ok(Self {
            inner: kvs_ipc::operator::Operator::connect(prefix).map_err(ipc_err)?,
        })
    }

    /// Sends ``"engage"``, ``"disengage"`` or ``"reset"``; ``ValueError`` for another name.
    fn send(&mut self, operation: &str) -> PyResult<()> {
        let op = kvs_ipc::msg::Operation::from_name(operation).ok_or_else(|| {
            crate::errors::value_err(format!(
                "operation {operation:?}: use \"engage\", \"disengage\" or \"reset\""
            ))
        })?;
        self.inner.send(op).map_err(ipc_err)
    }
}
