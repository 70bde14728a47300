//! The randomized case family ([`super::Case::Random`]): per seed, a workpiece on a pendulum of
//! drawn frequency (and so rope length), swing and phase, a change of motion at a drawn instant
//! (none, a catch, a push or a release), and a camera of drawn rate, latency and noise — the case
//! to tune against, since no list of its cases can be learnt. A draw that a rigid arm could not
//! follow within its limits (inverse dynamics along the true path, [`feasibility`]) is reported
//! as infeasible, not as a failure.
//!
//! The ranges ([`RANGES`]) span what the camera resolves and the arm can reach: swings from a
//! slow conveyor hook (0.15 Hz, an 11 m rope) to a short hanger (1.2 Hz, 17 cm), arcs of 5–50 cm
//! at the workpiece, cameras from 15 Hz with 100 ms of latency and 3 mm of noise to 60 Hz with
//! 20 ms and 0.5 mm.

use kvs_core::dynamics::rnea;
use kvs_core::nalgebra::{SVector, Vector3};
use kvs_core::Data;

use crate::rng::Rng;
use crate::scenario::{inverse_kinematics_6, Scenario};
use crate::target::MotionChange;
use crate::SimError;

/// The ranges the family draws from (uniform unless said).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ranges {
    /// Swing frequency (Hz), log-uniform.
    pub frequency_hz: [f64; 2],
    /// Arc amplitude at the rope's end (m); the angle is capped at `max_angle`.
    pub arc: [f64; 2],
    /// Largest swing angle (rad).
    pub max_angle: f64,
    /// When the motion changes (s).
    pub change_at: [f64; 2],
    /// How long a catch or a push takes (s).
    pub change_duration: [f64; 2],
    /// A push's change of rate, as a fraction of the swing's peak rate (either sign).
    pub push: [f64; 2],
    /// Camera rate (Hz).
    pub camera_hz: [f64; 2],
    /// Camera latency (s).
    pub latency: [f64; 2],
    /// Camera position noise per axis (m).
    pub position_noise: [f64; 2],
    /// Camera orientation noise per axis (rad).
    pub orientation_noise: [f64; 2],
    /// Fraction of the limits (torque and velocity) a rigid arm may need along the true path
    /// for the draw to be feasible: the rest is the feedback's.
    pub feasible_fraction: f64,
}

/// The family's ranges.
pub const RANGES: Ranges = Ranges {
    frequency_hz: [0.15, 1.2],
    arc: [0.05, 0.5],
    max_angle: 0.7,
    change_at: [3.0, 5.0],
    change_duration: [0.15, 0.3],
    push: [0.3, 1.0],
    camera_hz: [15.0, 60.0],
    latency: [0.02, 0.1],
    position_noise: [0.5e-3, 3e-3],
    orientation_noise: [
        0.1 * core::f64::consts::PI / 180.0,
        0.6 * core::f64::consts::PI / 180.0,
    ],
    feasible_fraction: 0.9,
};

/// A draw's change of motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ChangeKind {
    /// Swings on.
    None,
    /// Caught and held.
    Stop,
    /// Pushed.
    Push,
    /// Held, then let go.
    Release,
}

/// One draw of the family.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Draw {
    /// Swing frequency (Hz) and the rope length it gives (m).
    pub frequency_hz: f64,
    /// Rope length (m).
    pub length: f64,
    /// Swing amplitude (rad) and phase at t = 0 (rad).
    pub amplitude: f64,
    /// Phase at t = 0 (rad; 0: at the +θ turning point).
    pub phase: f64,
    /// The change of motion.
    pub kind: ChangeKind,
    /// The change as the pendulum applies it.
    pub change: Option<MotionChange>,
    /// Camera period (s), latency (s), position noise (m), orientation noise (rad).
    pub camera: [f64; 4],
}

impl Draw {
    /// The draw as JSON (names with units), in each run's record.
    #[cfg(feature = "mcap")]
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "frequency_hz": self.frequency_hz,
            "length_m": self.length,
            "amplitude_rad": self.amplitude,
            "phase_rad": self.phase,
            "change": format!("{:?}", self.kind).to_lowercase(),
            "change_at_s": self.change.map(|c| c.at()),
            "camera_hz": 1.0 / self.camera[0],
            "latency_s": self.camera[1],
            "position_noise_mm": self.camera[2] * 1e3,
            "orientation_noise_deg": self.camera[3].to_degrees(),
        })
    }
}

fn between(rng: &mut Rng, r: [f64; 2]) -> f64 {
    r[0] + (r[1] - r[0]) * rng.uniform()
}

