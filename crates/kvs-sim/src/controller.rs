//! The interface every controller plugs into the simulator through, the joint-space PD with
//! gravity compensation (a plant exerciser and the naive baseline's inner loop), and the adapter
//! that runs the KVS cascade.

use kvs_core::dynamics::gravity;
use kvs_core::nalgebra::{SVector, Vector3};
use kvs_core::{Data, Model, Transform};

use crate::camera::VisionMeasurement;
use crate::plant::JointMeasurement;

type V<const N: usize> = SVector<f64, N>;

/// What a controller gets each tick.
#[derive(Clone, Copy, Debug)]
pub struct ControlInput<'a, const N: usize> {
    /// Simulation time (s).
    pub t: f64,
    /// Control period (s).
    pub dt: f64,
    /// Encoder readings (motor side, and divided by the gear ratio: link side).
    pub joints: &'a JointMeasurement<N>,
    /// A vision measurement that arrived this tick, if any.
    pub vision: Option<&'a VisionMeasurement>,
    /// A camera frame captured this tick (capture time, frame) when the rendered camera leaves
    /// the detection to someone else ([`crate::rendered::RenderedCamera::detect_in_process`]).
    pub frame: Option<(f64, &'a crate::rendered::Frame)>,
}

/// The controller's target estimate, for the log.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetEstimate {
    /// Estimated grasp-frame pose, base frame.
    pub pose: Transform,
    /// Estimated linear velocity (m/s).
    pub lin_vel: Vector3<f64>,
    /// Estimated angular velocity (rad/s).
    pub ang_vel: Vector3<f64>,
}

impl TargetEstimate {
    /// The controller's estimate as the log keeps it; `None` while it is not valid.
    pub fn of(e: &kvs_core::vsdc::Estimate) -> Option<Self> {
        e.is_valid().then(|| Self {
            pose: e.pose(),
            lin_vel: e.velocity,
            ang_vel: e.angular_velocity,
        })
    }
}

/// What a controller returns each tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlOutput<const N: usize> {
    /// Torque command, link side (N·m). The plant converts nothing: `τ_motor = τ / r`.
    pub tau: V<N>,
    /// Position reference (rad), for the log.
    pub q_ref: V<N>,
    /// Velocity reference (rad/s).
    pub qd_ref: V<N>,
    /// Acceleration reference (rad/s²).
    pub qdd_ref: V<N>,
    /// Target estimate, if the controller has one.
    pub estimate: Option<TargetEstimate>,
    /// Controller-defined mode name (e.g. "approach", "track").
    pub mode: &'static str,
}

impl<const N: usize> Default for ControlOutput<N> {
    fn default() -> Self {
        Self {
            tau: V::zeros(),
            q_ref: V::zeros(),
            qd_ref: V::zeros(),
            qdd_ref: V::zeros(),
            estimate: None,
            mode: "",
        }
    }
}

/// A controller the scenario runner can drive at the control rate.
pub trait Controller<const N: usize> {
    /// Short name for logs and plots.
    fn name(&self) -> &str;
    /// Called once before the first tick with the first measurement.
    fn reset(&mut self, _t: f64, _joints: &JointMeasurement<N>) {}
    /// One control tick.
    fn update(&mut self, input: &ControlInput<'_, N>, out: &mut ControlOutput<N>);
}

/// A joint-space reference: position, velocity, acceleration at `t`.
pub type Reference<const N: usize> = Box<dyn FnMut(f64) -> (V<N>, V<N>, V<N>) + Send>;

/// `τ = G(q) + K_p (q_r − q) + K_d (q̇_r − q̇)` on the measured joint state (link side: the
/// encoders' motor-side readings divided by the gear ratio): exercises the plant, and is the
/// naive baseline's joint servo.
pub struct JointPd<const N: usize> {
    model: Model<N>,
    data: Data<N>,
    /// Proportional gains (N·m/rad).
    pub kp: [f64; N],
    /// Derivative gains (N·m·s/rad).
    pub kd: [f64; N],
    /// Add the model's gravity torque.
    pub gravity_compensation: bool,
    reference: Option<Reference<N>>,
    hold: V<N>,
}

impl<const N: usize> JointPd<N> {
    /// Holds the first measured position (or follows a reference set with
    /// [`JointPd::with_reference`]) with gains for a closed-loop bandwidth `hz` and damping ratio
    /// `zeta` on the model's mass-matrix diagonal at `q`.
    pub fn new(model: &Model<N>, q: &[f64; N], hz: f64, zeta: f64) -> Self {
        let mut data = Data::new(model);
        let m = kvs_core::dynamics::crba(model, &mut data, &V::from_column_slice(q));
        let w = core::f64::consts::TAU * hz;
        let kp = core::array::from_fn(|i| w * w * m[(i, i)]);
        let kd = core::array::from_fn(|i| 2.0 * zeta * w * m[(i, i)]);
        Self {
            model: *model,
            data,
            kp,
            kd,
            gravity_compensation: true,
            reference: None,
            hold: V::from_column_slice(q),
        }
    }

