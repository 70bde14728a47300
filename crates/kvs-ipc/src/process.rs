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

use kvs_core::dof::AnyModel;
use kvs_core::nalgebra::Vector3;
use kvs_core::spatial::rpy_to_matrix;
use kvs_core::urdf::UrdfOptions;
use kvs_core::vsdc::CameraMount;
use kvs_core::{ControllerConfig, Model, Transform};
use serde::{Deserialize, Serialize};

use crate::log::{Logger, Record};
use crate::msg::{
    ControlCommand, ControllerStatus, JointState, OperatorCommand, VisionMeasurement,
};
use crate::tick::ControllerNode;
use crate::{monotonic_ns, node as node_named, IpcError, Names, Ports};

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
    /// URDF link to use as the tool frame (on a tree: the chain to it is controlled, the other
    /// joints locked).
    pub tool: Option<String>,
    /// URDF link the chain starts at (default: the URDF's root).
    #[serde(default)]
    pub base: Option<String>,
    /// `"strict"` (default: read and check `<transmission>`s) or `"ignore"`.
    #[serde(default)]
    pub transmissions: Option<String>,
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
    /// Block on the joint-state event (no CPU while waiting; one wake-up per tick, which
    /// dominates the round trip).
    Event,
    /// Busy-poll (lowest latency; one core fully used). The default.
    #[default]
    Spin,
    /// Sleep until 0.4 ms before the next joint state is due, then poll: for machines with
    /// precise timers (a VM whose sleeps overshoot by a period supersedes joint states).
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
    /// The controller's clock: `"wall"` (the monotonic clock when the tick runs; for a real
    /// robot) or `"joint_stamp"` (each joint state's stamp: for a simulated robot run in
    /// lockstep, whose plant — and its camera's stamps — fall behind the wall clock when the
    /// machine is loaded, so the run's result does not depend on the load).
    #[serde(default)]
    pub clock: Clock,
}

/// `[ipc] clock`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// The monotonic clock at the tick.
    #[default]
    Wall,
    /// The joint state's stamp.
    JointStamp,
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
            clock: Clock::Wall,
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
    /// Real-time scheduling and memory ([`crate::realtime`]; off by default).
    #[serde(default)]
    pub realtime: crate::realtime::RealtimeSection,
    /// The controller (laws, gains, limits, estimator): `kvs_core::ControllerConfig`.
    #[serde(default)]
    pub controller: ControllerConfig,
}

impl ProcessConfig {
    /// Parses and validates TOML text; `base` resolves relative URDF paths.
    pub fn from_toml(text: &str, base: &Path) -> Result<Self, IpcError> {
        let mut c: ProcessConfig =
            toml::from_str(text).map_err(|e| IpcError::Config(e.to_string()))?;
        // A (re)started process waits for an operator's engage unless the file says otherwise:
        // a crash-restart loop must not resume motion by itself.
        let raw: toml::Value = toml::from_str(text).map_err(|e| IpcError::Config(e.to_string()))?;
        let explicit = raw
            .get("controller")
            .and_then(|c| c.get("modes"))
            .and_then(|m| m.get("auto_engage"))
            .is_some();
        if !explicit {
            c.controller.modes.auto_engage = false;
        }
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
        self.realtime.validate()?;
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
            // A record is ~1 kB: a million is ~1 GB of queue, more than a log of 15 minutes at
            // 1 kHz can need between two drains (a larger value once aborted on allocation).
            if l.queue == 0 || l.queue > MAX_LOG_QUEUE {
                return Err(IpcError::Config(format!(
                    "log.queue: must be in 1..={MAX_LOG_QUEUE} records"
                )));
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

/// The largest logging queue `validate` accepts (records).
pub const MAX_LOG_QUEUE: usize = 1_000_000;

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
    /// Vision measurements refused from a second publisher on a live source id.
    pub vision_second_writer: u64,
    /// Vision measurements accepted.
    pub vision_accepted: u64,
    /// Vision measurements superseded within one tick.
    pub vision_superseded: u64,
    /// Vision measurements the estimator fused.
    pub vision_fused: u64,
    /// End-to-end latency of the vision measurements, capture (the header's stamp) to the
    /// first command that used them (µs): median, 90th percentile, largest (of the first 2¹⁶).
    pub vision_latency_us: [f64; 3],
    /// Measurements the latency figures count.
    pub vision_latency_n: u64,
    /// Vision measurements the estimator rejected, by reason (as
    /// [`crate::msg::ControllerStatus::vision_rejected`]).
    pub vision_rejected: [u64; 8],
    /// Ticks whose joint data the controller rejected (a sensor fault).
    pub bad_joint_ticks: u64,
    /// Log records written and dropped.
    pub log_written: u64,
    /// Log records dropped.
    pub log_dropped: u64,
    /// Median and largest tick computation time (µs).
    pub tick_us_median: f64,
    /// 99th percentile of the tick computation time (µs).
    pub tick_us_p99: f64,
    /// Largest tick computation time (µs).
    pub tick_us_max: f64,
    /// Ticks whose computation took longer than the budget ([`Self::budget_us`]).
    pub overruns: u64,
    /// The tick budget (µs): `[realtime] budget`, or `[ipc] period`.
    pub budget_us: f64,
    /// Tick computation times by bin: counts below 50, 100, 200, 500, 1000, 2000 µs and above.
    pub tick_histogram: [u64; 7],
    /// Joint state sent (the robot side's stamp on the monotonic clock) to command sent (µs):
    /// median, 99th percentile, largest — what the robot's driver waits for its command.
    pub io_latency_us: [f64; 3],
    /// What `[realtime]` asked of the OS and got.
    pub realtime: crate::realtime::Granted,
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
    /// Operator commands applied and refused.
    pub operator_commands: [u64; 2],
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
        self.quantile_us(0.5)
    }
    /// The `q` quantile (µs, the bin's middle; 0 with no samples).
    fn quantile_us(&self, q: f64) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let need = ((self.n as f64) * q).ceil().max(1.0) as u64;
        let mut acc = 0u64;
        for (i, c) in self.bins.iter().enumerate() {
            acc += u64::from(*c);
            if acc >= need {
                return i as f64 + 0.5;
            }
        }
        self.bins.len() as f64
    }
    /// Counts below 50, 100, 200, 500, 1000, 2000 µs and above ([`Summary::tick_histogram`]).
    fn histogram(&self) -> [u64; 7] {
        const EDGES: [usize; 6] = [50, 100, 200, 500, 1000, 2000];
        let mut h = [0u64; 7];
        for (i, c) in self.bins.iter().enumerate() {
            let k = EDGES.iter().position(|&e| i < e).unwrap_or(EDGES.len());
            h[k] += u64::from(*c);
        }
        h
    }
}

