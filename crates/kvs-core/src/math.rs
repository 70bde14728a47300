//! Scalar functions through nalgebra's float abstraction, so they resolve to `libm` without
//! `std`: the one home of the wrappers every stage uses.

/// `x²`.
#[inline]
pub(crate) fn sq(x: f64) -> f64 {
    x * x
}

/// `√x`.
#[inline]
pub(crate) fn sqrt(x: f64) -> f64 {
    nalgebra::ComplexField::sqrt(x)
}

/// `sin x`.
#[inline]
pub(crate) fn sin(x: f64) -> f64 {
    nalgebra::ComplexField::sin(x)
}

/// `(sin x, cos x)`.
#[inline]
pub(crate) fn sincos(x: f64) -> (f64, f64) {
    (
        nalgebra::ComplexField::sin(x),
        nalgebra::ComplexField::cos(x),
    )
}

/// `eˣ`.
#[inline]
pub(crate) fn exp(x: f64) -> f64 {
    nalgebra::ComplexField::exp(x)
}

/// `ln x`.
#[inline]
pub(crate) fn ln(x: f64) -> f64 {
    nalgebra::ComplexField::ln(x)
}

/// `atan2(y, x)`.
#[inline]
pub(crate) fn atan2(y: f64, x: f64) -> f64 {
    nalgebra::RealField::atan2(y, x)
}

/// `asin x`.
#[inline]
pub(crate) fn asin(x: f64) -> f64 {
    nalgebra::ComplexField::asin(x)
}

/// `cos x`.
#[inline]
pub(crate) fn cos(x: f64) -> f64 {
    nalgebra::ComplexField::cos(x)
}

/// `acos x`.
#[inline]
pub(crate) fn acos(x: f64) -> f64 {
    nalgebra::ComplexField::acos(x)
}

/// `tan x`.
#[inline]
pub(crate) fn tan(x: f64) -> f64 {
    nalgebra::ComplexField::tan(x)
}