    /// Follows `reference(t)` instead of holding.
    pub fn with_reference(mut self, reference: Reference<N>) -> Self {
        self.reference = Some(reference);
        self
    }
}

impl<const N: usize> Controller<N> for JointPd<N> {
    fn name(&self) -> &str {
        "joint PD + gravity"
    }

    fn reset(&mut self, _t: f64, joints: &JointMeasurement<N>) {
        if self.reference.is_none() {
            self.hold = joints.q;
        }
    }

    fn update(&mut self, input: &ControlInput<'_, N>, out: &mut ControlOutput<N>) {
        let (qr, qdr, qddr) = match self.reference.as_mut() {
            Some(r) => r(input.t),
            None => (self.hold, V::zeros(), V::zeros()),
        };
        let q = &input.joints.q;
        let qd = &input.joints.qd;
        let mut tau = if self.gravity_compensation {
            *gravity(&self.model, &mut self.data, q)
        } else {
            V::zeros()
        };
        for i in 0..N {
            tau[i] += self.kp[i] * (qr[i] - q[i]) + self.kd[i] * (qdr[i] - qd[i]);
        }
        out.tau = tau;
        out.q_ref = qr;
        out.qd_ref = qdr;
        out.qdd_ref = qddr;
        out.estimate = None;
        out.mode = "pd";
    }
}

/// A naive vision-driven baseline for 6-DOF arms with a spherical wrist: the latest (delayed)
/// vision measurement, put in the base frame with the camera pose at its capture time, is held
/// (zero-order hold) and turned into a joint reference by inverse kinematics, low-pass filtered
/// and tracked by [`JointPd`]'s law. No latency compensation, no prediction: what the paper's
/// VSDC and KVS improve on, and a plant test until they land.
pub struct VisionIkPd {
    pd: JointPd<6>,
    mount: Transform,
    history: std::collections::VecDeque<(f64, V<6>)>,
    target: Option<Transform>,
    q_ref: V<6>,
    qd_ref: V<6>,
    filter_tau: f64,
    started: bool,
}

impl VisionIkPd {
    /// Gains as [`JointPd::new`]; `mount` is the camera in the tool frame; the joint reference is
    /// filtered with time constant `filter_tau` (s).
    pub fn new(
        model: &Model<6>,
        q0: &[f64; 6],
        mount: Transform,
        hz: f64,
        zeta: f64,
        filter_tau: f64,
    ) -> Self {
        Self {
            pd: JointPd::new(model, q0, hz, zeta),
            mount,
            history: std::collections::VecDeque::with_capacity(512),
            target: None,
            q_ref: V::from_column_slice(q0),
            qd_ref: V::zeros(),
            filter_tau: filter_tau.max(1e-3),
            started: false,
        }
    }

    fn q_at(&self, t: f64) -> Option<V<6>> {
        self.history
            .iter()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .map(|x| x.1)
    }
}

impl Controller<6> for VisionIkPd {
    fn name(&self) -> &str {
        "vision IK + joint PD (no latency compensation)"
    }

    fn reset(&mut self, _t: f64, joints: &JointMeasurement<6>) {
        self.q_ref = joints.q;
        self.qd_ref = V::zeros();
        self.history.clear();
        self.target = None;
        self.started = true;
    }

