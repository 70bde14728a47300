//! The standalone controller process (`kvs-controller`): configuration and the loop.
//!
//! The loop is driven by joint-state arrivals — the robot driver is the clock. Each accepted
//! joint state gets exactly one [`ControlCommand`] (answering its sequence number) and one
//! [`ControllerStatus`]. If no joint state arrives within `ipc.deadline` of the last one, the
//! deadline guard ticks with the old state: the controller sees the joint data go stale and
//! commands a safe stop (gravity hold, torque-limited), flagged in the command's mode. The
//! tick path neither allocates nor locks; logging goes through [`crate::log::Logger`].

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use kvs_core::dynamics::gravity;
use kvs_core::nalgebra::{Matrix3, SVector, Vector3};
use kvs_core::spatial::rpy_to_matrix;
use kvs_core::urdf::{model_from_urdf_file, UrdfOptions};
use kvs_core::vsdc::{CameraMount, CameraObservation};
use kvs_core::{presets, Controller, ControllerConfig, Data, Input, Model, Output, Transform};
use serde::{Deserialize, Serialize};

use crate::log::{Logger, Record};
use crate::msg::{
    mode_code, ControlCommand, ControllerStatus, JointState, Mode, VisionMeasurement, MAX_JOINTS,
};
use crate::{monotonic_ns, node, IpcError, Names, Ports, SeqTracker, SourceTrackers};

/// A pose as `xyz` (m) and roll-pitch-yaw (rad, URDF convention).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Translation (m).
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw (rad).
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl Pose {
    /// As a transform.
    pub fn transform(&self) -> Transform {
        Transform {
            rot: rpy_to_matrix(self.rpy),
            trans: Vector3::from(self.xyz),
        }
    }
}

/// `[robot]`: which model.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// A preset: `"m16ib"` or `"planar2"`.
    pub preset: Option<String>,
    /// Or a URDF file (relative paths are relative to the config file).
    pub urdf: Option<PathBuf>,
    /// URDF link to use as the tool frame.
    pub tool: Option<String>,
    /// Extra tool offset composed onto the model's tool frame (e.g. a gripper's TCP).
    pub tool_offset: Option<Pose>,
}

/// `[camera]`: the eye-in-hand camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// Frame the camera is fixed to (`"tool"`, a link name), or `"base"` for a fixed camera.
    #[serde(default = "default_frame")]
    pub frame: String,
    /// Camera pose in that frame.
    #[serde(default)]
    pub mount: Pose,
}

fn default_frame() -> String {
    "tool".into()
}

impl Default for CameraSection {
    fn default() -> Self {
        Self {
            frame: default_frame(),
            mount: Pose::default(),
        }
    }
}

/// How the loop waits for the next joint state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Wait {
    /// Block on the joint-state event (no CPU while waiting; one wake-up per tick). Measured
    /// here: ~70 µs median round trip, p99 ~0.7 ms — the wake-up dominates.
    Event,
    /// Busy-poll (lowest latency; one core fully used). The default: ~5–13 µs median round trip.
    #[default]
    Spin,
    /// Sleep until 0.4 ms before the next joint state is due, then poll. Not usable on this
    /// development VM, whose sleeps overshoot by up to 1 ms (joint states were superseded);
    /// kept for machines with precise timers.
    Hybrid,
}

/// `[ipc]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IpcSection {
    /// Service prefix (`kvs/<robot-name>`).
    #[serde(default = "default_prefix")]
    pub prefix: String,
    /// Waiting strategy.
    #[serde(default)]
    pub wait: Wait,
    /// Deadline guard: tick without a new joint state after this long (s).
    #[serde(default = "default_deadline")]
    pub deadline: f64,
    /// Expected joint-state period (s), for the hybrid wait.
    #[serde(default = "default_period")]
    pub period: f64,
    /// Source id stamped into this controller's messages.
    #[serde(default = "default_source")]
    pub source: u32,
    /// Pin the control loop to this CPU (optional; recommended with `wait = "spin"`).
    #[serde(default)]
    pub cpu: Option<usize>,
}

