//! Logging off the tick path: the tick pushes a fixed-size record into a bounded lock-free
//! queue (drop-and-count when full, never blocks, never allocates); a separate thread drains it
//! into an MCAP file through the project's one MCAP writer ([`kvs_sim::mcap_json`]: JSON
//! messages, one channel, a JSON schema — plottable in Foxglove). Its chunks are closed and
//! flushed every 0.25 s, so a killed controller's log loses at most that much. Given the arm
//! ([`ArmScene`]), it also writes the arm's `/tf` tree and `/scene` (Foxglove's
//! `FrameTransforms` and `SceneUpdate`, the simulator's drawing of the arm) at
//! [`SCENE_RATE_HZ`], so the 3D panel shows what the controller's joint states say.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_queue::ArrayQueue;
use serde_json::json;

use crate::msg::{ControlCommand, ControllerStatus, MAX_JOINTS};
use crate::IpcError;

/// One tick as logged.
#[derive(Clone, Copy, Debug, Default)]
pub struct Record {
    /// The status published this tick.
    pub status: ControllerStatus,
    /// The command published this tick.
    pub command: ControlCommand,
    /// Measured joint positions (rad).
    pub q: [f64; MAX_JOINTS],
    /// Measured joint velocities (rad/s).
    pub qd: [f64; MAX_JOINTS],
}

/// The arm's `/tf` and `/scene` messages for the measured joints `q` at log time `ns`: built on
/// the logging thread (never on the tick's), from the controller's model.
pub type ArmScene = Box<dyn FnMut(&[f64], u64) -> (serde_json::Value, serde_json::Value) + Send>;

/// Rate of the controller log's `/tf` and `/scene` (Hz, of the status stamps).
pub const SCENE_RATE_HZ: f64 = 50.0;

/// [`ArmScene`] for `model`, with the camera on the tool centre point at `camera_mount`.
pub fn arm_scene<const N: usize>(
    model: kvs_core::Model<N>,
    camera_mount: kvs_core::Transform,
) -> ArmScene {
    use kvs_sim::record::{arm_scene, arm_transforms, link_names};
    let names = link_names(&model);
    let mut data = kvs_core::Data::new(&model);
    Box::new(move |q: &[f64], ns: u64| {
        let mut qv = kvs_core::nalgebra::SVector::<f64, N>::zeros();
        for (d, s) in qv.iter_mut().zip(q) {
            *d = *s;
        }
        let tfs = arm_transforms(&model, &mut data, &qv, &names, ns, &camera_mount);
        (
            json!({ "transforms": tfs }),
            json!({ "deletions": [], "entities": arm_scene(ns, &model, &names) }),
        )
    })
}

/// The logging thread and its queue.
pub struct Logger {
    queue: Arc<ArrayQueue<Record>>,
    dropped: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<u64, IpcError>>>,
}

const SCHEMA: &str = r#"{"type":"object","properties":{"t":{"type":"number"},"mode":{"type":"integer"},"mode_name":{"type":"string","enum":["idle","approach","track","hold","safe_stop"]},"position_error":{"type":"array","items":{"type":"number"}},"orientation_error":{"type":"number"},"peak_torque_ratio":{"type":"number"},"staleness":{"type":"number"},"tick_us":{"type":"number"},"tau":{"type":"array","items":{"type":"number"}},"q":{"type":"array","items":{"type":"number"}},"qd":{"type":"array","items":{"type":"number"}},"q_d":{"type":"array","items":{"type":"number"}},"qd_d":{"type":"array","items":{"type":"number"}},"counters":{"type":"object"}}}"#;

impl Logger {
    /// Starts the thread writing to `path` with a queue of `capacity` records, and the arm's
    /// `/tf` and `/scene` when `arm` is given.
    pub fn start(path: &Path, capacity: usize, arm: Option<ArmScene>) -> Result<Self, IpcError> {
        if capacity == 0 {
            return Err(IpcError::Config("log.queue must be > 0".into()));
        }
        if let Some(dir) = path.parent() {
            if !dir.as_os_str().is_empty() {
                std::fs::create_dir_all(dir)
                    .map_err(|e| IpcError::Io(format!("{}: {e}", dir.display())))?;
            }
        }
        let file =
            File::create(path).map_err(|e| IpcError::Io(format!("{}: {e}", path.display())))?;
        let queue = Arc::new(ArrayQueue::new(capacity));
        let dropped = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (q, s) = (queue.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("kvs-log".into())
            .spawn(move || write_loop(BufWriter::new(file), &q, &s, arm))
            .map_err(|e| IpcError::Io(e.to_string()))?;
        Ok(Self {
            queue,
            dropped,
            stop,
            thread: Some(thread),
        })
    }

    /// Queues a record; when the queue is full the record is dropped and counted.
    pub fn push(&self, r: Record) {
        if self.queue.push(r).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Drains the queue, closes the file and returns the number of records written.
    pub fn finish(mut self) -> Result<u64, IpcError> {
        self.stop.store(true, Ordering::Release);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| IpcError::Io("the logging thread panicked".into()))?,
            None => Ok(0),
        }
    }
}

