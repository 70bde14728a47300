//! The paper's Fig. 8: a blindly set high KVS gain (25 1/s, no engagement ramp) asks for several
//! times what the 4, 4, 2, 2, 1, 1 N·m motors can give; the clipped torques degrade the response
//! (overshoot, ringing, the target leaving the view). Compared with the tuned Fig. 6 setting;
//! plots the torques against their limits.
//!
//! ```text
//! cargo run --release --example torque_saturation [-- --out out]
//! ```

use std::path::Path;

use kvs::sim::paper::{fig6_config, fig8_config, run_cascade, saturation_stats};
use kvs::sim::plot::plot_run;
use kvs::sim::{Metrics, MetricsConfig, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = kvs::cli::Example::new(
        "torque_saturation",
        "The paper's Fig. 8: a blindly set high gain saturates the motors",
    )
    .parse()
    .out;
    let dir = Path::new(&out);
    std::fs::create_dir_all(dir)?;
    let sc = Scenario::m16ib_swinging()?;
    for (name, prefix, cfg) in [
        ("tuned (Fig. 6)", "fig8_tuned", fig6_config()),
        ("high gain (Fig. 8)", "fig8_high_gain", fig8_config()),
    ] {
        let (log, tel) = run_cascade(&sc, &cfg, name)?;
        let m = Metrics::compute(&log, &MetricsConfig::default());
        let s = saturation_stats(&log, &tel);
        println!("{name}:");
        println!(
            "  torque clipped {:.3} s (per joint {:.3?} s); peak requested |tau|/tau_max {:.2?}",
            s.time_saturated, s.per_joint, s.peak_requested
        );
        println!(
            "  largest error after first reaching 20 mm: {:.1} mm; time out of view {:.3} s; \
             velocity excess {:.2} rad/s; RMS position (steady state from {:.2} s) {:.2} mm",
            s.overshoot * 1e3,
            m.time_out_of_view,
            s.velocity_excess,
            m.steady_from,
            m.rms_position * 1e3
        );
        for p in plot_run(&log, dir, prefix)? {
            println!("  wrote {}", p.display());
        }
    }
    Ok(())
}
