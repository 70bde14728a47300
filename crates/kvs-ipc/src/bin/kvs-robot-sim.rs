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

const HELP: &str = "\
kvs-robot-sim — the simulated robot and camera of the Fig. 6 scenario on the kvs services

USAGE:
    kvs-robot-sim [--prefix kvs/m16ib] [--duration 8] [--wait spin|event] [--lost-after 5]
                  [--connect-timeout 20] [--cpu N] [--summary FILE.json] [--lockstep]
                  [--vision simulated|rendered]

Publishes <prefix>/joint_state (1 kHz) and <prefix>/vision (30 Hz, 33 ms late), applies
<prefix>/command. Waits for a controller to answer before the clock starts. With --vision
rendered the camera renders 640x480 grey frames of an 8 cm tag36h11 on the workpiece and
publishes them on <prefix>/frames (33 ms after capture) for a vision process (kvs-vision),
instead of measurements on <prefix>/vision. A tick's command
counts as missed when it has not arrived 0.9 ms after the tick; --lockstep waits up to 100 ms
for it instead (functional tests on machines that cannot hold real time).";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "-h" || a == "--help") {
        println!("{HELP}");
        return ExitCode::SUCCESS;
    }
    let mut prefix = "kvs/m16ib".to_string();
    let mut duration = 8.0;
    let mut wait = Wait::Spin;
    let mut lost_after = 5u64;
    let mut connect = 20.0;
    let mut summary: Option<PathBuf> = None;
    let mut rendered = false;
    let lockstep = args.iter().any(|a| a == "--lockstep");
    let args: Vec<String> = args.into_iter().filter(|a| a != "--lockstep").collect();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let v = it.next();
        let ok = match (a.as_str(), v) {
            ("--prefix", Some(v)) => {
                prefix = v.clone();
                true
            }
            ("--duration", Some(v)) => v.parse().map(|x| duration = x).is_ok(),
            ("--wait", Some(v)) => match v.as_str() {
                "spin" => {
                    wait = Wait::Spin;
                    true
                }
                "event" => {
                    wait = Wait::Event;
                    true
                }
                _ => false,
            },
            ("--lost-after", Some(v)) => v.parse().map(|x| lost_after = x).is_ok(),
            ("--connect-timeout", Some(v)) => v.parse().map(|x| connect = x).is_ok(),
            ("--cpu", Some(v)) => match v.parse::<usize>() {
                Ok(c) => kvs_ipc::pin_to_cpu(c).is_ok(),
                Err(_) => false,
            },
            ("--vision", Some(v)) => match v.as_str() {
                "simulated" => true,
                "rendered" => {
                    rendered = true;
                    true
                }
                _ => false,
            },
            ("--summary", Some(v)) => {
                summary = Some(PathBuf::from(v));
                true
            }
            _ => false,
        };
        if !ok {
            eprintln!("kvs-robot-sim: bad argument {a:?} (see --help)");
            return ExitCode::from(2);
        }
    }
    match run(
        &prefix, duration, wait, lost_after, connect, summary, lockstep, rendered,
    ) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("kvs-robot-sim: {e}");
            ExitCode::from(1)
        }
    }
}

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
