//! The simulated robot: articulated-body forward dynamics with the effects a controller's model
//! does not contain (flexible joints, friction and inertia mismatch, torque saturation, actuation
//! delay, encoder quantisation and noise), integrated by fixed-step RK4 with substeps.
//!
//! Units: link (joint) side unless a name says `motor`: q in rad, τ in N·m. The controller model
//! ([`Model`]) gives the nominal drive (gear ratio, rotor inertia, friction, motor torque limits);
//! [`PlantConfig`] says how the simulated robot differs from it.
//!
//! ## Flexible joints
//! With [`FlexibleJoints`] on, each joint is the classic two-mass model (Spong 1987): the motor
//! (reflected inertia `B = r² J_m`, link-side angle `θ`) drives the link through a gear spring and
//! damper, `τ_s = K (θ − q) + D (θ̇ − q̇)`:
//!
//! ```text
//! M(q) q̈ + C(q, q̇) q̇ + G(q) = τ_s                 (links, ABA without rotor inertia)
//! B θ̈ + F(θ̇) + τ_s           = τ                    (motors; friction acts on the motor side)
//! ```
//!
//! The encoder sits on the motor, so the measured position is `θ`, not `q`: a controller sees the
//! link only through the spring, which is the robustness test the paper's simulator is built for.
//!
//! ## Friction
//! Coulomb friction is smoothed as `f_c tanh(q̇ / v_s)` ([`PlantConfig::friction_smoothing`]) so
//! the right-hand side is Lipschitz and RK4 keeps its order; `v_s` defaults to 0.05 rad/s.

use kvs_core::dynamics::{aba, crba, gravity};
use kvs_core::nalgebra::{SVector, Vector3};
use kvs_core::{Data, Drive, FrameId, Model, SpatialInertia, Transform};

use crate::rng::Rng;
use crate::SimError;

type V<const N: usize> = SVector<f64, N>;

/// Per-joint spring–damper between motor and link (link side).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlexibleJoints<const N: usize> {
    /// Gear stiffness `K` (N·m/rad), > 0.
    pub stiffness: [f64; N],
    /// Gear damping `D` (N·m·s/rad), ≥ 0.
    pub damping: [f64; N],
}

impl<const N: usize> FlexibleJoints<N> {
    /// Stiffness from a locked-motor natural frequency `hz` of each joint at configuration `q`:
    /// `K_i = (2π f)² M_ii(q)` with `M` the link mass matrix (rotor inertia excluded), and damping
    /// for damping ratio `zeta`: `D_i = 2 ζ √(K_i M_ii)`. Typical indirect-drive arms: 10–30 Hz.
    pub fn from_frequency(model: &Model<N>, q: &[f64; N], hz: f64, zeta: f64) -> Self {
        let links = without_drives(model);
        let mut d = Data::new(&links);
        let m = crba(&links, &mut d, &V::from_column_slice(q));
        let w = core::f64::consts::TAU * hz;
        let mut stiffness = [0.0; N];
        let mut damping = [0.0; N];
        for i in 0..N {
            let mii = m[(i, i)].max(1e-9);
            stiffness[i] = w * w * mii;
            damping[i] = 2.0 * zeta * (stiffness[i] * mii).sqrt();
        }
        Self { stiffness, damping }
    }

    /// Raises each joint's stiffness so the joint's full link torque winds the gear up by at most
    /// `max_windup` (rad), keeping each joint's damping ratio. A single locked-motor frequency
    /// over all joints makes the light wrist joints absurdly soft (a 15 Hz J6 of the M-16iB-like
    /// model is 15 N·m/rad: 1 N·m of command twists it by 4°), which no industrial reducer is.
    pub fn with_windup_floor(mut self, model: &Model<N>, q: &[f64; N], max_windup: f64) -> Self {
        let links = without_drives(model);
        let mut d = Data::new(&links);
        let m = crba(&links, &mut d, &V::from_column_slice(q));
        let limits = model.link_torque_limits();
        for i in 0..N {
            let floor = limits[i] / max_windup;
            if floor.is_finite() && floor > self.stiffness[i] {
                let mii = m[(i, i)].max(1e-9);
                let zeta = self.damping[i] / (2.0 * (self.stiffness[i] * mii).sqrt());
                self.stiffness[i] = floor;
                self.damping[i] = 2.0 * zeta * (floor * mii).sqrt();
            }
        }
        self
    }
}

