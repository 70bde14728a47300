//! The simulator stepped from Python (`kvs.sim.Env`): [`kvs_sim::Episode`] behind a class whose
//! `step` runs one or more 1 kHz ticks with the caller's action, and the built-in cascade as a
//! policy object that takes the same observations a user's policy does.

use kvs_core::controller::Telemetry;
use kvs_core::nalgebra::{Matrix3, SVector, Vector3};
use kvs_core::vsdc::{CameraMount, Vsdc};
use kvs_core::{ControllerConfig, Data, FrameId, Model, Transform};
use kvs_sim::record::{write_mcap, RecordOptions};
use kvs_sim::suite::{self, Case};
use kvs_sim::{
    ControlInput, ControlOutput, Controller, Episode, JointReference, KvsController,
    ReferenceServo, Scenario, Tick, VisionMeasurement,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{output, vector};
use crate::config;
use crate::errors::{kvs_err, value_err, Kind};

/// What the action of `step` is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Action {
    /// Joint torque, link side (N·m).
    Torque,
    /// Joint velocity reference (rad/s) through DSC + RDC.
    Velocity,
    /// Joint position reference (rad) through DSC + RDC.
    Position,
}

/// One episode of `N` joints and what stepping it needs.
struct Core<const N: usize> {
    episode: Episode<N>,
    servo: Option<ReferenceServo<N>>,
    /// The estimate observed with the measurements: the VSDC on the measured joints.
    vsdc: Option<(Vsdc<N>, Data<N>)>,
    estimate: Option<kvs_core::vsdc::Estimate>,
    out: ControlOutput<N>,
    /// The last tick observed (returned again once the episode is over).
    last: Tick<N>,
    /// The newest measurement delivered since the last observation, and how many were.
    vision: Option<VisionMeasurement>,
    vision_new: usize,
}

enum Inner {
    D2(Box<Core<2>>),
    D6(Box<Core<6>>),
}

macro_rules! with_core {
    ($e:expr, $c:ident => $body:expr) => {
        match $e {
            Inner::D2($c) => $body,
            Inner::D6($c) => $body,
        }
    };
}

fn sim_err(e: kvs_sim::SimError) -> PyErr {
    kvs_err(Kind::Sim, e.to_string())
}

impl<const N: usize> Core<N> {
    fn new(
        sc: &Scenario<N>,
        action: Action,
        cfg: &ControllerConfig,
        estimate: bool,
    ) -> PyResult<Self> {
        let mut episode = Episode::new(sc).map_err(sim_err)?;
        let servo = match action {
            Action::Torque => None,
            _ => Some(ReferenceServo::new(&sc.model, cfg).map_err(sim_err)?),
        };
        let vsdc = if estimate {
            let mount = CameraMount::EyeInHand {
                frame: FrameId::Tool,
                mount: sc.camera.mount,
            };
            let v = Vsdc::new(cfg.vsdc, mount)
                .map_err(|e| kvs_err(Kind::Config, format!("config.vsdc: {e}")))?;
            Some((v, Data::new(&sc.model)))
        } else {
            None
        };
        let first = episode
            .tick()
            .ok_or_else(|| value_err("duration: the episode has no tick"))?;
        let mut core = Self {
            episode,
            servo,
            vsdc,
            estimate: None,
            out: ControlOutput::default(),
            last: first,
            vision: None,
            vision_new: 0,
        };
        core.observe_tick(&first);
        Ok(core)
    }

    /// Takes in what a new tick brings: the measurement (counted), the estimate.
    fn observe_tick(&mut self, tick: &Tick<N>) {
        if let Some(v) = tick.vision {
            self.vision = Some(v);
            self.vision_new += 1;
        }
        if let Some((vsdc, data)) = &mut self.vsdc {
            let model = &self.episode.scenario().model;
            let obs = tick.vision.map(|m| m.to_observation());
            self.estimate = Some(vsdc.step(model, data, tick.t, &tick.joints.q, obs.as_ref()));
        }
        self.last = *tick;
    }

