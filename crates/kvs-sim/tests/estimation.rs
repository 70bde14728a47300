//! VSDC on the simulator's swinging target (30 Hz, 33 ms, 1 mm / 0.2° noise, eye-in-hand):
//! the comparison with a zero-order hold and a vision-rate Kalman filter, deterministic
//! (seeded noise), on the rigid and on the flexible paper plant.

use kvs_core::vsdc::VsdcConfig;
use kvs_sim::{compare_estimators, PlantConfig, Scenario};

fn scenario(rigid: bool) -> Scenario<6> {
    let mut sc = Scenario::m16ib_swinging().unwrap();
    sc.duration = 6.0;
    if rigid {
        sc.plant = PlantConfig::ideal();
    }
    sc
}

#[test]
fn vsdc_beats_hold_by_10x_and_vision_rate_kf_by_3x_on_the_rigid_plant() {
    let sc = scenario(true);
    let (c, log, _) = compare_estimators(
        &sc,
        sc.oracle_controller(2.0, 1.0),
        VsdcConfig::oscillator(),
        1.0,
    )
    .unwrap();
    println!("{c:#?}");
    assert_eq!(log.records.len(), 6001);
    assert!(c.vsdc.n > 4900);
    assert!(
        c.gain_over_zoh() >= 10.0,
        "vs hold {:.1}x",
        c.gain_over_zoh()
    );
    assert!(
        c.gain_over_kf() >= 3.0,
        "vs vision-rate KF {:.1}x",
        c.gain_over_kf()
    );
    assert!(c.vsdc.rms < 3e-3);
    // The swing frequency (√(g/L) ≈ 3.13 rad/s for L = 1 m) is found on the swing axis.
    assert!(
        (c.oscillator[1][0] - 3.13).abs() < 0.1,
        "{:?}",
        c.oscillator
    );
}

#[test]
fn vsdc_on_the_flexible_plant_is_limited_by_the_gravity_sag_the_encoders_cannot_see() {
    let sc = scenario(false);
    let (c, log, _) = compare_estimators(
        &sc,
        sc.oracle_controller(2.0, 1.0),
        VsdcConfig::oscillator(),
        1.0,
    )
    .unwrap();
    println!("{c:#?}");
    // Mean error along z over the window: the links sag under gravity by K⁻¹G, the motor-side
    // encoders do not see it: the true camera sits lower than the model says, so every estimate
    // comes out high.
    let (mut bias, mut n) = (0.0, 0.0);
    for r in log.records.iter().filter(|r| r.t >= 1.0) {
        if let Some(e) = r.estimate {
            bias += e.pose.trans.z - r.target.pose.trans.z;
            n += 1.0;
        }
    }
    bias /= n;
    assert!(bias.abs() > 2e-3, "z bias {bias}");
    assert!(
        c.gain_over_zoh() >= 5.0,
        "vs hold {:.1}x",
        c.gain_over_zoh()
    );
    assert!(
        c.gain_over_kf() >= 3.0,
        "vs vision-rate KF {:.1}x",
        c.gain_over_kf()
    );
}

#[test]
fn shipped_vsdc_against_fair_baselines_over_twelve_seeds() {
    // The shipped cascade's estimator (hanging-pendulum model, 5 mm / 0.6° noise) on the
    // flexible paper plant, against the hold and the vision-rate KF predicted at 1 kHz.
    let base = scenario(false);
    let cfg = kvs_core::ControllerConfig::default().vsdc;
    let mut worst = [f64::INFINITY; 2];
    for seed in 1..=12 {
        let sc = kvs_sim::paper::with_seed(&base, seed);
        let (c, _, _) = compare_estimators(&sc, sc.oracle_controller(2.0, 1.0), cfg, 1.0).unwrap();
        println!(
            "seed {seed}: VSDC {:.2} mm, hold {:.2} mm ({:.1}x), KF {:.2} mm ({:.1}x)",
            c.vsdc.rms * 1e3,
            c.zoh.rms * 1e3,
            c.gain_over_zoh(),
            c.vision_rate_kf.rms * 1e3,
            c.gain_over_kf()
        );
        worst[0] = worst[0].min(c.gain_over_zoh());
        worst[1] = worst[1].min(c.gain_over_kf());
    }
    println!(
        "worst over 12 seeds: {:.1}x hold, {:.1}x KF",
        worst[0], worst[1]
    );
    // Measured: at least 10.8x the hold and 7.3x the KF on every seed.
    assert!(
        worst[0] >= 10.0,
        "worst gain over the hold {:.1}x",
        worst[0]
    );
    assert!(worst[1] >= 3.0, "worst gain over the KF {:.1}x", worst[1]);
}
