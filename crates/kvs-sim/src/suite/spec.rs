//! Suite cases as files: a case is a TOML document of changes to an arm's nominal swinging-
//! workpiece scenario (camera, plant, target, start, duration) and the criteria it is judged
//! by. The built-in cases are such files (`crates/kvs-sim/cases/*.toml`, compiled in); a user's
//! file runs the same way (`kvs-sim sweep --cases my_case.toml`, `kvs.sweep(cases=[...])`,
//! `kvs.sim.Env(case="my_case.toml")`).
//!
//! ```toml
//! name = "slow_camera_heavy_tool"   # required: the name in records and tables
//! description = "15 Hz camera and a 2 kg tool"
//! robot = "m16ib"                  # m16ib (default), ur10, panda; or the command line's
//! duration = 8.0                   # s
//! settings = ["vsdc.gate=25"]      # changes to the law's preset, as `--set` takes them
//!
//! [start]                          # relative to the grasp at t = 0
//! back = 0.35                      # m behind it along the approach axis
//! side = [0.0, -0.08, 0.0]         # m, grasp axes
//! yaw_deg = 10.0                   # turned about the vertical
//!
//! [camera]
//! rate_hz = 15.0                   # or period = 0.0667 (s)
//! latency = 0.033                  # s
//! position_noise = 1e-3            # m per axis
//! orientation_noise_deg = 0.2      # per axis
//! dropout = 0.0                    # fraction of captures lost at random
//! blackout = [3.0, 4.0]            # s: no frames in this window
//! fov_half_angle_deg = 35.0        # the field of view's half angle
//!
//! [plant]
//! link_mass_scale = 1.0            # every link's mass, first moment and inertia
//! flex_hz = 8.0                    # gear flexibility at this locked-motor frequency
//! payload = { mass = 2.0, com = [0.0, 0.0, 0.05], radius = 0.05 }  # tool frame, m
//!
//! [target]                         # the pendulum's changes, or another target
//! kind = "pendulum"                # pendulum (default) | conveyor | tabulated
//! frequency_hz = 0.3               # same rest point and arc, a longer rope
//! theta0 = 0.3                     # rad, the swing's initial angle
//! stop_after = 4.0                 # s: stops at its first turning point after this
//! # conveyor: start = [x, y, z], rpy = [r, p, y], velocity = [vx, vy, vz] (base frame)
//! # tabulated: file = "path.csv" (t, x, y, z, roll, pitch, yaw per line; next to the TOML)
//!
//! [criteria]
//! converge_deadline = 2.5          # s after engagement to first reach 5 mm
//! steady_rms_mm = 3.0              # steady-window RMS bounds
//! steady_rms_deg = 1.0
//! disturbance = [3.0, 4.0]         # s: view may be lost here; back under 5 mm 1.5 s after
//! ```
//!
//! Every key is optional except `name`; an unknown key is an error naming it.

use kvs_core::nalgebra::Vector3;
use kvs_core::spatial::rpy_to_matrix;
use kvs_core::Transform;
use serde::Deserialize;

use crate::plant::{FlexibleJoints, Payload};
use crate::scenario::Scenario;
use crate::target::{Pendulum, Tabulated, Target};
use crate::SimError;

/// A case file.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CaseSpec {
    /// The case's name in records and tables.
    pub name: String,
    /// What the case changes, in a sentence.
    #[serde(default)]
    pub description: String,
    /// The arm (`m16ib`, `ur10`, `panda`); the command line's when absent.
    #[serde(default)]
    pub robot: Option<String>,
    /// Simulated time (s).
    #[serde(default)]
    pub duration: Option<f64>,
    /// `random`: the drawn family of [`super::random`] (per seed a swing, a change, a camera).
    #[serde(default)]
    pub family: Option<String>,
    /// Changes to the law's preset for this case, as `kvs-sim --set` takes them
    /// (`"vsdc.model={kind=\"constant_velocity\", accel_psd=0.01}"`): the estimator's prior
    /// for a target that does not swing, say. Applied after the command line's.
    #[serde(default)]
    pub settings: Vec<String>,
    /// Where the arm starts.
    #[serde(default)]
    pub start: StartSpec,
    /// The camera's changes.
    #[serde(default)]
    pub camera: CameraSpec,
    /// The plant's changes.
    #[serde(default)]
    pub plant: PlantSpec,
    /// The target's changes, or another target.
    #[serde(default)]
    pub target: TargetSpec,
    /// How the case is judged.
    #[serde(default)]
    pub criteria: CriteriaSpec,
    /// The folder the file was read from (for a tabulated target's path); not a key.
    #[serde(skip)]
    pub folder: Option<std::path::PathBuf>,
}

