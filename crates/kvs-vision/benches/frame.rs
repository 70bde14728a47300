//! The rendered camera measured: per-frame cost of rendering and of detection (in a window
//! about a prediction and in the whole frame, full resolution and decimated), the detector's
//! error against the rendering's truth over the working range, and the frames lost to motion
//! blur. Poses drawn across the suite's range (0.3–1.2 m, tilted up to 0.5 rad, 8 cm tag36h11,
//! the default 640×480 lens with 90° across the height, 4 ms exposure, 2 grey levels of noise).
//! Prints medians, p90 and worst. `cargo bench -p kvs-vision --bench frame`.

use std::time::Instant;

use kvs_core::so3::rotation_exp;
use kvs_core::spatial::Transform;
use kvs_vision::{Detector, DetectorConfig, Frame, Imaging, Lens, Marker, Renderer};
use nalgebra::{Matrix3, Vector3};

struct Lcg(u64);
impl Lcg {
    fn range(&mut self, a: f64, b: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        a + (b - a) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

fn stats(name: &str, mut v: Vec<f64>) {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize] * 1e3;
    println!(
        "{name:<28} median {:7.3} ms   p90 {:7.3} ms   worst {:7.3} ms   ({} frames)",
        q(0.5),
        q(0.9),
        q(1.0),
        v.len()
    );
}

/// Error of the windowed detection against the truth, by distance band.
fn accuracy(lens: Lens, marker: Marker, poses: &[(Transform, [f64; 6])]) {
    let r = Renderer::new(lens, marker, Imaging::default()).unwrap();
    let mut d = Detector::new(lens, marker, DetectorConfig::default()).unwrap();
    println!("error against the truth (windowed detection; RMS, and the worst):");
    for (lo, hi) in [(0.3, 0.6), (0.6, 0.9), (0.9, 1.2)] {
        let (mut ex, mut ey, mut ez, mut er, mut nees) = (vec![], vec![], vec![], vec![], vec![]);
        let mut lost = 0;
        for (k, (p, _)) in poses.iter().enumerate() {
            if p.trans.z < lo || p.trans.z >= hi {
                continue;
            }
            let mut f = Frame::new(1, 1);
            r.render(p, &[0.0; 6], 1000 + k as u64, &mut f).unwrap();
            let got = d.detect(&f, Some(p)).unwrap();
            let Some(m) = got.markers.first() else {
                lost += 1;
                continue;
            };
            let e = m.pose.trans - p.trans;
            ex.push(e.x * 1e3);
            ey.push(e.y * 1e3);
            ez.push(e.z * 1e3);
            er.push(kvs_vision::detect::rotation_angle(&m.pose.rot, &p.rot).to_degrees());
            nees.push(e.dot(&(m.position_cov.try_inverse().unwrap() * e)));
        }
        let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
        let worst = |v: &[f64]| v.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        println!(
            "  {lo:.1}–{hi:.1} m ({} frames, {lost} lost): x {:.2} mm ({:.2}), y {:.2} mm ({:.2}), depth {:.2} mm ({:.2}), rotation {:.2}° ({:.2}), position NEES mean {:.2}",
            ex.len() + lost,
            rms(&ex), worst(&ex), rms(&ey), worst(&ey), rms(&ez), worst(&ez), rms(&er), worst(&er),
            nees.iter().sum::<f64>() / nees.len().max(1) as f64
        );
    }
}

/// Frames lost to motion blur: the tag at 0.5 m moving across the image at increasing speed.
fn blur(lens: Lens, marker: Marker) {
    let r = Renderer::new(lens, marker, Imaging::default()).unwrap();
    let mut d = Detector::new(lens, marker, DetectorConfig::default()).unwrap();
    let face = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    println!("motion blur (tag at 0.5 m, 4 ms exposure, 100 frames per speed; detected, position error RMS):");
    for speed in [0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0] {
        let mut g = Lcg(5);
        let (mut found, mut e2) = (0, 0.0);
        let mut blur_px = 0.0;
        for k in 0..100 {
            let p = Transform {
                rot: rotation_exp(&Vector3::new(
                    g.range(-0.3, 0.3),
                    g.range(-0.3, 0.3),
                    g.range(-3.0, 3.0),
                )) * face,
                trans: Vector3::new(g.range(-0.1, 0.1), g.range(-0.08, 0.08), 0.5),
            };
            let a = g.range(0.0, core::f64::consts::TAU);
            let tw = [speed * a.cos(), speed * a.sin(), 0.0, 0.0, 0.0, 0.0];
            let mut f = Frame::new(1, 1);
            blur_px = r.render(&p, &tw, k, &mut f).unwrap().blur_px;
            if let Some(m) = d.detect(&f, Some(&p)).unwrap().markers.first() {
                found += 1;
                e2 += (m.pose.trans - p.trans).norm_squared();
            }
        }
        println!(
            "  {speed:.1} m/s ({blur_px:.1} px of blur): {found}/100 detected, {:.2} mm RMS",
            (e2 / found.max(1) as f64).sqrt() * 1e3
        );
    }
}

fn main() {
    let lens = Lens::from_vertical_fov(640, 480, core::f64::consts::FRAC_PI_2).unwrap();
    let marker = Marker::default();
    let face = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let mut g = Lcg(11);
    let poses: Vec<(Transform, [f64; 6])> = (0..300)
        .map(|_| {
            let z = g.range(0.3, 1.2);
            let p = Transform {
                rot: rotation_exp(&Vector3::new(
                    g.range(-0.5, 0.5),
                    g.range(-0.5, 0.5),
                    g.range(-3.0, 3.0),
                )) * face,
                trans: Vector3::new(g.range(-0.3, 0.3) * z, g.range(-0.25, 0.25) * z, z),
            };
            let tw = [
                g.range(-0.5, 0.5),
                g.range(-0.5, 0.5),
                0.0,
                0.0,
                0.0,
                g.range(-1.0, 1.0),
            ];
            (p, tw)
        })
        .collect();
    accuracy(lens, marker, &poses);
    blur(lens, marker);
    for (label, dist) in [
        ("", [0.0; 5]),
        (" (distorting lens)", [-0.12, 0.03, 0.0, 0.0, 0.0]),
    ] {
        let mut l = lens;
        l.dist = dist;
        let r = Renderer::new(l, marker, Imaging::default()).unwrap();
        let mut frames = Vec::new();
        let mut t_render = Vec::new();
        for (k, (p, tw)) in poses.iter().enumerate() {
            let mut f = Frame::new(1, 1);
            let t0 = Instant::now();
            r.render(p, tw, k as u64, &mut f).unwrap();
            t_render.push(t0.elapsed().as_secs_f64());
            frames.push(f);
        }
        stats(&format!("render{label}"), t_render);
        // In a window about a prediction 2 cm and 0.1 rad off (a tracker's), and in the
        // whole frame (the first detection, or after a loss).
        for (decimate, windowed) in [(1.0f32, true), (1.0, false), (2.0, false)] {
            let cfg = DetectorConfig {
                decimate,
                ..DetectorConfig::default()
            };
            let mut d = Detector::new(l, marker, cfg).unwrap();
            let mut t = Vec::new();
            let mut found = 0;
            for (f, (p, _)) in frames.iter().zip(&poses) {
                let off = Transform {
                    rot: rotation_exp(&Vector3::new(0.1, 0.0, 0.0)) * p.rot,
                    trans: p.trans + Vector3::new(0.02, 0.0, 0.0),
                };
                let got = d.detect(f, windowed.then_some(&off)).unwrap();
                found += !got.markers.is_empty() as usize;
                t.push(got.processing_time);
            }
            let how = if windowed { "window" } else { "whole frame" };
            stats(&format!("detect, {how}, decimate {decimate}{label}"), t);
            println!("{:<28} detected {found}/{}", "", frames.len());
        }
    }
}
