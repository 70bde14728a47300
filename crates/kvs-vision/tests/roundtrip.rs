//! Render → detect: the detector finds the rendered tag where it was put, with the corners in
//! the documented order, a covariance consistent with its error, and both planar poses.

use kvs_core::so3::rotation_exp;
use kvs_core::spatial::Transform;
use kvs_vision::detect::rotation_angle;
use kvs_vision::{Detector, DetectorConfig, Frame, Imaging, Lens, Marker, Renderer};
use nalgebra::{Matrix3, Vector3};

fn lens() -> Lens {
    // The default camera of `kvs.vision`: 640×480, 90° across the height.
    Lens::from_vertical_fov(640, 480, core::f64::consts::FRAC_PI_2).unwrap()
}

/// The marker facing the camera (its z towards the camera: a half turn about x), tilted.
fn pose(x: f64, y: f64, z: f64, tilt: [f64; 3]) -> Transform {
    let face = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    Transform {
        rot: rotation_exp(&Vector3::from(tilt)) * face,
        trans: Vector3::new(x, y, z),
    }
}

/// A small deterministic generator for the test's draws.
struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.uniform()
    }
}

#[test]
fn a_rendered_tag_is_found_where_it_was_put() {
    let marker = Marker::default();
    for dist in [[0.0; 5], [-0.12, 0.03, 0.0, 0.0, 0.0]] {
        let mut l = lens();
        l.dist = dist;
        let r = Renderer::new(l, marker, Imaging::default()).unwrap();
        let mut d = Detector::new(l, marker, DetectorConfig::default()).unwrap();
        let mut frame = Frame::new(1, 1);
        let mut g = Lcg(7);
        let (mut n, mut nees, mut lateral, mut depth, mut rot_worst, mut rot_nees) =
            (0, 0.0, 0.0f64, 0.0f64, 0.0f64, 0.0);
        for k in 0..60 {
            let z = g.range(0.35, 0.8);
            let truth = pose(
                g.range(-0.3, 0.3) * z,
                g.range(-0.25, 0.25) * z,
                z,
                [g.range(-0.4, 0.4), g.range(-0.4, 0.4), g.range(-3.0, 3.0)],
            );
            r.render(&truth, &[0.0; 6], k, &mut frame).unwrap();
            let got = d.detect(&frame, Some(&truth)).unwrap();
            assert_eq!(got.markers.len(), 1, "frame {k}: {:?}", truth.trans);
            let m = &got.markers[0];
            // The corners in `Marker::corners`' order: each next to its true projection.
            for (c, o) in m.corners.iter().zip(marker.corners()) {
                let uv = l.project(&truth.transform_point(&o)).unwrap();
                assert!(
                    (c[0] - uv[0]).hypot(c[1] - uv[1]) < 1.0,
                    "corner {c:?} vs {uv:?}"
                );
            }
            let e = m.pose.trans - truth.trans;
            nees += e.dot(&(m.position_cov.try_inverse().unwrap() * e));
            lateral = lateral.max(e.x.abs().max(e.y.abs()));
            depth = depth.max(e.z.abs());
            let e_rot = rotation_angle(&m.pose.rot, &truth.rot);
            rot_worst = rot_worst.max(e_rot);
            let er = kvs_core::so3::rotation_log(&(m.pose.rot * truth.rot.transpose()));
            rot_nees += er.dot(&(m.rotation_cov.try_inverse().unwrap() * er));
            assert!(m.reprojection_error < 0.5);
            n += 1;
        }
        let nees = nees / n as f64;
        let rot_nees = rot_nees / n as f64;
        eprintln!("lens {dist:?}: rotation NEES {rot_nees:.2}; position NEES {nees:.2}, worst lateral {:.2} mm, depth {:.2} mm, rotation {:.2}°", lateral * 1e3, depth * 1e3, rot_worst.to_degrees());
        // 60 draws of a 3-dof NEES: the mean of a consistent covariance lies in 2.3–3.8 (the
        // χ²(180)/60 band at 99 %). The corners' covariance from the edge fits is asked to be
        // within a factor of three of it, cautious side: on these sharp frames the corners are
        // good to a few hundredths of a pixel and the 0.03-px floor dominates (measured 1.4–2.2).
        assert!(nees > 1.0 && nees < 6.0, "NEES {nees}");
        // The rotation's error is heavy-tailed (the tilt of a small tag is weakly observed and
        // its two minima pull at each other): the worst of 60 is up to 4σ, and the mean NEES
        // is 1.5–2× too high (the corners sharing an edge are correlated, which the per-corner
        // covariance leaves out; the estimator takes only the position's covariance).
        assert!(rot_nees < 8.0, "rotation NEES {rot_nees}");
        assert!(
            lateral < 1e-3 && depth < 1e-2 && rot_worst < 0.175,
            "lateral {lateral} depth {depth} rotation {rot_worst}"
        );
    }
}

