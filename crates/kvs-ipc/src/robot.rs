//! The simulated robot and camera on the IPC services (`kvs-robot-sim`): a
//! [`kvs_sim::Controller`] whose "controller" is another process. Each tick it waits for the
//! tick's wall-clock time, publishes the vision measurement that arrived (with its capture
//! time) and the joint state, then waits for the command answering that joint state until the
//! next tick is due. Missing commands are counted; after `lost_after` consecutive misses the
//! controller is declared lost (the time is recorded) and the joints are held with gravity
//! compensation, torque-limited — what a drive does when its controller disappears.

use std::time::Duration;

use kvs_core::dynamics::gravity;
use kvs_core::nalgebra::SVector;
use kvs_core::{Data, Model};
use kvs_sim::{ControlInput, ControlOutput, JointMeasurement};
use serde::Serialize;

use crate::msg::{
    mode_code, mode_from_code, ControlCommand, JointState, Mode, VisionMeasurement, MAX_JOINTS,
};
use crate::process::Wait;
use crate::{monotonic_ns, IpcError, Ports, Receiver, Sender};

/// What the robot side saw of the link.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LinkStats {
    /// Joint states published (ticks).
    pub ticks: u64,
    /// Commands applied in time (answering the tick's joint state).
    pub commands: u64,
    /// Ticks without a command in time.
    pub missed: u64,
    /// Commands that arrived after their tick (discarded).
    pub late: u64,
    /// Time the controller was declared lost (s, scenario time), if it was.
    pub lost_at: Option<f64>,
    /// Time of the last command applied (s, scenario time).
    pub last_command_at: Option<f64>,
    /// Every time the controller was declared lost (a stall of the machine can do it too).
    pub losses: Vec<LossEvent>,
    /// Round-trip latency, joint state sent → command received (µs): median.
    pub latency_us_median: f64,
    /// 99th percentile (µs).
    pub latency_us_p99: f64,
    /// Largest (µs).
    pub latency_us_max: f64,
    /// Commands in safe-stop mode (applied in time, or unsolicited: below).
    pub safe_stop_commands: u64,
    /// Safe-stop commands that answer no joint state (`answers` 0: the controller's final
    /// command as it stops, or its deadline guard's): applied from the tick they arrive in
    /// until a controller answers again.
    pub unsolicited_safe_stops: u64,
    /// Vision measurements published.
    pub vision_sent: u64,
    /// Camera frames published (`--vision rendered`).
    pub frames_sent: u64,
}

/// One declared loss of the controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct LossEvent {
    /// When it was declared (s, scenario time).
    pub lost_at: f64,
    /// From the last command before it to the declaration (s): the detection delay.
    pub detect_delay: f64,
    /// When commands came back (s), if they did.
    pub recovered_at: Option<f64>,
}

/// The remote-controller adapter.
pub struct Remote<const N: usize> {
    js_tx: Sender<JointState>,
    vis_tx: Sender<VisionMeasurement>,
    cmd_rx: Receiver<ControlCommand>,
    model: Model<N>,
    data: Data<N>,
    dt: f64,
    wait: Wait,
    lost_after: u64,
    lockstep: bool,
    t0_ns: u64,
    last: Option<ControlCommand>,
    consecutive_missed: u64,
    latencies_ns: Vec<u32>,
    /// Rendered frames for a vision process: the sender, the camera's latency and exposure
    /// (s), and the frames captured but not yet due (capture time, width, height, pixels).
    frames: Option<Frames>,
    /// The counters.
    pub stats: LinkStats,
}

struct Frames {
    tx: crate::frames::FrameSender,
    latency: f64,
    exposure: f64,
    queue: std::collections::VecDeque<(f64, u32, u32, Vec<u8>)>,
}

impl<const N: usize> Remote<N> {
    /// Opens the robot's ports: publishes joint states and vision, receives commands.
    pub fn new(
        ports: &Ports<'_>,
        model: &Model<N>,
        dt: f64,
        wait: Wait,
        lost_after: u64,
    ) -> Result<Self, IpcError> {
        Ok(Self {
            js_tx: ports.sender("joint_state", 1)?,
            vis_tx: ports.sender("vision", 2)?,
            cmd_rx: ports.receiver("command")?,
            model: *model,
            data: Data::new(model),
            dt,
            wait,
            lost_after: lost_after.max(1),
            lockstep: false,
            t0_ns: 0,
            last: None,
            consecutive_missed: 0,
            latencies_ns: Vec::with_capacity(1 << 20),
            frames: None,
            stats: LinkStats::default(),
        })
    }

