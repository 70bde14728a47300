//! The suite's cases: the built-in ones, each a file under `crates/kvs-sim/cases/` (compiled
//! in; [`CaseSpec`] is their format), and a user's case file ([`Case::from_file`]).

use std::sync::OnceLock;

use kvs_core::nalgebra::Vector3;

use super::random;
use super::spec::CaseSpec;
use crate::paper;
use crate::scenario::Scenario;
use crate::SimError;

/// A change to an arm's nominal scenario, with the criteria it is judged by.
///
/// The built-in variants' changes and criteria are their files'; [`Case::File`] is a user's.
/// Compared, ordered and hashed by its place in [`Case::ALL`] (a user's after them) and name.
#[derive(Clone, Copy, Debug)]
pub enum Case {
    /// The main task as shipped.
    Nominal,
    /// Camera latency 66 ms.
    Latency66ms,
    /// Camera latency 100 ms.
    Latency100ms,
    /// Camera at 15 Hz.
    Camera15Hz,
    /// Camera position noise 3 mm per axis.
    PositionNoise3mm,
    /// Camera orientation noise 0.6° per axis.
    OrientationNoise0p6deg,
    /// Both camera noises ×3 (3 mm, 0.6°).
    NoiseX3,
    /// Every link 20 % heavier than the controller's model.
    LinkMassPlus20,
    /// A 3 kg payload at the tool, unknown to the controller.
    Payload3kg,
    /// Gear flexibility at 8 Hz.
    Flex8Hz,
    /// 10 % of the captures lost at random.
    Dropout10pct,
    /// No frames from 3 s to 4 s.
    Blackout1s,
    /// Starting 0.6 m behind the grasp.
    Offset0p6m,
    /// The workpiece swings at 0.3 Hz, with the same arc.
    Swing0p3Hz,
    /// The pendulum stops at its first turning point after 4 s.
    TargetStops,
    /// Starting 0.9 m behind the grasp and 0.2 m aside.
    FarStart,
    /// Starting turned 60° off the workpiece's axis.
    Side60deg,
    /// A lens of 20° half angle.
    NarrowLens,
    /// The workpiece swings at 0.7 Hz.
    FastSwing,
    /// The randomized family ([`super::random`]).
    Random,
    /// A case read from a user's file ([`Case::from_file`]).
    File(&'static CaseSpec),
}

/// The built-in cases' files, in [`Case::ALL`]'s order.
const FILES: [&str; 20] = [
    include_str!("../../cases/nominal.toml"),
    include_str!("../../cases/latency_66ms.toml"),
    include_str!("../../cases/latency_100ms.toml"),
    include_str!("../../cases/camera_15hz.toml"),
    include_str!("../../cases/position_noise_3mm.toml"),
    include_str!("../../cases/orientation_noise_0p6deg.toml"),
    include_str!("../../cases/noise_x3.toml"),
    include_str!("../../cases/link_mass_plus20.toml"),
    include_str!("../../cases/payload_3kg.toml"),
    include_str!("../../cases/flex_8hz.toml"),
    include_str!("../../cases/dropout_10pct.toml"),
    include_str!("../../cases/blackout_1s.toml"),
    include_str!("../../cases/offset_0p6m.toml"),
    include_str!("../../cases/swing_0p3hz.toml"),
    include_str!("../../cases/target_stops.toml"),
    include_str!("../../cases/far_start.toml"),
    include_str!("../../cases/side_60deg.toml"),
    include_str!("../../cases/narrow_lens.toml"),
    include_str!("../../cases/fast_swing.toml"),
    include_str!("../../cases/random.toml"),
];

fn builtins() -> &'static [CaseSpec] {
    static SPECS: OnceLock<Vec<CaseSpec>> = OnceLock::new();
    SPECS.get_or_init(|| {
        FILES
            .iter()
            .map(|text| {
                // Compiled in and parsed by the tests: a failure here is a build defect.
                CaseSpec::from_toml(text, None).expect("a built-in case file parses")
            })
            .collect()
    })
}

impl Case {
    /// Every built-in case, in the order of the tables.
    pub const ALL: [Case; 20] = [
        Case::Nominal,
        Case::Latency66ms,
        Case::Latency100ms,
        Case::Camera15Hz,
        Case::PositionNoise3mm,
        Case::OrientationNoise0p6deg,
        Case::NoiseX3,
        Case::LinkMassPlus20,
        Case::Payload3kg,
        Case::Flex8Hz,
        Case::Dropout10pct,
        Case::Blackout1s,
        Case::Offset0p6m,
        Case::Swing0p3Hz,
        Case::TargetStops,
        Case::FarStart,
        Case::Side60deg,
        Case::NarrowLens,
        Case::FastSwing,
        Case::Random,
    ];

    fn index(&self) -> usize {
        match self {
            Case::File(_) => Self::ALL.len(),
            c => Self::ALL
                .iter()
                .position(|x| core::mem::discriminant(x) == core::mem::discriminant(c))
                .unwrap_or(Self::ALL.len()),
        }
    }

