//! The paper's Fig. 12: the constrained-optimal KVS law (a QP per vision period, Clarabel) on
//! the M-16iB-like arm and the swinging workpiece, flexible-joint plant, with the aggressive
//! settings of Fig. 8. Over six camera/plant noise seeds it compares the optimal law
//! re-linearised along its own plans, the same with `M, C, G` frozen at each period's start
//! (the paper's (12)), the same with the Fig. 6 settings, the optimal law approaching with the
//! torque-bounded tailored law while its estimate settles (the QP then tracks), the tailored
//! Jacobian law with the Fig. 8 settings (it saturates), and the tailored law hand-tuned to
//! just avoid saturation (the baseline of the convergence comparison): requested torque
//! against the limits, velocity-limit violations, convergence (to 5 mm and to 10 mm, staying
//! there) and steady-state error. Plots the first seed's torques.
//!
//! ```text
//! cargo run --release --features qp --example optimal_saturation [-- --out out]
//! ```

use std::path::Path;

use kvs::sim::paper::{
    fig12_bounded_approach_config, fig12_config, fig12_frozen_config,
    fig12_tailored_baseline_config, fig6_config, fig8_config, torque_stats, with_seed,
    FIG12_MEAS_POS_STD,
};
use kvs::sim::plot::plot_run;
use kvs::sim::{KvsController, Metrics, MetricsConfig, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = kvs::cli::Example::new(
        "optimal_saturation",
        "The paper's Fig. 12: the constrained-optimal law with the Fig. 8 settings",
    )
    .parse()
    .out;
    let dir = Path::new(&out);
    std::fs::create_dir_all(dir)?;
    let base = Scenario::m16ib_swinging()?;
    let m10 = MetricsConfig {
        converge_threshold: 10e-3,
        ..MetricsConfig::default()
    };
    for seed in 1..=6u64 {
        let sc = with_seed(&base, seed);
        for (name, prefix, cfg) in [
            ("optimal, re-linearised", "fig12_optimal", fig12_config()),
            (
                "optimal, frozen M C G",
                "fig12_frozen",
                fig12_frozen_config(),
            ),
            ("optimal, Fig. 6 settings", "fig12_fig6", {
                let mut c = fig12_config();
                let f6 = fig6_config();
                c.gains = f6.gains;
                c.modes.engage_ramp = f6.modes.engage_ramp;
                c
            }),
            (
                "bounded approach + QP",
                "fig12_bounded",
                fig12_bounded_approach_config(),
            ),
            ("tailored (Fig. 8)", "fig12_tailored", {
                let mut c = fig8_config();
                c.vsdc.meas_pos_std = [FIG12_MEAS_POS_STD; 3];
                c
            }),
            (
                "tailored, unsaturated",
                "fig12_baseline",
                fig12_tailored_baseline_config(),
            ),
        ] {
            let mut ctl = KvsController::new(&sc.model, sc.camera.mount, &cfg)?.with_name(name);
            let log = sc.run(&mut ctl)?;
            let s = torque_stats(&log, &ctl.telemetry, 3.0);
            let m5 = Metrics::compute(&log, &MetricsConfig::default());
            let c10 = Metrics::compute(&log, &m10).converge_time;
            let fmt = |c: Option<f64>| c.map_or("never".to_string(), |t| format!("{t:.2} s"));
            let plans = &ctl.plan_torque;
            let plan_peak = plans.iter().map(|p| p[1]).fold(0.0, f64::max);
            let mut solve = ctl.solve_times.clone();
            solve.sort_by(f64::total_cmp);
            let extra = if plans.is_empty() {
                String::new()
            } else {
                format!(
                    "; {} plans, step-by-step model torque along them up to {plan_peak:.3} of the \
                     QP's limit; solve median {:.0} µs, worst {:.0} µs",
                    plans.len(),
                    solve[solve.len() / 2] * 1e6,
                    solve[solve.len() - 1] * 1e6
                )
            };
            println!(
                "seed {seed}, {name:>22}: peak requested |tau|/tau_max {:.2?}, {} ticks over; \
                 velocity violations {}; converged to 5 mm {}, to 10 mm {}; RMS after 3 s \
                 {:.2} mm{extra}",
                s.peak,
                s.ticks_over,
                m5.velocity_violations.iter().sum::<usize>(),
                fmt(m5.converge_time),
                fmt(c10),
                s.rms_after * 1e3
            );
            if seed == 1 && (prefix == "fig12_optimal" || prefix == "fig12_frozen") {
                for p in plot_run(&log, dir, prefix)? {
                    println!("  wrote {}", p.display());
                }
            }
        }
    }
    Ok(())
}