    /// Publishes the rendered camera's frames on `<prefix>/frames` (for a vision process),
    /// each `latency` s after its capture (the camera's readout and transfer; the header
    /// carries the capture time), instead of measurements on `<prefix>/vision`.
    pub fn with_frames(
        mut self,
        ports: &Ports<'_>,
        max_bytes: usize,
        latency: f64,
        exposure: f64,
    ) -> Result<Self, IpcError> {
        self.frames = Some(Frames {
            tx: ports.frame_sender(max_bytes, 2)?,
            latency,
            exposure,
            queue: std::collections::VecDeque::with_capacity(8),
        });
        Ok(self)
    }

    /// Lockstep: wait up to 100 ms for each tick's command instead of giving up when the next
    /// tick is due (the plant then falls behind the wall clock during a stall and catches up
    /// after it). For functional tests on machines that cannot hold real time; the real-time
    /// behaviour is what the default mode and the latency bench measure.
    pub fn with_lockstep(mut self, on: bool) -> Self {
        self.lockstep = on;
        self
    }

    /// Handshake: publishes the initial joint state every millisecond until a controller answers
    /// (or `timeout` passes); returns whether one did. The scenario clock starts after it.
    pub fn connect(
        &mut self,
        joints: &JointMeasurement<N>,
        timeout: Duration,
    ) -> Result<bool, IpcError> {
        let until = monotonic_ns() + timeout.as_nanos() as u64;
        while monotonic_ns() < until {
            let seq = self.publish_joints(joints)?;
            let t_end = monotonic_ns() + 1_000_000;
            while monotonic_ns() < t_end {
                if let Some(c) = self.cmd_rx.try_recv()? {
                    if c.answers == seq {
                        self.t0_ns = monotonic_ns();
                        return Ok(true);
                    }
                }
                self.cmd_rx.wait(Duration::from_micros(200))?;
            }
        }
        Ok(false)
    }

    fn publish_joints(&mut self, j: &JointMeasurement<N>) -> Result<u64, IpcError> {
        let stamp = monotonic_ns();
        self.publish_joints_at(j, stamp)
    }

    /// The joint state stamped `stamp_ns`: the wall clock, or in lockstep the plant's own time
    /// (`t0 + t`), on which the camera's stamps are too.
    fn publish_joints_at(
        &mut self,
        j: &JointMeasurement<N>,
        stamp_ns: u64,
    ) -> Result<u64, IpcError> {
        let mut q = [0.0; MAX_JOINTS];
        let mut qd = [0.0; MAX_JOINTS];
        q[..N].copy_from_slice(j.q.as_slice());
        qd[..N].copy_from_slice(j.qd.as_slice());
        self.js_tx.send(JointState {
            header: crate::msg::Header {
                stamp_ns,
                ..Default::default()
            },
            n: N as u32,
            reserved: 0,
            q,
            qd,
            tau: [0.0; MAX_JOINTS],
        })
    }

    fn sleep_until(&self, t_ns: u64) {
        loop {
            let now = monotonic_ns();
            if now >= t_ns {
                return;
            }
            let left = t_ns - now;
            if left > 300_000 {
                std::thread::sleep(Duration::from_nanos(left - 200_000));
            } else {
                std::hint::spin_loop();
            }
        }
    }

    /// The latency percentiles, computed from the samples so far.
    pub fn finish_stats(&mut self) -> LinkStats {
        let mut l = self.latencies_ns.clone();
        l.sort_unstable();
        if !l.is_empty() {
            let at = |p: f64| l[((l.len() - 1) as f64 * p).round() as usize] as f64 * 1e-3;
            self.stats.latency_us_median = at(0.5);
            self.stats.latency_us_p99 = at(0.99);
            self.stats.latency_us_max = at(1.0);
        }
        self.stats.clone()
    }