    /// Runs `hold` ticks with `action`; returns (reward, terminated, truncated, position
    /// error at the last tick applied).
    /// `annotate`: a built-in policy's last output, logged in place of the user's
    /// references, estimate and mode (the torque is the action either way).
    fn step(
        &mut self,
        action: &SVector<f64, N>,
        kind: Action,
        hold: usize,
        annotate: Option<&ControlOutput<N>>,
    ) -> PyResult<(f64, bool, bool, f64)> {
        if self.episode.finished() {
            return Err(kvs_err(
                Kind::Sim,
                "step: the episode is over; call reset()".to_string(),
            ));
        }
        self.vision_new = 0;
        let mut reward = 0.0;
        let mut err = 0.0;
        for _ in 0..hold {
            let Some(tick) = self.episode.tick() else {
                break;
            };
            let reference = match kind {
                Action::Velocity => Some(JointReference::Velocity(action.as_slice())),
                Action::Position => Some(JointReference::Position(action.as_slice())),
                Action::Torque => None,
            };
            match (&mut self.servo, reference) {
                (Some(servo), Some(r)) => {
                    servo
                        .step(&tick, r, &mut self.out)
                        .map_err(|e| value_err(format!("action: {e}")))?;
                }
                _ => {
                    self.out.tau = *action;
                    self.out.q_ref = tick.joints.q;
                    self.out.qd_ref = tick.joints.qd;
                    self.out.qdd_ref = SVector::zeros();
                }
            }
            self.out.estimate = self.estimate.as_ref().and_then(kvs_sim::TargetEstimate::of);
            self.out.mode = "user";
            if let Some(a) = annotate {
                self.out = ControlOutput {
                    tau: self.out.tau,
                    ..*a
                };
            }
            self.episode.apply(&self.out).map_err(sim_err)?;
            let rec = self.episode.records().last().map(|r| r.pos_error.norm());
            err = rec.unwrap_or(f64::NAN);
            reward -= err;
            if let Some(next) = self.episode.tick() {
                self.observe_tick(&next);
            }
        }
        let terminated = !matches!(self.episode.outcome(), kvs_sim::RunOutcome::Completed);
        let truncated = !terminated && self.episode.finished();
        Ok((reward, terminated, truncated, err))
    }

    fn obs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let t = &self.last;
        d.set_item("t", output(py, None, &[1], vec![t.t]))?;
        d.set_item("q", output(py, None, &[N], t.joints.q.as_slice().to_vec()))?;
        d.set_item(
            "qd",
            output(py, None, &[N], t.joints.qd.as_slice().to_vec()),
        )?;
        d.set_item("vision_new", self.vision_new)?;
        let (pos, rot, cap, seq) = match &self.vision {
            Some(v) => (v.pose.trans, v.pose.rot, v.capture_time, v.seq as f64),
            None => (Vector3::zeros(), Matrix3::identity(), 0.0, 0.0),
        };
        d.set_item(
            "vision_position",
            output(py, None, &[3], pos.as_slice().to_vec()),
        )?;
        let rows: Vec<f64> = (0..9).map(|k| rot[(k / 3, k % 3)]).collect();
        d.set_item("vision_rotation", output(py, None, &[3, 3], rows))?;
        d.set_item("vision_capture_time", output(py, None, &[1], vec![cap]))?;
        d.set_item("vision_seq", output(py, None, &[1], vec![seq]))?;
        if self.vsdc.is_some() {
            let (p, v, ok) = match self.estimate.filter(|e| e.is_valid()) {
                Some(e) => (e.position, e.velocity, 1usize),
                None => (Vector3::zeros(), Vector3::zeros(), 0),
            };
            d.set_item(
                "estimate_position",
                output(py, None, &[3], p.as_slice().to_vec()),
            )?;
            d.set_item(
                "estimate_velocity",
                output(py, None, &[3], v.as_slice().to_vec()),
            )?;
            d.set_item("estimate_valid", ok)?;
        }
        Ok(d)
    }

    fn model(&self) -> &Model<N> {
        &self.episode.scenario().model
    }
}

