//! A scenario stepped one control tick at a time, by a caller that owns the loop: the Python
//! `kvs.sim.Env`, a policy under training, a controller outside this crate.
//!
//! [`Scenario::run`] is this loop with a [`Controller`] in it, so a run and
//! an episode driven tick by tick with the same controller are the same computation.
//!
//! [`ReferenceServo`] turns a joint velocity or position reference into a torque through
//! kvs-core's DSC and RDC, for policies that act on references rather than torques.

use kvs_core::dsc::Dsc;
use kvs_core::nalgebra::SVector;
use kvs_core::rdc::{Clipping, Rdc};
use kvs_core::{ControllerConfig, Data, Model, Transform};

use crate::camera::{CameraSensor, CaptureOutcome, VisionMeasurement};
use crate::controller::{ControlInput, ControlOutput, Controller};
use crate::plant::{JointMeasurement, Plant};
use crate::scenario::{RunLog, RunOutcome, Scenario, TickRecord};
use crate::target::{Target, TargetState};
use crate::SimError;

type V<const N: usize> = SVector<f64, N>;

/// What a controller sees at one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tick<const N: usize> {
    /// Tick index (0 at t = 0).
    pub k: usize,
    /// Simulation time (s).
    pub t: f64,
    /// Control period (s).
    pub dt: f64,
    /// The encoders' reading this tick.
    pub joints: JointMeasurement<N>,
    /// The vision measurement that arrived this tick (captured one latency ago), if any.
    pub vision: Option<VisionMeasurement>,
    /// A frame captured this tick for a detector elsewhere (its capture time; the frame is
    /// [`Episode::frame`]): the rendered camera without in-process detection.
    pub frame_at: Option<f64>,
}

/// The ground truth of the pending tick, kept for its log record.
#[derive(Clone, Copy, Debug)]
struct Pending<const N: usize> {
    tick: Tick<N>,
    truth: TargetState,
    tool: Transform,
    in_view: bool,
    capture: CaptureOutcome,
}

/// A scenario in progress: call [`Episode::tick`] for the tick's measurements, then
/// [`Episode::apply`] with the command; repeat until `tick` returns `None`.
pub struct Episode<const N: usize> {
    scenario: Scenario<N>,
    plant: Plant<N>,
    camera: CameraSensor,
    target: Target,
    k: usize,
    ticks: usize,
    pending: Option<Pending<N>>,
    records: Vec<TickRecord<N>>,
    outcome: RunOutcome,
    diverged: bool,
}

impl<const N: usize> Episode<N> {
    /// Starts `scenario` from its initial state (the scenario is copied; targets and sensors
    /// start fresh).
    pub fn new(scenario: &Scenario<N>) -> Result<Self, SimError> {
        scenario.validate()?;
        let ticks = scenario.ticks();
        Ok(Self {
            plant: Plant::new(&scenario.model, scenario.plant, &scenario.q0)?,
            camera: CameraSensor::new(scenario.camera.clone())?,
            target: scenario.target.clone(),
            scenario: scenario.clone(),
            k: 0,
            ticks,
            pending: None,
            records: Vec::with_capacity(ticks),
            outcome: RunOutcome::Completed,
            diverged: false,
        })
    }

    /// The scenario being run.
    pub fn scenario(&self) -> &Scenario<N> {
        &self.scenario
    }

    /// The plant (true state, applied torque, limits).
    pub fn plant(&self) -> &Plant<N> {
        &self.plant
    }

    /// The rendered camera's last frame (`None` without one).
    pub fn frame(&self) -> Option<&crate::rendered::Frame> {
        self.camera.rendered().map(|r| r.0)
    }

    /// Ticks the episode has in all (`duration / dt + 1`).
    pub fn len(&self) -> usize {
        self.ticks
    }

    /// Whether the scenario has no tick at all (never: t = 0 is always one).
    pub fn is_empty(&self) -> bool {
        self.ticks == 0
    }

    /// Ticks applied so far.
    pub fn ticks_done(&self) -> usize {
        self.k
    }

    /// All ticks ran, or the plant diverged.
    pub fn finished(&self) -> bool {
        self.diverged || self.k >= self.ticks
    }

    /// How the episode went so far.
    pub fn outcome(&self) -> RunOutcome {
        self.outcome
    }

    /// The records of the applied ticks.
    pub fn records(&self) -> &[TickRecord<N>] {
        &self.records
    }