fn default_prefix() -> String {
    "kvs/robot".into()
}
fn default_deadline() -> f64 {
    0.005
}
fn default_period() -> f64 {
    0.001
}
fn default_source() -> u32 {
    100
}

impl Default for IpcSection {
    fn default() -> Self {
        Self {
            prefix: default_prefix(),
            wait: Wait::default(),
            deadline: default_deadline(),
            period: default_period(),
            source: default_source(),
            cpu: None,
        }
    }
}

/// `[log]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogSection {
    /// MCAP file to write (relative paths are relative to the working directory).
    pub mcap: PathBuf,
    /// Queue capacity (records); full queue: drop and count.
    #[serde(default = "default_queue")]
    pub queue: usize,
}

fn default_queue() -> usize {
    8192
}

/// The whole `kvs-controller` configuration file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessConfig {
    /// The robot model.
    pub robot: RobotConfig,
    /// The camera.
    #[serde(default)]
    pub camera: CameraSection,
    /// Transport.
    #[serde(default)]
    pub ipc: IpcSection,
    /// Logging (off if absent).
    pub log: Option<LogSection>,
    /// The controller (laws, gains, limits, estimator): `kvs_core::ControllerConfig`.
    #[serde(default)]
    pub controller: ControllerConfig,
}

impl ProcessConfig {
    /// Parses and validates TOML text; `base` resolves relative URDF paths.
    pub fn from_toml(text: &str, base: &Path) -> Result<Self, IpcError> {
        let mut c: ProcessConfig =
            toml::from_str(text).map_err(|e| IpcError::Config(e.to_string()))?;
        if let Some(u) = &c.robot.urdf {
            if u.is_relative() {
                c.robot.urdf = Some(base.join(u));
            }
        }
        c.validate()?;
        Ok(c)
    }

    /// Reads a TOML file.
    pub fn load(path: &Path) -> Result<Self, IpcError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| IpcError::Io(format!("{}: {e}", path.display())))?;
        Self::from_toml(&text, path.parent().unwrap_or(Path::new(".")))
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), IpcError> {
        match (&self.robot.preset, &self.robot.urdf) {
            (Some(_), Some(_)) | (None, None) => {
                return Err(IpcError::Config(
                    "robot: give exactly one of `preset` or `urdf`".into(),
                ))
            }
            (Some(p), None) if !matches!(p.as_str(), "m16ib" | "planar2") => {
                return Err(IpcError::Config(format!(
                    "robot.preset: {p:?} is not a preset (\"m16ib\", \"planar2\")"
                )))
            }
            _ => {}
        }
        Names::new(&self.ipc.prefix)?;
        let d = self.ipc.deadline;
        if !(d.is_finite() && d > 0.0 && d <= 1.0) {
            return Err(IpcError::Config("ipc.deadline: must be in (0, 1] s".into()));
        }
        let p = self.ipc.period;
        if !(p.is_finite() && p > 0.0 && p < d) {
            return Err(IpcError::Config(
                "ipc.period: must be > 0 and below ipc.deadline (s)".into(),
            ));
        }
        if let Some(l) = &self.log {
            if l.queue == 0 {
                return Err(IpcError::Config("log.queue: must be > 0".into()));
            }
        }
        for v in self
            .camera
            .mount
            .xyz
            .iter()
            .chain(&self.camera.mount.rpy)
            .chain(
                self.robot
                    .tool_offset
                    .iter()
                    .flat_map(|p| p.xyz.iter().chain(&p.rpy)),
            )
        {
            if !v.is_finite() {
                return Err(IpcError::Config(
                    "camera.mount / robot.tool_offset: not finite".into(),
                ));
            }
        }
        self.controller
            .validate()
            .map_err(|e| IpcError::Config(e.to_string()))
    }
}