/// The hybrid wait polls from this long before the next joint state is due (ns): sleeping
/// closer than this to the deadline overslept by more than a period on this machine.
const HYBRID_MARGIN_NS: u64 = 400_000;

/// The configured model, whatever its joint count (1 to [`kvs_core::dof::MAX_DOF`]), with the
/// tool offset applied.
pub fn load_model(cfg: &RobotConfig) -> Result<AnyModel, IpcError> {
    let any = match (&cfg.preset, &cfg.urdf) {
        (Some(p), _) => AnyModel::preset(p)
            .ok_or_else(|| IpcError::Config(format!("robot.preset {p:?} unknown")))?,
        (None, Some(path)) => {
            let transmissions = match cfg.transmissions.as_deref() {
                None | Some("strict") => kvs_core::urdf::Transmissions::Strict,
                Some("ignore") => kvs_core::urdf::Transmissions::Ignore,
                Some(other) => {
                    return Err(IpcError::Config(format!(
                        "robot.transmissions: {other:?} is not \"strict\" or \"ignore\""
                    )))
                }
            };
            let opts = UrdfOptions {
                tool_frame: cfg.tool.as_deref(),
                base: cfg.base.as_deref(),
                transmissions,
                ..Default::default()
            };
            let xml = std::fs::read_to_string(path)
                .map_err(|e| IpcError::Config(format!("robot.urdf: {}: {e}", path.display())))?;
            AnyModel::from_urdf_str(&xml, &opts)
                .map_err(|e| IpcError::Config(format!("robot.urdf: {e}")))?
        }
        (None, None) => return Err(IpcError::Config("robot: no model".into())),
    };
    let Some(off) = &cfg.tool_offset else {
        return Ok(any);
    };
    kvs_core::with_dof!(any, m => {
        let tool = m.tool().compose(&off.transform());
        m.with_tool(tool)
            .map(AnyModel::from)
            .map_err(|e| IpcError::Config(format!("robot.tool_offset: {e}")))
    })
}

/// Everything a start would check, without starting: the model loads (preset or URDF), the
/// controller and its camera mount build for it, and the MCAP log's directory can be created
/// and written. `kvs-controller --check` runs it.
pub fn check(cfg: &ProcessConfig) -> Result<(), IpcError> {
    cfg.validate()?;
    kvs_core::with_dof!(load_model(&cfg.robot)?, model => {
        controller_node(cfg, &model)?;
    });
    if let Some(l) = &cfg.log {
        if let Some(dir) = l.mcap.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| IpcError::Io(format!("log.mcap: {}: {e}", dir.display())))?;
        }
        let probe = l.mcap.with_extension("check");
        std::fs::write(&probe, b"")
            .map_err(|e| IpcError::Io(format!("log.mcap: {}: {e}", l.mcap.display())))?;
        let _ = std::fs::remove_file(&probe);
    }
    Ok(())
}