    /// The measurements of the next tick (the same ones again until [`Episode::apply`] is
    /// called), or `None` when the episode is finished. Reading the encoders and the camera
    /// happens here, once per tick.
    pub fn tick(&mut self) -> Option<Tick<N>> {
        if self.finished() {
            return None;
        }
        if let Some(p) = &self.pending {
            return Some(p.tick);
        }
        let dt = self.scenario.dt;
        let t = self.k as f64 * dt;
        let joints = self.plant.measure(dt);
        let truth = self.target.state(t);
        let tool = self.plant.tool_pose();
        let cam_pose = tool.compose(&self.scenario.camera.mount);
        let in_view = self
            .camera
            .in_view(&cam_pose.inverse().transform_point(&truth.pose.trans));
        let capture = self.camera.capture(t, &tool, &truth);
        let vision = self.camera.deliver(t);
        let frame_at = self.camera.take_frame();
        let tick = Tick {
            k: self.k,
            t,
            dt,
            joints,
            vision,
            frame_at,
        };
        self.pending = Some(Pending {
            tick,
            truth,
            tool,
            in_view,
            capture,
        });
        Some(tick)
    }

    /// Applies the command of the pending tick (reading it first if [`Episode::tick`] was not
    /// called), steps the plant one period and logs the tick. A non-finite torque is not
    /// applied (zero instead) and marks the outcome [`RunOutcome::BadCommand`]; a plant that
    /// diverges ends the episode ([`RunOutcome::Diverged`]). Applying to a finished episode is
    /// an error.
    pub fn apply(&mut self, out: &ControlOutput<N>) -> Result<(), SimError> {
        if self.tick().is_none() {
            return Err(SimError::config(
                "episode",
                "finished: no tick left to apply a command to",
            ));
        }
        let Some(p) = self.pending.take() else {
            return Err(SimError::config("episode", "no pending tick"));
        };
        let (pos_error, rot_error) = kvs_core::spatial::pose_error(&p.tool, &p.truth.pose);
        // The rendered camera's detector chooses between a marker's two poses by the estimate.
        self.camera.set_prediction(out.estimate.map(|e| e.pose));
        let st = *self.plant.state();
        let step = self.plant.step(&out.tau, self.scenario.dt);
        let t = p.tick.t;
        self.records.push(TickRecord {
            t,
            q: st.q,
            qd: st.qd,
            theta: st.theta,
            q_meas: p.tick.joints.q,
            qd_meas: p.tick.joints.qd,
            tau_cmd: out.tau,
            tau_applied: *self.plant.applied_torque(),
            q_ref: out.q_ref,
            qd_ref: out.qd_ref,
            qdd_ref: out.qdd_ref,
            tool: p.tool,
            target: p.truth,
            estimate: out.estimate,
            pos_error,
            rot_error: rot_error.norm(),
            in_view: p.in_view,
            capture: p.capture,
            vision_seq: p.tick.vision.map(|m| m.seq),
            vision_capture_time: p.tick.vision.map(|m| m.capture_time),
            mode: out.mode,
        });
        self.k += 1;
        match step {
            Ok(()) => Ok(()),
            Err(SimError::Diverged) => {
                self.outcome = RunOutcome::Diverged { t };
                self.diverged = true;
                Ok(())
            }
            Err(SimError::NonFinite { .. }) => {
                if self.outcome == RunOutcome::Completed {
                    self.outcome = RunOutcome::BadCommand { t };
                }
                Ok(())
            }
            Err(e) => Err(e),
        }
    }

    /// The log of the ticks applied so far, named after `controller`.
    pub fn log(&self, controller: &str) -> RunLog<N> {
        RunLog {
            scenario: self.scenario.name.clone(),
            controller: controller.to_string(),
            dt: self.scenario.dt,
            model: self.scenario.model,
            torque_limits: *self.plant.torque_limits(),
            velocity_limits: self.scenario.model.velocity_limits(),
            records: self.records.clone(),
            camera: *self.camera.stats(),
            vision: self.camera.rendered().map(|r| *r.2),
            frames: Vec::new(),
            camera_mount: self.scenario.camera.mount,
            outcome: self.outcome,
            target_change: self.target.change_window(),
        }
    }

    /// The log, without copying the records.
    pub fn into_log(mut self, controller: &str) -> RunLog<N> {
        RunLog {
            scenario: self.scenario.name,
            controller: controller.to_string(),
            dt: self.scenario.dt,
            model: self.scenario.model,
            torque_limits: *self.plant.torque_limits(),
            velocity_limits: self.scenario.model.velocity_limits(),
            records: self.records,
            camera: *self.camera.stats(),
            vision: self.camera.rendered().map(|r| *r.2),
            frames: self.camera.take_logged_frames(),
            camera_mount: self.scenario.camera.mount,
            outcome: self.outcome,
            target_change: self.target.change_window(),
        }
    }
}

