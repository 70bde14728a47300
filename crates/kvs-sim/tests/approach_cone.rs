//! The approach cone in the optimal law's QP (`kvs_core::optimal::ApproachConfig`) on the
//! paper's Fig. 7 task (0.30 m behind and 7 cm aside of the swinging workpiece), against the
//! tailored law's reduced approach gain, over 12 camera/plant noise seeds. The figures are
//! printed (`--nocapture`).
#![cfg(feature = "qp")]

use kvs_core::controller::Law;
use kvs_core::nalgebra::Vector3;
use kvs_sim::paper::{approach_stats, fig7_configs, relative_path, run_cascade, with_seed};
use kvs_sim::{Clearance, Metrics, MetricsConfig, RunOutcome, Scenario};

/// `(lateral offset at 10 cm from the grasp, min gripper–handle clearance (m), time to
/// converge (s), RMS tracking error after it (m), lateral offset when the tool first comes
/// within the stand-off of the grasp along its axis (m), nearest the tool comes to the grasp
/// while beside the cone's mouth (m))` of one run.
type Approach = (f64, f64, f64, f64, f64, f64);

/// The stand-off and the cone's half-angle tangent taken from the gripper
/// (`Clearance::parallel_gripper`): the fingertips, 2 cm beyond the TCP, reach the 10 cm deep
/// handle's near face with the TCP 7 cm behind the grasp, and there the fingers' gap leaves
/// 2.7 cm each side.
const STANDOFF: f64 = 0.07;
const TAN_HALF_ANGLE: f64 = 0.027 / 0.07;

/// [`Approach`] per seed.
fn approach(
    cfg: &kvs_core::ControllerConfig,
    seeds: std::ops::RangeInclusive<u64>,
) -> Vec<Approach> {
    let base = Scenario::m16ib_swinging_from(0.30, Vector3::new(0.06, -0.03, 0.0), 10.0).unwrap();
    let mcfg = MetricsConfig {
        clearance: Some(Clearance::parallel_gripper()),
        approach_until: 0.01,
        ..MetricsConfig::default()
    };
    seeds
        .map(|seed| {
            let sc = with_seed(&base, seed);
            let cfg = kvs_sim::suite::with_lens(cfg, sc.camera.fov_half_angle);
            let (log, _) = run_cascade(&sc, &cfg, "cone").unwrap();
            assert_eq!(log.outcome, RunOutcome::Completed);
            let m = Metrics::compute(&log, &mcfg);
            let path = relative_path(&log);
            let a = approach_stats(&path, 0.10);
            let entry = approach_stats(&path, STANDOFF);
            // Beside the mouth: farther off the axis than the cone's radius at the stand-off.
            let mouth = TAN_HALF_ANGLE * STANDOFF;
            let beside = path
                .iter()
                .filter(|(_, p)| p.x.hypot(p.y) > mouth)
                .map(|(_, p)| p.norm())
                .fold(f64::INFINITY, f64::min);
            (
                a.lateral_at,
                m.min_clearance.map_or(f64::NAN, |c| c.0),
                m.converge_time.unwrap_or(f64::NAN),
                m.rms_position,
                entry.lateral_at,
                beside,
            )
        })
        .collect()
}

fn summary(name: &str, r: &[Approach]) {
    let range = |f: &dyn Fn(&Approach) -> f64| {
        let v: Vec<f64> = r.iter().map(f).collect();
        (
            v.iter().cloned().fold(f64::INFINITY, f64::min),
            v.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        )
    };
    let (l, c, t, e) = (
        range(&|x| x.0 * 1e3),
        range(&|x| x.1 * 1e3),
        range(&|x| x.2),
        range(&|x| x.3 * 1e3),
    );
    let (m, b) = (range(&|x| x.4 * 1e3), range(&|x| x.5 * 1e3));
    println!(
        "{name:>34}: lateral at 10 cm {:.1}–{:.1} mm, min clearance {:.1}–{:.1} mm, converged \
         {:.2}–{:.2} s, RMS after {:.2}–{:.2} mm; lateral at the stand-off {:.1}–{:.1} mm, \
         nearest beside the mouth {:.1}–{:.1} mm",
        l.0, l.1, c.0, c.1, t.0, t.1, e.0, e.1, m.0, m.1, b.0, b.1
    );
}