/// The built-in scenario or suite case `scenario`/`case`, seeded with `seed` when given, with
/// the `kvs.sim.run` options applied.
fn scenario6(
    case: Option<Case>,
    seed: Option<u64>,
    options: &serde_json::Value,
    duration: Option<f64>,
) -> PyResult<Scenario<6>> {
    let mut sc = match case {
        Some(c) => c.scenario(seed.unwrap_or(1)).map_err(sim_err)?,
        None => {
            let sc = Scenario::m16ib_swinging().map_err(sim_err)?;
            match seed {
                Some(s) => kvs_sim::paper::with_seed(&sc, s),
                None => sc,
            }
        }
    };
    if let Some(d) = duration {
        sc.duration = d;
    }
    crate::sim::apply_options(&mut sc, options).map_err(value_err)?;
    Ok(sc)
}

fn scenario2(
    name: &str,
    seed: Option<u64>,
    options: &serde_json::Value,
    duration: Option<f64>,
) -> PyResult<Scenario<2>> {
    let mut sc = match name {
        "planar2_hand" => Scenario::planar2_hand(seed.unwrap_or(1)),
        _ => Scenario::planar2_conveyor(),
    }
    .map_err(sim_err)?;
    if let Some(s) = seed {
        sc = kvs_sim::paper::with_seed(&sc, s);
    }
    if let Some(d) = duration {
        sc.duration = d;
    }
    crate::sim::apply_options(&mut sc, options).map_err(value_err)?;
    Ok(sc)
}

/// A scenario stepped by the caller (the Rust half of `kvs.sim.Env`).
#[pyclass(name = "Episode", module = "kvs._kvs", unsendable)]
pub(crate) struct PyEpisode {
    inner: Inner,
    action: Action,
    case: Option<Case>,
    seed: u64,
}

