//! The constrained-optimal law end to end (work in progress, issue [5/7 optimal]): on the rigid
//! plant the controller requests a plan at every fused measurement, the adapter's planner solves
//! it outside the tick, and J1..J3 follow the plans. Fig. 12's targets (no saturation on the
//! flexible plant) are not reached yet; see the issue notes.

use kvs_core::controller::{ActiveLaw, Law};
use kvs_core::optimal::{OptimalConfig, PlanState};
use kvs_sim::paper::fig6_config;
use kvs_sim::{KvsController, PlantConfig, RunOutcome, Scenario};

#[test]
fn optimal_law_plans_every_period_and_tracks_on_the_rigid_plant() {
    let mut sc = Scenario::m16ib_swinging().unwrap();
    sc.plant = PlantConfig::ideal();
    sc.plant.saturate = true;
    let mut cfg = fig6_config();
    cfg.law = Law::Optimal {
        tailored: Default::default(),
        optimal: OptimalConfig {
            feedback: [100.0, 20.0],
            ..OptimalConfig::default()
        },
    };
    let mut ctl = KvsController::new(&sc.model, sc.camera.mount, &cfg).unwrap();
    let log = sc.run(&mut ctl).unwrap();
    assert_eq!(log.outcome, RunOutcome::Completed);
    let tel = &ctl.telemetry;
    let [requested, applied] = tel.last().unwrap().plans;
    let optimal = tel.iter().filter(|t| t.law == ActiveLaw::Optimal).count();
    let fresh = tel.iter().filter(|t| t.plan == PlanState::Fresh).count();
    let mut st = ctl.solve_times.clone();
    st.sort_by(f64::total_cmp);
    println!(
        "requested {requested}, applied {applied}, failed {}, optimal ticks {optimal}, fresh {fresh}, \
         median solve {:.0} µs",
        ctl.failed_plans,
        st[st.len() / 2] * 1e6
    );
    // One plan per fused measurement (30 Hz over ~8 s), all solved and applied.
    assert!(requested >= 200, "{requested}");
    assert_eq!(ctl.failed_plans, 0);
    assert!(applied + 1 >= requested);
    assert!(fresh as f64 > 0.8 * optimal as f64, "{fresh} of {optimal}");
    // And it tracks: the last second within a few mm.
    let tail: Vec<f64> = log
        .records
        .iter()
        .filter(|r| r.t > 7.0)
        .map(|r| r.pos_error.norm())
        .collect();
    let rms = (tail.iter().map(|e| e * e).sum::<f64>() / tail.len() as f64).sqrt();
    assert!(rms < 5e-3, "rms over the last second {rms}");
}