/// What a run of the loop did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Ticks (commands published).
    pub ticks: u64,
    /// Ticks issued by the deadline guard.
    pub deadline_ticks: u64,
    /// Joint-state counters.
    pub joint_gaps: u64,
    /// Joint states dropped as reordered or duplicate.
    pub joint_reordered: u64,
    /// Joint states superseded by a newer one before they were used (the loop was late).
    pub joint_superseded: u64,
    /// Vision sequence gaps.
    pub vision_gaps: u64,
    /// Vision measurements dropped as reordered or duplicate.
    pub vision_reordered: u64,
    /// Vision measurements accepted.
    pub vision_accepted: u64,
    /// Vision measurements superseded within one tick.
    pub vision_superseded: u64,
    /// Log records written and dropped.
    pub log_written: u64,
    /// Log records dropped.
    pub log_dropped: u64,
    /// Median and largest tick computation time (µs).
    pub tick_us_median: f64,
    /// Largest tick computation time (µs).
    pub tick_us_max: f64,
    /// Final mode.
    pub final_mode: String,
    /// The optimal law's plans solved by the worker thread, failed, and superseded before
    /// their solve started (0 for the other laws).
    pub plans_solved: u64,
    /// Plans that did not solve.
    pub plans_failed: u64,
    /// Requests replaced by a newer one before the worker took them.
    pub plans_superseded: u64,
    /// Largest solve time (µs).
    pub plan_solve_us_max: f64,
}

/// A fixed histogram of tick times (1 µs bins up to 10 ms), so the tick path never allocates.
struct TickTimes {
    bins: Box<[u32; 10_000]>,
    max_ns: u64,
    n: u64,
}

impl TickTimes {
    fn new() -> Self {
        Self {
            bins: Box::new([0; 10_000]),
            max_ns: 0,
            n: 0,
        }
    }
    fn add(&mut self, ns: u64) {
        let b = ((ns / 1000) as usize).min(self.bins.len() - 1);
        self.bins[b] += 1;
        self.max_ns = self.max_ns.max(ns);
        self.n += 1;
    }
    fn median_us(&self) -> f64 {
        let mut acc = 0u64;
        for (i, c) in self.bins.iter().enumerate() {
            acc += u64::from(*c);
            if 2 * acc >= self.n {
                return i as f64 + 0.5;
            }
        }
        0.0
    }
}

/// The hybrid wait polls from this long before the next joint state is due (ns): sleeping
/// closer than this to the deadline overslept by more than a period on this machine.
const HYBRID_MARGIN_NS: u64 = 400_000;

/// Loads the model a config names.
pub fn load_model<const N: usize>(cfg: &RobotConfig) -> Result<Model<N>, IpcError> {
    let m: Model<N> = match (&cfg.preset, &cfg.urdf) {
        (Some(p), _) => {
            let any: Option<Model<N>> = match p.as_str() {
                "m16ib" => preset_as(presets::m16ib()),
                "planar2" => preset_as(presets::planar2()),
                _ => None,
            };
            any.ok_or_else(|| {
                IpcError::Config(format!("robot.preset {p:?} does not have {N} joints"))
            })?
        }
        (None, Some(path)) => {
            let opts = UrdfOptions {
                tool_frame: cfg.tool.as_deref(),
                ..Default::default()
            };
            model_from_urdf_file::<N>(path, &opts)
                .map_err(|e| IpcError::Config(format!("robot.urdf: {e}")))?
                .0
        }
        (None, None) => return Err(IpcError::Config("robot: no model".into())),
    };
    match &cfg.tool_offset {
        Some(off) => {
            let tool = m.tool().compose(&off.transform());
            m.with_tool(tool)
                .map_err(|e| IpcError::Config(format!("robot.tool_offset: {e}")))
        }
        None => Ok(m),
    }
}

/// A preset as an `N`-joint model, through its URDF (the round trip is exact; tested in
/// kvs-core).
fn preset_as<const M: usize, const N: usize>(m: Model<M>) -> Option<Model<N>> {
    if M != N {
        return None;
    }
    let xml = kvs_core::urdf::to_urdf_string(&m, "kvs_tool", "preset");
    let opts = UrdfOptions {
        tool_frame: Some("kvs_tool"),
        ..Default::default()
    };
    kvs_core::urdf::model_from_urdf_str::<N>(&xml, &opts)
        .ok()
        .map(|(m, _)| m)
}