/// The start, relative to the grasp at t = 0.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// Behind the grasp along its approach axis (m).
    pub back: Option<f64>,
    /// Displacement in the grasp's axes (m).
    pub side: Option<[f64; 3]>,
    /// Turn about the vertical (°).
    pub yaw_deg: Option<f64>,
}

impl StartSpec {
    /// Behind (m), aside (m, grasp axes), turned (°): the nominal 0.35 m, (0, −0.08, 0), 10°
    /// where the file is silent.
    pub fn resolve(&self) -> (f64, Vector3<f64>, f64) {
        (
            self.back.unwrap_or(0.35),
            self.side
                .map_or(Vector3::new(0.0, -0.08, 0.0), Vector3::from),
            self.yaw_deg.unwrap_or(10.0),
        )
    }
}

/// The camera's changes.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Frame rate (Hz).
    pub rate_hz: Option<f64>,
    /// Frame period (s).
    pub period: Option<f64>,
    /// Capture-to-delivery latency (s).
    pub latency: Option<f64>,
    /// Position noise per axis (m).
    pub position_noise: Option<f64>,
    /// Orientation noise per axis (°).
    pub orientation_noise_deg: Option<f64>,
    /// Fraction of captures lost at random.
    pub dropout: Option<f64>,
    /// No frames in this window (s).
    pub blackout: Option<[f64; 2]>,
    /// Half angle of the camera's field of view (°; the default camera's is 35°).
    pub fov_half_angle_deg: Option<f64>,
}

/// An unknown payload at the tool.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PayloadSpec {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the tool frame (m).
    #[serde(default)]
    pub com: [f64; 3],
    /// Radius of the solid sphere its inertia is that of (m).
    #[serde(default = "default_radius")]
    pub radius: f64,
}

fn default_radius() -> f64 {
    0.05
}

/// The plant's changes.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// Every link's mass, first moment and inertia scaled by this.
    pub link_mass_scale: Option<f64>,
    /// Gear flexibility at this locked-motor frequency (Hz), 5 % damping.
    pub flex_hz: Option<f64>,
    /// An unknown payload.
    pub payload: Option<PayloadSpec>,
}

/// The target's changes (a pendulum's), or another target.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// `pendulum` (default), `conveyor` or `tabulated`.
    pub kind: Option<String>,
    /// Pendulum: the swing's frequency (Hz), the same rest point and arc.
    pub frequency_hz: Option<f64>,
    /// Pendulum: the initial swing angle (rad).
    pub theta0: Option<f64>,
    /// Pendulum: stops at its first turning point after this (s).
    pub stop_after: Option<f64>,
    /// Conveyor: position at t = 0 (m, base frame).
    pub start: Option<[f64; 3]>,
    /// Conveyor: orientation (roll, pitch, yaw; rad).
    pub rpy: Option<[f64; 3]>,
    /// Conveyor: velocity (m/s, base frame).
    pub velocity: Option<[f64; 3]>,
    /// Tabulated: a CSV of `t, x, y, z, roll, pitch, yaw` lines (s, m, rad).
    pub file: Option<String>,
}

/// How the case is judged.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CriteriaSpec {
    /// How long after engagement the error must first fall below 5 mm (s; default 2.5).
    pub converge_deadline: Option<f64>,
    /// Steady-window RMS position bound (mm; default 3).
    pub steady_rms_mm: Option<f64>,
    /// Steady-window RMS orientation bound (°; default 1).
    pub steady_rms_deg: Option<f64>,
    /// The disturbance window (s): the view may be lost in it, and the error must be back
    /// under 5 mm within 1.5 s of its end.
    pub disturbance: Option<[f64; 2]>,
}

fn bad(field: &'static str, reason: &'static str) -> SimError {
    SimError::config(field, reason)
}

fn finite_pos(x: Option<f64>) -> bool {
    x.is_none_or(|v| v.is_finite() && v > 0.0)
}

fn finite_nonneg(x: Option<f64>) -> bool {
    x.is_none_or(|v| v.is_finite() && v >= 0.0)
}

impl CaseSpec {
    /// Parses and checks a case file's text; `folder` is where relative paths in it start.
    pub fn from_toml(text: &str, folder: Option<&std::path::Path>) -> Result<Self, String> {
        let mut spec: Self = toml::from_str(text).map_err(|e| e.message().trim().to_string())?;
        spec.folder = folder.map(|f| f.to_path_buf());
        spec.validate().map_err(|e| e.to_string())?;
        Ok(spec)
    }