#[pymethods]
impl PyEpisode {
    #[new]
    #[pyo3(signature = (scenario, case, seed, action, config_json, estimate, duration, options_json))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        scenario: &str,
        case: Option<&str>,
        seed: Option<u64>,
        action: &str,
        config_json: &str,
        estimate: bool,
        duration: Option<f64>,
        options_json: Option<&str>,
    ) -> PyResult<Self> {
        let action = match action {
            "torque" => Action::Torque,
            "velocity" => Action::Velocity,
            "position" => Action::Position,
            _ => {
                return Err(value_err(format!(
                    "action: \"torque\", \"velocity\" or \"position\", got {action:?}"
                )))
            }
        };
        if let Some(d) = duration {
            if !(d.is_finite() && d > 0.0 && d <= 600.0) {
                return Err(value_err("duration: must be in (0, 600] s"));
            }
        }
        let options: serde_json::Value = match options_json {
            Some(t) => serde_json::from_str(t)
                .map_err(|_| value_err("options: expected a dict of dicts of numbers and bools"))?,
            None => serde_json::Value::Null,
        };
        let cfg = config::controller(config_json)?;
        let case = match case {
            None => None,
            Some(c) => {
                let c = Case::from_name_or_file(c).map_err(|e| value_err(format!("case: {e}")))?;
                if c.spec().robot.as_deref().is_some_and(|r| r != "m16ib") {
                    return Err(value_err(
                        "case: the Env's m16ib_swinging scenario runs M-16iB cases; this file names another arm (run it with kvs.sweep or kvs-sim)",
                    ));
                }
                Some(c)
            }
        };
        let inner = match scenario {
            "m16ib_swinging" => {
                let sc = scenario6(case, seed, &options, duration)?;
                crate::sim::check_dt(cfg.dt, sc.dt)?;
                Inner::D6(Box::new(Core::new(&sc, action, &cfg, estimate)?))
            }
            "planar2_conveyor" | "planar2_hand" => {
                if case.is_some() {
                    return Err(value_err(
                        "case: the suite's cases are changes to m16ib_swinging",
                    ));
                }
                let sc = scenario2(scenario, seed, &options, duration)?;
                crate::sim::check_dt(cfg.dt, sc.dt)?;
                Inner::D2(Box::new(Core::new(&sc, action, &cfg, estimate)?))
            }
            _ => {
                return Err(value_err(format!(
                    "scenario: unknown scenario {scenario:?}; one of {:?}",
                    crate::sim::SCENARIOS
                )))
            }
        };
        Ok(Self {
            inner,
            action,
            case,
            seed: seed.unwrap_or(1),
        })
    }

    /// Joints of the robot.
    #[getter]
    fn dof(&self) -> usize {
        with_core!(&self.inner, c => c.model().links().len())
    }

    /// Control period (s).
    #[getter]
    fn dt(&self) -> f64 {
        with_core!(&self.inner, c => c.episode.scenario().dt)
    }

    /// Ticks in the episode.
    #[getter]
    fn ticks(&self) -> usize {
        with_core!(&self.inner, c => c.episode.len())
    }

    /// Ticks applied so far.
    #[getter]
    fn ticks_done(&self) -> usize {
        with_core!(&self.inner, c => c.episode.ticks_done())
    }

    /// Link-side torque limits, velocity limits, lower and upper position limits.
    fn limits(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        with_core!(&self.inner, c => {
            let m = c.model();
            let (lo, hi): (Vec<f64>, Vec<f64>) =
                (0..m.links().len()).map(|j| (m.joint(j).limits.lower, m.joint(j).limits.upper)).unzip();
            (c.episode.plant().torque_limits().to_vec(), m.velocity_limits().to_vec(), lo, hi)
        })
    }

    /// The observation of the current tick.
    fn observe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        with_core!(&self.inner, c => c.obs(py))
    }

    /// Runs `hold` ticks with `action`; returns `(obs, reward, terminated, truncated,
    /// position_error)`. `policy`: the built-in policy that chose the action, whose
    /// references, estimate and mode the log then shows.
    #[pyo3(signature = (action, hold, policy=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
        hold: usize,
        policy: Option<PyRef<'_, PyBuiltin>>,
    ) -> PyResult<(Bound<'py, PyDict>, f64, bool, bool, f64)> {
        let kind = self.action;
        let hold = hold.max(1);
        match &mut self.inner {
            Inner::D6(c) => {
                let a = vector::<6>(action, "action")?;
                let ann = policy.as_ref().and_then(|p| match &p.inner {
                    BuiltinInner::D6(b) => Some(b.out),
                    BuiltinInner::D2(_) => None,
                });
                let (r, term, trunc, err) = c.step(&a, kind, hold, ann.as_ref())?;
                Ok((c.obs(py)?, r, term, trunc, err))
            }
            Inner::D2(c) => {
                let a = vector::<2>(action, "action")?;
                let ann = policy.as_ref().and_then(|p| match &p.inner {
                    BuiltinInner::D2(b) => Some(b.out),
                    BuiltinInner::D6(_) => None,
                });
                let (r, term, trunc, err) = c.step(&a, kind, hold, ann.as_ref())?;
                Ok((c.obs(py)?, r, term, trunc, err))
            }
        }
    }

    /// The episode so far as `kvs.sim.run` returns it (log and metrics); `controller` names
    /// it, `policy` (a built-in policy) adds its telemetry.
    #[pyo3(signature = (controller, policy=None, converge_threshold=0.005))]
    fn result<'py>(
        &self,
        py: Python<'py>,
        controller: &str,
        policy: Option<PyRef<'_, PyBuiltin>>,
        converge_threshold: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        match &self.inner {
            Inner::D6(c) => {
                let log = c.episode.log(controller);
                let tel = policy.and_then(|p| p.telemetry6()).unwrap_or_default();
                let m = crate::sim::metrics(&log, converge_threshold, true);
                crate::sim::finish(py, log, tel, m)
            }
            Inner::D2(c) => {
                let log = c.episode.log(controller);
                let tel = policy.and_then(|p| p.telemetry2()).unwrap_or_default();
                let m = crate::sim::metrics(&log, converge_threshold, false);
                crate::sim::finish(py, log, tel, m)
            }
        }
    }

    /// The robustness suite's record of the episode (a suite case only), judged by the suite's
    /// criteria; `law` names the controller, `policy` (a built-in policy) adds its telemetry.
    #[pyo3(signature = (law, policy=None))]
    fn record(&self, law: &str, policy: Option<PyRef<'_, PyBuiltin>>) -> PyResult<String> {
        let Some(case) = self.case else {
            return Err(value_err(
                "record: the episode is not one of the suite's cases (Env(case=...))",
            ));
        };
        let Inner::D6(c) = &self.inner else {
            return Err(value_err("record: the suite's cases are 6-DOF"));
        };
        let log = c.episode.log(law);
        let tel = policy.as_ref().and_then(|p| p.telemetry6());
        let restarts = policy.as_ref().map_or(0, |p| p.restarts());
        let r = suite::evaluate(case, law, self.seed, &log, tel.as_deref(), restarts);
        Ok(r.to_json().to_string())
    }

    /// Writes the episode so far as MCAP (parent folders are created).
    fn write_mcap(
        &self,
        py: Python<'_>,
        path: std::path::PathBuf,
        controller: &str,
    ) -> PyResult<()> {
        with_core!(&self.inner, c => {
            let log = c.episode.log(controller);
            py.detach(|| write_mcap(&path, &log, &RecordOptions::default())).map_err(sim_err)
        })
    }

    /// The built-in cascade for this episode's robot and camera, as a policy.
    fn builtin(&self, config_json: &str, name: &str) -> PyResult<PyBuiltin> {
        let cfg = config::controller(config_json)?;
        let inner = match &self.inner {
            Inner::D6(c) => BuiltinInner::D6(Box::new(Builtin::new(&c.episode, &cfg, name)?)),
            Inner::D2(c) => BuiltinInner::D2(Box::new(Builtin::new(&c.episode, &cfg, name)?)),
        };
        Ok(PyBuiltin { inner })
    }
}

