//! numpy in and out: dtype/shape/finiteness checks with `ValueError`s that name the argument,
//! and the (N,) / (n, N) batching convention.

use kvs_core::nalgebra::{Matrix3, SVector, Vector3};
use kvs_core::Transform;
use numpy::ndarray::{ArrayD, ArrayViewD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn};
use pyo3::prelude::*;

use crate::errors::value_err;

/// Batches at least this long are computed with the GIL released.
pub(crate) const DETACH_BATCH: usize = 64;

/// `obj` as an owned, C-ordered float64 array. Accepts float64 arrays of any layout (strided,
/// non-contiguous, read-only), other real dtypes (converted), and sequences; rejects complex,
/// bool, object and string data.
pub(crate) fn floats(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<ArrayD<f64>> {
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        return Ok(a.as_array().to_owned());
    }
    let py = obj.py();
    let np = py.import("numpy")?;
    let arr = np.call_method1("asarray", (obj,)).map_err(|e| {
        value_err(format!(
            "{name}: expected an array of real numbers ({})",
            e.value(py)
        ))
    })?;
    let dtype = arr.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "f" | "i" | "u") {
        let dname: String = dtype.getattr("name")?.extract()?;
        return Err(value_err(format!(
            "{name}: expected an array of real numbers, got dtype {dname}"
        )));
    }
    let arr = arr.call_method1("astype", ("float64",))?;
    let a: PyReadonlyArrayDyn<'_, f64> = arr.extract()?;
    Ok(a.as_array().to_owned())
}

fn shape_str(s: &[usize]) -> String {
    let inner: Vec<String> = s.iter().map(|d| d.to_string()).collect();
    if inner.len() == 1 {
        format!("({},)", inner[0])
    } else {
        format!("({})", inner.join(", "))
    }
}

/// Items of shape `item` (e.g. `[N]`, `[4, 4]`), one (`item`) or a batch (`(n, *item)`).
/// Returns the batch length (`None` for a single item) and the flat row-major data.
pub(crate) fn items(
    obj: &Bound<'_, PyAny>,
    name: &str,
    item: &[usize],
) -> PyResult<(Option<usize>, Vec<f64>)> {
    // Fast path: a float64 array is read in place (any strides), copied once.
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        return items_of(a.as_array(), name, item);
    }
    let a = floats(obj, name)?;
    items_of(a.view(), name, item)
}

fn items_of(
    a: ArrayViewD<'_, f64>,
    name: &str,
    item: &[usize],
) -> PyResult<(Option<usize>, Vec<f64>)> {
    let s = a.shape();
    let batch = if s == item {
        None
    } else if s.len() == item.len() + 1 && &s[1..] == item {
        Some(s[0])
    } else {
        let want = shape_str(item);
        let mut bat = vec![0usize];
        bat.extend_from_slice(item);
        let bat = shape_str(&bat).replacen('0', "n", 1);
        return Err(value_err(format!(
            "{name}: expected shape {want} or {bat}, got {}",
            shape_str(s)
        )));
    };
    let data: Vec<f64> = match a.as_slice() {
        Some(sl) => sl.to_vec(),
        None => a.iter().copied().collect(),
    };
    if let Some(pos) = data.iter().position(|x| !x.is_finite()) {
        return Err(value_err(format!(
            "{name}: element {pos} (flat index) is not finite ({})",
            data[pos]
        )));
    }
    Ok((batch, data))
}

/// The fast path of a single joint vector: `obj` a contiguous float64 array of shape `(N,)`,
/// copied straight out (no borrow bookkeeping, no conversion; values as they are). Anything
/// else is `None`, for the general path ([`items`]) that also gives the errors.
pub(crate) fn float64_vector<const N: usize>(obj: &Bound<'_, PyAny>) -> Option<SVector<f64, N>> {
    let v = obj.cast::<numpy::PyArray1<f64>>().ok()?.to_vec().ok()?;
    (v.len() == N).then(|| SVector::from_column_slice(&v))
}

/// A new `(rows, cols)` float64 array written row-major by `fill`: one allocation, no base
/// object and no view (the single-state fast path of the matrix-valued calls).
#[allow(unsafe_code)]
pub(crate) fn matrix_out<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    fill: impl FnOnce(&mut [f64]),
) -> Bound<'py, PyArrayDyn<f64>> {
    let a = numpy::PyArray2::<f64>::zeros(py, [rows, cols], false);
    // SAFETY: the array was created (zeroed, C-contiguous) just above and nothing else refers to
    // it until it is returned, so this is the only reference to its data.
    match unsafe { a.as_slice_mut() } {
        Ok(s) => fill(s),
        Err(_) => unreachable!("a new C-ordered array is contiguous"),
    }
    a.to_dyn().clone()
}

