//! `kvs.vision`'s Rust chain ([`kvs_vision`]): the renderer and the AprilTag detector the
//! simulator runs in process (`kvs-sim --vision rendered`), for Python users and for the tests
//! that check them against OpenCV's.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use kvs_core::camera::Pinhole;
use kvs_core::Transform;
use kvs_vision::{Detector, DetectorConfig, Family, Frame, Imaging, Lens, Marker, Renderer};

use crate::arrays::transform;
use crate::errors::value_err;

fn lens(intrinsics: [f64; 4], size: (u32, u32), dist: [f64; 5]) -> PyResult<Lens> {
    let [fx, fy, cx, cy] = intrinsics;
    let p = Pinhole::new(fx, fy, cx, cy, size.0, size.1)
        .map_err(|e| value_err(format!("camera: {e}")))?;
    Lens::new(p, dist).map_err(|e| value_err(e.to_string()))
}

fn marker(family: &str, id: u32, size: f64) -> PyResult<Marker> {
    let m = Marker {
        family: Family::from_name(family).map_err(|e| value_err(e.to_string()))?,
        id,
        size,
    };
    m.texture().map_err(|e| value_err(e.to_string()))?;
    Ok(m)
}

fn rows(t: &Transform) -> [[f64; 4]; 4] {
    let mut m = [[0.0; 4]; 4];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = t.rot[(i, j)];
        }
        m[i][3] = t.trans[i];
    }
    m[3][3] = 1.0;
    m
}

fn mat3(m: &kvs_core::nalgebra::Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(i, j)]))
}

/// The printed image of tag `id` of `family` as the AprilTag library draws it (its
/// `apriltag_to_image`: the reference the published tag images follow), one pixel per cell,
/// quiet zone included: (image, cells across the black square).
#[pyfunction]
pub(crate) fn tag_cells<'py>(
    py: Python<'py>,
    family: &str,
    id: u32,
) -> PyResult<(Bound<'py, PyAny>, usize)> {
    let t = marker(family, id, 1.0)?
        .texture()
        .map_err(|e| value_err(e.to_string()))?;
    let border = (1.0 / t.cell).round() as usize;
    let n = t.total;
    Ok((
        PyArray1::from_vec(py, t.cells).reshape([n, n])?.into_any(),
        border,
    ))
}

/// An 8-bit grey frame (H×W) of tag `id` of `family` (`tag36h11`, `tag25h9`, `tag16h5`),
/// `size` m across its black square, at `t_cam_marker` (4×4), through the pinhole `intrinsics`
/// (fx, fy, cx, cy) of `size_px` (W, H) with `dist` (k1, k2, p1, p2, k3).
#[pyfunction]
#[pyo3(signature = (intrinsics, size_px, dist, family, id, size, t_cam_marker, twist=[0.0; 6], exposure=0.0, gain=1.0, noise_std=2.0, background=150, supersample=3, seed=0))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn render_tag<'py>(
    py: Python<'py>,
    intrinsics: [f64; 4],
    size_px: (u32, u32),
    dist: [f64; 5],
    family: &str,
    id: u32,
    size: f64,
    t_cam_marker: &Bound<'py, PyAny>,
    twist: [f64; 6],
    exposure: f64,
    gain: f64,
    noise_std: f64,
    background: u8,
    supersample: u32,
    seed: u64,
) -> PyResult<Bound<'py, PyAny>> {
    let l = lens(intrinsics, size_px, dist)?;
    let m = marker(family, id, size)?;
    let pose = transform(t_cam_marker, "t_cam_marker")?;
    let imaging = Imaging {
        exposure,
        gain,
        noise_std,
        background,
        supersample,
    };
    let r = Renderer::new(l, m, imaging).map_err(|e| value_err(e.to_string()))?;
    let mut f = Frame::new(1, 1);
    py.detach(|| r.render(&pose, &twist, seed, &mut f))
        .map_err(|e| value_err(e.to_string()))?;
    let (w, h) = (f.width as usize, f.height as usize);
    Ok(PyArray1::from_vec(py, f.pixels).reshape([h, w])?.into_any())
}

/// The poses of tag `id` in `image` (H×W uint8) through the camera: a list of dicts with
/// `id`, `corners` (4×2 px), `T` and `T_alt` (4×4 or None), `reprojection_error` and
/// `reprojection_error_alt` (px), `position_cov` and `rotation_cov` (3×3), `ambiguous`,
/// `decision_margin`, `processing_time` (s). `prediction` (4×4): where the marker is expected.
#[pyfunction]
#[pyo3(signature = (image, intrinsics, dist, family, id, size, prediction=None, pixel_std=0.3))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn detect_tag<'py>(
    py: Python<'py>,
    image: PyReadonlyArray2<'py, u8>,
    intrinsics: [f64; 4],
    dist: [f64; 5],
    family: &str,
    id: u32,
    size: f64,
    prediction: Option<&Bound<'py, PyAny>>,
    pixel_std: f64,
) -> PyResult<Bound<'py, PyList>> {
    let shape = image.shape();
    let (h, w) = (shape[0] as u32, shape[1] as u32);
    let l = lens(intrinsics, (w, h), dist)?;
    let m = marker(family, id, size)?;
    let pred = prediction.map(|p| transform(p, "prediction")).transpose()?;
    let cfg = DetectorConfig {
        pixel_std,
        ..DetectorConfig::default()
    };
    let mut d = Detector::new(l, m, cfg).map_err(|e| value_err(e.to_string()))?;
    let pixels: Vec<u8> = match image.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => image.as_array().iter().copied().collect(),
    };
    let found = py
        .detach(|| d.detect_pixels(w, h, &pixels, pred.as_ref()))
        .map_err(|e| value_err(e.to_string()))?;
    let out = PyList::empty(py);
    for x in &found.markers {
        let dict = PyDict::new(py);
        dict.set_item("id", x.id)?;
        dict.set_item("corners", x.corners.to_vec())?;
        dict.set_item("T", rows(&x.pose))?;
        dict.set_item("T_alt", x.alternative.as_ref().map(rows))?;
        dict.set_item("reprojection_error", x.reprojection_error)?;
        dict.set_item("reprojection_error_alt", x.reprojection_error_alt)?;
        dict.set_item("position_cov", mat3(&x.position_cov))?;
        dict.set_item("rotation_cov", mat3(&x.rotation_cov))?;
        dict.set_item("ambiguous", x.ambiguous)?;
        dict.set_item("decision_margin", x.decision_margin)?;
        dict.set_item("processing_time", found.processing_time)?;
        out.append(dict)?;
    }
    Ok(out)
}