/// The number of moving joints of the configured model.
pub fn model_dof(cfg: &RobotConfig) -> Result<usize, IpcError> {
    match (&cfg.preset, &cfg.urdf) {
        (Some(p), _) => match p.as_str() {
            "m16ib" => Ok(6),
            "planar2" => Ok(2),
            _ => Err(IpcError::Config(format!("robot.preset {p:?} unknown"))),
        },
        (None, Some(path)) => {
            let opts = UrdfOptions {
                tool_frame: cfg.tool.as_deref(),
                ..Default::default()
            };
            let xml = std::fs::read_to_string(path)
                .map_err(|e| IpcError::Config(format!("robot.urdf: {}: {e}", path.display())))?;
            kvs_core::urdf::urdf_dof(&xml, &opts)
                .map_err(|e| IpcError::Config(format!("robot.urdf: {e}")))
        }
        (None, None) => Err(IpcError::Config("robot: no model".into())),
    }
}

/// Runs the loop until `stop` is set; then publishes a final safe-stop command and returns the
/// summary. Dispatches on the model's joint count (1 to 7).
pub fn run(cfg: &ProcessConfig, stop: Arc<AtomicBool>) -> Result<Summary, IpcError> {
    match model_dof(&cfg.robot)? {
        1 => run_n::<1>(cfg, &stop),
        2 => run_n::<2>(cfg, &stop),
        3 => run_n::<3>(cfg, &stop),
        4 => run_n::<4>(cfg, &stop),
        5 => run_n::<5>(cfg, &stop),
        6 => run_n::<6>(cfg, &stop),
        7 => run_n::<7>(cfg, &stop),
        n => Err(IpcError::Config(format!(
            "the model has {n} joints; kvs-controller handles 1 to 7"
        ))),
    }
}

fn to_array<const N: usize>(v: &SVector<f64, N>) -> [f64; MAX_JOINTS] {
    let mut a = [0.0; MAX_JOINTS];
    a[..N].copy_from_slice(v.as_slice());
    a
}

fn observation(v: &VisionMeasurement) -> CameraObservation {
    let r = &v.rotation;
    CameraObservation {
        seq: v.header.seq,
        capture_time: v.header.stamp_ns as f64 * 1e-9,
        position: Vector3::from(v.position),
        rotation: (v.has_rotation != 0)
            .then(|| Matrix3::new(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8])),
    }
}

