//! The robustness suite's CI subset: every run must be judged and pass the suite's criteria, on
//! seeds outside the range used while tuning (1–12). The full grid (15 cases × 2 laws × 48 seeds)
//! is `kvs-sim sweep --cases all --laws tailored,optimal --seeds 1001..1048`; its table is in
//! `docs/suite.md`.

use kvs_sim::suite::{grid, markdown_table, summarize, sweep, Case, Law};

/// Outside the tuning seeds (1–12), so CI checks what a user's run would see.
const CI_SEEDS: [u64; 3] = [1001, 1002, 1003];

fn check(cases: &[Case], laws: &[Law], seeds: &[u64]) {
    let jobs = grid(cases, laws, seeds);
    let records: Vec<_> = sweep(&jobs, &[], None, kvs_sim::suite::Vision::Simulated, &|_| {})
        .unwrap()
        .into_iter()
        .map(|r| r.unwrap())
        .collect();
    println!("{}", markdown_table(&summarize(&records)));
    let failed: Vec<_> = records
        .iter()
        .filter(|r| !r.ok || !r.judged)
        .map(|r| {
            format!(
                "{} {} seed {}: {:?}",
                r.case.name(),
                r.law,
                r.seed,
                r.failed
            )
        })
        .collect();
    assert!(failed.is_empty(), "{failed:#?}");
}

#[test]
fn both_laws_pass_the_ci_cases() {
    check(
        &[
            Case::Nominal,
            Case::Camera15Hz,
            Case::Flex8Hz,
            Case::Offset0p6m,
            // What the pendulum's bank and rope-frame orientation fixed (0/12 and 9/12 before).
            Case::Swing0p3Hz,
            Case::OrientationNoise0p6deg,
        ],
        &[Law::Tailored, Law::Optimal],
        &CI_SEEDS,
    );
}

#[test]
fn tailored_law_recovers_from_disturbances_and_an_unknown_payload() {
    check(
        &[Case::Payload3kg, Case::Blackout1s, Case::TargetStops],
        &[Law::Tailored],
        &CI_SEEDS,
    );
}

#[test]
fn case_names_round_trip() {
    for c in Case::ALL {
        assert_eq!(Case::from_name(c.name()), Some(c));
        c.scenario(1).unwrap().validate().unwrap();
    }
    for l in Law::ALL {
        assert_eq!(Law::from_name(l.name()), Some(l));
    }
    assert_eq!(Case::from_name("nope"), None);
    for v in ["simulated", "rendered", "ideal"] {
        assert_eq!(kvs_sim::suite::Vision::from_name(v).unwrap().name(), v);
    }
}

/// The ideal camera (a diagnostic): no noise, 120 Hz, 2 ms late, the case's other changes kept.
#[test]
fn the_ideal_camera_keeps_the_cases_changes_but_its_noise_rate_and_latency() {
    let mut sc = Case::Dropout10pct.scenario(1).unwrap();
    let (dropout, fov) = (sc.camera.dropout, sc.camera.fov_half_angle);
    kvs_sim::suite::Vision::Ideal.apply(&mut sc);
    let c = &sc.camera;
    assert_eq!((c.position_noise, c.orientation_noise), (0.0, 0.0));
    assert_eq!((c.period, c.latency), (1.0 / 120.0, 0.002));
    assert_eq!((c.dropout, c.fov_half_angle), (dropout, fov));
}

#[test]
fn settings_change_the_preset_and_name_bad_keys() {
    let base = Law::Tailored.config().unwrap();
    let cfg = kvs_sim::suite::with_settings(&base, &["modes.handover=0.5".to_string()]).unwrap();
    assert_eq!(cfg.modes.handover, 0.5);
    let err = kvs_sim::suite::with_settings(&base, &["modes.nope=1".to_string()]).unwrap_err();
    // The error names the setting, not the configuration's internal TOML.
    assert!(
        err.contains("setting `modes.nope=1`") && err.contains("nope"),
        "{err}"
    );
    assert!(!err.contains("line") && !err.contains('['), "{err}");
    let err = kvs_sim::suite::with_settings(&base, &["rdc.law.kp=-1".to_string()]).unwrap_err();
    assert!(err.contains("setting `rdc.law.kp=-1`"), "{err}");
    let err = kvs_sim::suite::with_settings(&base, &["modes.handover".to_string()]).unwrap_err();
    assert!(err.contains("key=value"), "{err}");
}
