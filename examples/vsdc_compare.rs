//! VSDC against the two baselines of a generic visual-servoing stack, on the paper's swinging
//! target (30 Hz, 33 ms latency, 1 mm / 0.2° noise, eye-in-hand camera, flexible-joint plant).
//! An oracle joint PD (2 Hz) moves the robot along the target so the camera keeps it in view; the
//! three estimators see the same measurements in the same run. Run on the paper plant (flexible
//! joints: the encoders are motor side, so gravity sag of the links biases every estimator's
//! camera pose) and on the rigid plant (the estimator's own error).
//!
//! ```text
//! cargo run --release --example vsdc_compare [-- --duration 10 --model oscillator|singer|cv] [--fit]
//! ```
//!
//! `--fit` also fits the noise (and ω, ζ) to each run's measurement log by EM
//! (`kvs::core::vsdc::tuning::fit`) and reruns with the fitted configuration.

use kvs::core::vsdc::{MotionModel, VsdcConfig};
use kvs::sim::{compare_estimators, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = kvs::cli::Example::new(
        "vsdc_compare",
        "VSDC against holding the late measurement and a vision-rate Kalman filter",
    )
    .duration()
    .flag("fit", "Fit the measurement noise by EM first")
    .choice(
        "model",
        &["oscillator", "singer", "cv"],
        "Only this motion model",
    )
    .parse();
    let duration = args.duration.unwrap_or(10.0);
    let fit = args.matches.get_flag("fit");
    let models: Vec<(&'static str, MotionModel)> =
        match args.matches.get_one::<String>("model").map(String::as_str) {
            None => vec![
                ("oscillator", MotionModel::SWING_OSCILLATOR),
                (
                    "singer",
                    MotionModel::Singer {
                        accel_std: 3.0,
                        tau: 0.3,
                    },
                ),
                (
                    "constant velocity",
                    MotionModel::ConstantVelocity { accel_psd: 2.0 },
                ),
            ],
            Some("oscillator") => vec![("oscillator", MotionModel::SWING_OSCILLATOR)],
            Some("singer") => vec![(
                "singer",
                MotionModel::Singer {
                    accel_std: 3.0,
                    tau: 0.3,
                },
            )],
            Some("cv") => vec![(
                "constant velocity",
                MotionModel::ConstantVelocity { accel_psd: 2.0 },
            )],
            Some(m) => return Err(format!("unknown --model {m}").into()),
        };
    let mut paper = Scenario::m16ib_swinging()?;
    paper.duration = duration;
    let mut rigid = paper.clone();
    rigid.plant = kvs::sim::PlantConfig::ideal();
    let from = 1.0;
    println!(
        "{duration} s swinging target, errors of the 1 kHz position estimate from t = {from} s"
    );
    for ((name, model), (plant, sc)) in models
        .iter()
        .flat_map(|m| [(*m, ("paper (flexible)", &paper)), (*m, ("rigid", &rigid))])
    {
        let cfg = VsdcConfig {
            model,
            ..VsdcConfig::oscillator()
        };
        let (c, _log, measured) =
            compare_estimators(sc, sc.oracle_controller(2.0, 1.0), cfg, from)?;
        println!("VSDC model: {name}, plant: {plant}");
        if fit {
            let (fitted, rep) = kvs::core::vsdc::tuning::fit(&cfg, &measured, &Default::default())?;
            let (cf, _, _) = compare_estimators(sc, sc.oracle_controller(2.0, 1.0), fitted, from)?;
            println!(
                "  EM fit on {} measurements: meas std {:.3} mm, accel {:.4}, omega/zeta {:?}; refit VSDC RMS {:.3} mm (was {:.3})",
                measured.len(),
                rep.meas_std * 1e3,
                rep.accel,
                rep.omega_zeta,
                cf.vsdc.rms * 1e3,
                c.vsdc.rms * 1e3
            );
        }
        println!(
            "  VSDC                        RMS {:7.3} mm  max {:7.3} mm  (velocity RMS {:.1} mm/s, orientation RMS {:.3} deg)",
            c.vsdc.rms * 1e3,
            c.vsdc.max * 1e3,
            c.vsdc_velocity.rms * 1e3,
            c.vsdc_orientation.rms.to_degrees()
        );
        println!(
            "  (a) zero-order hold         RMS {:7.3} mm  max {:7.3} mm  ratio {:5.1}x",
            c.zoh.rms * 1e3,
            c.zoh.max * 1e3,
            c.gain_over_zoh()
        );
        println!(
            "  (b) vision-rate CV Kalman   RMS {:7.3} mm  max {:7.3} mm  ratio {:5.1}x",
            c.vision_rate_kf.rms * 1e3,
            c.vision_rate_kf.max * 1e3,
            c.gain_over_kf()
        );
        if name == "oscillator" {
            let o = c.oscillator;
            println!(
                "  estimated omega (rad/s) x {:.3} y {:.3} z {:.3}; zeta y {:.4}",
                o[0][0], o[1][0], o[2][0], o[1][1]
            );
        }
        println!(
            "  fused {}, restarts {}, rejected [nonfinite, future, duplicate, out-of-order, too-old, outlier, bad-rotation, out-of-range] {:?}",
            c.counters.fused, c.counters.restarts, c.counters.rejected
        );
    }
    Ok(())
}
