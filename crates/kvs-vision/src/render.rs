//! Rendered frames of the marker: what the eye-in-hand camera sees of the workpiece's tag.
//!
//! - **Geometry**: the plane's projection is exact (a homography `K [r₁ r₂ t]`); each pixel is
//!   the mean of `supersample²` point samples of the printed tag over its area, stratified and
//!   jittered (a box filter, as a sensor integrates, without a regular grid's bias), so the
//!   edges are anti-aliased the way a real sensor's are.
//! - **Lens**: each distorted pixel shows what the ideal pinhole sees at its undistorted
//!   coordinates (a map computed once per lens).
//! - **Motion blur**: the mean of sub-frames along the marker's motion relative to the camera
//!   over the exposure (centred on the capture time), about one per pixel of image motion, at
//!   most 15.
//! - **Photometry**: lighting gain on the grey levels, then sensor noise of `noise_std` grey
//!   levels — the Irwin–Hall sum of four uniforms, scaled to that standard deviation (its
//!   variance exact, its tails bounded at ±3.5σ like a real sensor's clipped ones; 30× cheaper
//!   than a Gaussian draw per pixel) — rounded and clipped to 8 bits.
//!
//! Only the marker's bounding box is sampled; the rest of the frame is the background.

use kvs_core::so3::rotation_exp;
use kvs_core::spatial::Transform;
use nalgebra::{Matrix3, Vector3};

use crate::lens::Lens;
use crate::marker::{Marker, Texture};
use crate::VisionError;

/// An 8-bit grey frame, row-major, `width × height` bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Grey levels, row by row from the top.
    pub pixels: Vec<u8>,
}

impl Frame {
    /// A black frame.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            pixels: vec![0; width as usize * height as usize],
        }
    }

    /// A frame of a user's bytes (row-major grey), checked against its size.
    pub fn from_pixels(width: u32, height: u32, pixels: Vec<u8>) -> Result<Self, VisionError> {
        if width == 0 || height == 0 || pixels.len() != width as usize * height as usize {
            return Err(VisionError::field(
                "frame",
                format!("{} bytes for {width}×{height} grey pixels", pixels.len()),
            ));
        }
        Ok(Self {
            width,
            height,
            pixels,
        })
    }
}

/// The exposure and the sensor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Imaging {
    /// Exposure time (s): motion blur over it.
    pub exposure: f64,
    /// Lighting gain on the grey levels.
    pub gain: f64,
    /// Sensor noise (grey levels, standard deviation).
    pub noise_std: f64,
    /// Grey level of what is not the tag.
    pub background: u8,
    /// Point samples per pixel and axis.
    pub supersample: u32,
}

impl Default for Imaging {
    /// 4 ms of exposure (an indoor machine-vision camera), unit gain, 2 grey levels of noise, a
    /// mid-grey workpiece, 3×3 samples per pixel.
    fn default() -> Self {
        Self {
            exposure: 0.004,
            gain: 1.0,
            noise_std: 2.0,
            background: 150,
            supersample: 3,
        }
    }
}

impl Imaging {
    fn validate(&self) -> Result<(), VisionError> {
        if !(self.exposure.is_finite() && self.exposure >= 0.0 && self.exposure <= 1.0) {
            return Err(VisionError::field(
                "imaging.exposure",
                "must lie in [0, 1] s",
            ));
        }
        if !(self.gain.is_finite() && self.gain > 0.0) {
            return Err(VisionError::field("imaging.gain", "must be finite and > 0"));
        }
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(VisionError::field(
                "imaging.noise_std",
                "must be finite and >= 0",
            ));
        }
        if !(1..=8).contains(&self.supersample) {
            return Err(VisionError::field(
                "imaging.supersample",
                "must lie in 1..=8",
            ));
        }
        Ok(())
    }
}

/// What a render did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RenderStats {
    /// Sub-frames averaged for the motion blur.
    pub subframes: u32,
    /// The image motion over the exposure (px).
    pub blur_px: f64,
    /// Pixels sampled (the marker's bounding box).
    pub sampled: u64,
}