/// The cascade fed from observations.
struct Builtin<const N: usize> {
    ctl: KvsController<N>,
    out: ControlOutput<N>,
    last_t: f64,
    last_seq: f64,
    dt: f64,
}

impl<const N: usize> Builtin<N> {
    /// The cascade for `episode`'s robot, camera mount and control period.
    fn new(episode: &Episode<N>, cfg: &ControllerConfig, name: &str) -> PyResult<Self> {
        let sc = episode.scenario();
        let ctl = KvsController::new(&sc.model, sc.camera.mount, cfg)
            .map_err(|e| kvs_err(Kind::Config, format!("config: {e}")))?
            .with_name(name);
        Ok(Self {
            ctl,
            out: ControlOutput::default(),
            last_t: f64::NEG_INFINITY,
            last_seq: f64::NAN,
            dt: sc.dt,
        })
    }

    fn act(&mut self, obs: &Bound<'_, PyDict>) -> PyResult<SVector<f64, N>> {
        let get = |k: &str| {
            obs.get_item(k)?.ok_or_else(|| {
                value_err(format!("obs: no key {k:?} (an observation of kvs.sim.Env)"))
            })
        };
        let t: f64 = vector::<1>(&get("t")?, "obs['t']")?[0];
        let q = vector::<N>(&get("q")?, "obs['q']")?;
        let qd = vector::<N>(&get("qd")?, "obs['qd']")?;
        let new: usize = get("vision_new")?.extract()?;
        let vision = if new > 0 {
            let seq = vector::<1>(&get("vision_seq")?, "obs['vision_seq']")?[0];
            let cap = vector::<1>(&get("vision_capture_time")?, "obs['vision_capture_time']")?[0];
            let pos = crate::arrays::vec3(&get("vision_position")?, "obs['vision_position']")?;
            let rot = crate::arrays::rotation(&get("vision_rotation")?, "obs['vision_rotation']")?;
            // A detector's own covariance, when the caller puts one in the observation.
            let cov = match obs.get_item("vision_position_cov")? {
                Some(c) if !c.is_none() => {
                    Some(crate::arrays::covariance(&c, "obs['vision_position_cov']")?)
                }
                _ => None,
            };
            // The same measurement observed again (a repeated observation) is not new.
            (seq != self.last_seq).then_some((seq, cap, pos, rot, cov))
        } else {
            None
        };
        if t <= self.last_t {
            let joints = kvs_sim::JointMeasurement {
                q_motor: q,
                qd_motor: qd,
                q,
                qd,
            };
            self.ctl.reset(t, &joints);
        }
        self.last_t = t;
        let joints = kvs_sim::JointMeasurement {
            q_motor: q,
            qd_motor: qd,
            q,
            qd,
        };
        let vm = vision.map(|(seq, cap, pos, rot, cov)| {
            self.last_seq = seq;
            VisionMeasurement {
                seq: seq as u64,
                capture_time: cap,
                arrival_time: t,
                pose: Transform { rot, trans: pos },
                pixels: [[0.0; 2]; kvs_sim::camera::MAX_MARKERS],
                visible: [false; kvs_sim::camera::MAX_MARKERS],
                n_markers: 0,
                point: [0.0; 2],
                position_cov: cov,
            }
        });
        let input = ControlInput {
            t,
            dt: self.dt,
            joints: &joints,
            vision: vm.as_ref(),
            frame: None,
        };
        self.ctl.update(&input, &mut self.out);
        Ok(self.out.tau)
    }
}