#[test]
fn the_planar_ambiguity_appears_and_the_prediction_resolves_it() {
    // A small tag far away, slightly tilted: the two poses explain the corners about equally.
    let marker = Marker {
        size: 0.04,
        ..Marker::default()
    };
    let imaging = Imaging {
        noise_std: 4.0,
        ..Imaging::default()
    };
    let r = Renderer::new(lens(), marker, imaging).unwrap();
    let mut d = Detector::new(lens(), marker, DetectorConfig::default()).unwrap();
    let mut frame = Frame::new(1, 1);
    let truth = pose(0.05, -0.03, 1.0, [0.1, 0.0, 0.0]);
    let mirrored = |t: &Transform| rotation_angle(&t.rot, &truth.rot) > 0.2;
    let (mut n, mut ambiguous, mut blind_flips, mut guided_flips, mut one_minimum) =
        (0, 0, 0, 0, 0);
    for k in 0..60 {
        r.render(&truth, &[0.0; 6], 100 + k, &mut frame).unwrap();
        let Some(b) = d.detect(&frame, None).unwrap().markers.first().cloned() else {
            continue;
        };
        n += 1;
        ambiguous += b.ambiguous as u32;
        blind_flips += mirrored(&b.pose) as u32;
        let guided = d.detect(&frame, Some(&truth)).unwrap();
        let g = &guided.markers[0];
        guided_flips += mirrored(&g.pose) as u32;
        // With the prediction, a mirrored choice only where the corners admit no other minimum.
        if mirrored(&g.pose) {
            assert!(
                g.alternative.is_none(),
                "frame {k}: chose the mirror over the truth's minimum"
            );
            one_minimum += 1;
        }
    }
    assert!(n >= 45, "detected {n}/60");
    assert!(ambiguous >= n / 5, "ambiguous {ambiguous}/{n}");
    assert!(
        blind_flips >= n / 5,
        "the lower error chose the mirror on {blind_flips}/{n}"
    );
    assert!(
        2 * guided_flips <= blind_flips,
        "guided {guided_flips} vs blind {blind_flips} ({one_minimum} with one minimum)"
    );
}

#[test]
fn bad_frames_are_refused_and_empty_frames_find_nothing() {
    let marker = Marker::default();
    let mut d = Detector::new(lens(), marker, DetectorConfig::default()).unwrap();
    let small = Frame::new(320, 240);
    assert_eq!(d.detect(&small, None).unwrap_err().field, "frame");
    assert!(Frame::from_pixels(640, 480, vec![0; 10]).is_err());
    let grey = Frame::from_pixels(640, 480, vec![128; 640 * 480]).unwrap();
    assert!(d.detect(&grey, None).unwrap().markers.is_empty());
    let r = Renderer::new(lens(), marker, Imaging::default()).unwrap();
    let mut f = Frame::new(1, 1);
    let mut bad = pose(0.0, 0.0, 0.5, [0.0; 3]);
    bad.trans.x = f64::NAN;
    assert!(r.render(&bad, &[0.0; 6], 0, &mut f).is_err());
    // Behind the camera: a frame of background only, nothing detected.
    r.render(&pose(0.0, 0.0, -0.5, [0.0; 3]), &[0.0; 6], 0, &mut f)
        .unwrap();
    assert!(d.detect(&f, None).unwrap().markers.is_empty());
}

#[test]
fn motion_blur_smears_and_seeds_repeat() {
    let marker = Marker::default();
    let r = Renderer::new(lens(), marker, Imaging::default()).unwrap();
    let p = pose(0.0, 0.0, 0.5, [0.1, 0.0, 0.0]);
    let (mut a, mut b, mut c) = (Frame::new(1, 1), Frame::new(1, 1), Frame::new(1, 1));
    r.render(&p, &[0.0; 6], 3, &mut a).unwrap();
    r.render(&p, &[0.0; 6], 3, &mut b).unwrap();
    assert_eq!(a, b);
    let s = r
        .render(&p, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], 3, &mut c)
        .unwrap();
    // 1 m/s across at 0.5 m for 4 ms: 1.9 px of blur at f = 240 px.
    assert!(s.subframes == 2 && (s.blur_px - 240.0 * 0.004 / 0.5).abs() < 1e-9);
    assert_ne!(a, c);
}
