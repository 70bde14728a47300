//! The detector in the loop (`CameraConfig::imaging`): the planar-marker ambiguity happens in
//! the rendered frames — the image alone picks the mirror pose on some of them — and does not
//! reach the estimate when the detector chooses by the controller's prediction. A 4 cm tag with
//! 4 grey levels of noise on the `offset_0p6m` case (0.6 m farther out at the start): about a
//! tenth of the frames are ambiguous.

use kvs_core::so3::rotation_log;
use kvs_sim::paper::{fig6_config, run_cascade};
use kvs_sim::rendered::{Marker, RenderedCamera};
use kvs_sim::suite::Case;

/// Largest and RMS angle (°) between the estimate's orientation and the workpiece's, from
/// `from` s on, and the run's vision counters.
fn run(choose_by_estimate: bool, seed: u64) -> (f64, f64, kvs_sim::rendered::VisionStats, f64) {
    let mut sc = Case::Offset0p6m.scenario(seed).unwrap();
    let mut cam = RenderedCamera {
        marker: Marker {
            size: 0.04,
            ..Marker::default()
        },
        choose_by_estimate,
        ..RenderedCamera::default()
    };
    cam.imaging.noise_std = 4.0;
    sc.camera.imaging = Some(cam);
    let (log, _) = run_cascade(&sc, &fig6_config(), "tailored").unwrap();
    let (mut worst, mut sum, mut n) = (0.0f64, 0.0, 0);
    for r in log.records.iter().filter(|r| r.t > 3.0) {
        if let Some(e) = r.estimate {
            let a = rotation_log(&(e.pose.rot * r.target.pose.rot.transpose()))
                .norm()
                .to_degrees();
            worst = worst.max(a);
            sum += a * a;
            n += 1;
        }
    }
    let rms_mm = {
        let v: Vec<f64> = log
            .records
            .iter()
            .filter(|r| r.t > 4.0)
            .map(|r| r.pos_error.norm())
            .collect();
        (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt() * 1e3
    };
    (
        worst,
        (sum / n.max(1) as f64).sqrt(),
        log.vision.unwrap(),
        rms_mm,
    )
}

#[test]
fn the_planar_ambiguity_happens_in_rendered_frames_and_does_not_reach_the_estimate() {
    for seed in [1, 2] {
        let (worst, rms, st, mm) = run(true, seed);
        let (worst_blind, rms_blind, st_blind, mm_blind) = run(false, seed);
        eprintln!(
            "seed {seed}: by the estimate: estimate orientation error worst {worst:.2}°, RMS {rms:.2}°, tool {mm:.2} mm RMS; {} frames, {} detected, {} ambiguous, {} where the lower error was the other pose | by the image alone: worst {worst_blind:.2}°, RMS {rms_blind:.2}°, tool {mm_blind:.2} mm, {} ambiguous",
            st.frames, st.detected, st.ambiguous, st.resolved_by_prediction, st_blind.ambiguous
        );
        assert!(st.ambiguous > 0, "ambiguous frames occur");
        assert!(
            st.resolved_by_prediction > 0,
            "the raw choice would have flipped"
        );
        assert!(worst < 3.0, "estimate orientation bounded: {worst}°");
        assert!(
            mm < 3.0,
            "the tool tracks with the ambiguity in the loop: {mm} mm"
        );
        // The image alone (the lower reprojection error) hands the mirror poses on to the
        // estimator. It lost the workpiece (0.27–0.53 m RMS after 4 s) until the estimator
        // scored every frame in its bank before the gate and let its kinematic fit wait for the
        // tilt; it now rides through them too (0.85 mm on seed 1), so this is reported, not
        // asserted.
    }
}