/// Renders frames of one marker through one lens.
#[derive(Clone, Debug)]
pub struct Renderer {
    lens: Lens,
    marker: Marker,
    texture: Texture,
    imaging: Imaging,
    /// Each distorted pixel's undistorted coordinates (only for a distorting lens).
    map: Option<Vec<[f32; 2]>>,
}

impl Renderer {
    /// A renderer; the undistortion map is computed here when the lens distorts.
    pub fn new(lens: Lens, marker: Marker, imaging: Imaging) -> Result<Self, VisionError> {
        let lens = Lens::new(lens.pinhole, lens.dist)?;
        imaging.validate()?;
        let texture = marker.texture()?;
        let map = lens.distorts().then(|| {
            let (w, h) = (lens.pinhole.width as usize, lens.pinhole.height as usize);
            let mut m = Vec::with_capacity(w * h);
            for v in 0..h {
                for u in 0..w {
                    let p = lens.undistort_pixel([u as f64, v as f64]);
                    m.push([p[0] as f32, p[1] as f32]);
                }
            }
            m
        });
        Ok(Self {
            lens,
            marker,
            texture,
            imaging,
            map,
        })
    }

    /// The lens.
    pub fn lens(&self) -> &Lens {
        &self.lens
    }

    /// The marker.
    pub fn marker(&self) -> &Marker {
        &self.marker
    }

    /// The exposure and sensor.
    pub fn imaging(&self) -> &Imaging {
        &self.imaging
    }