/// The draw of `seed` (its own stream: the camera and plant noise streams of the seed are
/// not touched).
pub fn draw(seed: u64) -> Draw {
    let r = &RANGES;
    let mut rng = Rng::new(seed ^ 0x5EED_F00D_CA5E_0001);
    let f = (between(&mut rng, [r.frequency_hz[0].ln(), r.frequency_hz[1].ln()])).exp();
    let g = 9.80665;
    let w = 2.0 * core::f64::consts::PI * f;
    let length = g / (w * w);
    let amplitude = (between(&mut rng, r.arc) / length).min(r.max_angle);
    let phase = between(&mut rng, [0.0, 2.0 * core::f64::consts::PI]);
    let at = between(&mut rng, r.change_at);
    let duration = between(&mut rng, r.change_duration);
    let push = between(&mut rng, r.push) * if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
    let kind = match (rng.uniform() * 4.0) as u32 {
        0 => ChangeKind::None,
        1 => ChangeKind::Stop,
        2 => ChangeKind::Push,
        _ => ChangeKind::Release,
    };
    let change = match kind {
        ChangeKind::None => None,
        ChangeKind::Stop => Some(MotionChange::Stop { at, duration }),
        ChangeKind::Push => Some(MotionChange::Push {
            at,
            delta_rate: push * amplitude * w,
            duration,
        }),
        ChangeKind::Release => Some(MotionChange::Release { at }),
    };
    let camera = [
        1.0 / between(&mut rng, r.camera_hz),
        between(&mut rng, r.latency),
        between(&mut rng, r.position_noise),
        between(&mut rng, r.orientation_noise),
    ];
    Draw {
        frequency_hz: f,
        length,
        amplitude,
        phase,
        kind,
        change,
        camera,
    }
}

/// The main task with the draw of `seed`: the workpiece's rest position as in the main task
/// (the pivot `length` above it), the robot starting where the main task starts relative to
/// the workpiece at t = 0; 10 s (a change by 5.3 s, its recovery and the steady window fit).
pub fn scenario(seed: u64) -> Result<Scenario<6>, SimError> {
    let d = draw(seed);
    let mut p = Scenario::m16ib_pendulum();
    let rest_z = p.pivot.z - p.length;
    p.pivot.z = rest_z + d.length;
    p.length = d.length;
    let w = (p.gravity / d.length).sqrt();
    match d.kind {
        // Held at the turning point until let go.
        ChangeKind::Release => {
            p.theta0 = d.amplitude;
            p.theta_dot0 = 0.0;
        }
        _ => {
            p.theta0 = d.amplitude * d.phase.cos();
            p.theta_dot0 = -d.amplitude * w * d.phase.sin();
        }
    }
    p.change = d.change;
    let mut sc = Scenario::m16ib_swinging_with(p, 0.35, Vector3::new(0.0, -0.08, 0.0), 10.0)?;
    let [period, latency, pos, rot] = d.camera;
    sc.camera.period = period;
    sc.camera.latency = latency;
    sc.camera.position_noise = pos;
    sc.camera.orientation_noise = rot;
    sc.duration = 10.0;
    Ok(sc)
}

/// What a rigid arm following the true grasp path exactly would need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feasibility {
    /// Largest `|τ_i| / τ̄_i` along the path (inverse dynamics, gravity and friction included).
    pub torque_ratio: f64,
    /// Largest `|q̇_i| / v̄_i`.
    pub velocity_ratio: f64,
    /// The inverse kinematics found the path at every tick, within the joint limits.
    pub reachable: bool,
    /// How far (m) the workpiece moves across the camera's view, away from where it would
    /// have been without the change, before any tracker can know of it (the reaction time:
    /// the camera's latency and two frames): 0 without a change.
    pub change_divergence: f64,
    /// How far across the view the workpiece may move while the tool is at it before it leaves
    /// the camera's cone (m): the camera's distance to the grasp frame times the tangent of
    /// the half angle.
    pub view_margin: f64,
}

impl Feasibility {
    /// Within [`Ranges::feasible_fraction`] of every limit, reachable, and observable.
    pub fn feasible(&self) -> bool {
        self.reachable
            && self.torque_ratio <= RANGES.feasible_fraction
            && self.velocity_ratio <= RANGES.feasible_fraction
            && self.observable()
    }

    /// The change leaves the workpiece in view for as long as it takes the camera to show it:
    /// otherwise no causal controller, however it estimates, sees the change before the
    /// workpiece is gone from the image — the draw asks the camera for more than it has.
    pub fn observable(&self) -> bool {
        self.change_divergence < self.view_margin
    }
}

/// Inverse kinematics of the true grasp path at every tick of `sc`, joint rates and
/// accelerations by central differences, and the inverse dynamics' torques, against the
/// model's limits.
pub fn feasibility(sc: &Scenario<6>) -> Feasibility {
    let model = &sc.model;
    let mut target = sc.target.clone();
    let h = sc.dt;
    let n = sc.ticks();
    let mut qs: Vec<[f64; 6]> = Vec::with_capacity(n);
    let mut near = sc.q0;
    let mut reachable = true;
    for k in 0..n {
        let pose = target.state(k as f64 * h).pose;
        match inverse_kinematics_6(model, &pose, &near) {
            Ok(q) => {
                let within = (0..6).all(|i| {
                    let l = model.joint(i).limits;
                    q[i] >= l.lower && q[i] <= l.upper
                });
                reachable &= within;
                near = q;
            }
            Err(_) => reachable = false,
        }
        qs.push(near);
    }
    let limits = model.link_torque_limits();
    let mut data = Data::new(model);
    let (mut tr, mut vr) = (0.0f64, 0.0f64);
    for k in 1..n.saturating_sub(1) {
        let v = |k: usize| SVector::<f64, 6>::from_column_slice(&qs[k]);
        let (qm, q, qp) = (v(k - 1), v(k), v(k + 1));
        let qd = (qp - qm) / (2.0 * h);
        let qdd = (qp - q * 2.0 + qm) / (h * h);
        let tau = rnea(model, &mut data, &q, &qd, &qdd);
        for i in 0..6 {
            tr = tr.max(tau[i].abs() / limits[i]);
            vr = vr.max(qd[i].abs() / model.joint(i).limits.velocity);
        }
    }
    let (change_divergence, view_margin) = change_visibility(sc);
    Feasibility {
        torque_ratio: tr,
        velocity_ratio: vr,
        reachable,
        change_divergence,
        view_margin,
    }
}