/// How the simulated friction relates to the controller model's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FrictionTruth<const N: usize> {
    /// The model's viscous and Coulomb coefficients.
    AsModel,
    /// The model's coefficients scaled (e.g. 1.5 and 0.7: the model is wrong by that much).
    Scaled {
        /// Factor on viscous friction.
        viscous: f64,
        /// Factor on Coulomb friction.
        coulomb: f64,
    },
    /// Explicit coefficients (link side): viscous N·m·s/rad, Coulomb N·m.
    Explicit {
        /// Viscous coefficients.
        viscous: [f64; N],
        /// Coulomb coefficients.
        coulomb: [f64; N],
    },
    /// No friction at all.
    None,
}

/// A point-mass-with-inertia payload carried at the tool frame, unknown to the controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Payload {
    /// Mass (kg), ≥ 0.
    pub mass: f64,
    /// Centre of mass in the tool frame (m).
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, tool axes (kg·m²), diagonal.
    pub inertia_diag: Vector3<f64>,
}

/// Encoder on the motor shaft.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Encoder {
    /// Counts per motor revolution; `None` = ideal (no quantisation).
    pub counts_per_rev: Option<u32>,
    /// Position noise, motor side, standard deviation (rad).
    pub position_noise: f64,
    /// Velocity noise, motor side, standard deviation (rad/s).
    pub velocity_noise: f64,
    /// Velocity by backward difference of the (quantised) positions, as drives do, instead of the
    /// true motor velocity plus noise.
    pub velocity_by_difference: bool,
}

impl Default for Encoder {
    fn default() -> Self {
        Self {
            counts_per_rev: None,
            position_noise: 0.0,
            velocity_noise: 0.0,
            velocity_by_difference: false,
        }
    }
}

/// What the simulated robot does that the controller's model does not. Every option is off in
/// [`PlantConfig::ideal`]; [`PlantConfig::paper`] turns on what the paper's simulator has.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantConfig<const N: usize> {
    /// RK4 steps per control period (≥ 1). One step per 1 ms is accurate to ~1e-7 rad over 0.3 s
    /// for the paper plant (see the `rk4_converges_at_fourth_order` test); raise it for stiffer
    /// joints (coupled modes above ~100 Hz) or longer control periods.
    pub substeps: usize,
    /// Gear spring–damper between motor and link; `None` = rigid joints.
    pub flexible: Option<FlexibleJoints<N>>,
    /// Simulated friction.
    pub friction: FrictionTruth<N>,
    /// Velocity scale of the Coulomb smoothing `tanh(q̇ / v_s)` (rad/s), > 0.
    pub friction_smoothing: f64,
    /// Factor on each link's inertia (mass, first moment and rotational inertia together; 1 = exact).
    pub inertia_scale: [f64; N],
    /// Payload at the tool the controller does not know about.
    pub payload: Option<Payload>,
    /// Clip the applied torque at the motor torque limits (`r τ_max,motor` link side).
    pub saturate: bool,
    /// Apply each command one control period late (the command of tick k acts during tick k + 1).
    pub actuation_delay: bool,
    /// Encoder model.
    pub encoder: Encoder,
    /// Seed of the encoder noise.
    pub seed: u64,
}

impl<const N: usize> PlantConfig<N> {
    /// Rigid, exact model, no saturation, no delay, ideal encoder; friction as the model says.
    pub fn ideal() -> Self {
        Self {
            substeps: 1,
            flexible: None,
            friction: FrictionTruth::AsModel,
            friction_smoothing: 0.05,
            inertia_scale: [1.0; N],
            payload: None,
            saturate: false,
            actuation_delay: false,
            encoder: Encoder::default(),
            seed: 1,
        }
    }

