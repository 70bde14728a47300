//! The marker's pose from a frame: the AprilRobotics detector finds the tag's corners, both
//! local minima of the planar pose problem are refined on them (through the lens's distortion),
//! and each comes with its covariance.
//!
//! - **Corners**: `apriltag` (the reference C library: adaptive threshold, quads, edge
//!   refinement, the family's code with its Hamming distance).
//! - **The planar ambiguity**: a square seen at a distance admits two poses that explain its
//!   corners almost equally (mirror tilts about the line of sight). Both minima are found by
//!   Gauss–Newton on the distorted corners from two starts — the corners' homography
//!   decomposed, and its normal reflected about the line of sight (as IPPE's two solutions
//!   are related) — and from the prediction when there is one. The chosen one is the nearer to a `prediction` (the estimator's pose
//!   of the marker in the camera frame) when the caller gives one, else the lower reprojection
//!   error; `ambiguous` says the image alone could not tell.
//! - **Covariance**: `σ² (JᵀJ)⁻¹` of the four corners' reprojection Jacobian `J` (8×6) at the
//!   chosen pose, `σ` the corners' pixel noise: the rotation as a left perturbation
//!   `R = exp(δ) R̂` in the camera frame, the position of the marker's centre in the camera
//!   frame — what `kvs_core::vsdc::CameraObservation::position_cov` takes.

use std::time::Instant;

use apriltag::{DetectorBuilder, Family as AtFamily, Image};
use kvs_core::so3::{rotation_exp, skew};
use kvs_core::spatial::Transform;
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector3};

use crate::family::Family;
use crate::ffi::SendDetector;
use crate::lens::Lens;
use crate::marker::Marker;
use crate::render::Frame;
use crate::VisionError;

/// The detector's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectorConfig {
    /// The corners' noise (px, standard deviation) where the frame cannot say: when the edge
    /// refinement fails and the library's corners are used (0.3 px: their error against the
    /// truth on rendered frames is 0.1–0.3 px). Where the edges are refined, each corner's
    /// covariance comes from the residuals of its two edge fits instead; this is then its floor
    /// divided by ten (the unmodelled part: the renderer's jitter, a calibration's residual).
    pub pixel_std: f64,
    /// The other pose is "ambiguous" when its RMS error is within twice `pixel_std` or within
    /// this factor of the better one's.
    pub ambiguity_ratio: f64,
    /// Quad detection on a frame decimated by this factor (1: full resolution; 2 halves the
    /// time and loses tags under about 20 px). The code and the corners use full resolution.
    pub decimate: f32,
    /// Bits of the code the detector may correct (more: farther tags, more false reads).
    pub bits_corrected: usize,
    /// Least grey-level difference between a quad's black and white sides (the library's
    /// `min_white_black_diff`, 5 by default). 20: a printed tag's sides differ by well over 100
    /// levels in any usable exposure, while a few levels of sensor noise over a plain
    /// background otherwise make the quad search segment the noise (4× slower here).
    pub min_contrast: u8,
    /// With a prediction, search a window about the predicted marker first (its projected
    /// extent grown by this fraction of its size on every side, at least 24 px) and the whole
    /// frame only if the window has none — a tracker's region of interest: about 20× less
    /// work for a 40-px tag in a 640×480 frame.
    pub window_margin: f64,
}

impl Default for DetectorConfig {
    /// 0.3 px, ratio 1.5, full resolution, one bit corrected.
    fn default() -> Self {
        Self {
            pixel_std: 0.3,
            ambiguity_ratio: 1.5,
            decimate: 1.0,
            bits_corrected: 1,
            min_contrast: 20,
            window_margin: 0.75,
        }
    }
}

/// One marker found in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// The tag's id.
    pub id: u32,
    /// The black square's corners in the frame (px, distorted, as found), in
    /// [`Marker::corners`]'s order.
    pub corners: [[f64; 2]; 4],
    /// The chosen pose of the marker in the camera frame.
    pub pose: Transform,
    /// The other solution of the planar ambiguity (`None` if the solver found one).
    pub alternative: Option<Transform>,
    /// RMS reprojection error of `pose` over the eight corner coordinates (px).
    pub reprojection_error: f64,
    /// The same for `alternative` (NaN without one).
    pub reprojection_error_alt: f64,
    /// Covariance of the marker's centre in the camera frame (m²).
    pub position_cov: Matrix3<f64>,
    /// Covariance of the rotation's left perturbation in the camera frame (rad²).
    pub rotation_cov: Matrix3<f64>,
    /// The other solution explains the corners too: the choice was the prediction's (when one
    /// was given) or the lower error's.
    pub ambiguous: bool,
    /// The library's decoding margin (higher: a cleaner read).
    pub decision_margin: f32,
    /// Bits corrected in the code.
    pub hamming: u32,
}

