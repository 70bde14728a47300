//! The main job: the M-16iB-like arm catches up with and tracks the swinging workpiece, seen by
//! the eye-in-hand camera at 30 Hz with 33 ms latency, on the high-fidelity plant (flexible
//! joints, friction and inertia mismatch, saturation, one-sample delay, encoder quantisation).
//!
//! Until the KVS controller lands, the controller is the naive vision baseline
//! ([`kvs::sim::VisionIkPd`]: delayed measurement held, inverse kinematics, joint PD + gravity),
//! so the run shows what latency and a 30 Hz hold cost. Writes PNG plots and an MCAP log
//! (open it in Foxglove) to `out/`.
//!
//! ```text
//! cargo run --release --example m16ib_swinging [-- --duration 8] [--out out]
//! ```

use std::path::Path;
use std::time::Instant;

use kvs::sim::plot::plot_run;
use kvs::sim::record::{write_mcap, RecordOptions};
use kvs::sim::{Metrics, MetricsConfig, Scenario, VisionIkPd};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut sc = Scenario::m16ib_swinging()?;
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--duration") {
        sc.duration = args.get(i + 1).ok_or("--duration needs seconds")?.parse()?;
    }
    let out = match args.iter().position(|a| a == "--out") {
        Some(i) => args.get(i + 1).ok_or("--out needs a directory")?.clone(),
        None => "out".to_string(),
    };
    let mut ctl = VisionIkPd::new(&sc.model, &sc.q0, sc.camera.mount, 8.0, 1.0, 0.06);
    let t0 = Instant::now();
    let log = sc.run(&mut ctl)?;
    let wall = t0.elapsed().as_secs_f64();
    let m = Metrics::compute(&log, &MetricsConfig::default());
    println!(
        "{} with {}: {:?}",
        log.scenario, log.controller, log.outcome
    );
    println!(
        "simulated {:.1} s in {:.1} ms ({:.0}x real time)",
        sc.duration,
        wall * 1e3,
        sc.duration / wall
    );
    println!(
        "camera: {} due, {} captured, {} out of view, {} delivered",
        log.camera.due, log.camera.captured, log.camera.out_of_view, log.camera.delivered
    );
    match m.converge_time {
        Some(t) => println!("converged (|e| < 5 mm for good) at {t:.3} s"),
        None => println!("did not converge to 5 mm"),
    }
    println!(
        "steady state from {:.2} s: RMS position {:.2} mm, max {:.2} mm, RMS orientation {:.3} deg",
        m.steady_from,
        m.rms_position * 1e3,
        m.max_position * 1e3,
        m.rms_orientation.to_degrees()
    );
    println!(
        "peak |tau_cmd|/tau_max per joint: {:.2?}",
        m.peak_torque_ratio
    );
    println!(
        "torque-limit violations (ticks):   {:?}",
        m.torque_violations
    );
    println!(
        "velocity-limit violations (ticks): {:?}",
        m.velocity_violations
    );
    println!("time out of view: {:.3} s", m.time_out_of_view);
    if let Some((d, t)) = m.min_clearance {
        println!(
            "min tool-workpiece clearance during approach: {:.1} mm at {t:.2} s",
            d * 1e3
        );
    }
    let dir = Path::new(&out);
    std::fs::create_dir_all(dir)?;
    for p in plot_run(&log, dir, "m16ib_swinging")? {
        println!("wrote {}", p.display());
    }
    let mcap = dir.join("m16ib_swinging.mcap");
    write_mcap(&mcap, &log, &RecordOptions::default())?;
    println!(
        "wrote {} ({} kB)",
        mcap.display(),
        std::fs::metadata(&mcap)?.len() / 1024
    );
    Ok(())
}
