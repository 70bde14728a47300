//! `kvs-robot-sim`: the simulated M-16iB-like robot and its eye-in-hand camera on the kvs
//! services, in real time (1 kHz joint states, 30 Hz camera with 33 ms latency) — the Fig. 6
//! scenario with the controller in another process. Prints (and optionally writes) a JSON
//! summary: the tracking metrics, the link counters and the round-trip latency.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use kvs_ipc::process::Wait;
use kvs_ipc::robot::Remote;
use kvs_ipc::{node, Names, Ports};
use kvs_sim::{Metrics, MetricsConfig, Scenario};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum WaitArg {
    /// Busy-wait for each command (lowest latency, one core).
    Spin,
    /// Wait on iceoryx2 events.
    Event,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum VisionArg {
    /// The target's pose with Gaussian noise on <prefix>/vision.
    Simulated,
    /// Rendered 640×480 frames of an 8 cm tag36h11 on <prefix>/frames (33 ms after capture)
    /// for a vision process (kvs-vision), instead of measurements.
    Rendered,
}

/// The simulated robot and camera of the Fig. 6 scenario on the kvs services: publishes
/// <prefix>/joint_state (1 kHz) and <prefix>/vision (30 Hz, 33 ms late), applies
/// <prefix>/command; waits for a controller to answer before the clock starts. A tick's
/// command counts as missed when it has not arrived 0.9 ms after the tick. Prints a JSON
/// summary (tracking metrics, link counters, round-trip latency). Exit codes: 0 done, 1 the
/// run failed (no controller, transport error), 2 bad arguments.
#[derive(clap::Parser)]
#[command(name = "kvs-robot-sim", version)]
struct Cli {
    /// Service prefix.
    #[arg(long, default_value = "kvs/m16ib")]
    prefix: String,
    /// Simulated time (s).
    #[arg(long, default_value_t = 8.0)]
    duration: f64,
    /// How to wait for each command.
    #[arg(long, value_enum, default_value = "spin")]
    wait: WaitArg,
    /// Consecutive missed commands after which the controller is declared lost (the joints
    /// then hold with gravity compensation).
    #[arg(long, default_value_t = 5)]
    lost_after: u64,
    /// Seconds to wait for a controller to answer.
    #[arg(long = "connect-timeout", default_value_t = 20.0)]
    connect_timeout: f64,
    /// Pin to this CPU.
    #[arg(long)]
    cpu: Option<usize>,
    /// Also write the JSON summary to this file.
    #[arg(long)]
    summary: Option<PathBuf>,
    /// Wait up to 100 ms for each tick's command instead (functional tests on machines that
    /// cannot hold real time; joint states are then stamped with the plant's own time).
    #[arg(long)]
    lockstep: bool,
    /// What the camera publishes.
    #[arg(long, value_enum, default_value = "simulated")]
    vision: VisionArg,
}

fn main() -> ExitCode {
    let cli = <Cli as clap::Parser>::parse();
    if let Some(c) = cli.cpu {
        if let Err(e) = kvs_ipc::pin_to_cpu(c) {
            eprintln!("kvs-robot-sim: {e}");
            return ExitCode::from(2);
        }
    }
    let wait = match cli.wait {
        WaitArg::Spin => Wait::Spin,
        WaitArg::Event => Wait::Event,
    };
    match run(
        &cli.prefix,
        cli.duration,
        wait,
        cli.lost_after,
        cli.connect_timeout,
        cli.summary,
        cli.lockstep,
        cli.vision == VisionArg::Rendered,
    ) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("kvs-robot-sim: {e}");
            ExitCode::from(1)
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn run(
    prefix: &str,
    duration: f64,
    wait: Wait,
    lost_after: u64,
    connect: f64,
    summary: Option<PathBuf>,
    lockstep: bool,
    rendered: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut sc = Scenario::m16ib_swinging()?;
    sc.duration = duration;
    if rendered {
        sc.camera.imaging = Some(kvs_sim::rendered::RenderedCamera {
            detect_in_process: false,
            ..Default::default()
        });
    }
    let node = node(&format!("kvs-robot-sim-{}", std::process::id()))?;
    let ports = Ports::new(&node, Names::new(prefix)?);
    let mut remote =
        Remote::new(&ports, &sc.model, sc.dt, wait, lost_after)?.with_lockstep(lockstep);
    if let Some(r) = &sc.camera.imaging {
        let p = r.lens.pinhole;
        remote = remote.with_frames(
            &ports,
            p.width as usize * p.height as usize,
            sc.camera.latency,
            r.imaging.exposure,
        )?;
    }
    let mut plant = kvs_sim::Plant::new(&sc.model, sc.plant, &sc.q0)?;
    let first = plant.measure(sc.dt);
    eprintln!("kvs-robot-sim: prefix {prefix:?}, waiting for a controller");
    if !remote.connect(&first, Duration::from_secs_f64(connect))? {
        return Err(format!("no controller answered on {prefix:?} within {connect} s").into());
    }
    let log = sc.run(&mut remote)?;
    let m = Metrics::compute(&log, &MetricsConfig::default());
    let link = remote.finish_stats();
    let out = serde_json::json!({
        "converge_time": m.converge_time,
        "rms_position": m.rms_position,
        "max_position": m.max_position,
        "rms_orientation": m.rms_orientation,
        "peak_torque_ratio": m.peak_torque_ratio,
        "velocity_violations": m.velocity_violations,
        "outcome": format!("{:?}", log.outcome),
        "vision": log.vision.map(|v| v.to_json()),
        "link": link,
    });
    let text = serde_json::to_string_pretty(&out)?;
    println!("{text}");
    if let Some(p) = summary {
        std::fs::write(p, text)?;
    }
    Ok(())
}
