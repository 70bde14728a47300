//! Scenario runner checks: the presets are consistent (target in view at the start and at the
//! grasp), the log is complete, and the plant with an oracle joint reference tracks.

use kvs_sim::camera::CameraSensor;
use kvs_sim::scenario::inverse_kinematics_6;
use kvs_sim::{Metrics, MetricsConfig, RunOutcome, Scenario};

#[test]
fn m16ib_preset_sees_the_target_at_start_and_at_the_grasp() {
    let sc = Scenario::m16ib_swinging().unwrap();
    let mut target = sc.target.clone();
    let cam = CameraSensor::new(sc.camera.clone()).unwrap();
    let mut plant = kvs_sim::Plant::new(&sc.model, sc.plant, &sc.q0).unwrap();
    let tool = plant.tool_pose();
    let tgt = target.state(0.0);
    let rel = tool
        .compose(&sc.camera.mount)
        .inverse()
        .transform_point(&tgt.pose.trans);
    let dist = (tgt.pose.trans - tool.trans).norm();
    println!("start: target in camera {rel:?}, tool-target distance {dist:.3} m");
    assert!(
        cam.in_view(&rel),
        "target must be in view at the start: {rel:?}"
    );
    assert!((0.2..0.6).contains(&dist), "start distance {dist}");
    // At a perfect grasp the target sits ahead of the camera, in view.
    let grasp = tgt.pose;
    let rel = grasp
        .compose(&sc.camera.mount)
        .inverse()
        .transform_point(&grasp.trans);
    assert!(cam.in_view(&rel), "at the grasp: {rel:?}");
    // The grasp pose is reachable along the whole swing.
    let mut near = sc.q0;
    for k in 0..80 {
        let s = target.state(k as f64 * 0.1);
        near = inverse_kinematics_6(&sc.model, &s.pose, &near).unwrap();
        assert!(
            near[4].abs() > 0.3,
            "J5 near its singularity at t = {}: {near:?}",
            k as f64 * 0.1
        );
    }
}

#[test]
fn oracle_joint_reference_tracks_the_swinging_target_on_the_paper_plant() {
    let mut sc = Scenario::m16ib_swinging().unwrap();
    sc.duration = 4.0;
    let mut pd = sc.oracle_controller(8.0, 1.0);
    let log = sc.run(&mut pd).unwrap();
    assert_eq!(log.outcome, RunOutcome::Completed);
    assert_eq!(log.records.len(), 4001);
    let m = Metrics::compute(
        &log,
        &MetricsConfig {
            steady_from: Some(2.0),
            ..MetricsConfig::default()
        },
    );
    println!("{m:#?}");
    println!("camera {:?}", log.camera);
    // A PD on the motors through 15 Hz gear springs, with the true reference: cm-level tracking.
    assert!(m.rms_position < 0.03, "rms {}", m.rms_position);
    assert!(m.time_out_of_view < 0.5);
    // Vision measurements arrive 33-34 ms after capture, in order.
    let lat: Vec<f64> = log
        .records
        .iter()
        .filter_map(|r| r.vision_capture_time.map(|c| r.t - c))
        .collect();
    assert!(lat.len() > 100);
    assert!(lat
        .iter()
        .all(|l| (0.033 - 1e-9..=0.034 + 1e-9).contains(l)));
}