impl Drop for Logger {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn write_loop(
    w: BufWriter<File>,
    q: &ArrayQueue<Record>,
    stop: &AtomicBool,
    mut arm: Option<ArmScene>,
) -> Result<u64, IpcError> {
    let io = |e: kvs_sim::mcap_json::McapError| IpcError::Io(e.0);
    let mut wr = kvs_sim::mcap_json::JsonMcap::new(w).map_err(io)?;
    let ch = wr
        .channel("/kvs/controller", "kvs.ControllerStatus", SCHEMA)
        .map_err(io)?;
    let scene_ch = match arm {
        Some(_) => Some((
            wr.channel(
                "/tf",
                "foxglove.FrameTransforms",
                kvs_sim::record::FRAME_TRANSFORMS_SCHEMA,
            )
            .map_err(io)?,
            wr.channel(
                "/scene",
                "foxglove.SceneUpdate",
                kvs_sim::record::SCENE_UPDATE_SCHEMA,
            )
            .map_err(io)?,
        )),
        None => None,
    };
    let scene_every_ns = (1e9 / SCENE_RATE_HZ) as u64;
    let mut next_scene_ns = 0u64;
    let mut n: u64 = 0;
    // Records carry the controller's monotonic clock; MCAP readers (Foxglove) expect log and
    // publish times as wall-clock nanoseconds since the epoch: the offset between the two
    // clocks, taken once (the JSON's `t` stays the controller's own clock).
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i128);
    let offset = wall - crate::monotonic_ns() as i128;
    let to_wall = |mono: u64| (mono as i128 + offset).clamp(0, u64::MAX as i128) as u64;
    // A chunk is closed and the file flushed every quarter second: a controller killed
    // (SIGKILL, a crash) leaves a log a reader opens, short of its last quarter second.
    let mut flushed = std::time::Instant::now();
    loop {
        let done = stop.load(Ordering::Acquire);
        if flushed.elapsed() >= Duration::from_millis(250) {
            wr.flush().map_err(io)?;
            flushed = std::time::Instant::now();
        }
        while let Some(r) = q.pop() {
            // Within a backlog too (the thread behind a loaded machine's ticks): the loss at a
            // kill stays the last quarter second of what was written, plus what was queued.
            if flushed.elapsed() >= Duration::from_millis(250) {
                wr.flush().map_err(io)?;
                flushed = std::time::Instant::now();
            }
            n += 1;
            let k = (r.command.n as usize).min(MAX_JOINTS);
            let s = &r.status;
            let v = json!({
                "t": s.header.stamp_ns as f64 * 1e-9,
                "mode": s.mode,
                "mode_name": crate::msg::mode_from_code(s.mode).name(),
                "position_error": s.position_error,
                "orientation_error": s.orientation_error,
                "peak_torque_ratio": s.peak_torque_ratio,
                "staleness": if s.staleness.is_finite() { s.staleness } else { -1.0 },
                "tick_us": s.tick_ns as f64 * 1e-3,
                "tau": &r.command.tau[..k],
                "q": &r.q[..k],
                "qd": &r.qd[..k],
                "q_d": &r.command.q_d[..k],
                "qd_d": &r.command.qd_d[..k],
                "counters": {
                    "joint_gaps": s.joint_gaps, "joint_reordered": s.joint_reordered,
                    "deadline_ticks": s.deadline_ticks, "vision_gaps": s.vision_gaps,
                    "vision_reordered": s.vision_reordered, "vision_second_writer": s.vision_second_writer, "log_dropped": s.log_dropped,
                    "bad_joint_ticks": s.bad_joint_ticks, "vision_fused": s.vision_fused,
                    "overruns": s.overruns,
                    "vision_rejected": s.vision_rejected, "fault": s.fault,
                },
            });
            // Log and publish time: when the controller sent the status (wall clock).
            let at = to_wall(s.header.send_ns);
            wr.write(ch, at, at, &v).map_err(io)?;
            if let (Some(f), Some((tf_ch, sc_ch))) = (arm.as_mut(), scene_ch) {
                if s.header.send_ns >= next_scene_ns {
                    next_scene_ns = s.header.send_ns + scene_every_ns;
                    let (tf, scene) = f(&r.q[..k], at);
                    wr.write(tf_ch, at, at, &tf).map_err(io)?;
                    wr.write(sc_ch, at, at, &scene).map_err(io)?;
                }
            }
        }
        if done {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    wr.finish().map_err(io)?;
    Ok(n)
}
