//! The robustness suite: the main task ([`Scenario::m16ib_swinging`]) under named changes
//! ([`Case`]), run with each shipped law ([`Law`]) over camera/plant noise seeds, and judged by
//! one set of criteria ([`evaluate`]).
//!
//! A case is one change to the nominal scenario — a later or slower camera, more noise, a heavier
//! or more flexible arm, an unknown payload, lost frames, a farther start, a slower swing, a
//! workpiece that stops — and every case is seeded the same way ([`crate::paper::with_seed`]).
//! [`sweep`] runs cases × laws × seeds on all cores (rayon); the `kvs-sim` binary prints, writes
//! and plots the records.

mod case;
mod evaluate;
#[cfg(feature = "plot")]
mod plot;
pub mod random;
mod report;
mod robots;
pub mod spec;

pub use case::Case;
pub use evaluate::{evaluate, evaluate_on, Criteria, RunRecord};
#[cfg(feature = "plot")]
pub use plot::plot_grid;
pub use report::{markdown_table, summarize, wilson_interval, Summary};
pub use robots::{arm_scenario, run_arm, run_robot, Robot};
pub use spec::CaseSpec;

use kvs_core::controller::{ControllerConfig, Law as CoreLaw, Telemetry};
use kvs_core::kvs::{FeatureSet, JacobianConfig};
use rayon::prelude::*;

use crate::controller::KvsController;
use crate::paper;
use crate::scenario::{RunLog, Scenario};
use crate::SimError;

/// A shipped law.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Law {
    /// The tailored law (9): the Fig. 6 preset ([`paper::fig6_config`]).
    Tailored,
    /// The constrained-optimal law: the Fig. 12 preset (`paper::fig12_config`, feature `qp`).
    Optimal,
    /// The generic law (3) on the pose features with the Fig. 6 settings otherwise.
    Jacobian,
}

impl Law {
    /// Every law.
    pub const ALL: [Law; 3] = [Law::Tailored, Law::Optimal, Law::Jacobian];

    /// The law's name on the command line and in records.
    pub fn name(&self) -> &'static str {
        match self {
            Law::Tailored => "tailored",
            Law::Optimal => "optimal",
            Law::Jacobian => "jacobian",
        }
    }

    /// The law called `name`.
    pub fn from_name(name: &str) -> Option<Law> {
        Law::ALL.into_iter().find(|l| l.name() == name)
    }

    /// The preset's configuration: the paper's ([`paper::fig6_config`], [`paper::fig12_config`]),
    /// the tailored and optimal laws with the look-at task on ([`look_at`]). Not the generic law
    /// (3): it servos the whole tool's pose, and turned toward the target during the approach on
    /// the M-16iB it lost `far_start` and `link_mass_plus20` (12/12 → 0/12 each, seeds 1001–1012).
    pub fn config(&self) -> Result<ControllerConfig, SimError> {
        match self {
            Law::Jacobian => self.paper_config().map(search),
            _ => self.paper_config().map(look_at).map(search),
        }
    }

    /// The paper's configuration of this law, as its figures use it.
    fn paper_config(&self) -> Result<ControllerConfig, SimError> {
        match self {
            Law::Tailored => Ok(paper::fig6_config()),
            #[cfg(feature = "qp")]
            Law::Optimal => Ok(paper::fig12_config()),
            #[cfg(not(feature = "qp"))]
            Law::Optimal => Err(SimError::config(
                "law",
                "optimal needs kvs-sim built with the `qp` feature",
            )),
            Law::Jacobian => Ok(ControllerConfig {
                law: CoreLaw::Jacobian(JacobianConfig {
                    features: FeatureSet::Pose,
                    ..JacobianConfig::default()
                }),
                ..paper::fig6_config()
            }),
        }
    }
}