    /// Reads a case file.
    pub fn from_file(path: &std::path::Path) -> Result<Self, String> {
        let meta = std::fs::metadata(path).map_err(|e| format!("{}: {e}", path.display()))?;
        if !meta.is_file() || meta.len() > 1 << 20 {
            return Err(format!(
                "{}: not a regular file of at most 1 MiB",
                path.display()
            ));
        }
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Self::from_toml(&text, path.parent()).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Checks the values the keys' types do not.
    pub fn validate(&self) -> Result<(), SimError> {
        let ok_name = !self.name.is_empty()
            && self.name.len() <= 64
            && self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !ok_name {
            return Err(bad("name", "1 to 64 of [A-Za-z0-9_-]"));
        }
        if let Some(r) = &self.robot {
            if super::Robot::from_name(r).is_none() {
                return Err(bad("robot", "m16ib, ur10 or panda"));
            }
        }
        if !matches!(self.family.as_deref(), None | Some("random")) {
            return Err(bad("family", "only `random` (the drawn family)"));
        }
        if !finite_pos(self.duration) {
            return Err(bad("duration", "must be finite and > 0 (s)"));
        }
        let c = &self.camera;
        let all_ok = finite_pos(c.rate_hz)
            && finite_pos(c.period)
            && finite_nonneg(c.latency)
            && finite_nonneg(c.position_noise)
            && finite_nonneg(c.orientation_noise_deg)
            && c.dropout.is_none_or(|d| (0.0..1.0).contains(&d))
            && c.fov_half_angle_deg.is_none_or(|f| f > 0.0 && f < 90.0)
            && c.blackout
                .is_none_or(|[a, b]| a.is_finite() && b.is_finite() && a <= b);
        if !all_ok {
            return Err(bad(
                "camera",
                "rates, periods > 0; latency and noises >= 0; dropout in [0, 1); fov_half_angle_deg in (0, 90); blackout = [from, to] with from <= to",
            ));
        }
        if c.rate_hz.is_some() && c.period.is_some() {
            return Err(bad("camera", "give rate_hz or period, not both"));
        }
        let p = &self.plant;
        if !(finite_pos(p.link_mass_scale) && finite_pos(p.flex_hz))
            || p.payload.is_some_and(|q| {
                !(q.mass.is_finite()
                    && q.mass >= 0.0
                    && q.radius.is_finite()
                    && q.radius >= 0.0
                    && q.com.iter().all(|x| x.is_finite()))
            })
        {
            return Err(bad(
                "plant",
                "link_mass_scale and flex_hz > 0; payload mass, radius >= 0, com finite",
            ));
        }
        let t = &self.target;
        let kind = t.kind.as_deref().unwrap_or("pendulum");
        let pendulum_keys =
            t.frequency_hz.is_some() || t.theta0.is_some() || t.stop_after.is_some();
        let conveyor_keys = t.start.is_some() || t.rpy.is_some() || t.velocity.is_some();
        match kind {
            "pendulum" if conveyor_keys || t.file.is_some() => {
                return Err(bad(
                    "target",
                    "start, rpy, velocity and file are not pendulum keys",
                ))
            }
            "conveyor" if pendulum_keys || t.file.is_some() || t.start.is_none() => {
                return Err(bad(
                    "target",
                    "a conveyor takes start (required), rpy and velocity",
                ))
            }
            "tabulated" if pendulum_keys || conveyor_keys || t.file.is_none() => {
                return Err(bad(
                    "target",
                    "a tabulated target takes file (required) only",
                ))
            }
            "pendulum" | "conveyor" | "tabulated" => {}
            _ => return Err(bad("target.kind", "pendulum, conveyor or tabulated")),
        }
        let finite = |x: Option<f64>| x.is_none_or(f64::is_finite);
        if !(finite_pos(t.frequency_hz) && finite(t.theta0) && finite_nonneg(t.stop_after))
            || [t.start, t.rpy, t.velocity]
                .iter()
                .flatten()
                .any(|v| v.iter().any(|x| !x.is_finite()))
        {
            return Err(bad("target", "values must be finite (frequency_hz > 0)"));
        }
        let k = &self.criteria;
        if !(finite_pos(k.converge_deadline)
            && finite_pos(k.steady_rms_mm)
            && finite_pos(k.steady_rms_deg))
            || k.disturbance
                .is_some_and(|[a, b]| !(a.is_finite() && b.is_finite() && a <= b))
        {
            return Err(bad(
                "criteria",
                "deadline and bounds > 0; disturbance = [from, to] with from <= to",
            ));
        }
        Ok(())
    }

    /// `sc` with this case's changes: the target first (a new target moves the start with it),
    /// then the duration, the camera and the plant (its flexibility computed at the start).
    pub fn apply<const N: usize>(&self, sc: &mut Scenario<N>) -> Result<(), SimError> {
        self.apply_target(sc)?;
        if let Some(d) = self.duration {
            sc.duration = d;
        }
        let c = &self.camera;
        let cam = &mut sc.camera;
        if let Some(r) = c.rate_hz {
            cam.period = 1.0 / r;
        }
        if let Some(p) = c.period {
            cam.period = p;
        }
        if let Some(l) = c.latency {
            cam.latency = l;
        }
        if let Some(n) = c.position_noise {
            cam.position_noise = n;
        }
        if let Some(n) = c.orientation_noise_deg {
            cam.orientation_noise = n.to_radians();
        }
        if let Some(d) = c.dropout {
            cam.dropout = d;
        }
        if let Some([a, b]) = c.blackout {
            cam.blackout = Some((a, b));
        }
        if let Some(f) = c.fov_half_angle_deg {
            cam.fov_half_angle = f.to_radians();
        }
        let p = &self.plant;
        if let Some(s) = p.link_mass_scale {
            sc.plant.inertia_scale = sc.plant.inertia_scale.map(|x| x * s);
        }
        if let Some(q) = p.payload {
            sc.plant.payload = Some(Payload {
                mass: q.mass,
                com: Vector3::from(q.com),
                inertia_diag: Vector3::repeat(q.mass * q.radius * q.radius * 0.4),
            });
        }
        if let Some(hz) = p.flex_hz {
            sc.plant.flexible = Some(
                FlexibleJoints::from_frequency(&sc.model, &sc.q0, hz, 0.05)
                    .with_windup_floor(&sc.model, &sc.q0, 0.05),
            );
        }
        Ok(())
    }

    /// After the target was replaced: the arm starts where the case's start puts it relative to
    /// the new target at t = 0 (inverse kinematics from the old start), and the plant's gear
    /// flexibility (the paper's 15 Hz) is recomputed there.
    fn restart<const N: usize>(&self, sc: &mut Scenario<N>) -> Result<(), SimError> {
        let (back, side, yaw) = self.start.resolve();
        let start = crate::scenario::start_pose(&sc.target.state(0.0).pose, back, side, yaw);
        sc.q0 = crate::arms::inverse_kinematics(&sc.model, &start, &sc.q0)?;
        if sc.plant.flexible.is_some() {
            sc.plant.flexible = crate::plant::PlantConfig::paper(&sc.model, &sc.q0).flexible;
        }
        Ok(())
    }

    fn apply_target<const N: usize>(&self, sc: &mut Scenario<N>) -> Result<(), SimError> {
        let t = &self.target;
        match t.kind.as_deref().unwrap_or("pendulum") {
            "conveyor" => {
                let r = t.rpy.unwrap_or([0.0; 3]);
                sc.target = Target::Conveyor {
                    start: Transform {
                        rot: rpy_to_matrix(r),
                        trans: Vector3::from(t.start.unwrap_or([0.0; 3])),
                    },
                    velocity: Vector3::from(t.velocity.unwrap_or([0.0; 3])),
                };
                self.restart(sc)?;
            }
            "tabulated" => {
                let file = t.file.as_deref().unwrap_or_default();
                let path = match &self.folder {
                    Some(f) => f.join(file),
                    None => std::path::PathBuf::from(file),
                };
                sc.target = Target::Tabulated(read_path(&path)?);
                self.restart(sc)?;
            }
            _ => {
                if t.frequency_hz.is_none() && t.theta0.is_none() && t.stop_after.is_none() {
                    return Ok(());
                }
                let Target::Pendulum(p) = &sc.target else {
                    return Err(bad("target", "the scenario's target is not a pendulum"));
                };
                let mut c = *p.config();
                if let Some(hz) = t.frequency_hz {
                    // Same rest position and arc length, another rope.
                    let wn = core::f64::consts::TAU * hz;
                    let length = c.gravity / (wn * wn);
                    c.pivot.z += length - c.length;
                    c.theta0 *= c.length / length;
                    c.length = length;
                }
                if let Some(th) = t.theta0 {
                    c.theta0 = th;
                }
                if let Some(s) = t.stop_after {
                    c.stop_after = Some(s);
                }
                sc.target = Target::Pendulum(Pendulum::new(c)?);
            }
        }
        Ok(())
    }
}

/// A tabulated path: one `t, x, y, z, roll, pitch, yaw` line per sample (`#` comments and a
/// header line of names allowed).
fn read_path(path: &std::path::Path) -> Result<Tabulated, SimError> {
    let text = std::fs::read_to_string(path).map_err(|_| {
        bad(
            "target.file",
            "cannot be read (the path is relative to the TOML)",
        )
    })?;
    let mut samples = Vec::new();
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with(|c: char| c.is_alphabetic())
        {
            continue;
        }
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad("target.file", "a line is not 7 numbers"))?;
        if v.len() != 7 || v.iter().any(|x| !x.is_finite()) {
            return Err(bad("target.file", "a line is not 7 finite numbers"));
        }
        samples.push((
            v[0],
            Transform {
                rot: rpy_to_matrix([v[4], v[5], v[6]]),
                trans: Vector3::new(v[1], v[2], v[3]),
            },
        ));
    }
    Tabulated::new(&samples)
}
