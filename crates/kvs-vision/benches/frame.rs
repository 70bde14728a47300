//! Per-frame cost of the rendered camera: rendering, and detection at full resolution and
//! decimated, over marker poses drawn across the suite's working range (0.3–1.2 m, tilted up
//! to 0.5 rad, 8 cm tag36h11, the default 640×480 lens). Prints median, p90 and worst (ms) and
//! the detection rate. `cargo bench -p kvs-vision --bench frame`.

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
