//! `kvs.sim`: the paper's scenarios run in Rust, the logs returned as numpy arrays.

use kvs_core::controller::Telemetry;
use kvs_core::nalgebra::Vector3;
use kvs_core::ControllerConfig;
use kvs_sim::record::{write_mcap, RecordOptions};
use kvs_sim::{KvsController, Metrics, MetricsConfig, RunLog, Scenario, VisionIkPd};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::output;
use crate::config;
use crate::errors::{kvs_err, value_err, Kind};

/// The scenario names [`run_scenario`] knows.
pub(crate) const SCENARIOS: &[&str] = &["m16ib_swinging", "planar2_conveyor", "planar2_hand"];

/// The planar scenario by name.
fn planar(name: &str) -> Result<Scenario<2>, kvs_sim::SimError> {
    if name == "planar2_hand" {
        Scenario::planar2_hand(1)
    } else {
        Scenario::planar2_conveyor()
    }
}

/// Names of the built-in scenarios.
#[pyfunction]
pub(crate) fn scenario_names() -> Vec<&'static str> {
    SCENARIOS.to_vec()
}

/// The robustness suite's case names, in the tables' order (the one list: Rust's `Case::ALL`).
#[pyfunction]
pub(crate) fn suite_case_names() -> Vec<&'static str> {
    kvs_sim::suite::Case::ALL.iter().map(|c| c.name()).collect()
}

fn sim_err(e: kvs_sim::SimError) -> PyErr {
    kvs_err(Kind::Sim, e.to_string())
}

/// Per-tick columns of a log.
fn log_dict<'py, const N: usize>(
    py: Python<'py>,
    log: &RunLog<N>,
    tel: &[Telemetry<N>],
) -> PyResult<Bound<'py, PyDict>> {
    let r = &log.records;
    let n = r.len();
    let d = PyDict::new(py);
    let col =
        |f: &dyn Fn(&kvs_sim::TickRecord<N>) -> f64| -> Vec<f64> { r.iter().map(f).collect() };
    let joints = |f: &dyn Fn(&kvs_sim::TickRecord<N>) -> kvs_core::nalgebra::SVector<f64, N>| {
        let v: Vec<f64> = r.iter().flat_map(|x| f(x).as_slice().to_vec()).collect();
        output(py, Some(n), &[N], v)
    };
    let vec3 = |f: &dyn Fn(&kvs_sim::TickRecord<N>) -> Vector3<f64>| {
        let v: Vec<f64> = r.iter().flat_map(|x| f(x).as_slice().to_vec()).collect();
        output(py, Some(n), &[3], v)
    };
    let rot = |f: &dyn Fn(&kvs_sim::TickRecord<N>) -> kvs_core::nalgebra::Matrix3<f64>| {
        let v: Vec<f64> = r
            .iter()
            .flat_map(|x| {
                let m = f(x);
                (0..9).map(move |k| m[(k / 3, k % 3)])
            })
            .collect();
        output(py, Some(n), &[3, 3], v)
    };
    d.set_item("t", output(py, None, &[n], col(&|x| x.t)))?;
    d.set_item("q", joints(&|x| x.q))?;
    d.set_item("qd", joints(&|x| x.qd))?;
    d.set_item("theta", joints(&|x| x.theta))?;
    d.set_item("q_meas", joints(&|x| x.q_meas))?;
    d.set_item("qd_meas", joints(&|x| x.qd_meas))?;
    d.set_item("tau_cmd", joints(&|x| x.tau_cmd))?;
    d.set_item("tau_applied", joints(&|x| x.tau_applied))?;
    d.set_item("q_ref", joints(&|x| x.q_ref))?;
    d.set_item("qd_ref", joints(&|x| x.qd_ref))?;
    d.set_item("qdd_ref", joints(&|x| x.qdd_ref))?;
    d.set_item("tool_position", vec3(&|x| x.tool.trans))?;
    d.set_item("tool_rotation", rot(&|x| x.tool.rot))?;
    d.set_item("target_position", vec3(&|x| x.target.pose.trans))?;
    d.set_item("target_rotation", rot(&|x| x.target.pose.rot))?;
    d.set_item("target_velocity", vec3(&|x| x.target.lin_vel))?;
    let nan = Vector3::repeat(f64::NAN);
    d.set_item(
        "estimate_position",
        vec3(&|x| x.estimate.map_or(nan, |e| e.pose.trans)),
    )?;
    d.set_item(
        "estimate_velocity",
        vec3(&|x| x.estimate.map_or(nan, |e| e.lin_vel)),
    )?;
    d.set_item("position_error", vec3(&|x| x.pos_error))?;
    d.set_item(
        "position_error_norm",
        output(py, None, &[n], col(&|x| x.pos_error.norm())),
    )?;
    d.set_item(
        "orientation_error",
        output(py, None, &[n], col(&|x| x.rot_error)),
    )?;
    let in_view: Vec<bool> = r.iter().map(|x| x.in_view).collect();
    d.set_item("in_view", in_view.into_pyarray(py))?;
    let modes: Vec<&str> = r.iter().map(|x| x.mode).collect();
    d.set_item("mode", modes)?;
    if tel.len() == n && n > 0 {
        let peak: Vec<f64> = tel.iter().map(|t| t.clipping.peak_ratio).collect();
        d.set_item("peak_torque_ratio", output(py, None, &[n], peak))?;
        let req: Vec<f64> = tel
            .iter()
            .flat_map(|t| t.clipping.requested.as_slice().to_vec())
            .collect();
        d.set_item("tau_requested", output(py, Some(n), &[N], req))?;
        let clipped: Vec<u32> = tel.iter().map(|t| t.clipping.joints_clipped).collect();
        d.set_item("joints_clipped", clipped.into_pyarray(py))?;
    }
    Ok(d)
}