    /// The case's file.
    pub fn spec(&self) -> &'static CaseSpec {
        match self {
            Case::File(s) => s,
            c => &builtins()[c.index()],
        }
    }

    /// The case's name on the command line and in records.
    pub fn name(&self) -> &'static str {
        &self.spec().name
    }

    /// The built-in case called `name`.
    pub fn from_name(name: &str) -> Option<Case> {
        Case::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The case in the file at `path`: its name may not be a built-in one's. The case lives
    /// until the process ends (a command line's or a session's handful).
    pub fn from_file(path: &std::path::Path) -> Result<Case, String> {
        let spec = CaseSpec::from_file(path)?;
        if Case::from_name(&spec.name).is_some() {
            return Err(format!(
                "{}: `{}` is a built-in case's name; give the file's case another",
                path.display(),
                spec.name
            ));
        }
        // Each distinct file content is kept once: a sweep that names the file in every job
        // does not keep a copy per job.
        static KEPT: std::sync::Mutex<Vec<&'static CaseSpec>> = std::sync::Mutex::new(Vec::new());
        let mut kept = KEPT.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(s) = kept.iter().find(|s| ***s == spec) {
            return Ok(Case::File(s));
        }
        let s: &'static CaseSpec = Box::leak(Box::new(spec));
        kept.push(s);
        Ok(Case::File(s))
    }

    /// A built-in case's name, or a case file's path (ending in `.toml`).
    pub fn from_name_or_file(s: &str) -> Result<Case, String> {
        if s.ends_with(".toml") {
            return Case::from_file(std::path::Path::new(s));
        }
        Case::from_name(s).ok_or_else(|| {
            let names: Vec<_> = Case::ALL.iter().map(Case::name).collect();
            format!(
                "unknown case `{s}`; cases: {}, or a case file (.toml)",
                names.join(", ")
            )
        })
    }

    /// The drawn family ([`super::random`]) rather than one scenario.
    pub fn is_random(&self) -> bool {
        self.spec().family.as_deref() == Some("random")
    }

    /// The start relative to the grasp at t = 0: behind it (m), aside (m, grasp axes), turned
    /// about the vertical (°); the nominal 0.35 m, (0, −0.08, 0), 10° where the file is silent.
    pub fn start(&self) -> (f64, Vector3<f64>, f64) {
        self.spec().start.resolve()
    }

    /// The M-16iB's nominal scenario with this change, seeded with `seed`
    /// ([`paper::with_seed`]).
    pub fn scenario(&self, seed: u64) -> Result<Scenario<6>, SimError> {
        let sc = if self.is_random() {
            random::scenario(seed)?
        } else {
            let (back, side, yaw) = self.start();
            Scenario::m16ib_swinging_from(back, side, yaw)?
        };
        self.changed(sc, seed)
    }

    /// `sc` (the nominal scenario of some arm, with the case's start) with this case's change
    /// and seeded with `seed`.
    pub fn changed<const N: usize>(
        &self,
        sc: Scenario<N>,
        seed: u64,
    ) -> Result<Scenario<N>, SimError> {
        let mut sc = paper::with_seed(&sc, seed);
        sc.name = format!("{}/{}", sc.name, self.name());
        self.spec().apply(&mut sc)?;
        Ok(sc)
    }

    /// How long after engagement the error must first fall below 5 mm (s).
    pub fn converge_deadline(&self) -> f64 {
        self.spec().criteria.converge_deadline.unwrap_or(2.5)
    }

    /// The steady-state bounds: RMS position (m) and orientation (rad).
    pub fn steady_bounds(&self) -> (f64, f64) {
        let c = &self.spec().criteria;
        (
            c.steady_rms_mm.unwrap_or(3.0) * 1e-3,
            c.steady_rms_deg.unwrap_or(1.0).to_radians(),
        )
    }

    /// The disturbance window `[from, to]` (s) of the cases that have one: the view may be lost
    /// in it, and the error must be back under 5 mm within 1.5 s of its end.
    pub fn disturbance(&self) -> Option<(f64, f64)> {
        self.spec().criteria.disturbance.map(|[a, b]| (a, b))
    }
}

impl PartialEq for Case {
    fn eq(&self, other: &Self) -> bool {
        self.index() == other.index() && self.name() == other.name()
    }
}

impl Eq for Case {}

impl core::hash::Hash for Case {
    fn hash<H: core::hash::Hasher>(&self, h: &mut H) {
        self.index().hash(h);
        self.name().hash(h);
    }
}

impl PartialOrd for Case {
    fn partial_cmp(&self, other: &Self) -> Option<core::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Case {
    fn cmp(&self, other: &Self) -> core::cmp::Ordering {
        (self.index(), self.name()).cmp(&(other.index(), other.name()))
    }
}
