//! The controller process's logic without the process: [`ControllerNode`] takes the joint states
//! and vision measurements the bus delivered and makes each tick's command and status. The wait
//! loop ([`crate::process::run`]) only moves messages between the bus and the node, so
//! everything the process decides can be tested by calling the node.

use kvs_core::nalgebra::{Matrix3, SVector, Vector3};
use kvs_core::vsdc::{CameraMount, CameraObservation};
use kvs_core::{Controller, ControllerConfig, Input, Model, Output};

use crate::msg::{
    fault_code, mode_code, ControlCommand, ControllerStatus, Header, JointState, Operation,
    OperatorCommand, VisionMeasurement, MAX_JOINTS,
};
use crate::{IpcError, SeqTracker, SourceTrackers};

/// Most vision sources waiting at once (one slot each).
pub const MAX_SOURCES: usize = 8;

/// The controller of the process with its message bookkeeping.
pub struct ControllerNode<const N: usize> {
    /// Boxed: about 140 kB (the estimator's reorder history holds six whole estimator states).
    ctl: Box<Controller<N>>,
    out: Output<N>,
    planner: Option<crate::planner::PlanWorker>,
    joints: SeqTracker,
    vision: SourceTrackers,
    /// The newest accepted joint state not yet ticked on.
    fresh: Option<JointState>,
    /// The joint state of the last tick.
    last: Option<JointState>,
    /// The newest accepted measurement of each source not yet given to the controller, one
    /// slot per source: a source that floods overwrites its own slot only, and each tick takes
    /// the slot with the oldest capture, so no source can starve another.
    measurements: [Option<VisionMeasurement>; MAX_SOURCES],
    /// Ticks made (commands), and those the deadline guard made with an old joint state.
    pub ticks: u64,
    /// Ticks issued by the deadline guard.
    pub deadline_ticks: u64,
    /// Joint states superseded by a newer one before they were ticked on.
    pub joint_superseded: u64,
    /// Vision measurements superseded by a newer one within one tick.
    pub vision_superseded: u64,
    /// Plan replies the controller refused (malformed, non-finite, stale).
    pub plans_rejected: u64,
    /// The last tick's time (ns): the vision sources' clock for freeing silent ones.
    now_ns: u64,
    /// Tick on the joint state's stamp instead of `now_ns` (`[ipc] clock = "joint_stamp"`).
    pub joint_clock: bool,
    /// When the last fresh joint state was ticked (wall ns) and its stamp.
    fresh_at: (u64, u64),
    /// Operator commands applied, and those refused (unknown code, or an old sequence number).
    pub operator_commands: [u64; 2],
    /// The stamp of the last applied operator command (ns): each command is a new sender (one
    /// CLI call), so order is by stamp, not by sequence number.
    operator_stamp: u64,
}

impl<const N: usize> ControllerNode<N> {
    /// The node for `model` with the camera at `mount` and the controller `cfg`; the optimal
    /// law's solver starts on its own thread.
    pub fn new(
        model: &Model<N>,
        mount: CameraMount,
        cfg: &ControllerConfig,
    ) -> Result<Self, IpcError> {
        let ctl = Box::new(
            Controller::<N>::new(model, mount, cfg).map_err(|e| IpcError::Config(e.to_string()))?,
        );
        let planner = match (cfg.law, kvs_core::optimal::planned_joints(model)) {
            (kvs_core::controller::Law::Optimal { optimal, .. }, Some(j)) => Some(
                crate::planner::PlanWorker::start(&optimal, j)
                    .map_err(|e| IpcError::Config(e.to_string()))?,
            ),
            _ => None,
        };
        Ok(Self {
            ctl,
            out: Output::default(),
            planner,
            joints: SeqTracker::default(),
            vision: SourceTrackers::default(),
            fresh: None,
            last: None,
            measurements: [None; MAX_SOURCES],
            ticks: 0,
            deadline_ticks: 0,
            joint_superseded: 0,
            vision_superseded: 0,
            plans_rejected: 0,
            now_ns: 0,
            joint_clock: false,
            fresh_at: (0, 0),
            operator_commands: [0; 2],
            operator_stamp: 0,
        })
    }

    /// The controller.
    pub fn controller(&self) -> &Controller<N> {
        &self.ctl
    }

    /// The optimal law's solver thread, if the law has one.
    pub fn planner(&self) -> Option<&crate::planner::PlanWorker> {
        self.planner.as_ref()
    }

    /// The joint-state sequence counters.
    pub fn joint_tracker(&self) -> &SeqTracker {
        &self.joints
    }

    /// The vision sequence counters, per source.
    pub fn vision_tracker(&self) -> &SourceTrackers {
        &self.vision
    }