fn metrics_dict<'py, const N: usize>(
    py: Python<'py>,
    m: &Metrics<N>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("converge_time", m.converge_time)?;
    d.set_item("steady_from", m.steady_from)?;
    d.set_item("rms_position", m.rms_position)?;
    d.set_item("rms_orientation", m.rms_orientation)?;
    d.set_item("max_position", m.max_position)?;
    d.set_item("final_position", m.final_position)?;
    d.set_item("peak_torque_ratio", m.peak_torque_ratio.to_vec())?;
    d.set_item("peak_applied_ratio", m.peak_applied_ratio.to_vec())?;
    d.set_item("torque_violations", m.torque_violations.to_vec())?;
    d.set_item("max_torque_excess", m.max_torque_excess.to_vec())?;
    d.set_item("velocity_violations", m.velocity_violations.to_vec())?;
    d.set_item("max_velocity_excess", m.max_velocity_excess.to_vec())?;
    d.set_item("time_out_of_view", m.time_out_of_view)?;
    d.set_item("min_clearance", m.min_clearance.map(|(c, _)| c))?;
    d.set_item("min_clearance_time", m.min_clearance.map(|(_, t)| t))?;
    Ok(d)
}

pub(crate) fn finish<'py, const N: usize>(
    py: Python<'py>,
    log: RunLog<N>,
    tel: Vec<Telemetry<N>>,
    metrics: Metrics<N>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("scenario", &log.scenario)?;
    d.set_item("controller", &log.controller)?;
    d.set_item("dt", log.dt)?;
    d.set_item("torque_limits", log.torque_limits.to_vec())?;
    d.set_item("velocity_limits", log.velocity_limits.to_vec())?;
    d.set_item("outcome", format!("{:?}", log.outcome))?;
    // The main job's measures (`m16ib_swinging` prints them): engagement, time to 5 mm after
    // it, and the steady state from 2 s after it.
    let e = kvs_sim::paper::engagement_stats(&log, 5e-3, 2.0);
    let eng = PyDict::new(py);
    eng.set_item("engaged_at", e.engaged_at)?;
    eng.set_item("time_to_5mm", e.time_to_threshold)?;
    eng.set_item("steady_from", e.engaged_at + e.settle)?;
    eng.set_item("rms_position", e.rms_position)?;
    eng.set_item("max_position", e.max_position)?;
    eng.set_item("rms_orientation", e.rms_orientation)?;
    eng.set_item("fraction_within_5mm", e.fraction_within)?;
    d.set_item("engagement", eng)?;
    d.set_item("log", log_dict(py, &log, &tel)?)?;
    d.set_item("metrics", metrics_dict(py, &metrics)?)?;
    Ok(d)
}

