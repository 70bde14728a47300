//! The main job (the paper's Fig. 6): the M-16iB-like arm catches up with and tracks the swinging
//! workpiece, seen by the eye-in-hand camera at 30 Hz with 33 ms latency, on the high-fidelity
//! plant (flexible joints, friction and inertia mismatch, saturation, one-sample delay, encoder
//! quantisation), with the full cascade: VSDC → tailored Jacobian KVS (9) → DSC → RDC.
//!
//! Prints the metrics (against the naive baseline without latency compensation, for contrast),
//! writes PNG plots and an MCAP log (open it in Foxglove) to `out/`.
//!
//! ```text
//! cargo run --release --example m16ib_swinging [-- --duration 8] [--out out] [--config controller.toml] [--seed N] [--vision rendered]
//! ```
//!
//! `--vision rendered`: the camera renders frames of an AprilTag on the workpiece and the
//! detector's poses (with their covariance) are the measurements; the MCAP then carries the
//! frames (`/camera/image`) and the detections (`/camera/annotations`).

use std::path::Path;
use std::time::Instant;

use kvs::core::ControllerConfig;
use kvs::sim::paper::{engagement_stats, fig6_config, run_cascade, saturation_stats};
use kvs::sim::plot::plot_run;
use kvs::sim::record::{write_mcap, RecordOptions};
use kvs::sim::{Metrics, MetricsConfig, Scenario, VisionIkPd};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = kvs::cli::Example::new(
        "m16ib_swinging",
        "The main job (Fig. 6): the 6-DOF arm catches up with and tracks the swinging workpiece",
    )
    .seed()
    .duration()
    .config()
    .choice(
        "vision",
        &["simulated", "rendered"],
        "simulated: the pose with Gaussian noise (default); rendered: AprilTag frames read by the detector",
    )
    .parse();
    let mut sc = Scenario::m16ib_swinging()?;
    if let Some(s) = args.seed {
        // Camera noise seed s, plant (encoder) seed s + 100, as the robustness suite seeds.
        sc = kvs::sim::paper::with_seed(&sc, s);
    }
    if let Some(d) = args.duration {
        sc.duration = d;
    }
    let rendered = args
        .matches
        .get_one::<String>("vision")
        .is_some_and(|v| v == "rendered");
    if rendered {
        kvs::sim::suite::Vision::Rendered.apply_logging(&mut sc, true);
    }
    let out = args.out;
    let cfg: ControllerConfig = args.config.unwrap_or_else(fig6_config);
    let t0 = Instant::now();
    let (log, telemetry) = run_cascade(&sc, &cfg, "VSDC + tailored KVS (9) + DSC + RDC")?;
    let wall = t0.elapsed().as_secs_f64();
    let m = Metrics::compute(&log, &MetricsConfig::default());
    let e = engagement_stats(&log, 5e-3, 2.0);
    let s = saturation_stats(&log, &telemetry);
    println!(
        "{} with {}: {:?}",
        log.scenario, log.controller, log.outcome
    );
    println!(
        "seeds: camera noise {}, plant encoder {} (--seed N sets N and N + 100; `kvs-sim sweep` runs 12)",
        sc.camera.seed, sc.plant.seed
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
    if let Some(v) = &log.vision {
        let n = v.frames.max(1) as f64;
        println!(
            "rendered camera: {} frames, {} detected, {} ambiguous; render {:.2} ms, detect {:.2} ms per frame (mean)",
            v.frames,
            v.detected,
            v.ambiguous,
            v.render_total / n * 1e3,
            v.detect_total / n * 1e3
        );
    }
    println!(
        "engaged at {:.3} s; position error below 5 mm {:.3} s later",
        e.engaged_at, e.time_to_threshold
    );
    println!(
        "from 2 s after engagement: RMS position {:.2} mm, max {:.2} mm, {:.1} % of ticks below 5 mm, RMS orientation {:.3} deg",
        e.rms_position * 1e3,
        e.max_position * 1e3,
        e.fraction_within * 100.0,
        e.rms_orientation.to_degrees()
    );
    match m.converge_time {
        Some(t) => println!("converged for good (|e| < 5 mm to the end) at {t:.3} s"),
        None => println!("did not stay below 5 mm to the end"),
    }
    println!(
        "peak |tau_cmd|/tau_max per joint: {:.2?}",
        m.peak_torque_ratio
    );
    println!(
        "torque clipped {:.3} s in total (per joint {:.3?} s); velocity-limit violations {:?}",
        s.time_saturated, s.per_joint, m.velocity_violations
    );
    println!("time out of view: {:.3} s", m.time_out_of_view);
    if let Some((d, t)) = m.min_clearance {
        println!(
            "min tool-workpiece clearance during approach: {:.1} mm at {t:.2} s",
            d * 1e3
        );
    }
    // The naive baseline, for contrast.
    let mut base = VisionIkPd::new(&sc.model, &sc.q0, sc.camera.mount, 8.0, 1.0, 0.06);
    let bl = sc.run(&mut base)?;
    let be = engagement_stats(&bl, 5e-3, 2.0);
    println!(
        "baseline ({}): RMS position {:.2} mm, RMS orientation {:.3} deg",
        bl.controller,
        be.rms_position * 1e3,
        be.rms_orientation.to_degrees()
    );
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