    /// A frame of the marker at `t_cam_marker` (the marker frame in the camera frame), moving
    /// with `twist` (`v` m/s then `ω` rad/s of the marker relative to the camera, camera axes)
    /// during the exposure; noise drawn from `seed`. `frame` is resized to the lens's image.
    pub fn render(
        &self,
        t_cam_marker: &Transform,
        twist: &[f64; 6],
        seed: u64,
        frame: &mut Frame,
    ) -> Result<RenderStats, VisionError> {
        if !t_cam_marker.is_finite() || !twist.iter().all(|v| v.is_finite()) {
            return Err(VisionError::field(
                "pose",
                "the marker's pose and twist must be finite",
            ));
        }
        let c = &self.lens.pinhole;
        let (w, h) = (c.width as usize, c.height as usize);
        frame.width = c.width;
        frame.height = c.height;
        frame.pixels.resize(w * h, 0);
        let im = &self.imaging;
        let v = Vector3::new(twist[0], twist[1], twist[2]);
        let om = Vector3::new(twist[3], twist[4], twist[5]);
        let depth = t_cam_marker.trans.z.max(1e-3);
        let speed = v.norm() + om.norm() * self.marker.size;
        let blur_px = c.fx * speed * im.exposure / depth;
        let k = if im.exposure > 0.0 {
            blur_px.ceil().clamp(1.0, 15.0) as usize
        } else {
            1
        };
        let kmat = Matrix3::new(c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0);
        // Per sub-frame: the pixel → plane homography, and the print's bounding box.
        let mut inv = Vec::with_capacity(k);
        let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        let mut whole = false;
        let s = self.texture.half;
        for i in 0..k {
            let dt = if k > 1 {
                ((i as f64 + 0.5) / k as f64 - 0.5) * im.exposure
            } else {
                0.0
            };
            let r = rotation_exp(&(om * dt)) * t_cam_marker.rot;
            let t = t_cam_marker.trans + v * dt;
            let hm = kmat * Matrix3::from_columns(&[r.column(0).into(), r.column(1).into(), t]);
            match hm.try_inverse() {
                Some(hi) => inv.push(hi),
                None => continue, // seen edge-on: nothing of the print shows
            }
            // The print's edge, 16 points a side (a distorting lens bends the edges).
            for e in 0..4 {
                for q in 0..16 {
                    let a = -s + 2.0 * s * q as f64 / 16.0;
                    let (x, y) = match e {
                        0 => (a, s),
                        1 => (s, -a),
                        2 => (-a, -s),
                        _ => (-s, a),
                    };
                    let p = r * Vector3::new(x, y, 0.0) + t;
                    match self.lens.project(&p) {
                        Some(uv) if p.z > 1e-3 => {
                            u0 = u0.min(uv[0]);
                            u1 = u1.max(uv[0]);
                            v0 = v0.min(uv[1]);
                            v1 = v1.max(uv[1]);
                        }
                        // Part of the print behind the camera: sample everything.
                        _ => whole = true,
                    }
                }
            }
        }
        let bg = im.background as f32;
        let (bu0, bv0, bu1, bv1) = if inv.is_empty() {
            (0, 0, 0, 0)
        } else if whole {
            (0, 0, w, h)
        } else if u1 < -2.0 || v1 < -2.0 || u0 > w as f64 + 2.0 || v0 > h as f64 + 2.0 {
            (0, 0, 0, 0)
        } else {
            (
                (u0 - 2.0).floor().max(0.0) as usize,
                (v0 - 2.0).floor().max(0.0) as usize,
                ((u1 + 3.0).ceil() as usize).min(w),
                ((v1 + 3.0).ceil() as usize).min(h),
            )
        };
        let bw = bu1.saturating_sub(bu0);
        let mut acc = vec![bg; bw * bv1.saturating_sub(bv0)];
        let ss = im.supersample as usize;
        let inv_ss = 1.0 / ss as f64;
        let norm = 1.0 / (inv.len().max(1) * ss * ss) as f32;
        // Stratified and jittered: one sample at a random place in each of the `ss × ss` cells
        // of a pixel (its own draw per pixel and sub-frame, from the seed). A regular grid
        // would put every pixel along an edge at the same phase and bias the edge by up to
        // half a grid step (1/6 px at 3×); jitter makes that error zero-mean, so it averages
        // out along an edge as a detector's line fit does. 16 bits per coordinate.
        let mut jit = SplitMix(seed.wrapping_mul(0xD134_2543_DE82_EF95) ^ 0x5851_F42D_4C95_7F2D);
        let (mut bits, mut left) = (0u64, 0u32);
        const J: f64 = 1.0 / 65536.0;
        // A pixel whose four corners lie in one cell of the print (or all off it), in every
        // sub-frame, is that cell's grey exactly: the pixel's footprint on the plane is a
        // convex quadrilateral (a homography maps lines to lines), inside the convex cell when
        // its corners are. Most of a near tag's pixels are; only those on a cell's edge are
        // sampled. (Not with a distorting lens: the footprint is then only approximately the
        // quadrilateral of the corners.)
        let bh = bv1.saturating_sub(bv0);
        let cw = bw + 1;
        let corner_cells: Vec<Vec<i32>> = if self.map.is_none() && bw > 0 {
            inv.iter()
                .map(|hi| {
                    let mut g = Vec::with_capacity(cw * (bh + 1));
                    for j in 0..=bh {
                        let y = (bv0 + j) as f64 - 0.5;
                        for i in 0..=bw {
                            let x = (bu0 + i) as f64 - 0.5;
                            // Off the print: -1; behind the camera: -2 (never uniform).
                            g.push(match on_plane(hi, x, y) {
                                Some((px, py)) => {
                                    self.texture.cell(px, py).map_or(-1, |c| c as i32)
                                }
                                None => -2,
                            });
                        }
                    }
                    g
                })
                .collect()
        } else {
            Vec::new()
        };
        let uniform = |i: usize, j: usize| -> Option<i32> {
            let first = corner_cells.first()?[j * cw + i];
            // Off the print is not convex (a corner of the print can poke into a pixel whose
            // corners are all off it): only cells count.
            if first < 0 {
                return None;
            }
            corner_cells
                .iter()
                .all(|g| {
                    g[j * cw + i] == first
                        && g[j * cw + i + 1] == first
                        && g[(j + 1) * cw + i] == first
                        && g[(j + 1) * cw + i + 1] == first
                })
                .then_some(first)
        };
        for pv in bv0..bv1 {
            for pu in bu0..bu1 {
                if let Some(c) = uniform(pu - bu0, pv - bv0) {
                    acc[(pv - bv0) * bw + (pu - bu0)] = if c >= 0 {
                        self.texture.cells[c as usize] as f32
                    } else {
                        bg
                    };
                    continue;
                }
                let (uu, vv) = match &self.map {
                    Some(m) => {
                        let p = m[pv * w + pu];
                        (p[0] as f64, p[1] as f64)
                    }
                    None => (pu as f64, pv as f64),
                };
                let mut sum = 0u32;
                let mut n_bg = 0u32;
                for hi in &inv {
                    for sy in 0..ss {
                        for sx in 0..ss {
                            if left == 0 {
                                (bits, left) = (jit.next(), 2);
                            }
                            let (jx, jy) = (
                                (bits & 0xffff) as f64 * J,
                                ((bits >> 16) & 0xffff) as f64 * J,
                            );
                            bits >>= 32;
                            left -= 1;
                            let x = uu + (sx as f64 + jx) * inv_ss - 0.5;
                            let y = vv + (sy as f64 + jy) * inv_ss - 0.5;
                            match on_plane(hi, x, y)
                                .and_then(|(px, py)| self.texture.sample(px, py))
                            {
                                Some(g) => sum += g as u32,
                                None => n_bg += 1,
                            }
                        }
                    }
                }
                acc[(pv - bv0) * bw + (pu - bu0)] = (sum as f32 + n_bg as f32 * bg) * norm;
            }
        }
        let sampled = acc.len() as u64;
        // Gain, noise, 8 bits.
        let mut rng = SplitMix(seed ^ 0x9E37_79B9_7F4A_7C15);
        let gain = im.gain as f32;
        // Irwin–Hall of four bytes: mean 510, standard deviation √(4 (256² − 1)/12).
        let scale = (im.noise_std / (4.0 * (65536.0 - 1.0) / 12.0f64).sqrt()) as f32;
        let noisy = im.noise_std > 0.0;
        let noise = |r: u64| {
            let sum = (r & 0xff) + ((r >> 8) & 0xff) + ((r >> 16) & 0xff) + ((r >> 24) & 0xff);
            (sum as f32 - 510.0) * scale
        };
        let byte_sum = |r: u64| {
            ((r & 0xff) + ((r >> 8) & 0xff) + ((r >> 16) & 0xff) + ((r >> 24) & 0xff)) as usize
        };
        let quantise = |x: f32| ((x.clamp(0.0, 255.0)) + 0.5) as u8; // the cast truncates
                                                                     // The background's grey level depends on the noise draw only: a table of the 1021 sums.
        let table: Vec<u8> = (0..=1020)
            .map(|k| {
                quantise(
                    bg * gain
                        + if noisy {
                            (k as f32 - 510.0) * scale
                        } else {
                            0.0
                        },
                )
            })
            .collect();
        let mid = table[510];
        for px in frame.pixels.chunks_mut(2) {
            if noisy {
                let r = rng.next();
                for (j, p) in px.iter_mut().enumerate() {
                    *p = table[byte_sum(r >> (32 * j))];
                }
            } else {
                px.fill(mid);
            }
        }
        // The marker's box over it, with its own draws.
        for (i, x) in acc.iter().enumerate() {
            let (v, u) = (bv0 + i / bw.max(1), bu0 + i % bw.max(1));
            let n = if noisy { noise(rng.next()) } else { 0.0 };
            frame.pixels[v * w + u] = quantise(x * gain + n);
        }
        Ok(RenderStats {
            subframes: inv.len() as u32,
            blur_px,
            sampled,
        })
    }
}

/// The marker-plane point (m) that pixel `(x, y)` (undistorted) sees through the inverse
/// homography `hi`; `None` where the pixel's ray meets the plane behind the camera.
#[inline]
fn on_plane(hi: &Matrix3<f64>, x: f64, y: f64) -> Option<(f64, f64)> {
    let qz = hi[(2, 0)] * x + hi[(2, 1)] * y + hi[(2, 2)];
    (qz > 0.0).then(|| {
        let iz = 1.0 / qz;
        (
            (hi[(0, 0)] * x + hi[(0, 1)] * y + hi[(0, 2)]) * iz,
            (hi[(1, 0)] * x + hi[(1, 1)] * y + hi[(1, 2)]) * iz,
        )
    })
}

/// SplitMix64 (Steele, Lea, Flood 2014): a fast generator whose every output is a full 64-bit
/// mix of a counter, enough for sensor noise.
struct SplitMix(u64);

impl SplitMix {
    #[inline]
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}