/// What to run, owned (moved into the GIL-free closure).
struct Job {
    scenario: String,
    controller: String,
    cfg: ControllerConfig,
    duration: Option<f64>,
    start: Option<(f64, [f64; 3], f64)>,
    mcap: Option<std::path::PathBuf>,
    converge_threshold: f64,
    options: serde_json::Value,
}

fn num(v: &serde_json::Value, key: &str, lo: f64, hi: f64) -> Result<f64, String> {
    let x = v
        .as_f64()
        .ok_or_else(|| format!("options.{key}: expected a number"))?;
    if !(x.is_finite() && x >= lo && x <= hi) {
        return Err(format!("options.{key}: {x} is outside [{lo}, {hi}]"));
    }
    Ok(x)
}

fn flag(v: &serde_json::Value, key: &str) -> Result<bool, String> {
    v.as_bool()
        .ok_or_else(|| format!("options.{key}: expected true or false"))
}

/// Applies the scenario options (see `kvs.sim.run`) to `sc`.
pub(crate) fn apply_options<const N: usize>(
    sc: &mut Scenario<N>,
    o: &serde_json::Value,
) -> Result<(), String> {
    let Some(map) = o.as_object() else {
        return if o.is_null() {
            Ok(())
        } else {
            Err("options: expected a dict".into())
        };
    };
    for (group, v) in map {
        if !matches!(group.as_str(), "plant" | "camera" | "target") {
            return Err(format!(
                "options: unknown option group {group:?}; groups: \"plant\", \"camera\", \"target\""
            ));
        }
        let Some(fields) = v.as_object() else {
            return Err(format!("options.{group}: expected a dict"));
        };
        for (k, x) in fields {
            let key = format!("{group}.{k}");
            match (group.as_str(), k.as_str()) {
                ("plant", "flexible") => {
                    if !flag(x, &key)? {
                        sc.plant.flexible = None;
                    }
                }
                ("plant", "saturate") => sc.plant.saturate = flag(x, &key)?,
                ("plant", "actuation_delay") => sc.plant.actuation_delay = flag(x, &key)?,
                ("plant", "ideal") => {
                    if flag(x, &key)? {
                        sc.plant = kvs_sim::PlantConfig::ideal();
                    }
                }
                ("plant", "seed") => sc.plant.seed = num(x, &key, 0.0, 1e15)? as u64,
                ("camera", "period") => sc.camera.period = num(x, &key, 1e-3, 1.0)?,
                ("camera", "latency") => sc.camera.latency = num(x, &key, 0.0, 0.2)?,
                ("camera", "latency_jitter") => sc.camera.latency_jitter = num(x, &key, 0.0, 0.05)?,
                ("camera", "position_noise") => sc.camera.position_noise = num(x, &key, 0.0, 0.1)?,
                ("camera", "orientation_noise") => {
                    sc.camera.orientation_noise = num(x, &key, 0.0, 0.5)?
                }
                ("camera", "dropout") => sc.camera.dropout = num(x, &key, 0.0, 0.9)?,
                ("camera", "seed") => sc.camera.seed = num(x, &key, 0.0, 1e15)? as u64,
                ("target", "damping_ratio" | "spin_rate" | "theta_dot0") => {
                    let kvs_sim::Target::Pendulum(p) = &mut sc.target else {
                        return Err(format!(
                            "options.{key}: the scenario's target is not the pendulum"
                        ));
                    };
                    let mut c = *p.config();
                    match k.as_str() {
                        "damping_ratio" => c.damping_ratio = num(x, &key, 0.0, 1.0)?,
                        "spin_rate" => c.spin_rate = num(x, &key, -2.0, 2.0)?,
                        _ => c.theta_dot0 = num(x, &key, -2.0, 2.0)?,
                    }
                    *p = kvs_sim::Pendulum::new(c).map_err(|e| format!("options.{key}: {e}"))?;
                }
                _ => return Err(format!("options: unknown option {key:?}")),
            }
        }
    }
    sc.validate().map_err(|e| format!("options: {e}"))
}