impl<const N: usize> Scenario<N> {
    /// Runs the scenario with `controller` from the initial state. The scenario itself is not
    /// changed (targets and sensors are cloned), so one scenario can be run many times.
    pub fn run(&self, controller: &mut dyn Controller<N>) -> Result<RunLog<N>, SimError> {
        let mut episode = Episode::new(self)?;
        let mut out = ControlOutput::<N>::default();
        while let Some(tick) = episode.tick() {
            if tick.k == 0 {
                controller.reset(tick.t, &tick.joints);
            }
            let frame = tick
                .frame_at
                .and_then(|at| episode.frame().map(|f| (at, f)));
            let input = ControlInput {
                t: tick.t,
                dt: tick.dt,
                joints: &tick.joints,
                vision: tick.vision.as_ref(),
                frame,
            };
            controller.update(&input, &mut out);
            episode.apply(&out)?;
        }
        Ok(episode.into_log(controller.name()))
    }
}

/// A joint reference for [`ReferenceServo`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointReference<'a> {
    /// Joint velocities (rad/s): filtered and integrated by the DSC, as the KVS law's output is.
    Velocity(&'a [f64]),
    /// Joint positions (rad): a set point the references approach with the time constant
    /// [`POSITION_TIME_CONSTANT`] (a velocity command `(p − q_d)/T` within the velocity limits,
    /// filtered by the DSC), so the RDC tracks a smooth path to it.
    Position(&'a [f64]),
}

/// Time constant of a [`JointReference::Position`] set point's approach (s).
pub const POSITION_TIME_CONSTANT: f64 = 0.1;

/// DSC + RDC of the cascade, without a KVS law: the torque that makes the joints follow a
/// reference a policy gives, with the controller's model, gains and torque limits.
pub struct ReferenceServo<const N: usize> {
    model: Model<N>,
    data: Data<N>,
    cfg: ControllerConfig,
    dsc: Dsc<N>,
    rdc: Rdc<N>,
    limits: [f64; N],
    velocity: [f64; N],
    anchored: bool,
}

impl<const N: usize> ReferenceServo<N> {
    /// A servo for `model` with the DSC, RDC and torque limits of `cfg`.
    pub fn new(model: &Model<N>, cfg: &ControllerConfig) -> Result<Self, SimError> {
        cfg.validate()
            .map_err(|_| SimError::config("config", "invalid controller configuration"))?;
        Ok(Self {
            model: *model,
            data: Data::new(model),
            cfg: *cfg,
            dsc: Dsc::default(),
            rdc: Rdc::default(),
            limits: model.link_torque_limits(),
            velocity: model.velocity_limits(),
            anchored: false,
        })
    }

    /// Forgets the references; the next step anchors them to the measured state.
    pub fn reset(&mut self) {
        self.anchored = false;
        self.rdc.reset();
    }

    /// The torque for `reference` at this tick's measurement; fills `out` (torque and
    /// references) and returns what the limits did. A reference of the wrong length is an
    /// error and leaves the state unchanged.
    pub fn step(
        &mut self,
        tick: &Tick<N>,
        reference: JointReference<'_>,
        out: &mut ControlOutput<N>,
    ) -> Result<Clipping<N>, SimError> {
        let (JointReference::Velocity(r) | JointReference::Position(r)) = reference;
        if r.len() != N {
            return Err(SimError::config(
                "action",
                "a joint reference needs one value per joint",
            ));
        }
        if r.iter().any(|x| !x.is_finite()) {
            return Err(SimError::NonFinite { what: "action" });
        }
        let (q, qd) = (&tick.joints.q, &tick.joints.qd);
        if !self.anchored {
            self.dsc.anchor(q, qd);
            self.anchored = true;
        }
        match reference {
            JointReference::Velocity(v) => {
                let cmd = V::<N>::from_column_slice(v);
                self.dsc.step(&self.cfg.dsc, tick.dt, &cmd, q);
            }
            JointReference::Position(p) => {
                let cmd = V::<N>::from_fn(|j, _| {
                    let v = (p[j] - self.dsc.q[j]) / POSITION_TIME_CONSTANT;
                    v.clamp(-self.velocity[j], self.velocity[j])
                });
                self.dsc.step(&self.cfg.dsc, tick.dt, &cmd, q);
            }
        }
        self.rdc.set_clock(tick.t);
        let clip = self.rdc.compute(
            &self.model,
            &mut self.data,
            &self.cfg.rdc,
            tick.dt,
            q,
            qd,
            &self.dsc,
            &self.limits,
            &mut out.tau,
        );
        out.q_ref = self.dsc.q;
        out.qd_ref = self.dsc.qd;
        out.qdd_ref = self.dsc.qdd;
        Ok(clip)
    }
}