    fn update(&mut self, input: &ControlInput<'_, 6>, out: &mut ControlOutput<6>) {
        if !self.started {
            self.reset(input.t, input.joints);
        }
        self.history.push_back((input.t, input.joints.q));
        while self.history.len() > 500 {
            self.history.pop_front();
        }
        if let Some(m) = input.vision {
            if let Some(qc) = self.q_at(m.capture_time) {
                let model = &self.pd.model;
                kvs_core::kinematics::forward_kinematics(model, &mut self.pd.data, &qc);
                let tool =
                    kvs_core::kinematics::frame_pose(model, &self.pd.data, kvs_core::FrameId::Tool);
                self.target = Some(tool.compose(&self.mount).compose(&m.pose));
            }
        }
        let mut mode = "wait";
        if let Some(tgt) = &self.target {
            let near: [f64; 6] = core::array::from_fn(|i| self.q_ref[i]);
            let model = &self.pd.model;
            let ik = kvs_core::wrist::ArmWrist::new(model)
                .ok()
                .and_then(|aw| aw.inverse_kinematics(model, tgt, &near).ok());
            if let Some(q) = ik {
                let goal = V::from_column_slice(&q);
                let a = (input.dt / self.filter_tau).min(1.0);
                let new_ref = self.q_ref + (goal - self.q_ref) * a;
                self.qd_ref = (new_ref - self.q_ref) / input.dt;
                self.q_ref = new_ref;
                mode = "track";
            } else {
                self.qd_ref = V::zeros();
                mode = "unreachable";
            }
        }
        let q = &input.joints.q;
        let qd = &input.joints.qd;
        let mut tau = *gravity(&self.pd.model, &mut self.pd.data, q);
        for i in 0..6 {
            tau[i] +=
                self.pd.kp[i] * (self.q_ref[i] - q[i]) + self.pd.kd[i] * (self.qd_ref[i] - qd[i]);
        }
        out.tau = tau;
        out.q_ref = self.q_ref;
        out.qd_ref = self.qd_ref;
        out.qdd_ref = V::zeros();
        out.estimate = self.target.map(|pose| TargetEstimate {
            pose,
            lin_vel: Vector3::zeros(),
            ang_vel: Vector3::zeros(),
        });
        out.mode = mode;
    }
}

/// The kvs-core cascade controller (VSDC → KVS → DSC → RDC) driven by the simulator: the
/// measurement is handed over as the driver would (joint stamp = now, the camera's measurement
/// with its capture time), and every tick's telemetry is kept for the metrics and plots.
pub struct KvsController<const N: usize> {
    /// Boxed: the controller is 178–280 kB (the estimator's reorder history holds six whole
    /// estimator states; the optimal law's plans), too much to move around a test thread's stack.
    inner: Box<kvs_core::Controller<N>>,
    name: String,
    /// Telemetry of every tick of the last run.
    pub telemetry: Vec<kvs_core::controller::Telemetry<N>>,
    out: kvs_core::Output<N>,
    /// The optimal law's solver (the "worker": every request is solved right after the tick
    /// that made it, and its plan starts a period later).
    #[cfg(feature = "qp")]
    planner: Option<kvs_core::optimal::PlanSolver>,
    /// Wall-clock solve time of every plan (s), and the plans that failed.
    #[cfg(feature = "qp")]
    pub solve_times: Vec<f64>,
    /// Plans that did not solve.
    #[cfg(feature = "qp")]
    pub failed_plans: usize,
    /// Per solved plan: the largest `|τ|/τ̄` by the QP's torque model and by the planned
    /// joints' model evaluated step by step (what freezing `M, C, G` misses).
    #[cfg(feature = "qp")]
    pub plan_torque: Vec<[f64; 2]>,
    /// Per request: its start (s) and the planned joints' torque bound it was given (N·m).
    #[cfg(feature = "qp")]
    pub plan_bounds: Vec<(f64, [f64; kvs_core::optimal::MAX_PLANNED])>,
}

impl<const N: usize> KvsController<N> {
    /// Builds the cascade for `model` with the camera at `mount` on the tool frame.
    pub fn new(
        model: &Model<N>,
        mount: Transform,
        cfg: &kvs_core::ControllerConfig,
    ) -> Result<Self, kvs_core::controller::ControllerError> {
        let inner = Box::new(kvs_core::Controller::new(
            model,
            kvs_core::vsdc::CameraMount::EyeInHand {
                frame: kvs_core::FrameId::Tool,
                mount,
            },
            cfg,
        )?);
        #[allow(unreachable_patterns)]
        let law = match cfg.law {
            kvs_core::controller::Law::Jacobian(_) => "Jacobian KVS (3)",
            kvs_core::controller::Law::Tailored(_) => "tailored KVS (9)",
            kvs_core::controller::Law::Pose(_) => "pose KVS (3) for any arm",
            _ => "constrained-optimal KVS (10)-(13)",
        };
        let rdc = match cfg.rdc.law {
            kvs_core::rdc::RdcLaw::Robust { .. } => "robust",
            kvs_core::rdc::RdcLaw::Pid { .. } => "PID",
        };
        #[cfg(feature = "qp")]
        let planner = match cfg.law {
            kvs_core::controller::Law::Optimal { optimal, .. } => {
                kvs_core::optimal::planned_joints(model)
                    .and_then(|j| kvs_core::optimal::PlanSolver::new(&optimal, j).ok())
            }
            _ => None,
        };
        Ok(Self {
            inner,
            name: format!("VSDC + {law} + DSC + RDC ({rdc})"),
            telemetry: Vec::new(),
            out: kvs_core::Output::default(),
            #[cfg(feature = "qp")]
            planner,
            #[cfg(feature = "qp")]
            solve_times: Vec::new(),
            #[cfg(feature = "qp")]
            failed_plans: 0,
            #[cfg(feature = "qp")]
            plan_torque: Vec::new(),
            #[cfg(feature = "qp")]
            plan_bounds: Vec::new(),
        })
    }