/// What one frame gave.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Detections {
    /// The configured marker's detections (at most one per id in a sane scene).
    pub markers: Vec<Detection>,
    /// Wall time spent on the frame (s): detection and both poses.
    pub processing_time: f64,
}

/// The detector of one marker through one lens.
pub struct Detector {
    inner: SendDetector,
    lens: Lens,
    marker: Marker,
    cfg: DetectorConfig,
    /// Cells across the tag's black square.
    border_cells: usize,
}

impl core::fmt::Debug for Detector {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Detector")
            .field("lens", &self.lens)
            .field("marker", &self.marker)
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

impl Clone for Detector {
    /// A fresh detector of the same marker, lens and settings (a detector holds no state
    /// between frames).
    fn clone(&self) -> Self {
        Self::new(self.lens, self.marker, self.cfg).expect("built from a valid detector")
    }
}

impl Detector {
    /// A detector of `marker` through `lens`.
    pub fn new(lens: Lens, marker: Marker, cfg: DetectorConfig) -> Result<Self, VisionError> {
        let lens = Lens::new(lens.pinhole, lens.dist)?;
        // The id exists in the family; the black square's width in cells.
        let tex = marker.texture()?;
        let border_cells = (marker.size / tex.cell).round() as usize;
        if !(cfg.pixel_std.is_finite() && cfg.pixel_std > 0.0) {
            return Err(VisionError::field(
                "detector.pixel_std",
                "must be finite and > 0",
            ));
        }
        if cfg.ambiguity_ratio.is_nan() || cfg.ambiguity_ratio < 1.0 {
            return Err(VisionError::field(
                "detector.ambiguity_ratio",
                "must be >= 1",
            ));
        }
        if !(cfg.decimate >= 1.0 && cfg.decimate <= 8.0) {
            return Err(VisionError::field(
                "detector.decimate",
                "must lie in [1, 8]",
            ));
        }
        if !(cfg.window_margin.is_finite() && cfg.window_margin >= 0.0) {
            return Err(VisionError::field(
                "detector.window_margin",
                "must be finite and >= 0",
            ));
        }
        if cfg.bits_corrected > 3 {
            return Err(VisionError::field(
                "detector.bits_corrected",
                "must be <= 3",
            ));
        }
        let family = match marker.family {
            Family::Tag36h11 => AtFamily::tag_36h11(),
            Family::Tag25h9 => AtFamily::tag_25h9(),
            Family::Tag16h5 => AtFamily::tag_16h5(),
        };
        let det = DetectorBuilder::new()
            .add_family_bits(family, cfg.bits_corrected)
            .build()
            .map_err(|e| VisionError::field("detector", e.to_string()))?;
        let mut det = crate::ffi::with_min_contrast(det, cfg.min_contrast);
        det.set_decimation(cfg.decimate);
        det.set_refine_edges(true);
        det.set_thread_number(1);
        let (w, h) = (lens.pinhole.width as usize, lens.pinhole.height as usize);
        let image = Image::zeros_with_alignment(w, h, 64)
            .map_err(|e| VisionError::field("frame", e.to_string()))?;
        Ok(Self {
            inner: SendDetector { det, image },
            lens,
            marker,
            cfg,
            border_cells,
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

    /// The settings.
    pub fn config(&self) -> &DetectorConfig {
        &self.cfg
    }

    /// The configured marker's poses in `frame` (the lens's size). `prediction`: where the
    /// caller expects the marker (camera frame), to choose between the two planar poses.
    pub fn detect(
        &mut self,
        frame: &Frame,
        prediction: Option<&Transform>,
    ) -> Result<Detections, VisionError> {
        self.detect_pixels(frame.width, frame.height, &frame.pixels, prediction)
    }

    /// [`Self::detect`] on borrowed grey pixels (row-major `width × height`): a frame in
    /// shared memory is read where it lies.
    pub fn detect_pixels(
        &mut self,
        width: u32,
        height: u32,
        pixels: &[u8],
        prediction: Option<&Transform>,
    ) -> Result<Detections, VisionError> {
        let c = self.lens.pinhole;
        if width != c.width
            || height != c.height
            || pixels.len() != c.width as usize * c.height as usize
        {
            return Err(VisionError::field(
                "frame",
                format!(
                    "{width}×{height} ({} bytes) is not the lens's {}×{}",
                    pixels.len(),
                    c.width,
                    c.height
                ),
            ));
        }
        let frame = View {
            width: width as usize,
            height: height as usize,
            pixels,
        };
        if prediction.is_some_and(|p| !p.is_finite()) {
            return Err(VisionError::field("prediction", "must be finite"));
        }
        let t0 = Instant::now();
        // A window about the predicted marker first, then the whole frame.
        let window = prediction.and_then(|p| self.window(p));
        let mut found = Vec::new();
        let mut origin = [0usize; 2];
        if let Some([u0, v0, u1, v1]) = window {
            let (ww, wh) = (u1 - u0, v1 - v0);
            let mut img = Image::zeros_with_alignment(ww, wh, 64)
                .map_err(|e| VisionError::field("frame", e.to_string()))?;
            let stride = img.stride();
            let dst = img.as_slice_mut();
            for row in 0..wh {
                let src = (v0 + row) * c.width as usize + u0;
                dst[row * stride..row * stride + ww].copy_from_slice(&pixels[src..src + ww]);
            }
            found = self.inner.det.detect(&img);
            origin = [u0, v0];
        }
        if !found.iter().any(|d| d.id() as u32 == self.marker.id) {
            let (w, stride) = (c.width as usize, self.inner.image.stride());
            let dst = self.inner.image.as_slice_mut();
            for (row, src) in pixels.chunks_exact(w).enumerate() {
                dst[row * stride..row * stride + w].copy_from_slice(src);
            }
            found = self.inner.det.detect(&self.inner.image);
            origin = [0, 0];
        }
        let obj = self.marker.corners();
        let mut markers = Vec::new();
        for d in found.iter().filter(|d| d.id() as u32 == self.marker.id) {
            // The library's corners wrap counter-clockwise from the tag's bottom left as
            // printed; `Marker::corners` runs top left, top right, bottom right, bottom left.
            // Its pixel coordinates put a pixel's centre at +0.5 (kvs's and OpenCV's at 0).
            let p = d
                .corners()
                .map(|q| [q[0] - 0.5 + origin[0] as f64, q[1] - 0.5 + origin[1] as f64]);
            let found_corners = [p[3], p[2], p[1], p[0]];
            let floor = 0.1 * self.cfg.pixel_std;
            let (corners, corner_cov) =
                refine_corners(&self.lens, &frame, &found_corners, self.border_cells, floor)
                    .unwrap_or((
                        found_corners,
                        [Matrix2::identity() * self.cfg.pixel_std.powi(2); 4],
                    ));
            // The corners' RMS noise: the scale the ambiguity test compares errors with.
            let corner_std = (corner_cov.iter().map(|c| c.trace()).sum::<f64>() / 8.0).sqrt();
            // Starts: the corners' homography decomposed, and its mirror (the plane's normal
            // reflected about the line of sight: the other minimum of a square's pose).
            let mut sols: Vec<(Transform, f64)> = Vec::new();
            if let Some(h) = homography_pose(&self.lens, &obj, &corners) {
                sols.extend(refine(&self.lens, &obj, &corners, h));
                sols.extend(refine(&self.lens, &obj, &corners, mirror(&h)));
            }
            // The prediction as a third start: the library's iteration may return one minimum
            // only, the mirror one, while the other lies next to the prediction.
            if let Some(pred) = prediction {
                sols.extend(refine(&self.lens, &obj, &corners, *pred));
            }
            if sols.is_empty() {
                continue;
            }
            sols.sort_by(|a, b| a.1.total_cmp(&b.1));
            // Minima that converged to one pose are one solution.
            let mut k = 1;
            while k < sols.len() {
                if sols[..k]
                    .iter()
                    .any(|s| rotation_angle(&s.0.rot, &sols[k].0.rot) < 1e-3)
                {
                    sols.remove(k);
                } else {
                    k += 1;
                }
            }
            // `sols` is sorted by error: the better two decide whether the frame is ambiguous;
            // the prediction (if any) then picks among all distinct minima, and the best of the
            // rest is the alternative.
            let ambiguous = sols.len() > 1
                && (sols[1].1 <= 2.0 * corner_std
                    || sols[1].1 <= self.cfg.ambiguity_ratio * sols[0].1);
            if let (Some(pred), true) = (prediction, sols.len() > 1) {
                let near = (0..sols.len())
                    .min_by(|&a, &b| {
                        rotation_angle(&sols[a].0.rot, &pred.rot)
                            .total_cmp(&rotation_angle(&sols[b].0.rot, &pred.rot))
                    })
                    .unwrap_or(0);
                let chosen = sols.remove(near);
                sols.insert(0, chosen);
            }
            sols.truncate(2);
            let (pose, err) = sols[0];
            let Some((position_cov, rotation_cov)) =
                covariance(&self.lens, &obj, &pose, &corner_cov)
            else {
                continue;
            };
            markers.push(Detection {
                id: d.id() as u32,
                corners,
                pose,
                alternative: sols.get(1).map(|s| s.0),
                reprojection_error: err,
                reprojection_error_alt: sols.get(1).map_or(f64::NAN, |s| s.1),
                position_cov,
                rotation_cov,
                ambiguous,
                decision_margin: d.decision_margin(),
                hamming: d.hamming() as u32,
            });
        }
        Ok(Detections {
            markers,
            processing_time: t0.elapsed().as_secs_f64(),
        })
    }
}

/// The corners refined on the frame's edges: each side of the black square is sampled along its
/// length (its middle 70 %, twice per pixel), each sample's edge found from the area of the grey
/// level's profile between the black inside and the white quiet zone along the side's normal
/// (bilinear, over ±0.8 of a cell: the black border and the quiet zone are one cell wide, at
/// most ±3 px), the points undistorted and fitted with a line (total least squares);
/// adjacent lines meet at the corners, distorted back. Unbiased where the library's quad fit
/// is not (0.1–0.3 px on sharp rendered frames). `None` where a side has too few clean samples.
fn refine_corners(
    lens: &Lens,
    frame: &View<'_>,
    c: &[[f64; 2]; 4],
    border_cells: usize,
    floor: f64,
) -> Option<(Corners, [Matrix2<f64>; 4])> {
    let (w, h) = (frame.width, frame.height);
    let px = |x: f64, y: f64| -> Option<f64> {
        if !(x >= 0.0 && y >= 0.0 && x < (w - 1) as f64 && y < (h - 1) as f64) {
            return None;
        }
        let (x0, y0) = (x as usize, y as usize);
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let at = |u: usize, v: usize| frame.pixels[v * w + u] as f64;
        Some(
            (at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx) * (1.0 - fy)
                + (at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx) * fy,
        )
    };
    let centre = [
        c.iter().map(|p| p[0]).sum::<f64>() / 4.0,
        c.iter().map(|p| p[1]).sum::<f64>() / 4.0,
    ];
    // Each side's line in undistorted pixels: a point, a unit direction, and its fit's
    // residual variance, sample count and Σt² (for the offset's variance along it).
    let mut lines = [([0.0; 2], [0.0; 2]); 4];
    let mut fits = [(0.0, 0.0, 0.0); 4];
    for s in 0..4 {
        let (a, b) = (c[s], c[(s + 1) % 4]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy);
        if len < 6.0 {
            return None;
        }
        let (tx, ty) = (dx / len, dy / len);
        // The outward normal: away from the square's centre.
        let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        let (mut nx, mut ny) = (-ty, tx);
        if nx * (mid[0] - centre[0]) + ny * (mid[1] - centre[1]) < 0.0 {
            (nx, ny) = (-nx, -ny);
        }
        // The profile's half-length: within the one-cell border and quiet zone.
        let reach = (0.8 * len / border_cells as f64).min(3.0);
        if reach < 0.75 {
            return None;
        }
        let n = (2.0 * len * 0.7) as usize;
        let mut pts = Vec::with_capacity(n);
        'sample: for k in 0..n {
            let f = 0.15 + 0.7 * (k as f64 + 0.5) / n as f64;
            let (x0, y0) = (a[0] + dx * f, a[1] + dy * f);
            let mut prof = [0.0; 25];
            let step = reach / 12.0;
            for (i, p) in prof.iter_mut().enumerate() {
                let d = -reach + step * i as f64;
                match px(x0 + nx * d, y0 + ny * d) {
                    Some(v) => *p = v,
                    None => continue 'sample,
                }
            }
            let (lo, hi) = (
                prof[0..8].iter().sum::<f64>() / 8.0,
                prof[17..].iter().sum::<f64>() / 8.0,
            );
            if hi - lo < 20.0 {
                continue;
            }
            // The edge where the black length along the profile ends: the area between the
            // profile and the white level over the contrast (trapezoid rule). Exact for a step
            // blurred by any symmetric kernel — the box filter of the pixels, the lens, the
            // motion — where a threshold crossing of interpolated pixels is biased by up to
            // 0.1 px.
            let mut black = 0.0;
            for i in 0..24 {
                let f = |v: f64| ((hi - v) / (hi - lo)).clamp(0.0, 1.0);
                black += 0.5 * (f(prof[i]) + f(prof[i + 1])) * step;
            }
            let best = Some(-reach + black);
            if let Some(d) = best {
                pts.push(lens.undistort_pixel([x0 + nx * d, y0 + ny * d]));
            }
        }
        if pts.len() < 6 {
            return None;
        }
        // Total least squares: the mean and the principal direction.
        let m = pts.len() as f64;
        let (mx, my) = (
            pts.iter().map(|p| p[0]).sum::<f64>() / m,
            pts.iter().map(|p| p[1]).sum::<f64>() / m,
        );
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in &pts {
            let (u, v) = (p[0] - mx, p[1] - my);
            sxx += u * u;
            sxy += u * v;
            syy += v * v;
        }
        let ang = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let (dx, dy) = (ang.cos(), ang.sin());
        lines[s] = ([mx, my], [dx, dy]);
        let (mut r2, mut t2) = (0.0, 0.0);
        for p in &pts {
            let (u, v) = (p[0] - mx, p[1] - my);
            r2 += (u * (-dy) + v * dx).powi(2);
            t2 += (u * dx + v * dy).powi(2);
        }
        fits[s] = (r2 / (m - 2.0), m, t2);
    }
    let mut cov = [Matrix2::zeros(); 4];
    let mut out = [[0.0; 2]; 4];
    for k in 0..4 {
        // Corner k joins side k − 1 (from corner k − 1) and side k (from corner k).
        let (p, d) = lines[(k + 3) % 4];
        let (q, e) = lines[k];
        let det = d[0] * (-e[1]) - d[1] * (-e[0]);
        if det.abs() < 1e-6 {
            return None;
        }
        let (rx, ry) = (q[0] - p[0], q[1] - p[1]);
        let s = (rx * (-e[1]) - ry * (-e[0])) / det;
        let und = [p[0] + s * d[0], p[1] + s * d[1]];
        // The corner's covariance: each line's normal offset at the corner has the variance
        // σ² (1/n + t²/Σt²) of a straight-line fit; the corner solves nₐ·c = aₐ, n_b·c = a_b.
        let at = |l: usize| {
            let ((m, d), (var, n, t2)) = (lines[l], fits[l]);
            let t = (und[0] - m[0]) * d[0] + (und[1] - m[1]) * d[1];
            (
                Matrix2::new(-d[1], d[0], 0.0, 0.0),
                var * (1.0 / n + t * t / t2),
            )
        };
        let ((na, va), (nb, vb)) = (at((k + 3) % 4), at(k));
        let normals = Matrix2::new(na[(0, 0)], na[(0, 1)], nb[(0, 0)], nb[(0, 1)]);
        let ninv = normals.try_inverse()?;
        // Back through the distortion.
        let cam = &lens.pinhole;
        let ([xd, yd], jd) = lens.distort((und[0] - cam.cx) / cam.fx, (und[1] - cam.cy) / cam.fy);
        out[k] = [cam.fx * xd + cam.cx, cam.fy * yd + cam.cy];
        let f = Matrix2::new(cam.fx, 0.0, 0.0, cam.fy);
        let jpx = f * jd * f.try_inverse()?;
        cov[k] = jpx * ninv * Matrix2::new(va, 0.0, 0.0, vb) * ninv.transpose() * jpx.transpose()
            + Matrix2::identity() * floor * floor;
        // A refinement that moved a corner by more than two pixels found another edge.
        if (out[k][0] - c[k][0]).hypot(out[k][1] - c[k][1]) > 2.0 {
            return None;
        }
    }
    Some((out, cov))
}

impl Detector {
    /// The search window about the marker predicted at `p` (camera frame): `[u0, v0, u1, v1)`
    /// in pixels, or `None` if the prediction is not in front of the camera or its window is
    /// not inside the frame.
    fn window(&self, p: &Transform) -> Option<[usize; 4]> {
        let c = &self.lens.pinhole;
        let h =
            0.5 * self.marker.size * (self.border_cells as f64 + 2.0) / self.border_cells as f64;
        let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for (x, y) in [(-h, -h), (h, -h), (h, h), (-h, h)] {
            let q = p.transform_point(&Vector3::new(x, y, 0.0));
            let uv = self.lens.project(&q)?;
            if q.z < 1e-3 {
                return None;
            }
            u0 = u0.min(uv[0]);
            u1 = u1.max(uv[0]);
            v0 = v0.min(uv[1]);
            v1 = v1.max(uv[1]);
        }
        let m = (self.cfg.window_margin * (u1 - u0).max(v1 - v0)).max(24.0);
        let (w, hgt) = (c.width as f64, c.height as f64);
        let (a, b) = ((u0 - m).max(0.0), (v0 - m).max(0.0));
        let (e, f) = ((u1 + m).min(w), (v1 + m).min(hgt));
        // A window that covers most of the frame saves nothing; one off the frame finds
        // nothing.
        if e - a < 16.0 || f - b < 16.0 || (e - a) * (f - b) > 0.5 * w * hgt {
            return None;
        }
        Some([a as usize, b as usize, e.ceil() as usize, f.ceil() as usize])
    }
}

/// The marker's pose from the homography of its four corners (undistorted, normalised), by
/// the direct linear transform and the plane's decomposition `H ∝ [r₁ r₂ t]`, the rotation
/// made orthonormal (its nearest rotation by SVD); `None` if degenerate.
fn homography_pose(lens: &Lens, obj: &[Vector3<f64>; 4], corners: &Corners) -> Option<Transform> {
    let c = &lens.pinhole;
    let mut a = SMatrix::<f64, 8, 9>::zeros();
    for k in 0..4 {
        let p = lens.undistort_pixel(corners[k]);
        let (u, v) = ((p[0] - c.cx) / c.fx, (p[1] - c.cy) / c.fy);
        let (x, y) = (obj[k].x, obj[k].y);
        let r0 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        let r1 = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v];
        for j in 0..9 {
            a[(2 * k, j)] = r0[j];
            a[(2 * k + 1, j)] = r1[j];
        }
    }
    // The null vector of A: the eigenvector of AᵀA with the smallest eigenvalue.
    let e = (a.transpose() * a).symmetric_eigen();
    let (imin, _) = e
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let hv = e.eigenvectors.column(imin);
    let h = Matrix3::new(
        hv[0], hv[1], hv[2], hv[3], hv[4], hv[5], hv[6], hv[7], hv[8],
    );
    let (h1, h2, h3) = (h.column(0), h.column(1), h.column(2));
    let mut lambda = 2.0 / (h1.norm() + h2.norm());
    if h3[2] * lambda < 0.0 {
        lambda = -lambda; // the marker in front of the camera
    }
    let (r1, r2) = (h1 * lambda, h2 * lambda);
    let r = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    let svd = r.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut rot = u * vt;
    if rot.determinant() < 0.0 {
        rot = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0)) * vt;
    }
    let t = h3 * lambda;
    let pose = Transform {
        rot,
        trans: Vector3::new(t[0], t[1], t[2]),
    };
    pose.is_finite().then_some(pose)
}