    /// The paper's high-fidelity plant for `model` at configuration `q0`: flexible joints at
    /// 15 Hz locked-motor frequency and 5 % damping, stiffened where the full link torque would
    /// wind a joint up by more than 0.05 rad (the wrist; see
    /// [`FlexibleJoints::with_windup_floor`]), friction 30 % above the model's viscous and
    /// 20 % below its Coulomb, 5 % inertia error, saturation at the motor limits, one-sample delay,
    /// a 2¹⁷-count encoder.
    pub fn paper(model: &Model<N>, q0: &[f64; N]) -> Self {
        Self {
            flexible: Some(
                FlexibleJoints::from_frequency(model, q0, 15.0, 0.05)
                    .with_windup_floor(model, q0, 0.05),
            ),
            friction: FrictionTruth::Scaled {
                viscous: 1.3,
                coulomb: 0.8,
            },
            inertia_scale: [1.05; N],
            saturate: true,
            actuation_delay: true,
            encoder: Encoder {
                counts_per_rev: Some(1 << 17),
                ..Encoder::default()
            },
            ..Self::ideal()
        }
    }

    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: &'static str, reason: &'static str| Err(SimError::config(field, reason));
        let bad_i = |field: &'static str, reason: &'static str, i: usize| {
            Err(SimError::Config {
                field,
                reason,
                index: Some(i),
            })
        };
        if self.substeps == 0 || self.substeps > 10_000 {
            return bad("substeps", "must be in 1..=10000");
        }
        if !(self.friction_smoothing.is_finite() && self.friction_smoothing > 0.0) {
            return bad("friction_smoothing", "must be finite and > 0");
        }
        for i in 0..N {
            let s = self.inertia_scale[i];
            if !(s.is_finite() && s > 0.0) {
                return bad_i("inertia_scale", "must be finite and > 0", i);
            }
        }
        if let Some(f) = &self.flexible {
            for i in 0..N {
                if !(f.stiffness[i].is_finite() && f.stiffness[i] > 0.0) {
                    return bad_i("flexible.stiffness", "must be finite and > 0", i);
                }
                if !(f.damping[i].is_finite() && f.damping[i] >= 0.0) {
                    return bad_i("flexible.damping", "must be finite and >= 0", i);
                }
            }
        }
        match &self.friction {
            FrictionTruth::Scaled { viscous, coulomb } => {
                if !(viscous.is_finite()
                    && *viscous >= 0.0
                    && coulomb.is_finite()
                    && *coulomb >= 0.0)
                {
                    return bad("friction", "scale factors must be finite and >= 0");
                }
            }
            FrictionTruth::Explicit { viscous, coulomb } => {
                for i in 0..N {
                    if !(viscous[i].is_finite()
                        && viscous[i] >= 0.0
                        && coulomb[i].is_finite()
                        && coulomb[i] >= 0.0)
                    {
                        return bad_i("friction", "coefficients must be finite and >= 0", i);
                    }
                }
            }
            FrictionTruth::AsModel | FrictionTruth::None => {}
        }
        if let Some(p) = &self.payload {
            let ok = p.mass.is_finite()
                && p.mass >= 0.0
                && p.com.iter().all(|x| x.is_finite())
                && p.inertia_diag.iter().all(|x| x.is_finite() && *x >= 0.0);
            if !ok {
                return bad(
                    "payload",
                    "mass, com and inertia must be finite, mass and inertia >= 0",
                );
            }
        }
        let e = &self.encoder;
        if e.counts_per_rev == Some(0) {
            return bad("encoder.counts_per_rev", "must be > 0");
        }
        if !(e.position_noise.is_finite() && e.position_noise >= 0.0) {
            return bad("encoder.position_noise", "must be finite and >= 0");
        }
        if !(e.velocity_noise.is_finite() && e.velocity_noise >= 0.0) {
            return bad("encoder.velocity_noise", "must be finite and >= 0");
        }
        Ok(())
    }
}

/// What the drives report each tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointMeasurement<const N: usize> {
    /// Motor-shaft angle (rad, motor side): `r θ` (flexible) or `r q` (rigid), quantised and noisy.
    pub q_motor: V<N>,
    /// Motor-shaft velocity (rad/s, motor side).
    pub qd_motor: V<N>,
    /// `q_motor / r`: the joint angle as the controller sees it (rad, link side).
    pub q: V<N>,
    /// `qd_motor / r` (rad/s, link side).
    pub qd: V<N>,
}