    /// Renames the controller (for plots and logs).
    pub fn with_name(mut self, name: &str) -> Self {
        self.name = name.to_string();
        self
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &kvs_core::Controller<N> {
        &self.inner
    }

    /// The wrapped controller, mutable (engage, gains).
    pub fn inner_mut(&mut self) -> &mut kvs_core::Controller<N> {
        &mut self.inner
    }
}

impl<const N: usize> Controller<N> for KvsController<N> {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self, _t: f64, _joints: &JointMeasurement<N>) {
        self.inner.reset();
        self.telemetry.clear();
        #[cfg(feature = "qp")]
        {
            self.solve_times.clear();
            self.failed_plans = 0;
            self.plan_torque.clear();
            self.plan_bounds.clear();
        }
    }

    fn update(&mut self, input: &ControlInput<'_, N>, out: &mut ControlOutput<N>) {
        let inp = kvs_core::Input {
            t: input.t,
            q: input.joints.q,
            qd: input.joints.qd,
            joint_stamp: input.t,
            vision: input.vision.map(VisionMeasurement::to_observation).into(),
        };
        self.inner.update(&inp, &mut self.out);
        self.telemetry.push(self.out.telemetry);
        #[cfg(feature = "qp")]
        if let (Some(p), Some(req)) = (self.planner.as_mut(), self.inner.take_plan_request()) {
            self.plan_bounds.push((req.t0, req.tau_max));
            let t0 = std::time::Instant::now();
            match p.solve(&req) {
                Ok(reply) if reply.solved => {
                    self.plan_torque
                        .push([reply.peak_torque_ratio, reply.model_torque_ratio]);
                    // A refused reply counts as a failed plan.
                    if self.inner.submit_plan(&reply).is_err() {
                        self.failed_plans += 1;
                    }
                }
                _ => self.failed_plans += 1,
            }
            self.solve_times.push(t0.elapsed().as_secs_f64());
        }
        out.tau = self.out.tau;
        out.q_ref = self.out.q_d;
        out.qd_ref = self.out.qd_d;
        out.qdd_ref = self.out.qdd_d;
        out.estimate = self.out.estimate.as_ref().and_then(TargetEstimate::of);
        out.mode = self.out.telemetry.mode.name();
    }
}