/// [`Feasibility::change_divergence`] and [`Feasibility::view_margin`] of `sc`: the true path
/// against the one without its change (a released workpiece held on, a stopped or pushed one
/// swinging on) over the reaction time `latency + 2 periods` from the change — a lower bound on
/// any tracker's (the first frame after the change arrives up to a period and a latency late,
/// and one frame cannot tell a change from noise) — across the camera's axis at the grasp
/// frame (the tool's orientation while tracking).
fn change_visibility(sc: &Scenario<6>) -> (f64, f64) {
    let cam = &sc.camera;
    let margin = cam.mount.trans.norm() * cam.fov_half_angle.tan();
    let crate::target::Target::Pendulum(p) = &sc.target else {
        return (0.0, margin);
    };
    let mut cfg = *p.config();
    let Some(change) = cfg.change else {
        return (0.0, margin);
    };
    cfg.change = match change {
        MotionChange::Release { .. } => Some(MotionChange::Release { at: 1e9 }),
        _ => None,
    };
    let Ok(unchanged) = crate::target::Pendulum::new(cfg) else {
        return (f64::INFINITY, margin);
    };
    let (mut truth, mut other) = (
        sc.target.clone(),
        crate::target::Target::Pendulum(unchanged),
    );
    let (t0, reaction) = (change.at(), cam.latency + 2.0 * cam.period);
    let mut worst = 0.0f64;
    let mut t = t0;
    while t <= t0 + reaction {
        let (a, b) = (truth.state(t).pose, other.state(t).pose);
        let axis = b.rot * cam.mount.rot * Vector3::z();
        let d = a.trans - b.trans;
        worst = worst.max((d - axis * d.dot(&axis)).norm());
        t += sc.dt;
    }
    (worst, margin)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_cover_the_ranges_and_repeat_per_seed() {
        assert_eq!(draw(7), draw(7));
        let ds: Vec<Draw> = (0..400).map(draw).collect();
        let r = &RANGES;
        for d in &ds {
            assert!(d.frequency_hz >= r.frequency_hz[0] && d.frequency_hz <= r.frequency_hz[1]);
            assert!(d.amplitude > 0.0 && d.amplitude <= r.max_angle);
            assert!(d.camera[0] >= 1.0 / r.camera_hz[1] - 1e-12);
        }
        for k in [
            ChangeKind::None,
            ChangeKind::Stop,
            ChangeKind::Push,
            ChangeKind::Release,
        ] {
            let n = ds.iter().filter(|d| d.kind == k).count();
            assert!((70..=130).contains(&n), "{k:?}: {n} of 400");
        }
        let slow = ds.iter().filter(|d| d.frequency_hz < 0.3).count();
        let fast = ds.iter().filter(|d| d.frequency_hz > 0.8).count();
        assert!(slow > 60 && fast > 40, "{slow} {fast}");
    }

    /// The main task's own path needs 0.57 of the torque limits (mostly gravity) and 0.29 of the
    /// velocity limits; a 10 cm hanger swinging 0.7 rad (1.6 Hz) asks the wrist for more than its
    /// velocity limits (the workpiece turns at the swing's rate).
    #[test]
    fn feasibility_by_inverse_dynamics() {
        let nominal = Scenario::m16ib_swinging().unwrap();
        let f = feasibility(&nominal);
        assert!(f.reachable && f.feasible(), "{f:?}");
        assert!(f.torque_ratio > 0.2 && f.torque_ratio < 0.9, "{f:?}");
        assert!((f.torque_ratio - 0.57).abs() < 0.03 && (f.velocity_ratio - 0.29).abs() < 0.03);
        let mut p = Scenario::m16ib_pendulum();
        p.pivot.z -= 0.9;
        p.length = 0.1;
        p.theta0 = 0.7;
        let fast = Scenario::m16ib_swinging_with(p, 0.35, Vector3::zeros(), 10.0).unwrap();
        let f = feasibility(&fast);
        assert!(
            f.reachable && f.velocity_ratio > 1.0 && !f.feasible(),
            "{f:?}"
        );
        for seed in 0..8 {
            let sc = scenario(seed).unwrap();
            sc.validate().unwrap();
        }
    }
}