fn run6(job: &Job) -> Result<(RunLog<6>, Vec<Telemetry<6>>, Metrics<6>), kvs_sim::SimError> {
    let mut sc = match job.start {
        Some((back, side, yaw)) => Scenario::m16ib_swinging_from(back, Vector3::from(side), yaw)?,
        None => Scenario::m16ib_swinging()?,
    };
    if let Some(d) = job.duration {
        sc.duration = d;
    }
    apply_options(&mut sc, &job.options).map_err(kvs_sim::SimError::Io)?;
    let (log, tel) = match job.controller.as_str() {
        "baseline" => {
            let mut base = VisionIkPd::new(&sc.model, &sc.q0, sc.camera.mount, 8.0, 1.0, 0.06);
            (sc.run(&mut base)?, Vec::new())
        }
        _ => {
            let mut ctl = KvsController::new(&sc.model, sc.camera.mount, &job.cfg)
                .map_err(|_| {
                    kvs_sim::SimError::config("controller", "invalid controller configuration")
                })?
                .with_name("kvs");
            let log = sc.run(&mut ctl)?;
            (log, std::mem::take(&mut ctl.telemetry))
        }
    };
    let m = metrics(&log, job.converge_threshold, true);
    if let Some(p) = &job.mcap {
        write_mcap(p, &log, &RecordOptions::default())?;
    }
    Ok((log, tel, m))
}

/// The metrics `kvs.sim.run` reports (`clearance`: the gripper–workpiece clearance of the
/// 6-DOF scenario).
pub(crate) fn metrics<const N: usize>(
    log: &RunLog<N>,
    converge_threshold: f64,
    clearance: bool,
) -> Metrics<N> {
    let d = MetricsConfig::default();
    let mc = MetricsConfig {
        converge_threshold,
        clearance: if clearance { d.clearance } else { None },
        ..d
    };
    Metrics::compute(log, &mc)
}

/// A controller period that is not the scenario's is the caller's error (the controller would
/// integrate its references with the wrong step).
pub(crate) fn check_dt(cfg_dt: f64, scenario_dt: f64) -> PyResult<()> {
    if (cfg_dt - scenario_dt).abs() > 1e-12 {
        return Err(value_err(format!(
            "config.dt: {cfg_dt} s is not the scenario's control period {scenario_dt} s"
        )));
    }
    Ok(())
}

/// One run of the robustness suite (`kvs.sweep`'s built-in laws): its record as JSON text.
#[pyfunction]
#[pyo3(signature = (case, law, seed, settings, duration=None))]
pub(crate) fn suite_run(
    py: Python<'_>,
    case: &str,
    law: &str,
    seed: u64,
    settings: Vec<String>,
    duration: Option<f64>,
) -> PyResult<String> {
    use kvs_sim::suite::{self, Case, Law, Robot};
    let c = Case::from_name_or_file(case).map_err(|e| value_err(format!("cases: {e}")))?;
    let robot = c
        .spec()
        .robot
        .as_deref()
        .and_then(Robot::from_name)
        .unwrap_or_default();
    let l = Law::from_name(law).ok_or_else(|| {
        let names: Vec<&str> = Law::ALL.iter().map(|l| l.name()).collect();
        value_err(format!(
            "laws: unknown law {law:?}; built-in laws: {names:?}"
        ))
    })?;
    let cfg = robot.config(l).map_err(sim_err)?;
    let cfg = suite::with_settings(&cfg, &settings).map_err(value_err)?;
    let r = py
        .detach(|| {
            suite::run_robot(
                robot,
                c,
                l,
                seed,
                Some(&cfg),
                duration,
                suite::Vision::Simulated,
            )
        })
        .map_err(sim_err)?;
    Ok(r.to_json().to_string())
}