/// The true (unmeasured) state of the plant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantState<const N: usize> {
    /// Link angles (rad).
    pub q: V<N>,
    /// Link velocities (rad/s).
    pub qd: V<N>,
    /// Motor angles, link side (rad); equal to `q` with rigid joints.
    pub theta: V<N>,
    /// Motor velocities, link side (rad/s).
    pub thetad: V<N>,
}

/// The simulated robot.
#[derive(Clone, Debug)]
pub struct Plant<const N: usize> {
    cfg: PlantConfig<N>,
    /// Links as simulated: inertia errors and payload applied; drives stripped (friction handled
    /// here, rotor inertia kept in the rigid case only).
    truth: Model<N>,
    data: Data<N>,
    state: PlantState<N>,
    gear: [f64; N],
    rotor: [f64; N],
    viscous: [f64; N],
    coulomb: [f64; N],
    limit: [f64; N],
    pending: V<N>,
    applied: V<N>,
    prev_q_motor: Option<V<N>>,
    rng: Rng,
}

/// The model with friction removed from every drive and, optionally, rotor inertia too.
fn without_drives<const N: usize>(model: &Model<N>) -> Model<N> {
    strip(model, true)
}

fn strip<const N: usize>(model: &Model<N>, drop_rotor: bool) -> Model<N> {
    let mut m = *model;
    for i in 0..N {
        let d = m.joint(i).drive;
        let nd = Drive {
            viscous: 0.0,
            coulomb: 0.0,
            rotor_inertia: if drop_rotor { 0.0 } else { d.rotor_inertia },
            ..d
        };
        // Zero friction and rotor inertia are always valid.
        m = m.with_drive(i, nd).unwrap_or(m);
    }
    m
}

