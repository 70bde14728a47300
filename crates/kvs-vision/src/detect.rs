//! The marker's pose from a frame: the AprilRobotics detector finds the tag's corners, both
//! local minima of the planar pose problem are refined on them (through the lens's distortion),
//! and each comes with its covariance.
//!
//! - **Corners**: `apriltag` (the reference C library: adaptive threshold, quads, edge
//!   refinement, the family's code with its Hamming distance).
//! - **The planar ambiguity**: a square seen at a distance admits two poses that explain its
//!   corners almost equally (mirror tilts about the line of sight). The library's orthogonal
//!   iteration (Schweighofer and Pinz) returns both minima; each is refined by Gauss–Newton on the
//!   distorted corners. The chosen one is the nearer to a `prediction` (the estimator's pose
//!   of the marker in the camera frame) when the caller gives one, else the lower reprojection
//!   error; `ambiguous` says the image alone could not tell.
//! - **Covariance**: `σ² (JᵀJ)⁻¹` of the four corners' reprojection Jacobian `J` (8×6) at the
//!   chosen pose, `σ` the corners' pixel noise: the rotation as a left perturbation
//!   `R = exp(δ) R̂` in the camera frame, the position of the marker's centre in the camera
//!   frame — what `kvs_core::vsdc::CameraObservation::position_cov` takes.

use std::time::Instant;

use apriltag::{DetectorBuilder, Family as AtFamily, Image, TagParams};
use kvs_core::so3::{rotation_exp, skew};
use kvs_core::spatial::Transform;
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector3};

use crate::ffi::SendDetector;
use crate::lens::Lens;
use crate::marker::{Family, Marker};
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
}

impl Default for DetectorConfig {
    /// 0.3 px, ratio 1.5, full resolution, one bit corrected.
    fn default() -> Self {
        Self {
            pixel_std: 0.3,
            ambiguity_ratio: 1.5,
            decimate: 1.0,
            bits_corrected: 1,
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
    image: Image,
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

/// The AprilTag library's tag frame (x right, y down, z into the print) in the marker frame
/// (x right, y up, z out of the print): a half turn about x.
fn apriltag_to_marker() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)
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
        let mut det = DetectorBuilder::new()
            .add_family_bits(family, cfg.bits_corrected)
            .build()
            .map_err(|e| VisionError::field("detector", e.to_string()))?;
        det.set_decimation(cfg.decimate);
        det.set_refine_edges(true);
        det.set_thread_number(1);
        let (w, h) = (lens.pinhole.width as usize, lens.pinhole.height as usize);
        let image = Image::zeros_with_alignment(w, h, 64)
            .map_err(|e| VisionError::field("frame", e.to_string()))?;
        Ok(Self {
            inner: SendDetector(det),
            lens,
            marker,
            cfg,
            image,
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
        let c = self.lens.pinhole;
        if frame.width != c.width
            || frame.height != c.height
            || frame.pixels.len() != c.width as usize * c.height as usize
        {
            return Err(VisionError::field(
                "frame",
                format!(
                    "{}×{} ({} bytes) is not the lens's {}×{}",
                    frame.width,
                    frame.height,
                    frame.pixels.len(),
                    c.width,
                    c.height
                ),
            ));
        }
        if prediction.is_some_and(|p| !p.is_finite()) {
            return Err(VisionError::field("prediction", "must be finite"));
        }
        let t0 = Instant::now();
        let (w, stride) = (c.width as usize, self.image.stride());
        let dst = self.image.as_slice_mut();
        for (row, src) in frame.pixels.chunks_exact(w).enumerate() {
            dst[row * stride..row * stride + w].copy_from_slice(src);
        }
        let found = self.inner.0.detect(&self.image);
        let params = TagParams {
            tagsize: self.marker.size,
            fx: c.fx,
            fy: c.fy,
            // The library's pixel centres are at +0.5: its principal point is ours + 0.5.
            cx: c.cx + 0.5,
            cy: c.cy + 0.5,
        };
        let obj = self.marker.corners();
        let mut markers = Vec::new();
        for d in found.iter().filter(|d| d.id() as u32 == self.marker.id) {
            // The library's corners wrap counter-clockwise from the tag's bottom left as
            // printed; `Marker::corners` runs top left, top right, bottom right, bottom left.
            // Its pixel coordinates put a pixel's centre at +0.5 (kvs's and OpenCV's at 0).
            let p = d.corners().map(|c| [c[0] - 0.5, c[1] - 0.5]);
            let found_corners = [p[3], p[2], p[1], p[0]];
            let floor = 0.1 * self.cfg.pixel_std;
            let (corners, corner_cov) =
                refine_corners(&self.lens, frame, &found_corners, self.border_cells, floor)
                    .unwrap_or((
                        found_corners,
                        [Matrix2::identity() * self.cfg.pixel_std.powi(2); 4],
                    ));
            // The corners' RMS noise: the scale the ambiguity test compares errors with.
            let corner_std = (corner_cov.iter().map(|c| c.trace()).sum::<f64>() / 8.0).sqrt();
            let mut sols: Vec<(Transform, f64)> = d
                .estimate_tag_pose_orthogonal_iteration(&params, 50)
                .iter()
                .filter_map(|e| {
                    let (r, t) = (e.pose.rotation(), e.pose.translation());
                    let r = Matrix3::from_fn(|i, j| r.data()[i * 3 + j]);
                    let t = Vector3::from_fn(|i, _| t.data()[i]);
                    let start = Transform {
                        rot: r * apriltag_to_marker(),
                        trans: t,
                    };
                    refine(&self.lens, &obj, &corners, start)
                })
                .collect();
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
    frame: &Frame,
    c: &[[f64; 2]; 4],
    border_cells: usize,
    floor: f64,
) -> Option<(Corners, [Matrix2<f64>; 4])> {
    let (w, h) = (frame.width as usize, frame.height as usize);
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