/// Runs the loop until `stop` is set; then publishes a final safe-stop command and returns the
/// summary. Dispatches on the model's joint count.
pub fn run(cfg: &ProcessConfig, stop: Arc<AtomicBool>) -> Result<Summary, IpcError> {
    kvs_core::with_dof!(load_model(&cfg.robot)?, model => run_n(cfg, model, &stop))
}

/// The [`ControllerNode`] `cfg` configures for `model`: the camera frame resolved against the
/// model's frames.
pub fn controller_node<const N: usize>(
    cfg: &ProcessConfig,
    model: &Model<N>,
) -> Result<ControllerNode<N>, IpcError> {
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
    let mut node = ControllerNode::new(model, mount, &cfg.controller)?;
    node.joint_clock = cfg.ipc.clock == Clock::JointStamp;
    Ok(node)
}

fn run_n<const N: usize>(
    cfg: &ProcessConfig,
    model: Model<N>,
    stop: &AtomicBool,
) -> Result<Summary, IpcError> {
    // The optimal law's solver thread starts with the node, before pinning, so it does not
    // share the tick's CPU.
    let mut node = controller_node(cfg, &model)?;
    if let Some(cpu) = cfg.ipc.cpu {
        crate::pin_to_cpu(cpu)?;
    }
    let ipc_node = node_named(&format!("kvs-controller-{}", std::process::id()))?;
    let ports = Ports::new(&ipc_node, Names::new(&cfg.ipc.prefix)?);
    let js_rx = ports.receiver::<JointState>("joint_state")?;
    let vis_rx = ports.receiver::<VisionMeasurement>("vision")?;
    let op_rx = ports.receiver::<OperatorCommand>("operator")?;
    // One controller per robot: a second one on the prefix refuses to start.
    let mut cmd_tx = ports.exclusive_sender::<ControlCommand>("command", cfg.ipc.source)?;
    let mut st_tx = ports.sender::<ControllerStatus>("status", cfg.ipc.source)?;
    let logger = match &cfg.log {
        Some(l) => {
            // The camera drawn on the tool centre point when it is mounted there.
            let mount = match cfg.camera.frame.as_str() {
                "tool" => cfg.camera.mount.transform(),
                _ => kvs_core::Transform::IDENTITY,
            };
            let arm = crate::log::arm_scene(model, mount);
            Some(Logger::start(&l.mcap, l.queue, Some(arm))?)
        }
        None => None,
    };
    let mut times = TickTimes::new();
    let mut io_times = TickTimes::new();
    let budget_ns = (cfg.realtime.budget.unwrap_or(cfg.ipc.period) * 1e9) as u64;
    let mut overruns = 0u64;
    // Last before the loop: the logger's and the planner's threads (started above) keep the
    // normal scheduler; the control thread takes SCHED_FIFO, the memory is locked, the stack
    // touched.
    let granted = crate::realtime::apply(&cfg.realtime, &crate::realtime::System)?;
    // Capture stamps of the measurements taken this tick, and their latencies to the command.
    let mut vis_stamps: Vec<u64> = Vec::with_capacity(64);
    let mut vis_latency: Vec<u64> = Vec::with_capacity(1 << 16);
    let mut last_arrival_ns: u64 = 0;
    let deadline_ns = (cfg.ipc.deadline * 1e9) as u64;
    let period_ns = (cfg.ipc.period * 1e9) as u64;
    while !stop.load(Ordering::Relaxed) {
        // 1. Wait for a joint state (or the deadline).
        let started = node.has_joint_state();
        let guard_at = if started {
            last_arrival_ns + deadline_ns
        } else {
            monotonic_ns() + 100_000_000 // idle: re-check the stop flag every 0.1 s
        };
        loop {
            while let Some(js) = js_rx.try_recv()? {
                node.offer_joint_state(js);
            }
            if node.has_fresh_joint_state() {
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
                    if started && now + HYBRID_MARGIN_NS + 50_000 < due {
                        std::thread::sleep(Duration::from_nanos(due - now - HYBRID_MARGIN_NS));
                    } else if !started {
                        js_rx.wait(Duration::from_nanos(remaining.min(10_000_000)))?;
                    } else {
                        std::hint::spin_loop();
                    }
                }
            }
        }
        if !node.has_joint_state() {
            continue; // nothing ever arrived: keep waiting
        }
        // 2. Operator commands (applied at once), and the vision measurements that arrived
        //    (the node keeps the newest).
        while let Some(op) = op_rx.try_recv()? {
            node.offer_operator(&op, monotonic_ns());
        }
        while let Some((v, writer)) = vis_rx.try_recv_with_origin()? {
            if vis_stamps.len() < vis_stamps.capacity() {
                vis_stamps.push(v.header.stamp_ns);
            }
            node.offer_vision_from(v, Some(writer));
        }
        // 3. Tick (the guard fires once per deadline interval when no state came).
        let fresh = node.has_fresh_joint_state();
        let t0 = monotonic_ns();
        last_arrival_ns = t0;
        let Some((cmd, mut status)) = node.tick(t0) else {
            continue;
        };
        cmd_tx.send(cmd)?;
        let sent = monotonic_ns();
        for stamp in vis_stamps.drain(..) {
            // Never past the capacity reserved before the loop (no allocation on the tick's
            // path): the figures are of the first 2¹⁶ measurements (36 min at 30 Hz).
            if vis_latency.len() < vis_latency.capacity() {
                vis_latency.push(sent.saturating_sub(stamp));
            }
        }
        let tick_ns = sent - t0;
        times.add(tick_ns);
        if tick_ns > budget_ns {
            overruns += 1;
        }
        if let Some(js) = node
            .last_joint_state()
            .filter(|j| fresh && j.header.send_ns > 0)
        {
            io_times.add(sent.saturating_sub(js.header.send_ns));
        }
        status.tick_ns = tick_ns;
        status.overruns = overruns;
        status.log_dropped = logger.as_ref().map_or(0, Logger::dropped);
        // The sender stamps its own copy; the log's copy gets the same moment (its wall time).
        status.header.send_ns = sent;
        st_tx.send(status)?;
        if let Some(l) = &logger {
            let js = node.last_joint_state().unwrap_or_default();
            l.push(Record {
                status,
                command: cmd,
                q: js.q,
                qd: js.qd,
            });
        }
    }
    // Final safe command: the core's safe stop at the last good joint state.
    let mut last_status = ControllerStatus::default();
    if let Some((cmd, status)) = node.final_command(monotonic_ns()) {
        cmd_tx.send(cmd)?;
        st_tx.send(status)?;
        last_status = status;
    }
    let jt = node.joint_tracker();
    let vt = node.vision_tracker();
    let mut sum = Summary {
        ticks: node.ticks,
        deadline_ticks: node.deadline_ticks,
        joint_gaps: jt.gaps,
        joint_reordered: jt.reordered,
        joint_superseded: node.joint_superseded,
        vision_gaps: vt.gaps(),
        vision_reordered: vt.reordered(),
        vision_second_writer: vt.second_writer,
        vision_accepted: vt.accepted(),
        vision_superseded: node.vision_superseded,
        vision_fused: last_status.vision_fused,
        vision_rejected: last_status.vision_rejected,
        bad_joint_ticks: last_status.bad_joint_ticks,
        tick_us_median: times.median_us(),
        tick_us_p99: times.quantile_us(0.99),
        tick_us_max: times.max_ns as f64 * 1e-3,
        overruns,
        budget_us: budget_ns as f64 * 1e-3,
        tick_histogram: times.histogram(),
        io_latency_us: [
            io_times.median_us(),
            io_times.quantile_us(0.99),
            io_times.max_ns as f64 * 1e-3,
        ],
        realtime: granted,
        final_mode: node.controller().mode().name().to_owned(),
        operator_commands: node.operator_commands,
        ..Summary::default()
    };
    vis_latency.sort_unstable();
    if let Some(&max) = vis_latency.last() {
        let at = |p: f64| vis_latency[((vis_latency.len() - 1) as f64 * p).round() as usize];
        sum.vision_latency_us = [at(0.5), at(0.9), max].map(|ns| ns as f64 * 1e-3);
        sum.vision_latency_n = vis_latency.len() as u64;
    }
    if let Some(p) = node.planner() {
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

#[cfg(test)]
mod tests {
    use super::TickTimes;

    #[test]
    fn tick_times_give_quantiles_and_the_histogram_of_what_was_added() {
        let mut t = TickTimes::new();
        assert_eq!(t.quantile_us(0.99), 0.0);
        // 1000 ticks: 980 of 10 µs, 15 of 150 µs, 5 of 3 ms.
        for _ in 0..980 {
            t.add(10_000);
        }
        for _ in 0..15 {
            t.add(150_000);
        }
        for _ in 0..5 {
            t.add(3_000_000);
        }
        assert_eq!(t.median_us(), 10.5);
        assert_eq!(t.quantile_us(0.99), 150.5);
        assert_eq!(t.quantile_us(0.999), 3000.5);
        assert_eq!(t.histogram(), [980, 0, 15, 0, 0, 0, 5]);
        assert_eq!(t.max_ns, 3_000_000);
    }
}