impl<const N: usize> Plant<N> {
    /// A plant for the controller model `model` as changed by `cfg`, at rest at `q0` (rad).
    ///
    /// With flexible joints the motors start deflected by `K⁻¹ G(q0)`, so the robot is in static
    /// equilibrium when the controller holds gravity.
    pub fn new(model: &Model<N>, cfg: PlantConfig<N>, q0: &[f64; N]) -> Result<Self, SimError> {
        cfg.validate()?;
        if q0.iter().any(|x| !x.is_finite()) {
            return Err(SimError::NonFinite { what: "q0" });
        }
        let mut truth = strip(model, cfg.flexible.is_some());
        for i in 0..N {
            let s = cfg.inertia_scale[i];
            let li = truth.link(i).inertia;
            let scaled = SpatialInertia {
                mass: li.mass * s,
                h: li.h * s,
                i_o: li.i_o * s,
            };
            truth = truth.with_link_inertia(i, scaled)?;
        }
        if let Some(p) = &cfg.payload {
            if N > 0 && p.mass > 0.0 {
                let tool: &Transform = truth.tool();
                let i_com = tool.rot
                    * kvs_core::nalgebra::Matrix3::from_diagonal(&p.inertia_diag)
                    * tool.rot.transpose();
                let pay = SpatialInertia::from_com(p.mass, tool.transform_point(&p.com), i_com);
                let last = truth.link(N - 1).inertia;
                truth = truth.with_link_inertia(N - 1, last.add(&pay))?;
            }
        }
        let mut gear = [1.0; N];
        let mut rotor = [0.0; N];
        let mut viscous = [0.0; N];
        let mut coulomb = [0.0; N];
        let mut limit = [f64::INFINITY; N];
        for i in 0..N {
            let d = model.joint(i).drive;
            gear[i] = d.gear_ratio;
            rotor[i] = d.armature();
            limit[i] = d.link_torque_limit();
            let (v, c) = match cfg.friction {
                FrictionTruth::AsModel => (d.viscous, d.coulomb),
                FrictionTruth::Scaled { viscous, coulomb } => {
                    (d.viscous * viscous, d.coulomb * coulomb)
                }
                FrictionTruth::Explicit {
                    viscous: vs,
                    coulomb: cs,
                } => (vs[i], cs[i]),
                FrictionTruth::None => (0.0, 0.0),
            };
            viscous[i] = v;
            coulomb[i] = c;
            if cfg.flexible.is_some() && rotor[i] <= 0.0 {
                return Err(SimError::Config {
                    field: "flexible",
                    reason: "a flexible joint needs a motor with rotor inertia > 0 in the model",
                    index: Some(i),
                });
            }
        }
        let q = V::from_column_slice(q0);
        let mut data = Data::new(&truth);
        let theta = match &cfg.flexible {
            Some(f) => {
                let g = gravity(&truth, &mut data, &q);
                V::from_fn(|i, _| q[i] + g[i] / f.stiffness[i])
            }
            None => q,
        };
        Ok(Self {
            cfg,
            truth,
            data,
            state: PlantState {
                q,
                qd: V::zeros(),
                theta,
                thetad: V::zeros(),
            },
            gear,
            rotor,
            viscous,
            coulomb,
            limit,
            pending: V::zeros(),
            applied: V::zeros(),
            prev_q_motor: None,
            rng: Rng::new(cfg.seed),
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &PlantConfig<N> {
        &self.cfg
    }

    /// The links as simulated (inertia errors and payload applied, friction removed).
    pub fn truth_model(&self) -> &Model<N> {
        &self.truth
    }

    /// The true state.
    pub fn state(&self) -> &PlantState<N> {
        &self.state
    }

    /// Sets the true state (velocities too); motors follow the links when joints are rigid.
    pub fn set_state(&mut self, state: PlantState<N>) -> Result<(), SimError> {
        let all = [state.q, state.qd, state.theta, state.thetad];
        if all.iter().any(|v| v.iter().any(|x| !x.is_finite())) {
            return Err(SimError::NonFinite {
                what: "plant state",
            });
        }
        self.state = state;
        if self.cfg.flexible.is_none() {
            self.state.theta = state.q;
            self.state.thetad = state.qd;
        }
        self.prev_q_motor = None;
        Ok(())
    }

    /// The torque applied during the last [`Plant::step`] (link side, after delay and saturation).
    pub fn applied_torque(&self) -> &V<N> {
        &self.applied
    }

    /// Link-side torque limits `r τ_max,motor` (N·m).
    pub fn torque_limits(&self) -> &[f64; N] {
        &self.limit
    }

    /// Encoder readings of the current state. Each call draws fresh noise; call once per tick.
    pub fn measure(&mut self, dt: f64) -> JointMeasurement<N> {
        let e = self.cfg.encoder;
        let mut q_motor = V::zeros();
        let mut qd_motor = V::zeros();
        for i in 0..N {
            let mut x = self.state.theta[i] * self.gear[i];
            if let Some(c) = e.counts_per_rev {
                let res = core::f64::consts::TAU / f64::from(c);
                x = (x / res).round() * res;
            }
            q_motor[i] = x + self.rng.gauss(e.position_noise);
        }
        for i in 0..N {
            qd_motor[i] = if e.velocity_by_difference {
                match &self.prev_q_motor {
                    Some(p) if dt > 0.0 => (q_motor[i] - p[i]) / dt,
                    _ => self.state.thetad[i] * self.gear[i],
                }
            } else {
                self.state.thetad[i] * self.gear[i] + self.rng.gauss(e.velocity_noise)
            };
        }
        self.prev_q_motor = Some(q_motor);
        JointMeasurement {
            q_motor,
            qd_motor,
            q: V::from_fn(|i, _| q_motor[i] / self.gear[i]),
            qd: V::from_fn(|i, _| qd_motor[i] / self.gear[i]),
        }
    }

    #[inline]
    fn friction(&self, i: usize, v: f64) -> f64 {
        self.viscous[i] * v + self.coulomb[i] * (v / self.cfg.friction_smoothing).tanh()
    }

    /// Time derivative of the state under link-side drive torque `tau`.
    fn derivative(&mut self, s: &PlantState<N>, tau: &V<N>) -> PlantState<N> {
        match &self.cfg.flexible {
            None => {
                let mut t = *tau;
                for i in 0..N {
                    t[i] -= self.friction(i, s.qd[i]);
                }
                let qdd = *aba(&self.truth, &mut self.data, &s.q, &s.qd, &t);
                PlantState {
                    q: s.qd,
                    qd: qdd,
                    theta: s.qd,
                    thetad: qdd,
                }
            }
            Some(f) => {
                let mut ts = V::zeros();
                for i in 0..N {
                    ts[i] = f.stiffness[i] * (s.theta[i] - s.q[i])
                        + f.damping[i] * (s.thetad[i] - s.qd[i]);
                }
                let mut thdd = V::zeros();
                for i in 0..N {
                    thdd[i] = (tau[i] - ts[i] - self.friction(i, s.thetad[i])) / self.rotor[i];
                }
                let qdd = *aba(&self.truth, &mut self.data, &s.q, &s.qd, &ts);
                PlantState {
                    q: s.qd,
                    qd: qdd,
                    theta: s.thetad,
                    thetad: thdd,
                }
            }
        }
    }

    /// Advances one control period `dt` (s) under the commanded link-side torque `tau_cmd` (N·m).
    ///
    /// A non-finite command is replaced by zero torque for the period and reported as an error
    /// (the state is unchanged in value, time still advances by `dt`).
    pub fn step(&mut self, tau_cmd: &V<N>, dt: f64) -> Result<(), SimError> {
        let cmd_ok = tau_cmd.iter().all(|x| x.is_finite());
        let cmd = if cmd_ok { *tau_cmd } else { V::zeros() };
        let mut tau = if self.cfg.actuation_delay {
            core::mem::replace(&mut self.pending, cmd)
        } else {
            cmd
        };
        if self.cfg.saturate {
            for i in 0..N {
                tau[i] = tau[i].clamp(-self.limit[i], self.limit[i]);
            }
        }
        self.applied = tau;
        let before = self.state;
        let h = dt / self.cfg.substeps as f64;
        for _ in 0..self.cfg.substeps {
            let s0 = self.state;
            let k1 = self.derivative(&s0, &tau);
            let k2 = self.derivative(&axpy(&s0, &k1, h * 0.5), &tau);
            let k3 = self.derivative(&axpy(&s0, &k2, h * 0.5), &tau);
            let k4 = self.derivative(&axpy(&s0, &k3, h), &tau);
            let w = h / 6.0;
            let mut s = s0;
            s.q += (k1.q + (k2.q + k3.q) * 2.0 + k4.q) * w;
            s.qd += (k1.qd + (k2.qd + k3.qd) * 2.0 + k4.qd) * w;
            if self.cfg.flexible.is_some() {
                s.theta += (k1.theta + (k2.theta + k3.theta) * 2.0 + k4.theta) * w;
                s.thetad += (k1.thetad + (k2.thetad + k3.thetad) * 2.0 + k4.thetad) * w;
            } else {
                s.theta = s.q;
                s.thetad = s.qd;
            }
            self.state = s;
        }
        let st = &self.state;
        if [st.q, st.qd, st.theta, st.thetad]
            .iter()
            .any(|v| v.iter().any(|x| !x.is_finite()))
        {
            self.state = before;
            return Err(SimError::Diverged);
        }
        if !cmd_ok {
            return Err(SimError::NonFinite {
                what: "torque command",
            });
        }
        Ok(())
    }

    /// Pose of the tool in the base frame at the true link angles, by the model's kinematics.
    pub fn tool_pose(&mut self) -> Transform {
        kvs_core::kinematics::forward_kinematics(&self.truth, &mut self.data, &self.state.q);
        kvs_core::kinematics::frame_pose(&self.truth, &self.data, FrameId::Tool)
    }
}

#[inline]
fn axpy<const N: usize>(s: &PlantState<N>, k: &PlantState<N>, h: f64) -> PlantState<N> {
    PlantState {
        q: s.q + k.q * h,
        qd: s.qd + k.qd * h,
        theta: s.theta + k.theta * h,
        thetad: s.thetad + k.thetad * h,
    }
}
