//! The paper's Fig. 7: controlling the relative approach direction with the KVS gain. The robot
//! starts 0.30 m behind and 7 cm to the side of the swinging workpiece; with equal gains in the
//! workpiece frame it closes in diagonally, with a reduced gain along the approach axis it first
//! moves with the workpiece across the axis and then closes in along it. Prints the lateral
//! offset when the tool is 10 cm from the grasp and the minimum clearance between a parallel
//! gripper and the handle; plots the relative paths and each run's tracking.
//!
//! ```text
//! cargo run --release --example approach_direction [-- --out out]
//! ```

use std::path::Path;

use kvs::core::nalgebra::Vector3;
use kvs::sim::paper::{
    approach_stats, fig7_configs, plot_relative_paths, relative_path, run_cascade, PathSample,
};
use kvs::sim::plot::plot_run;
use kvs::sim::{Clearance, Metrics, MetricsConfig, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = kvs::cli::Example::new(
        "approach_direction",
        "The paper's Fig. 7: the approach direction shaped by the KVS gains",
    )
    .parse()
    .out;
    let dir = Path::new(&out);
    std::fs::create_dir_all(dir)?;
    let sc = Scenario::m16ib_swinging_from(0.30, Vector3::new(0.06, -0.03, 0.0), 10.0)?;
    let mcfg = MetricsConfig {
        clearance: Some(Clearance::parallel_gripper()),
        approach_until: 0.01,
        ..MetricsConfig::default()
    };
    let mut paths = Vec::new();
    for (k, (name, cfg)) in fig7_configs().into_iter().enumerate() {
        let (log, _) = run_cascade(&sc, &cfg, name)?;
        let m = Metrics::compute(&log, &mcfg);
        let path = relative_path(&log);
        let a = approach_stats(&path, 0.10);
        println!(
            "{name:>22}: K = {:?} 1/s (workpiece frame); lateral offset at 10 cm: {:.1} mm; \
             min clearance during approach: {}",
            cfg.gains.position,
            a.lateral_at * 1e3,
            m.min_clearance.map_or("n/a".to_string(), |(d, t)| format!(
                "{:.1} mm at {t:.2} s",
                d * 1e3
            )),
        );
        plot_run(&log, dir, &format!("fig7_{k}"))?;
        paths.push((name, path));
    }
    let p = dir.join("fig7_relative_path.png");
    let runs: Vec<(&str, &[PathSample])> = paths.iter().map(|(n, p)| (*n, p.as_slice())).collect();
    plot_relative_paths(&p, &runs)?;
    println!("wrote {}", p.display());
    Ok(())
}