/// `cfg` with the look-at task on ([`kvs_core::controller::LookAtConfig`], its default
/// distances): while the tool is more than 3 cm from the target the eye-in-hand camera is turned
/// toward the estimate, fully from 15 cm, so an approach or a re-acquisition after a change of
/// motion keeps the workpiece in the image. On the family (`--cases random`, seeds 7001–7200,
/// never used while building it): tailored 114 → 120/198, optimal 94 → 102/198; the fixed cases
/// keep their pass counts (the optimal law's gain some) and spend less time out of view
/// (`docs/estimator.md`).
pub fn look_at(cfg: ControllerConfig) -> ControllerConfig {
    ControllerConfig {
        look_at: kvs_core::controller::LookAtConfig {
            enabled: true,
            ..cfg.look_at
        },
        ..cfg
    }
}

/// `cfg` with the search on ([`kvs_core::controller::SearchConfig`], its default rates): while
/// engaged without an estimate the eye-in-hand camera turns toward where the target was last
/// seen, or before that toward the scenario's [`crate::target::Target::rest_point`]
/// ([`with_watch_point`]).
pub fn search(cfg: ControllerConfig) -> ControllerConfig {
    ControllerConfig {
        search: kvs_core::controller::SearchConfig {
            enabled: true,
            ..cfg.search
        },
        ..cfg
    }
}

/// `cfg` with the search's watch point, when it has none, at the scenario target's
/// [`crate::target::Target::rest_point`]: where a user would say the workpiece hangs.
pub fn with_watch_point(
    cfg: &ControllerConfig,
    target: &crate::target::Target,
) -> ControllerConfig {
    let mut cfg = *cfg;
    if cfg.search.watch_point.is_none() {
        let p = target.rest_point();
        cfg.search.watch_point = Some([p.x, p.y, p.z]);
    }
    cfg
}

/// `cfg` with the optimal law's field-of-view rows ([`kvs_core::optimal::ViewConfig`]) told
/// the scenario camera's lens, its half angle (as a user configures the lens they servo
/// with); any other law as it is.
pub fn with_lens(cfg: &ControllerConfig, half_angle: f64) -> ControllerConfig {
    #[allow(unused_mut)]
    let mut cfg = *cfg;
    #[cfg(feature = "qp")]
    if let CoreLaw::Optimal { optimal, .. } = &mut cfg.law {
        optimal.view.half_angle = half_angle.min(89f64.to_radians());
    }
    #[cfg(not(feature = "qp"))]
    let _ = half_angle;
    cfg
}

/// `cfg` with `key=value` settings applied, e.g. `vsdc.meas_pos_std=[0.003, 0.003, 0.003]` or
/// `rdc.law.gain=40`: dotted paths into the configuration's TOML form, values in TOML syntax.
/// An unknown key or a bad value is an error that names the setting.
pub fn with_settings(
    cfg: &ControllerConfig,
    settings: &[String],
) -> Result<ControllerConfig, String> {
    if settings.is_empty() {
        return Ok(*cfg);
    }
    let mut table: toml::Table = cfg
        .to_toml()
        .parse()
        .map_err(|e| format!("configuration as TOML: {e}"))?;
    for s in settings {
        let (key, value) = s
            .split_once('=')
            .ok_or_else(|| format!("setting `{s}`: expected key=value"))?;
        let value: toml::Value = format!("v = {}", value.trim())
            .parse::<toml::Table>()
            .map_err(|e| format!("setting `{s}`: the value is not TOML: {e}"))?
            .remove("v")
            .ok_or_else(|| format!("setting `{s}`: no value"))?;
        let path: Vec<&str> = key.trim().split('.').collect();
        let (last, parents) = path
            .split_last()
            .ok_or_else(|| format!("setting `{s}`: empty key"))?;
        let mut t = &mut table;
        for p in parents {
            t = t
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .ok_or_else(|| format!("setting `{s}`: `{p}` is not a table"))?;
        }
        t.insert(last.to_string(), value);
        // Checked one setting at a time, so the error names the setting (and not the
        // configuration's internal TOML).
        let cfg: ControllerConfig = toml::from_str(&table.to_string())
            .map_err(|e| format!("setting `{s}`: {}", e.message().trim()))?;
        cfg.validate().map_err(|e| format!("setting `{s}`: {e}"))?;
    }
    ControllerConfig::from_toml(&table.to_string()).map_err(|e| format!("settings: {e}"))
}