/// The other minimum's start: the marker's normal reflected about the line of sight to its
/// centre, by the smallest rotation that does so, about the centre.
fn mirror(p: &Transform) -> Transform {
    let v = p.trans.normalize();
    let n = p.rot.column(2).into_owned();
    let n2 = v * (2.0 * n.dot(&v)) - n;
    let axis = n.cross(&n2);
    let s = axis.norm();
    let q = if s < 1e-12 {
        Matrix3::identity()
    } else {
        rotation_exp(&(axis / s * s.atan2(n.dot(&n2))))
    };
    Transform {
        rot: q * p.rot,
        trans: p.trans,
    }
}

/// Grey pixels borrowed, row-major.
struct View<'a> {
    width: usize,
    height: usize,
    pixels: &'a [u8],
}

/// Four corners in the frame (px).
type Corners = [[f64; 2]; 4];

/// The angle between two rotations (rad).
pub fn rotation_angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    (((a.transpose() * b).trace() - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
}

/// Residuals (8: the corners' pixels minus the observed) and their Jacobian in the left
/// rotation perturbation and the translation, at `pose`; `None` if a corner is behind.
fn reprojection(
    lens: &Lens,
    obj: &[Vector3<f64>; 4],
    corners: Option<&[[f64; 2]; 4]>,
    pose: &Transform,
) -> Option<(SVector<f64, 8>, SMatrix<f64, 8, 6>)> {
    let mut r = SVector::<f64, 8>::zeros();
    let mut j = SMatrix::<f64, 8, 6>::zeros();
    for (k, c) in obj.iter().enumerate() {
        let rc = pose.rot * c;
        let (uv, jp) = lens.project_with_jacobian(&(rc + pose.trans))?;
        if let Some(z) = corners {
            r[2 * k] = uv[0] - z[k][0];
            r[2 * k + 1] = uv[1] - z[k][1];
        }
        let jr = jp * (-skew(&rc));
        j.fixed_view_mut::<2, 3>(2 * k, 0).copy_from(&jr);
        j.fixed_view_mut::<2, 3>(2 * k, 3).copy_from(&jp);
    }
    Some((r, j))
}

/// Gauss–Newton (with a small Levenberg damping) on the corners' reprojection error from
/// `start`: the refined pose and its RMS error (px), `None` if it leaves the camera's front.
fn refine(
    lens: &Lens,
    obj: &[Vector3<f64>; 4],
    corners: &[[f64; 2]; 4],
    start: Transform,
) -> Option<(Transform, f64)> {
    let mut pose = start;
    let (mut r, mut j) = reprojection(lens, obj, Some(corners), &pose)?;
    for _ in 0..20 {
        let a = j.transpose() * j + SMatrix::<f64, 6, 6>::identity() * 1e-9;
        let g = j.transpose() * r;
        let dx = a.cholesky()?.solve(&(-g));
        let next = Transform {
            rot: rotation_exp(&Vector3::new(dx[0], dx[1], dx[2])) * pose.rot,
            trans: pose.trans + Vector3::new(dx[3], dx[4], dx[5]),
        };
        let Some((rn, jn)) = reprojection(lens, obj, Some(corners), &next) else {
            break;
        };
        if rn.norm_squared() > r.norm_squared() {
            break;
        }
        let done = dx.norm() < 1e-12;
        (pose, r, j) = (next, rn, jn);
        if done {
            break;
        }
    }
    Some((pose, (r.norm_squared() / 8.0).sqrt()))
}

/// `(Jᵀ W J)⁻¹` at `pose`, `W` the corners' information (their covariances' inverses):
/// (position, rotation) blocks.
fn covariance(
    lens: &Lens,
    obj: &[Vector3<f64>; 4],
    pose: &Transform,
    corner_cov: &[Matrix2<f64>; 4],
) -> Option<(Matrix3<f64>, Matrix3<f64>)> {
    let (_, j) = reprojection(lens, obj, None, pose)?;
    let mut info = SMatrix::<f64, 6, 6>::zeros();
    for k in 0..4 {
        let jk = j.fixed_view::<2, 6>(2 * k, 0);
        info += jk.transpose() * corner_cov[k].try_inverse()? * jk;
    }
    let cov = info.try_inverse()?;
    let sym = |m: Matrix3<f64>| (m + m.transpose()) * 0.5;
    Some((
        sym(cov.fixed_view::<3, 3>(3, 3).into_owned()),
        sym(cov.fixed_view::<3, 3>(0, 0).into_owned()),
    ))
}