#[test]
fn the_cone_brings_the_optimal_law_in_along_the_approach_axis() {
    let seeds = 1..=12;
    let [(_, _equal), (_, reduced)] = fig7_configs();
    let optimal = kvs_sim::suite::Law::Optimal.config().unwrap();
    // The cone from the gripper ([`STANDOFF`], [`TAN_HALF_ANGLE`]).
    let mut cone = optimal;
    if let Law::Optimal { optimal, .. } = &mut cone.law {
        optimal.approach.enabled = true;
        optimal.approach.standoff = STANDOFF;
        optimal.approach.half_angle = TAN_HALF_ANGLE.atan();
    }
    let r_red = approach(&reduced, seeds.clone());
    let r_opt = approach(&optimal, seeds.clone());
    let r_cone = approach(&cone, seeds);
    summary("tailored, reduced approach gain", &r_red);
    summary("optimal preset", &r_opt);
    summary("optimal preset + approach cone", &r_cone);
    for (k, ((red, opt), cone)) in r_red.iter().zip(&r_opt).zip(&r_cone).enumerate() {
        let seed = k + 1;
        println!(
            "seed {seed}: lateral {:.1} / {:.1} / {:.1} mm (reduced gain / preset / cone), \
             clearance {:.1} / {:.1} / {:.1} mm, convergence ×{:.2}, lateral at the stand-off \
             {:.1} / {:.1} / {:.1} mm, nearest beside the mouth {:.1} / {:.1} / {:.1} mm",
            red.0 * 1e3,
            opt.0 * 1e3,
            cone.0 * 1e3,
            red.1 * 1e3,
            opt.1 * 1e3,
            cone.1 * 1e3,
            cone.2 / opt.2,
            red.4 * 1e3,
            opt.4 * 1e3,
            cone.4 * 1e3,
            red.5 * 1e3,
            opt.5 * 1e3,
            cone.5 * 1e3,
        );
        // Closer to the axis than the reduced gain at 10 cm, and than the preset without the
        // cone; the fingers never near the handle (the preset alone comes within 3 mm).
        assert!(
            cone.0 < red.0 && cone.0 < opt.0,
            "seed {seed}: {cone:?} {red:?} {opt:?}"
        );
        assert!(
            cone.1 > 0.015 && cone.1 > opt.1,
            "seed {seed}: {cone:?} {opt:?}"
        );
        // Issue #32's clearance: the tool comes within the stand-off inside the cone's mouth
        // (1.2–7.0 mm off the axis against its 27 mm radius, seeds 1–12), nearer the axis
        // than the reduced gain (11.4–16.9 mm), and beside the mouth it never comes within
        // the stand-off of the grasp (158 mm at the nearest; the preset alone comes within
        // 33 mm, beside the mouth at 28.5–33.7 mm off the axis).
        assert!(
            cone.4 <= TAN_HALF_ANGLE * STANDOFF && cone.4 < red.4,
            "seed {seed}: {cone:?} {red:?}"
        );
        assert!(cone.5 >= STANDOFF, "seed {seed}: {cone:?}");
        // Coming in along the axis is the longer way: convergence 1.03–1.18× the preset's
        // (1.30–1.47 s against 1.22–1.29 s, seeds 1–12); the tracking after it is not worse.
        assert!(cone.2 <= 1.25 * opt.2, "seed {seed}: {cone:?} {opt:?}");
        assert!(cone.3 <= 1.1 * opt.3, "seed {seed}: {cone:?} {opt:?}");
    }
}