/// What the camera hands the controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Vision {
    /// The target's pose with the case's Gaussian noise.
    #[default]
    Simulated,
    /// Rendered frames of an AprilTag on the workpiece read by the detector
    /// ([`crate::rendered`]); the case's camera noise scales the sensor's grey-level noise
    /// (2 levels per mm of the nominal 1 mm), its rate, latency, dropouts and blackouts stay.
    Rendered,
    /// A diagnostic, not a camera anyone has: the pose without noise, 120 Hz, 2 ms late (the
    /// case's dropouts, blackouts and field of view stay). What fails with it is the
    /// estimator's models and the controller's, not the camera's noise, rate or latency.
    Ideal,
}

impl Vision {
    /// `simulated`, `rendered` or `ideal`.
    pub fn name(&self) -> &'static str {
        match self {
            Vision::Simulated => "simulated",
            Vision::Rendered => "rendered",
            Vision::Ideal => "ideal",
        }
    }

    /// The vision named `name`.
    pub fn from_name(name: &str) -> Option<Vision> {
        [Vision::Simulated, Vision::Rendered, Vision::Ideal]
            .into_iter()
            .find(|v| v.name() == name)
    }

    /// `sc`'s camera switched to this vision.
    pub fn apply<const N: usize>(&self, sc: &mut Scenario<N>) {
        self.apply_logging(sc, false);
    }

    /// [`Self::apply`], the rendered frames kept for the log when `log_frames`.
    pub fn apply_logging<const N: usize>(&self, sc: &mut Scenario<N>, log_frames: bool) {
        if *self == Vision::Ideal {
            let cam = &mut sc.camera;
            cam.position_noise = 0.0;
            cam.orientation_noise = 0.0;
            cam.period = 1.0 / 120.0;
            cam.latency = 0.002;
        }
        if *self == Vision::Rendered {
            let mut r = crate::rendered::RenderedCamera {
                log_frames,
                ..Default::default()
            };
            r.imaging.noise_std *= sc.camera.position_noise / 1e-3;
            sc.camera.imaging = Some(r);
        }
    }
}

/// One run of the suite with everything the figures need (`N` joints: 6 on the M-16iB).
pub struct SuiteRun<const N: usize = 6> {
    /// The judged record.
    pub record: RunRecord,
    /// The per-tick log.
    pub log: RunLog<N>,
    /// The controller's telemetry per tick.
    pub telemetry: Vec<Telemetry<N>>,
}

/// Runs `law` (or `cfg`, when given, instead of the law's preset) on `case` with `seed`, for
/// `duration` s (the scenario's 8 s when `None`).
pub fn run(
    case: Case,
    law: Law,
    seed: u64,
    cfg: Option<&ControllerConfig>,
    duration: Option<f64>,
) -> Result<SuiteRun, SimError> {
    run_with(case, law, seed, cfg, duration, Vision::Simulated, false)
}

/// [`run`] with the camera's `vision`; `log_frames`: keep the rendered frames in the log
/// (for the MCAP).
pub fn run_with(
    case: Case,
    law: Law,
    seed: u64,
    cfg: Option<&ControllerConfig>,
    duration: Option<f64>,
    vision: Vision,
    log_frames: bool,
) -> Result<SuiteRun, SimError> {
    let cfg = match cfg {
        Some(c) => *c,
        None => law.config()?,
    };
    let sc = case.scenario(seed)?;
    let job = Job {
        robot: Robot::M16ib,
        case,
        law,
        seed,
    };
    run_scenario(sc, job, &cfg, duration, vision, log_frames)
}

