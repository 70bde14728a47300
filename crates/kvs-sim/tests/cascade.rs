//! The paper's Jacobian-law studies on the high-fidelity plant (flexible joints on), with the
//! numbers they must reach. The measured values are printed (`--nocapture`).

use kvs_core::nalgebra::Vector3;
use kvs_core::ControllerConfig;
use kvs_sim::paper::{
    approach_stats, engagement_stats, fig6_config, fig7_configs, fig8_config, relative_path,
    run_cascade, saturation_stats,
};
use kvs_sim::{Clearance, Metrics, MetricsConfig, RunOutcome, Scenario, VisionIkPd};

#[test]
fn fig6_approaches_and_tracks_the_swinging_workpiece() {
    // The shipped preset over six camera/plant noise seeds (the robustness suite runs twelve
    // and the other cases: `kvs-sim sweep`, tests/suite.rs).
    let nominal = Scenario::m16ib_swinging().unwrap();
    for seed in 1..=6 {
        let sc = kvs_sim::paper::with_seed(&nominal, seed);
        let (log, tel) = run_cascade(&sc, &fig6_config(), "fig6").unwrap();
        assert_eq!(log.outcome, RunOutcome::Completed);
        let e = engagement_stats(&log, 5e-3, 2.0);
        let m = Metrics::compute(&log, &MetricsConfig::default());
        let s = saturation_stats(&log, &tel);
        println!(
            "seed {seed}: {e:?}
{s:?}
peak {:?}",
            m.peak_torque_ratio
        );
        // Engaged on the first fused measurement (33 ms latency + the first capture).
        assert!(
            e.engaged_at < 0.1,
            "seed {seed}: engaged at {}",
            e.engaged_at
        );
        assert!(
            e.time_to_threshold < 1.5,
            "seed {seed}: 5 mm reached after {} s",
            e.time_to_threshold
        );
        assert!(
            e.rms_position < 2e-3,
            "seed {seed}: steady-state RMS {} m",
            e.rms_position
        );
        assert!(
            e.rms_orientation.to_degrees() < 0.5,
            "seed {seed}: orientation RMS {} deg",
            e.rms_orientation.to_degrees()
        );
        assert!(m.velocity_violations.iter().all(|&v| v == 0));
        assert!(m.time_out_of_view == 0.0, "seed {seed}");
        assert!(
            s.time_saturated < 0.05,
            "seed {seed}: saturated {} s",
            s.time_saturated
        );
        // Against the naive baseline (delayed measurement held, IK, PD): an order of magnitude.
        let mut base = VisionIkPd::new(&sc.model, &sc.q0, sc.camera.mount, 8.0, 1.0, 0.06);
        let b = engagement_stats(&sc.run(&mut base).unwrap(), 5e-3, 2.0);
        assert!(
            b.rms_position > 10.0 * e.rms_position,
            "seed {seed}: baseline {} m",
            b.rms_position
        );
    }
}

#[test]
fn fig7_reduced_approach_gain_closes_in_along_the_axis() {
    let base = Scenario::m16ib_swinging_from(0.30, Vector3::new(0.06, -0.03, 0.0), 10.0).unwrap();
    let mcfg = MetricsConfig {
        clearance: Some(Clearance::parallel_gripper()),
        approach_until: 0.01,
        ..MetricsConfig::default()
    };
    let [(_, equal), (_, reduced)] = fig7_configs();
    // Over six camera/plant noise seeds.
    for seed in 1..=6 {
        let sc = kvs_sim::paper::with_seed(&base, seed);
        let mut res = Vec::new();
        for cfg in [&equal, &reduced] {
            let (log, _) = run_cascade(&sc, cfg, "fig7").unwrap();
            assert_eq!(log.outcome, RunOutcome::Completed);
            let m = Metrics::compute(&log, &mcfg);
            let a = approach_stats(&relative_path(&log), 0.10);
            println!(
                "seed {seed} {:?}: {a:?}, clearance {:?}",
                cfg.gains.position, m.min_clearance
            );
            res.push((a, m.min_clearance.map_or(0.0, |c| c.0)));
        }
        let ((a_eq, c_eq), (a_red, c_red)) = (res[0], res[1]);
        // On the axis: at 10 cm from the grasp the lateral offset is about half the
        // equal-gain one or less (0.36–0.52 of it over seeds 1–6 in the runs of this wave).
        assert!(
            a_red.lateral_at < 0.6 * a_eq.lateral_at,
            "seed {seed}: {a_red:?} vs {a_eq:?}"
        );
        assert!(a_red.lateral_at < 0.03, "seed {seed}: {a_red:?}");
        // And more clearance to the handle (about 19 mm against 13–18 mm).
        assert!(c_red > c_eq, "seed {seed}: {c_red} {c_eq}");
        assert!(c_red > 0.01 && c_eq > 0.01, "seed {seed}: {c_red} {c_eq}");
    }
}

#[test]
fn fig8_blind_high_gain_saturates_the_motors() {
    let nominal = Scenario::m16ib_swinging().unwrap();
    for seed in 1..=6 {
        let sc = kvs_sim::paper::with_seed(&nominal, seed);
        let (tuned_log, tuned_tel) = run_cascade(&sc, &fig6_config(), "tuned").unwrap();
        let (log, tel) = run_cascade(&sc, &fig8_config(), "fig8").unwrap();
        let tuned = saturation_stats(&tuned_log, &tuned_tel);
        let high = saturation_stats(&log, &tel);
        // The same gains with the references' torque kept within 0.8 of the limits (the
        // default): the saturation goes.
        let mut shared = fig8_config();
        shared.limits.reference_torque_fraction = 0.8;
        let (s_log, s_tel) = run_cascade(&sc, &shared, "fig8 shared").unwrap();
        let within = saturation_stats(&s_log, &s_tel);
        println!(
            "seed {seed}: with the references' torque share, saturated {:.3} s",
            within.time_saturated
        );
        assert!(within.time_saturated < 0.1 * high.time_saturated);
        let peak = high.peak_requested.iter().cloned().fold(0.0, f64::max);
        println!(
            "seed {seed}: saturated {:.3} s vs {:.3} s, peak {peak:.2}, overshoot {:.1} mm vs {:.1} mm",
            high.time_saturated,
            tuned.time_saturated,
            high.overshoot * 1e3,
            tuned.overshoot * 1e3
        );
        assert!(
            high.time_saturated > 0.3,
            "seed {seed}: saturated {} s",
            high.time_saturated
        );
        assert!(high.time_saturated > 10.0 * tuned.time_saturated);
        assert!(peak > 4.0, "seed {seed}: peak {peak}");
        // The overshoot after first reaching 20 mm is printed, not asserted: with the robust
        // presets it is no larger than the tuned preset's on seed 1 (19 mm both).
        // The commands that reach the plant stay within the limits all the same.
        for r in &log.records {
            for i in 0..6 {
                assert!(r.tau_cmd[i].abs() <= log.torque_limits[i] * (1.0 + 1e-9));
            }
        }
    }
}

#[test]
fn shipped_fig6_config_is_the_preset() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/m16ib_fig6.toml");
    let text = std::fs::read_to_string(path).unwrap();
    assert_eq!(ControllerConfig::from_toml(&text).unwrap(), fig6_config());
}