    /// A joint state from the bus; kept for the next tick if its sequence number is new (a
    /// newer one replaces it, counted). Returns whether it was kept.
    pub fn offer_joint_state(&mut self, js: JointState) -> bool {
        if !self.joints.accept(js.header.seq) {
            return false;
        }
        if self.fresh.replace(js).is_some() {
            self.joint_superseded += 1;
        }
        true
    }

    /// Whether a new joint state waits for a tick.
    pub fn has_fresh_joint_state(&self) -> bool {
        self.fresh.is_some()
    }

    /// The joint state of the last tick.
    pub fn last_joint_state(&self) -> Option<JointState> {
        self.last
    }

    /// Whether any joint state has ever arrived.
    pub fn has_joint_state(&self) -> bool {
        self.fresh.is_some() || self.last.is_some()
    }

    /// A vision measurement from the bus, if its source's sequence number is new: kept in its
    /// source's slot (a newer one from the same source replaces it, counted), given to the
    /// controller by [`Self::tick`], oldest capture first, one per tick. Beyond
    /// [`MAX_SOURCES`] sources at once, a new source's measurement is dropped (counted).
    pub fn offer_vision(&mut self, v: VisionMeasurement) {
        self.offer_vision_from(v, None);
    }

    /// [`Self::offer_vision`] with the publisher that wrote it: a second writer on a live
    /// source id is refused and counted (`Status::vision_second_writer`).
    pub fn offer_vision_from(&mut self, v: VisionMeasurement, writer: Option<u128>) {
        if !self
            .vision
            .accept_from(v.header.source, v.header.seq, self.now_ns, writer)
        {
            return;
        }
        let slot = self
            .measurements
            .iter()
            .position(|m| m.is_some_and(|m| m.header.source == v.header.source))
            .or_else(|| self.measurements.iter().position(Option::is_none));
        match slot {
            Some(i) => {
                if self.measurements[i].replace(v).is_some() {
                    self.vision_superseded += 1;
                }
            }
            None => self.vision_superseded += 1,
        }
    }

    /// The waiting measurement with the oldest capture, taken from its slot.
    fn next_measurement(&mut self) -> Option<VisionMeasurement> {
        let i = self
            .measurements
            .iter()
            .enumerate()
            .filter_map(|(i, m)| m.map(|m| (i, m.header.stamp_ns)))
            .min_by_key(|&(_, stamp)| stamp)?
            .0;
        self.measurements[i].take()
    }

    /// An operator command from the bus at `now_ns` (`CLOCK_MONOTONIC`), applied at once:
    /// engage (also clears a latched safe stop), disengage, or reset. A disengage is always
    /// applied; an engage or reset only if stamped after the last applied command and not
    /// after now (a replay, or a future stamp that would lock out every later command, is
    /// refused). Returns the operation applied, `None` for an unknown code or a refused one
    /// (counted).
    pub fn offer_operator(&mut self, cmd: &OperatorCommand, now_ns: u64) -> Option<Operation> {
        let stamp = cmd.header.stamp_ns;
        // Stamped later than now (plus a millisecond for the sender's clock read): forged or
        // broken; it may neither act nor move the replay guard.
        let plausible = stamp <= now_ns.saturating_add(1_000_000);
        let op = Operation::from_code(cmd.operation).filter(|op| match op {
            // Stopping is always safe: a disengage acts whatever its stamp, so no message (a
            // stamp near u64::MAX, a replay) can lock the operator out of stopping the arm.
            Operation::Disengage => true,
            _ => plausible && stamp > self.operator_stamp,
        });
        if op.is_some() && plausible {
            self.operator_stamp = self.operator_stamp.max(stamp);
        }
        match op {
            Some(Operation::Engage) => self.ctl.engage(),
            Some(Operation::Disengage) => self.ctl.disengage(),
            Some(Operation::Reset) => self.ctl.reset(),
            None => {
                self.operator_commands[1] += 1;
                return None;
            }
        }
        self.operator_commands[0] += 1;
        op
    }