fn run_n<const N: usize>(cfg: &ProcessConfig, stop: &AtomicBool) -> Result<Summary, IpcError> {
    let model: Model<N> = load_model(&cfg.robot)?;
    let mount = if cfg.camera.frame == "base" {
        CameraMount::Fixed(cfg.camera.mount.transform())
    } else {
        let frame = model.frame_id(&cfg.camera.frame).ok_or_else(|| {
            IpcError::Config(format!(
                "camera.frame {:?} is not a frame of the model",
                cfg.camera.frame
            ))
        })?;
        CameraMount::EyeInHand {
            frame,
            mount: cfg.camera.mount.transform(),
        }
    };
    let mut ctl = Controller::<N>::new(&model, mount, &cfg.controller)
        .map_err(|e| IpcError::Config(e.to_string()))?;
    // The optimal law's solver runs on its own thread (started before pinning, so it does not
    // share the tick's CPU).
    let planner = match (cfg.controller.law, kvs_core::optimal::planned_joints(N)) {
        (kvs_core::controller::Law::Optimal { optimal, .. }, Some(j)) => Some(
            crate::planner::PlanWorker::start(&optimal, j)
                .map_err(|e| IpcError::Config(e.to_string()))?,
        ),
        _ => None,
    };
    if let Some(cpu) = cfg.ipc.cpu {
        crate::pin_to_cpu(cpu)?;
    }
    let node = node(&format!("kvs-controller-{}", std::process::id()))?;
    let ports = Ports::new(&node, Names::new(&cfg.ipc.prefix)?);
    let js_rx = ports.receiver::<JointState>("joint_state")?;
    let vis_rx = ports.receiver::<VisionMeasurement>("vision")?;
    let mut cmd_tx = ports.sender::<ControlCommand>("command", cfg.ipc.source)?;
    let mut st_tx = ports.sender::<ControllerStatus>("status", cfg.ipc.source)?;
    let logger = match &cfg.log {
        Some(l) => Some(Logger::start(&l.mcap, l.queue)?),
        None => None,
    };
    let torque_limits = model.link_torque_limits();
    let mut out = Output::<N>::default();
    let mut sum = Summary::default();
    let mut jt = SeqTracker::default();
    let mut vt = SourceTrackers::default();
    let mut times = TickTimes::new();
    let mut last_js: Option<JointState> = None;
    let mut last_arrival_ns: u64 = 0;
    let deadline_ns = (cfg.ipc.deadline * 1e9) as u64;
    let period_ns = (cfg.ipc.period * 1e9) as u64;
    let mut data = Data::new(&model);
    while !stop.load(Ordering::Relaxed) {
        // 1. Wait for a joint state (or the deadline).
        let mut fresh: Option<JointState> = None;
        let guard_at = if last_js.is_some() {
            last_arrival_ns + deadline_ns
        } else {
            monotonic_ns() + 100_000_000 // idle: re-check the stop flag every 0.1 s
        };
        loop {
            while let Some(js) = js_rx.try_recv()? {
                if jt.accept(js.header.seq) {
                    if fresh.is_some() {
                        sum.joint_superseded += 1;
                    }
                    fresh = Some(js);
                }
            }
            if fresh.is_some() {
                break;
            }
            let now = monotonic_ns();
            if now >= guard_at || stop.load(Ordering::Relaxed) {
                break;
            }
            let remaining = guard_at - now;
            match cfg.ipc.wait {
                Wait::Event => {
                    js_rx.wait(Duration::from_nanos(remaining))?;
                }
                Wait::Spin => std::hint::spin_loop(),
                Wait::Hybrid => {
                    // Sleep until `HYBRID_MARGIN` before the next state is due, then poll.
                    let due = last_arrival_ns + period_ns;
                    if last_js.is_some() && now + HYBRID_MARGIN_NS + 50_000 < due {
                        std::thread::sleep(Duration::from_nanos(due - now - HYBRID_MARGIN_NS));
                    } else if last_js.is_none() {
                        js_rx.wait(Duration::from_nanos(remaining.min(10_000_000)))?;
                    } else {
                        std::hint::spin_loop();
                    }
                }
            }
        }
        let Some(js) = fresh.or(last_js) else {
            continue; // nothing ever arrived: keep waiting
        };
        let is_fresh = fresh.is_some();
        let t0 = monotonic_ns();
        if is_fresh {
            last_arrival_ns = t0;
            last_js = Some(js);
        } else {
            sum.deadline_ticks += 1;
            last_arrival_ns = t0; // the guard fires once per deadline interval
        }
        // 2. The newest vision measurement, if any.
        let mut vision: Option<VisionMeasurement> = None;
        while let Some(v) = vis_rx.try_recv()? {
            if vt.accept(v.header.source, v.header.seq) {
                if vision.is_some() {
                    sum.vision_superseded += 1;
                }
                vision = Some(v);
            }
        }
        // 3. Tick.
        let mut q = SVector::<f64, N>::zeros();
        let mut qd = SVector::<f64, N>::zeros();
        let n = (js.n as usize).min(N);
        q.as_mut_slice()[..n].copy_from_slice(&js.q[..n]);
        qd.as_mut_slice()[..n].copy_from_slice(&js.qd[..n]);
        let bad_n = js.n as usize != N;
        let inp = Input {
            t: t0 as f64 * 1e-9,
            q: if bad_n { SVector::repeat(f64::NAN) } else { q },
            qd,
            joint_stamp: js.header.stamp_ns as f64 * 1e-9,
            vision: vision.as_ref().map(observation),
        };
        if let Some(p) = &planner {
            if let Some(reply) = p.poll() {
                ctl.submit_plan(&reply);
            }
        }
        ctl.update(&inp, &mut out);
        if let (Some(p), Some(req)) = (&planner, ctl.take_plan_request()) {
            p.submit(req);
        }
        let tel = &out.telemetry;
        let cmd = ControlCommand {
            header: crate::msg::Header {
                stamp_ns: js.header.stamp_ns,
                ..Default::default()
            },
            answers: if is_fresh { js.header.seq } else { 0 },
            n: N as u32,
            mode: mode_code(tel.mode),
            tau: to_array(&out.tau),
            q_d: to_array(&out.q_d),
            qd_d: to_array(&out.qd_d),
            qdd_d: to_array(&out.qdd_d),
        };
        cmd_tx.send(cmd)?;
        let tick_ns = monotonic_ns() - t0;
        times.add(tick_ns);
        sum.ticks += 1;
        let status = ControllerStatus {
            header: crate::msg::Header {
                stamp_ns: t0,
                ..Default::default()
            },
            mode: cmd.mode,
            joints_clipped: tel.clipping.joints_clipped,
            estimator: tel.estimator as u32,
            final_status: 0,
            position_error: tel.position_error.into(),
            orientation_error: tel.orientation_error,
            peak_torque_ratio: tel.clipping.peak_ratio,
            staleness: tel.staleness,
            tick_ns,
            ticks: sum.ticks,
            joint_gaps: jt.gaps,
            joint_reordered: jt.reordered,
            deadline_ticks: sum.deadline_ticks,
            vision_gaps: vt.gaps(),
            vision_reordered: vt.reordered(),
            vision_accepted: vt.accepted(),
            log_dropped: logger.as_ref().map_or(0, Logger::dropped),
            bad_joint_ticks: tel.bad_joint_ticks,
        };
        st_tx.send(status)?;
        if let Some(l) = &logger {
            l.push(Record {
                status,
                command: cmd,
                q: js.q,
                qd: js.qd,
            });
        }
    }
    // Final safe command: gravity hold at the last measured state, torque-limited.
    if let Some(js) = last_js {
        let mut q = SVector::<f64, N>::zeros();
        q.as_mut_slice().copy_from_slice(&js.q[..N]);
        let mut tau = *gravity(&model, &mut data, &q);
        let f = cfg.controller.modes.safe_torque_fraction;
        for i in 0..N {
            tau[i] = tau[i].clamp(-f * torque_limits[i], f * torque_limits[i]);
        }
        let cmd = ControlCommand {
            header: crate::msg::Header {
                stamp_ns: js.header.stamp_ns,
                ..Default::default()
            },
            answers: 0,
            n: N as u32,
            mode: mode_code(Mode::SafeStop),
            tau: to_array(&tau),
            q_d: js.q,
            qd_d: [0.0; MAX_JOINTS],
            qdd_d: [0.0; MAX_JOINTS],
        };
        cmd_tx.send(cmd)?;
        st_tx.send(ControllerStatus {
            mode: mode_code(Mode::SafeStop),
            final_status: 1,
            ticks: sum.ticks,
            ..Default::default()
        })?;
    }
    sum.joint_gaps = jt.gaps;
    sum.joint_reordered = jt.reordered;
    sum.vision_gaps = vt.gaps();
    sum.vision_reordered = vt.reordered();
    sum.vision_accepted = vt.accepted();
    sum.tick_us_median = times.median_us();
    sum.tick_us_max = times.max_ns as f64 * 1e-3;
    sum.final_mode = ctl.mode().name().to_owned();
    if let Some(p) = &planner {
        let st = p.stats();
        sum.plans_solved = st.solved.load(Ordering::Relaxed);
        sum.plans_failed = st.failed.load(Ordering::Relaxed);
        sum.plans_superseded = st.superseded.load(Ordering::Relaxed);
        sum.plan_solve_us_max = st.max_solve_ns.load(Ordering::Relaxed) as f64 * 1e-3;
    }
    if let Some(l) = logger {
        sum.log_dropped = l.dropped();
        sum.log_written = l.finish()?;
    }
    Ok(sum)
}
