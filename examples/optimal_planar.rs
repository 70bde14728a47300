//! The paper's Fig. 10: the constrained-optimal KVS law (a QP per vision period) on the 2-DOF
//! planar arm with a point sensor, following a target moved by hand (a smooth random path),
//! flexible-joint plant. Compared with the generic Jacobian law at the same aggressive gain:
//! the QP keeps the requested torque within the limits, the Jacobian law saturates. Three
//! random paths; plots the torques against their limits and the tracking error of the first.
//!
//! ```text
//! cargo run --release --features qp --example optimal_planar [-- --out out]
//! ```

use std::path::Path;

use kvs::sim::paper::{fig10_config, fig10_jacobian_config, torque_stats};
use kvs::sim::plot::plot_run;
use kvs::sim::{KvsController, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = kvs::cli::Example::new(
        "optimal_planar",
        "The paper's Fig. 10: the constrained-optimal law on the planar arm",
    )
    .parse()
    .out;
    let dir = Path::new(&out);
    std::fs::create_dir_all(dir)?;
    for seed in 1..=3u64 {
        let sc = Scenario::planar2_hand(seed)?;
        for (name, prefix, cfg) in [
            ("optimal (QP)", "fig10_optimal", fig10_config()),
            ("Jacobian, K = 8", "fig10_jacobian", fig10_jacobian_config()),
        ] {
            let mut ctl = KvsController::new(&sc.model, sc.camera.mount, &cfg)?.with_name(name);
            let log = sc.run(&mut ctl)?;
            let s = torque_stats(&log, &ctl.telemetry, 1.0);
            let mut solve = ctl.solve_times.clone();
            solve.sort_by(f64::total_cmp);
            let solve = match solve.len() {
                0 => String::new(),
                n => format!(
                    "; {n} plans, solve median {:.0} µs, worst {:.0} µs, {} failed",
                    solve[n / 2] * 1e6,
                    solve[n - 1] * 1e6,
                    ctl.failed_plans
                ),
            };
            println!(
                "path {seed}, {name:>16}: peak requested |tau|/tau_max {:.3?}, {} of {} ticks over; \
                 error after 1 s: RMS {:.2} mm, max {:.1} mm{solve}",
                s.peak,
                s.ticks_over,
                s.ticks,
                s.rms_after * 1e3,
                s.max_after * 1e3
            );
            if seed == 1 {
                for p in plot_run(&log, dir, prefix)? {
                    println!("  wrote {}", p.display());
                }
            }
        }
    }
    Ok(())
}