    /// One tick at `now_ns` (`CLOCK_MONOTONIC`): on the new joint state, or, without one, on the
    /// last (the deadline guard: the controller sees the data go stale and safe-stops). The
    /// command answers the joint state's sequence number (0 for a deadline tick). `None`
    /// before any joint state arrived. The status's `tick_ns` and `log_dropped` are the
    /// caller's to fill.
    pub fn tick(&mut self, now_ns: u64) -> Option<(ControlCommand, ControllerStatus)> {
        self.now_ns = now_ns;
        let is_fresh = self.fresh.is_some();
        let js = self.fresh.take().or(self.last)?;
        self.last = Some(js);
        if !is_fresh {
            self.deadline_ticks += 1;
        }
        let vision = self.next_measurement();
        let mut q = SVector::<f64, N>::zeros();
        let mut qd = SVector::<f64, N>::zeros();
        let n = (js.n as usize).min(N);
        q.as_mut_slice()[..n].copy_from_slice(&js.q[..n]);
        qd.as_mut_slice()[..n].copy_from_slice(&js.qd[..n]);
        // A joint state of the wrong joint count is bad data: the controller safe-stops.
        let bad_n = js.n as usize != N;
        // On the joint clock, a deadline tick (no new joint state) is the last state's stamp
        // plus the wall time since it came: the data's age is what it must see.
        let t_ns = match (self.joint_clock, is_fresh) {
            (false, _) => now_ns,
            (true, true) => {
                self.fresh_at = (now_ns, js.header.stamp_ns);
                js.header.stamp_ns
            }
            (true, false) => self.fresh_at.1 + now_ns.saturating_sub(self.fresh_at.0),
        };
        let inp = Input {
            t: t_ns as f64 * 1e-9,
            q: if bad_n { SVector::repeat(f64::NAN) } else { q },
            qd,
            joint_stamp: js.header.stamp_ns as f64 * 1e-9,
            vision: vision.as_ref().map(observation).into(),
        };
        if let Some(p) = &self.planner {
            if let Some(reply) = p.poll() {
                if self.ctl.submit_plan(&reply).is_err() {
                    self.plans_rejected += 1;
                }
            }
        }
        self.ctl.update(&inp, &mut self.out);
        if let (Some(p), Some(req)) = (&self.planner, self.ctl.take_plan_request()) {
            p.submit(req);
        }
        self.ticks += 1;
        let cmd = self.command(&js, if is_fresh { js.header.seq } else { 0 });
        let status = self.status(now_ns);
        Some((cmd, status))
    }

    /// The command that ends a run at `now_ns`: the core's safe stop at the last good joint
    /// state ([`Controller::safe_stop`]: gravity hold within the safe torque fraction, flagged
    /// SafeStop), and the final status (its real stamp and counters, `final_status` 1). `None`
    /// if no joint state ever arrived.
    pub fn final_command(&mut self, now_ns: u64) -> Option<(ControlCommand, ControllerStatus)> {
        let js = self.last.or(self.fresh)?;
        self.ctl.safe_stop(&mut self.out);
        let cmd = self.command(&js, 0);
        let mut status = self.status(now_ns);
        status.final_status = 1;
        Some((cmd, status))
    }

    /// The status of the last output at `now_ns`.
    fn status(&self, now_ns: u64) -> ControllerStatus {
        let tel = &self.out.telemetry;
        let counters = self.out.estimate.map(|e| e.counters).unwrap_or_default();
        ControllerStatus {
            header: Header {
                stamp_ns: now_ns,
                ..Default::default()
            },
            mode: mode_code(tel.mode),
            joints_clipped: tel.clipping.joints_clipped,
            estimator: tel.estimator as u32,
            final_status: 0,
            position_error: tel.position_error.into(),
            orientation_error: tel.orientation_error,
            peak_torque_ratio: tel.clipping.peak_ratio,
            staleness: tel.staleness,
            tick_ns: 0,
            overruns: 0,
            ticks: self.ticks,
            joint_gaps: self.joints.gaps,
            joint_reordered: self.joints.reordered,
            deadline_ticks: self.deadline_ticks,
            vision_gaps: self.vision.gaps(),
            vision_reordered: self.vision.reordered(),
            vision_second_writer: self.vision.second_writer,
            vision_accepted: self.vision.accepted(),
            log_dropped: 0,
            bad_joint_ticks: tel.bad_joint_ticks,
            vision_fused: counters.fused,
            vision_rejected: counters.rejected,
            fault: fault_code(tel.fault),
            reserved: 0,
        }
    }

    /// The command carrying this tick's output.
    fn command(&self, js: &JointState, answers: u64) -> ControlCommand {
        let out = &self.out;
        ControlCommand {
            header: Header {
                stamp_ns: js.header.stamp_ns,
                ..Default::default()
            },
            answers,
            n: N as u32,
            mode: mode_code(out.telemetry.mode),
            tau: to_array(&out.tau),
            q_d: to_array(&out.q_d),
            qd_d: to_array(&out.qd_d),
            qdd_d: to_array(&out.qdd_d),
        }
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
        source: v.header.source,
        seq: v.header.seq,
        capture_time: v.header.stamp_ns as f64 * 1e-9,
        position: Vector3::from(v.position),
        // The position variances when the pipeline states them (a detector's, camera axes);
        // zeros: the configured noise. Bad ones (negative, NaN) reach the estimator, which
        // refuses the measurement and counts it.
        position_cov: (v.variance[..3] != [0.0; 3]).then(|| {
            Matrix3::from_diagonal(&Vector3::new(v.variance[0], v.variance[1], v.variance[2]))
        }),
        rotation: (v.has_rotation != 0)
            .then(|| Matrix3::new(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8])),
    }
}