enum BuiltinInner {
    D2(Box<Builtin<2>>),
    D6(Box<Builtin<6>>),
}

/// The built-in cascade (VSDC → KVS → DSC → RDC) as a policy: observation in, torque out.
#[pyclass(name = "BuiltinPolicy", module = "kvs._kvs", unsendable)]
pub(crate) struct PyBuiltin {
    inner: BuiltinInner,
}

impl PyBuiltin {
    fn telemetry6(&self) -> Option<Vec<Telemetry<6>>> {
        match &self.inner {
            BuiltinInner::D6(b) => Some(b.ctl.telemetry.clone()),
            BuiltinInner::D2(_) => None,
        }
    }

    fn telemetry2(&self) -> Option<Vec<Telemetry<2>>> {
        match &self.inner {
            BuiltinInner::D2(b) => Some(b.ctl.telemetry.clone()),
            BuiltinInner::D6(_) => None,
        }
    }

    fn restarts(&self) -> u64 {
        match &self.inner {
            BuiltinInner::D2(b) => {
                b.ctl
                    .inner()
                    .vsdc()
                    .estimator()
                    .estimate()
                    .counters
                    .restarts
            }
            BuiltinInner::D6(b) => {
                b.ctl
                    .inner()
                    .vsdc()
                    .estimator()
                    .estimate()
                    .counters
                    .restarts
            }
        }
    }
}

#[pymethods]
impl PyBuiltin {
    /// The torque for observation `obs` (a dict from `kvs.sim.Env`).
    fn __call__<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyDict>,
    ) -> PyResult<Bound<'py, numpy::PyArrayDyn<f64>>> {
        match &mut self.inner {
            BuiltinInner::D2(b) => Ok(output(py, None, &[2], b.act(obs)?.as_slice().to_vec())),
            BuiltinInner::D6(b) => Ok(output(py, None, &[6], b.act(obs)?.as_slice().to_vec())),
        }
    }

    /// The controller's mode after the last call.
    #[getter]
    fn mode(&self) -> &'static str {
        match &self.inner {
            BuiltinInner::D2(b) => b.out.mode,
            BuiltinInner::D6(b) => b.out.mode,
        }
    }
}