/// Runs `job`'s scenario `sc` (any arm) with `cfg`, judged as `job`'s case: the one body of
/// [`run_with`] and [`run_arm`].
pub(crate) fn run_scenario<const N: usize>(
    mut sc: Scenario<N>,
    job: Job,
    cfg: &ControllerConfig,
    duration: Option<f64>,
    vision: Vision,
    log_frames: bool,
) -> Result<SuiteRun<N>, SimError> {
    vision.apply_logging(&mut sc, log_frames);
    if let Some(d) = duration {
        sc.duration = d;
    }
    let cfg = &with_watch_point(&with_lens(cfg, sc.camera.fov_half_angle), &sc.target);
    let mut ctl = KvsController::new(&sc.model, sc.camera.mount, cfg)
        .map_err(|_| SimError::config("controller", "invalid controller configuration"))?
        .with_name(job.law.name());
    let log = sc.run(&mut ctl)?;
    let restarts = ctl.inner().vsdc().estimator().estimate().counters.restarts;
    let telemetry = std::mem::take(&mut ctl.telemetry);
    #[allow(unused_mut)]
    let mut record = evaluate_on(
        job.robot,
        job.case,
        job.law.name(),
        job.seed,
        &log,
        Some(&telemetry),
        restarts,
    );
    #[cfg(feature = "qp")]
    {
        record.failed_plans = ctl.failed_plans as u64;
    }
    Ok(SuiteRun {
        record,
        log,
        telemetry,
    })
}

/// One cell of a sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Job {
    /// The arm.
    pub robot: Robot,
    /// The case.
    pub case: Case,
    /// The law.
    pub law: Law,
    /// The seed.
    pub seed: u64,
}

/// Every `case × law × seed` job on the M-16iB, cases outermost.
pub fn grid(cases: &[Case], laws: &[Law], seeds: &[u64]) -> Vec<Job> {
    grid_on(&[Robot::M16ib], cases, laws, seeds)
}

/// Every `robot × case × law × seed` job, robots outermost; the cases an arm does not have
/// ([`Robot::has_case`]) are left out.
pub fn grid_on(robots: &[Robot], cases: &[Case], laws: &[Law], seeds: &[u64]) -> Vec<Job> {
    let mut jobs = Vec::new();
    for &robot in robots {
        for &case in cases.iter().filter(|c| robot.has_case(**c)) {
            for &law in laws {
                for &seed in seeds {
                    jobs.push(Job {
                        robot,
                        case,
                        law,
                        seed,
                    });
                }
            }
        }
    }
    jobs
}

/// Runs `jobs` in parallel on rayon's pool, each law with its preset changed by `settings`
/// ([`with_settings`]); `progress` is called once per finished job. A job whose scenario or
/// controller cannot be built gives an `Err` in its place; the records come back in the jobs'
/// order.
pub fn sweep(
    jobs: &[Job],
    settings: &[String],
    duration: Option<f64>,
    vision: Vision,
    progress: &(dyn Fn(&Job) + Sync),
) -> Result<Vec<Result<RunRecord, SimError>>, String> {
    let mut configs = Vec::new();
    for robot in Robot::ALL {
        for law in Law::ALL {
            if jobs.iter().any(|j| j.law == law && j.robot == robot) {
                let cfg = robot
                    .config(law)
                    .map_err(|e| format!("{} on {}: {e}", law.name(), robot.name()))?;
                configs.push(((robot, law), with_settings(&cfg, settings)?));
            }
        }
    }
    Ok(jobs
        .par_iter()
        .map(|j| {
            let cfg = configs
                .iter()
                .find(|(k, _)| *k == (j.robot, j.law))
                .map(|(_, c)| c);
            let r = run_robot(j.robot, j.case, j.law, j.seed, cfg, duration, vision);
            progress(j);
            r
        })
        .collect())
}
