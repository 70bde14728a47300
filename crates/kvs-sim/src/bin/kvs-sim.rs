//! `kvs-sim`: the robustness suite on the command line.
//!
//! ```text
//! kvs-sim run   [--case nominal] [--law tailored] [--seed 1] [--config FILE.toml] [--out DIR]
//! kvs-sim sweep [--robots m16ib] [--cases all] [--laws tailored,optimal] [--seeds 1..12] [--json F] [--md F] [--png F]
//! ```

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use kvs_core::ControllerConfig;
use kvs_sim::suite::{self, Case, Law, Robot, RunRecord, Vision};

/// `println!` that does not panic when stdout is closed (`kvs-sim sweep | head`): the output is
/// dropped, the run goes on.
macro_rules! say {
    ($($arg:tt)*) => {{
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

#[derive(Parser)]
#[command(
    name = "kvs-sim",
    version,
    about = "The kvs robustness suite: the 6-DOF swinging-target task under named changes, judged by one set of criteria."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// One scenario: prints its record, writes plots, an MCAP log and the record (JSON) to --out.
    Run {
        /// The arm: `m16ib` (the paper's), `ur10` or `panda` (on those two `jacobian` is the
        /// pose law for any arm); the case file's, or the M-16iB, by default.
        #[arg(long, value_parser = parse_robot)]
        robot: Option<Robot>,
        /// The case: a built-in case's name or a case file (`my_case.toml`).
        #[arg(long, default_value = "nominal", value_parser = parse_case)]
        case: Case,
        /// The law's preset.
        #[arg(long, default_value = "tailored", value_parser = parse_law)]
        law: Law,
        /// Camera noise seed (the plant's encoder seed is seed + 100).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// A controller configuration (TOML) used instead of the law's preset.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Change one setting of the configuration: `--set rdc.law.kp=300` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        settings: Vec<String>,
        /// Simulated time (s); the scenario's 8 s by default.
        #[arg(long)]
        duration: Option<f64>,
        /// What the camera hands the controller: `simulated` (the pose with Gaussian noise),
        /// `rendered` (frames of an AprilTag read by the detector, in process) or `ideal` (a
        /// diagnostic: the pose without noise at 120 Hz, 2 ms late).
        #[arg(long, default_value = "simulated", value_parser = parse_vision)]
        vision: Vision,
        /// Output folder (created if missing).
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Prints a law's preset as TOML (a starting point for --config files).
    Config {
        /// The law's preset.
        #[arg(long, default_value = "tailored", value_parser = parse_law)]
        law: Law,
        /// Change one setting: `--set rdc.law.kp=300` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        settings: Vec<String>,
    },
    /// Cases × laws × seeds in parallel on all cores; prints the table.
    Sweep {
        /// Comma-separated arms: `m16ib` (the paper's), `ur10`, `panda`; `auto`: the M-16iB
        /// and the arms the case files name. On the UR10 and the Panda `jacobian` is the pose
        /// law for any arm; `random` runs on the M-16iB only.
        #[arg(long, default_value = "auto")]
        robots: String,
        /// Comma-separated case names or case files (`my_case.toml`, see
        /// `kvs_sim::suite::spec`), or `all` (the built-in cases).
        #[arg(long, default_value = "all")]
        cases: String,
        /// Comma-separated law names.
        #[arg(long, default_value = "tailored,optimal")]
        laws: String,
        /// Seeds: `A..B` (inclusive), a comma-separated list, or both (`1..6,9`).
        #[arg(long, default_value = "1..12")]
        seeds: String,
        /// Simulated time per run (s); the scenario's 8 s by default.
        #[arg(long)]
        duration: Option<f64>,
        /// What the camera hands the controller: `simulated`, `rendered` or `ideal` (see `run`).
        #[arg(long, default_value = "simulated", value_parser = parse_vision)]
        vision: Vision,
        /// Write one JSON record per run (a JSON array) to this file.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the Markdown table to this file.
        #[arg(long)]
        md: Option<PathBuf>,
        /// Draw the passed-seed chart into this PNG.
        #[arg(long)]
        png: Option<PathBuf>,
        /// Change one setting of every law's preset: `--set vsdc.gate=25` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        settings: Vec<String>,
        /// Worker threads (all cores by default).
        #[arg(long)]
        threads: Option<usize>,
    },
}

fn parse_case(s: &str) -> Result<Case, String> {
    Case::from_name_or_file(s)
}

fn parse_robot(s: &str) -> Result<Robot, String> {
    Robot::from_name(s).ok_or_else(|| format!("unknown arm `{s}`; arms: m16ib, ur10, panda"))
}

fn parse_vision(s: &str) -> Result<Vision, String> {
    Vision::from_name(s)
        .ok_or_else(|| format!("unknown vision {s:?}: simulated, rendered or ideal"))
}

fn parse_law(s: &str) -> Result<Law, String> {
    Law::from_name(s).ok_or_else(|| {
        let names: Vec<_> = Law::ALL.iter().map(Law::name).collect();
        format!("unknown law `{s}`; laws: {}", names.join(", "))
    })
}

fn parse_cases(s: &str) -> Result<Vec<Case>, String> {
    if s == "all" {
        return Ok(Case::ALL.to_vec());
    }
    s.split(',').map(|c| parse_case(c.trim())).collect()
}

fn parse_seeds(s: &str) -> Result<Vec<u64>, String> {
    let mut out = Vec::new();
    for part in s.split(',') {
        let part = part.trim();
        let num = |x: &str| {
            x.trim()
                .parse::<u64>()
                .map_err(|_| format!("--seeds: `{x}` is not a seed (a whole number >= 0)"))
        };
        if let Some((a, b)) = part.split_once("..") {
            let (a, b) = (num(a)?, num(b.trim_start_matches('='))?);
            if b < a {
                return Err(format!("--seeds: empty range `{part}`"));
            }
            out.extend(a..=b);
        } else {
            out.push(num(part)?);
        }
    }
    Ok(out)
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn print_record(r: &RunRecord) {
    say!(
        "{}{} / {} / seed {}: {}{}",
        match r.robot {
            Robot::M16ib => String::new(),
            robot => format!("{} / ", robot.name()),
        },
        r.case.name(),
        r.law,
        r.seed,
        match (r.judged, r.infeasible, r.ok) {
            (_, true, _) => "not judged (the draw asks more than the arm or the camera has)",
            (false, _, _) =>
                "not judged (shorter than its steady window, or its disturbance's recovery)",
            (true, _, true) => "ok",
            (true, _, false) => "FAILED",
        },
        if r.failed.is_empty() || !r.judged {
            String::new()
        } else {
            format!(" ({})", r.failed.join(", "))
        }
    );
    let ms = |x: f64| {
        if x.is_finite() {
            format!("{x:.3} s")
        } else {
            "never".into()
        }
    };
    say!(
        "  engaged at {}; {}",
        ms(r.engaged_at),
        if r.time_to_5mm.is_finite() {
            format!("|e_p| < 5 mm {:.3} s later", r.time_to_5mm)
        } else {
            "|e_p| never under 5 mm".into()
        }
    );
    if r.rms_mm.is_finite() {
        say!(
            "  from 3 s after engagement: RMS {:.2} mm, {:.3} deg; max {:.2} mm",
            r.rms_mm,
            r.rms_deg,
            r.max_mm
        );
    } else {
        say!("  no steady window (the run ends before 3 s after engagement)");
    }
    say!(
        "  torque: peak requested {:.2}, applied {:.2} of the limit; over the limit on {:.2} % of ticks; feedback throttled on {:.1} %; largest 1 ms step {:.2} of the limit (J{} at {:.3} s)",
        r.peak_requested,
        r.peak_applied,
        r.over_limit_pct,
        r.throttled_pct,
        r.max_step,
        r.max_step_at.1 + 1,
        r.max_step_at.0
    );
    say!(
        "  out of view {:.3} s; estimator starts {}; re-acquisitions {}",
        r.time_out_of_view,
        r.restarts,
        r.reacquisitions
    );
}

/// Per tick: time, mode, |e_p| (mm), orientation error (°), estimate error (mm and °), the error the
/// controller sees (its estimate against its tool pose, mm), the estimate's position error per
/// base axis (mm) and its velocity error's norm (mm/s), the limits' velocity and reference
/// scales and the joints the position limits held ([`kvs_core::Telemetry`]), and per joint
/// the requested and commanded torque over the limit, the acceleration reference and the
/// position tracking error `q_d − q_measured` (rad).
fn ticks_csv<const N: usize>(run: &suite::SuiteRun<N>) -> String {
    let mut s = String::from("t,mode,e_mm,e_deg,est_err_mm,est_err_deg,ctl_err_mm,in_view");
    s.push_str(
        ",est_x_mm,est_y_mm,est_z_mm,est_vel_mm_s,velocity_scale,reference_scale,position_limited",
    );
    for p in ["req", "cmd", "qdd_ref", "qerr"] {
        for j in 1..=N {
            s.push_str(&format!(",{p}{j}"));
        }
    }
    s.push('\n');
    let lim = &run.log.torque_limits;
    for (r, tel) in run.log.records.iter().zip(&run.telemetry) {
        let est = r.estimate.map_or(f64::NAN, |e| {
            (e.pose.trans - r.target.pose.trans).norm() * 1e3
        });
        let est_deg = r.estimate.map_or(f64::NAN, |e| {
            kvs_core::imaging::rotation_log(&(e.pose.rot * r.target.pose.rot.transpose()))
                .norm()
                .to_degrees()
        });
        s.push_str(&format!(
            "{:.3},{},{:.4},{:.4},{:.4},{:.4},{:.4},{}",
            r.t,
            r.mode,
            r.pos_error.norm() * 1e3,
            r.rot_error.to_degrees(),
            est,
            est_deg,
            tel.position_error.norm() * 1e3,
            u8::from(r.in_view)
        ));
        let (d, dv) = r.estimate.map_or(([f64::NAN; 3], f64::NAN), |e| {
            let d = (e.pose.trans - r.target.pose.trans) * 1e3;
            ([d.x, d.y, d.z], (e.lin_vel - r.target.lin_vel).norm() * 1e3)
        });
        s.push_str(&format!(
            ",{:.4},{:.4},{:.4},{:.3},{:.4},{:.4},{}",
            d[0], d[1], d[2], dv, tel.velocity_scale, tel.reference_scale, tel.position_limited
        ));
        for j in 0..N {
            s.push_str(&format!(",{:.4}", tel.clipping.requested[j] / lim[j]));
        }
        for j in 0..N {
            s.push_str(&format!(",{:.4}", r.tau_cmd[j] / lim[j]));
        }
        for j in 0..N {
            s.push_str(&format!(",{:.4}", r.qdd_ref[j]));
        }
        for j in 0..N {
            s.push_str(&format!(",{:.6}", r.q_ref[j] - r.q_meas[j]));
        }
        s.push('\n');
    }
    s
}

fn run_one(
    robot: Option<Robot>,
    case: Case,
    law: Law,
    seed: u64,
    config: Option<PathBuf>,
    settings: &[String],
    duration: Option<f64>,
    vision: Vision,
    out: &Path,
) -> Result<bool, String> {
    let robot = robot
        .or_else(|| case.spec().robot.as_deref().and_then(Robot::from_name))
        .unwrap_or_default();
    if !robot.has_case(case) {
        return Err(format!(
            "case `{}` does not run on the {}",
            case.name(),
            robot.name()
        ));
    }
    let cfg = match &config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| format!("cannot read {}: {e}", p.display()))?;
            ControllerConfig::from_toml(&text).map_err(|e| format!("{}: {e}", p.display()))?
        }
        None => robot.config(law).map_err(|e| e.to_string())?,
    };
    let cfg = suite::with_settings(&cfg, settings)?;
    let cfg = suite::with_settings(&cfg, &case.spec().settings)
        .map_err(|e| format!("case {}: {e}", case.name()))?;
    let t0 = Instant::now();
    let e = |e: kvs_sim::SimError| format!("run: {e}");
    let arm = |r| suite::run_arm(robot, r, case, law, seed, &cfg, duration, vision, true);
    match robot {
        Robot::M16ib => {
            let run = suite::run_with(case, law, seed, Some(&cfg), duration, vision, true);
            report_run(run.map_err(e)?, t0, robot, out)
        }
        Robot::Ur10 => report_run(
            arm(&kvs_sim::arms::ur10().map_err(e)?).map_err(e)?,
            t0,
            robot,
            out,
        ),
        Robot::Panda => {
            let p = kvs_sim::arms::panda().map_err(e)?;
            let run = suite::run_arm(robot, &p, case, law, seed, &cfg, duration, vision, true);
            report_run(run.map_err(e)?, t0, robot, out)
        }
    }
}

/// Prints `run`'s record and writes its plots, MCAP log, per-tick CSV and JSON record to `out`.
fn report_run<const N: usize>(
    run: suite::SuiteRun<N>,
    t0: Instant,
    robot: Robot,
    out: &Path,
) -> Result<bool, String> {
    let (case, law, seed) = (run.record.case, run.record.law.clone(), run.record.seed);
    let wall = t0.elapsed().as_secs_f64();
    let sim = run.log.records.last().map_or(0.0, |r| r.t);
    print_record(&run.record);
    say!(
        "  simulated {sim:.1} s in {:.0} ms ({:.0}x real time)",
        wall * 1e3,
        sim / wall
    );
    if let Some(v) = &run.record.vision {
        let n = v.frames.max(1) as f64;
        say!(
            "  rendered camera: {} frames, {} detected, {} ambiguous ({} resolved by the estimate); render {:.2} ms mean ({:.2} worst), detect {:.2} ms mean ({:.2} worst)",
            v.frames,
            v.detected,
            v.ambiguous,
            v.resolved_by_prediction,
            v.render_total / n * 1e3,
            v.render_max * 1e3,
            v.detect_total / n * 1e3,
            v.detect_max * 1e3
        );
    }
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let prefix = match robot {
        Robot::M16ib => format!("{}_{law}_seed{seed}", case.name()),
        r => format!("{}_{}_{law}_seed{seed}", r.name(), case.name()),
    };
    for p in kvs_sim::plot::plot_run(&run.log, out, &prefix).map_err(|e| e.to_string())? {
        say!("wrote {}", p.display());
    }
    let mcap = out.join(format!("{prefix}.mcap"));
    kvs_sim::record::write_mcap(&mcap, &run.log, &kvs_sim::record::RecordOptions::default())
        .map_err(|e| e.to_string())?;
    say!("wrote {}", mcap.display());
    let csv = out.join(format!("{prefix}.csv"));
    write(&csv, &ticks_csv(&run))?;
    say!("wrote {}", csv.display());
    let json = out.join(format!("{prefix}.json"));
    write(&json, &format!("{:#}\n", run.record.to_json()))?;
    say!("wrote {}", json.display());
    // A run not judged is no failure (exit 0); it says so above.
    Ok(run.record.ok || !run.record.judged)
}

#[allow(clippy::too_many_arguments)]
fn run_sweep(
    robots: &str,
    cases: &str,
    laws: &str,
    seeds: &str,
    duration: Option<f64>,
    vision: Vision,
    json: Option<PathBuf>,
    md: Option<PathBuf>,
    png: Option<PathBuf>,
    settings: &[String],
    threads: Option<usize>,
) -> Result<bool, String> {
    let cases = parse_cases(cases).map_err(|e| format!("--cases: {e}"))?;
    let laws: Vec<Law> = laws
        .split(',')
        .map(|l| parse_law(l.trim()))
        .collect::<Result<_, _>>()
        .map_err(|e| format!("--laws: {e}"))?;
    let robots: Vec<Robot> = if robots == "auto" {
        Robot::ALL
            .into_iter()
            .filter(|r| {
                *r == Robot::M16ib
                    || cases
                        .iter()
                        .any(|c| c.spec().robot.as_deref() == Some(r.name()))
            })
            .collect()
    } else {
        robots
            .split(',')
            .map(|r| parse_robot(r.trim()).map_err(|e| format!("--robots: {e}")))
            .collect::<Result<_, _>>()?
    };
    let seeds = parse_seeds(seeds)?;
    if let Some(n) = threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| format!("--threads: {e}"))?;
    }
    let jobs = suite::grid_on(&robots, &cases, &laws, &seeds);
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::new(jobs.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs  {elapsed} (eta {eta}) {msg}")
            .map_err(|e| e.to_string())?,
    );
    let t0 = Instant::now();
    let results = suite::sweep(&jobs, settings, duration, vision, &|j| {
        bar.set_message(format!("{} {} {}", j.case.name(), j.law.name(), j.seed));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    let mut records = Vec::with_capacity(results.len());
    for (j, r) in jobs.iter().zip(results) {
        match r {
            Ok(rec) => records.push(rec),
            Err(e) => {
                return Err(format!(
                    "{} / {} / {} / seed {}: {e}",
                    j.robot.name(),
                    j.case.name(),
                    j.law.name(),
                    j.seed
                ))
            }
        }
    }
    let summaries = suite::summarize(&records);
    let table = suite::markdown_table(&summaries);
    let ok = records.iter().filter(|r| r.ok).count();
    let threads = rayon::current_num_threads();
    let footer = format!(
        "{ok}/{} runs ok; {} runs in {wall:.1} s on {threads} threads\n",
        records.len(),
        records.len()
    );
    say!("{table}\n{footer}");
    if let Some(p) = &json {
        let all: Vec<_> = records.iter().map(RunRecord::to_json).collect();
        write(p, &format!("{:#}\n", serde_json::Value::Array(all)))?;
    }
    if let Some(p) = &md {
        write(p, &format!("{table}\n{footer}"))?;
    }
    if let Some(p) = &png {
        if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        }
        suite::plot_grid(p, &summaries).map_err(|e| e.to_string())?;
    }
    Ok(ok == records.len())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let res = match cli.command {
        Command::Run {
            robot,
            case,
            law,
            seed,
            config,
            settings,
            duration,
            vision,
            out,
        } => run_one(
            robot, case, law, seed, config, &settings, duration, vision, &out,
        ),
        Command::Config { law, settings } => law
            .config()
            .map_err(|e| e.to_string())
            .and_then(|c| suite::with_settings(&c, &settings))
            .map(|c| {
                say!("{}", c.to_toml());
                true
            }),
        Command::Sweep {
            robots,
            cases,
            laws,
            seeds,
            duration,
            vision,
            json,
            md,
            png,
            settings,
            threads,
        } => run_sweep(
            &robots, &cases, &laws, &seeds, duration, vision, json, md, png, &settings, threads,
        ),
    };
    match res {
        Ok(true) => ExitCode::SUCCESS,
        // Ran, but some run failed its criteria.
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("kvs-sim: {e}");
            ExitCode::from(2)
        }
    }
}