fn run2(job: &Job) -> Result<(RunLog<2>, Vec<Telemetry<2>>, Metrics<2>), kvs_sim::SimError> {
    let mut sc = planar(&job.scenario)?;
    if let Some(d) = job.duration {
        sc.duration = d;
    }
    apply_options(&mut sc, &job.options).map_err(kvs_sim::SimError::Io)?;
    if job.controller == "baseline" {
        return Err(kvs_sim::SimError::config(
            "controller",
            "the baseline controller is for the 6-DOF scenario",
        ));
    }
    let mut ctl = KvsController::new(&sc.model, sc.camera.mount, &job.cfg)
        .map_err(|_| kvs_sim::SimError::config("controller", "invalid controller configuration"))?
        .with_name("kvs");
    let log = sc.run(&mut ctl)?;
    let tel = std::mem::take(&mut ctl.telemetry);
    let m = metrics(&log, job.converge_threshold, false);
    if let Some(p) = &job.mcap {
        write_mcap(p, &log, &RecordOptions::default())?;
    }
    Ok((log, tel, m))
}

/// Runs a built-in scenario with the GIL released; see ``kvs.sim.run``.
#[pyfunction]
#[pyo3(signature = (scenario, config_json, controller="kvs", duration=None, start=None, mcap=None, converge_threshold=0.005, options_json=None))]
pub(crate) fn run_scenario<'py>(
    py: Python<'py>,
    scenario: &str,
    config_json: &str,
    controller: &str,
    duration: Option<f64>,
    start: Option<(f64, [f64; 3], f64)>,
    mcap: Option<std::path::PathBuf>,
    converge_threshold: f64,
    options_json: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let options: serde_json::Value = match options_json {
        Some(t) => serde_json::from_str(t).map_err(|e| value_err(format!("options: {e}")))?,
        None => serde_json::Value::Null,
    };
    if !SCENARIOS.contains(&scenario) {
        return Err(value_err(format!(
            "unknown scenario {scenario:?}; one of {SCENARIOS:?}"
        )));
    }
    if !matches!(controller, "kvs" | "baseline") {
        return Err(value_err(format!(
            "controller: \"kvs\" (the cascade) or \"baseline\", got {controller:?}"
        )));
    }
    if let Some(d) = duration {
        if !(d.is_finite() && d > 0.0 && d <= 600.0) {
            return Err(value_err("duration: must be in (0, 600] s"));
        }
    }
    if !(converge_threshold.is_finite() && converge_threshold > 0.0) {
        return Err(value_err("converge_threshold: must be finite and > 0 (m)"));
    }
    if let Some((b, s, y)) = start {
        if !(b.is_finite() && y.is_finite() && s.iter().all(|x| x.is_finite())) {
            return Err(value_err("start: (back, side, yaw_deg) must be finite"));
        }
    }
    let job = Job {
        scenario: scenario.to_owned(),
        controller: controller.to_owned(),
        cfg: config::controller(config_json)?,
        duration,
        start,
        mcap,
        converge_threshold,
        options,
    };
    // Options errors are the caller's: ValueError, before anything runs.
    let dt = if job.scenario == "m16ib_swinging" {
        let mut probe = Scenario::m16ib_swinging().map_err(sim_err)?;
        apply_options(&mut probe, &job.options).map_err(value_err)?;
        probe.dt
    } else {
        let mut probe = planar(&job.scenario).map_err(sim_err)?;
        apply_options(&mut probe, &job.options).map_err(value_err)?;
        probe.dt
    };
    check_dt(job.cfg.dt, dt)?;
    if job.scenario == "m16ib_swinging" {
        let (log, tel, m) = py.detach(|| run6(&job)).map_err(sim_err)?;
        finish(py, log, tel, m)
    } else {
        let (log, tel, m) = py.detach(|| run2(&job)).map_err(sim_err)?;
        finish(py, log, tel, m)
    }
}