    fn tick(
        &mut self,
        input: &ControlInput<'_, N>,
        out: &mut ControlOutput<N>,
    ) -> Result<(), IpcError> {
        let due = self.t0_ns + (input.t * 1e9) as u64;
        self.sleep_until(due);
        if let Some(f) = self.frames.as_mut() {
            if let Some((at, frame)) = input.frame {
                // At most 8 in flight (8 × 33 ms of latency); the oldest goes first.
                if f.queue.len() == 8 {
                    f.queue.pop_front();
                }
                f.queue
                    .push_back((at, frame.width, frame.height, frame.pixels.clone()));
            }
            while f
                .queue
                .front()
                .is_some_and(|q| q.0 + f.latency <= input.t + 5e-7)
            {
                let Some((at, w, h, px)) = f.queue.pop_front() else {
                    break;
                };
                let stamp = self.t0_ns + (at * 1e9) as u64;
                f.tx.send_with(w, h, stamp, (f.exposure * 1e9) as u64, |dst| {
                    dst.copy_from_slice(&px)
                })?;
                self.stats.frames_sent += 1;
            }
        }
        if let Some(v) = input.vision {
            let r = v.pose.rot;
            let mut rot = [0.0; 9];
            for k in 0..9 {
                rot[k] = r[(k / 3, k % 3)];
            }
            self.vis_tx.send(VisionMeasurement {
                header: crate::msg::Header {
                    stamp_ns: self.t0_ns + (v.capture_time * 1e9) as u64,
                    ..Default::default()
                },
                position: v.pose.trans.into(),
                rotation: rot,
                has_rotation: 1,
                reserved: 0,
                quality: 1.0,
                variance: [0.0; 6],
            })?;
            self.stats.vision_sent += 1;
        }
        let seq = if self.lockstep {
            self.publish_joints_at(input.joints, due)?
        } else {
            self.publish_joints(input.joints)?
        };
        let sent = monotonic_ns();
        self.stats.ticks += 1;
        let give_up = if self.lockstep {
            sent + 100_000_000
        } else {
            due + (self.dt * 0.9e9) as u64
        };
        let mut got: Option<ControlCommand> = None;
        loop {
            while let Some(c) = self.cmd_rx.try_recv()? {
                if c.answers == seq {
                    got = Some(c);
                } else if c.answers == 0 && c.mode == mode_code(Mode::SafeStop) {
                    // The controller says stop without a joint state to answer (it is
                    // shutting down): hold its safe stop rather than the last tracking torque.
                    self.stats.safe_stop_commands += 1;
                    self.stats.unsolicited_safe_stops += 1;
                    self.last = Some(c);
                } else if c.answers != 0 {
                    self.stats.late += 1;
                }
            }
            if got.is_some() {
                break;
            }
            let now = monotonic_ns();
            if now >= give_up {
                break;
            }
            match self.wait {
                Wait::Event => {
                    self.cmd_rx.wait(Duration::from_nanos(give_up - now))?;
                }
                _ => std::hint::spin_loop(),
            }
        }
        match got {
            Some(c) => {
                let lat = monotonic_ns() - sent;
                self.latencies_ns.push(lat.min(u64::from(u32::MAX)) as u32);
                self.stats.commands += 1;
                self.stats.last_command_at = Some(input.t);
                if c.mode == mode_code(Mode::SafeStop) {
                    self.stats.safe_stop_commands += 1;
                }
                if self.consecutive_missed >= self.lost_after {
                    if let Some(e) = self.stats.losses.last_mut() {
                        e.recovered_at = Some(input.t);
                    }
                }
                self.consecutive_missed = 0;
                self.last = Some(c);
            }
            None => {
                self.stats.missed += 1;
                self.consecutive_missed += 1;
                if self.consecutive_missed == self.lost_after {
                    self.stats.lost_at.get_or_insert(input.t);
                    self.stats.losses.push(LossEvent {
                        lost_at: input.t,
                        detect_delay: self.stats.last_command_at.map_or(0.0, |t| input.t - t),
                        recovered_at: None,
                    });
                }
            }
        }
        if self.consecutive_missed >= self.lost_after {
            // Controller lost: gravity hold, half the torque limits.
            let g = *gravity(&self.model, &mut self.data, &input.joints.q);
            let lim = self.model.link_torque_limits();
            out.tau = SVector::from_fn(|i, _| g[i].clamp(-0.5 * lim[i], 0.5 * lim[i]));
            out.mode = "lost";
        } else if let Some(c) = &self.last {
            out.tau = SVector::from_column_slice(&c.tau[..N]);
            out.q_ref = SVector::from_column_slice(&c.q_d[..N]);
            out.qd_ref = SVector::from_column_slice(&c.qd_d[..N]);
            out.qdd_ref = SVector::from_column_slice(&c.qdd_d[..N]);
            out.mode = mode_from_code(c.mode).name();
        }
        Ok(())
    }
}

impl<const N: usize> kvs_sim::Controller<N> for Remote<N> {
    fn name(&self) -> &str {
        "kvs-controller over iceoryx2"
    }

    fn update(&mut self, input: &ControlInput<'_, N>, out: &mut ControlOutput<N>) {
        if let Err(e) = self.tick(input, out) {
            eprintln!(
                "kvs-robot-sim: transport error at t = {:.3} s: {e}",
                input.t
            );
            self.stats.missed += 1;
        }
    }
}