/// Joint vectors of length `N`, single or batched.
pub(crate) fn vectors<const N: usize>(
    obj: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<(Option<usize>, Vec<SVector<f64, N>>)> {
    let (b, d) = items(obj, name, &[N])?;
    Ok((
        b,
        d.chunks_exact(N).map(SVector::from_column_slice).collect(),
    ))
}

/// One joint vector of length `N`.
pub(crate) fn vector<const N: usize>(
    obj: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<SVector<f64, N>> {
    let (b, d) = items(obj, name, &[N])?;
    if b.is_some() {
        return Err(value_err(format!(
            "{name}: expected shape ({N},), got a batch"
        )));
    }
    Ok(SVector::from_column_slice(&d))
}

/// A 3-vector.
pub(crate) fn vec3(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vector3<f64>> {
    vector::<3>(obj, name)
}

/// A 3×3 rotation matrix (checked orthonormal to 1e-6).
pub(crate) fn rotation(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Matrix3<f64>> {
    let (b, d) = items(obj, name, &[3, 3])?;
    if b.is_some() {
        return Err(value_err(format!(
            "{name}: expected shape (3, 3), got a batch"
        )));
    }
    let r = Matrix3::from_row_slice(&d);
    check_rotation(&r, name)?;
    Ok(r)
}

/// A 3×3 covariance ([`kvs_core::vsdc::covariance_problem`]).
pub(crate) fn covariance(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Matrix3<f64>> {
    let (b, d) = items(obj, name, &[3, 3])?;
    if b.is_some() {
        return Err(value_err(format!(
            "{name}: expected shape (3, 3), got a batch"
        )));
    }
    let c = Matrix3::from_row_slice(&d);
    match kvs_core::vsdc::covariance_problem(&c) {
        Some(why) => Err(value_err(format!("{name}: {why}"))),
        None => Ok(c),
    }
}

fn check_rotation(r: &Matrix3<f64>, name: &str) -> PyResult<()> {
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > 1e-6 || r.determinant() < 0.0 {
        return Err(value_err(format!(
            "{name}: not a rotation matrix (|RᵀR − I| = {err:.2e}, det = {:.3})",
            r.determinant()
        )));
    }
    Ok(())
}

/// A 4×4 homogeneous transform (rotation block checked, last row [0, 0, 0, 1]).
pub(crate) fn transform(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Transform> {
    let (b, d) = items(obj, name, &[4, 4])?;
    if b.is_some() {
        return Err(value_err(format!(
            "{name}: expected shape (4, 4), got a batch"
        )));
    }
    transform_from_rows(&d, name)
}

pub(crate) fn transform_from_rows(d: &[f64], name: &str) -> PyResult<Transform> {
    let rot = Matrix3::new(d[0], d[1], d[2], d[4], d[5], d[6], d[8], d[9], d[10]);
    check_rotation(&rot, name)?;
    let last = [d[12], d[13], d[14], d[15]];
    if last != [0.0, 0.0, 0.0, 1.0] {
        return Err(value_err(format!(
            "{name}: the last row of a homogeneous transform must be [0, 0, 0, 1], got {last:?}"
        )));
    }
    Ok(Transform {
        rot,
        trans: Vector3::new(d[3], d[7], d[11]),
    })
}

/// Row-major 4×4 of `x`.
pub(crate) fn transform_rows(x: &Transform, out: &mut [f64]) {
    for r in 0..3 {
        for c in 0..3 {
            out[4 * r + c] = x.rot[(r, c)];
        }
        out[4 * r + 3] = x.trans[r];
    }
    out[12..16].copy_from_slice(&[0.0, 0.0, 0.0, 1.0]);
}

/// A numpy array of shape `item` (single) or `(n, *item)` from flat row-major data.
pub(crate) fn output<'py>(
    py: Python<'py>,
    batch: Option<usize>,
    item: &[usize],
    data: Vec<f64>,
) -> Bound<'py, PyArrayDyn<f64>> {
    let mut shape = Vec::with_capacity(item.len() + 1);
    if let Some(n) = batch {
        shape.push(n);
    }
    shape.extend_from_slice(item);
    ArrayD::from_shape_vec(IxDyn(&shape), data)
        .expect("the data length matches the shape by construction")
        .into_pyarray(py)
}

/// A length-`k` vector as a 1-D numpy array.
pub(crate) fn vec_out<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArrayDyn<f64>> {
    output(py, None, &[v.len()], v.to_vec())
}

/// A 3×3 matrix as a numpy array.
pub(crate) fn mat3_out<'py>(py: Python<'py>, m: &Matrix3<f64>) -> Bound<'py, PyArrayDyn<f64>> {
    let mut d = Vec::with_capacity(9);
    for r in 0..3 {
        for c in 0..3 {
            d.push(m[(r, c)]);
        }
    }
    output(py, None, &[3, 3], d)
}

/// A 4×4 transform as a numpy array.
pub(crate) fn transform_out<'py>(py: Python<'py>, x: &Transform) -> Bound<'py, PyArrayDyn<f64>> {
    let mut d = vec![0.0; 16];
    transform_rows(x, &mut d);
    output(py, None, &[4, 4], d)
}

/// The common batch of several inputs: all single, or all the same length.
pub(crate) fn same_batch(parts: &[(&str, Option<usize>)]) -> PyResult<Option<usize>> {
    let first = parts[0].1;
    for (name, b) in &parts[1..] {
        if *b != first {
            let show = |b: Option<usize>| match b {
                None => "a single state".to_owned(),
                Some(n) => format!("a batch of {n}"),
            };
            return Err(value_err(format!(
                "{name} is {} but {} is {}",
                show(*b),
                parts[0].0,
                show(first)
            )));
        }
    }
    Ok(first)
}
