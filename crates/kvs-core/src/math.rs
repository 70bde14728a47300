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

/// The standard normal's upper-tail quantile: `z` with `P(Z > z) = alpha`, `0 < alpha < 1`
/// (Acklam's rational approximation, relative error below 1.2e-9).
pub(crate) fn normal_upper_quantile(alpha: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    // The lower-tail quantile of p = 1 − alpha, negated symmetry used for the tails.
    let p = 1.0 - alpha;
    let tail = |q: f64| {
        let t = sqrt(-2.0 * ln(q));
        (((((C[0] * t + C[1]) * t + C[2]) * t + C[3]) * t + C[4]) * t + C[5])
            / ((((D[0] * t + D[1]) * t + D[2]) * t + D[3]) * t + 1.0)
    };
    if p < 0.02425 {
        tail(p)
    } else if p > 1.0 - 0.02425 {
        -tail(alpha)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// The χ² distribution's upper-tail quantile of `dof` degrees of freedom at `alpha` (Wilson–
/// Hilferty's cube-root normal approximation: within 1.5 % for dof ≥ 12 down to alpha = 1e-5,
/// 2–6 % at 3 dof; conservative, slightly above the exact value, in the upper tail).
pub(crate) fn chi2_upper_quantile(dof: f64, alpha: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    let c = 1.0 - a + normal_upper_quantile(alpha) * sqrt(a);
    dof * c * c * c
}

#[cfg(test)]
mod quantile_tests {
    use super::chi2_upper_quantile;

    /// Against SciPy's `chi2.isf` (exact): 16.266 (3, 1e-3), 42.312 (18, 1e-3), 51.179
    /// (24, 1e-3), 55.683 (18, 1e-5), 45.076 (12, 1e-5), 25.902 (3, 1e-5), and the lower tail
    /// 30.755 (48, 0.975).
    #[test]
    fn chi2_quantiles_match_the_exact_values() {
        for (k, a, exact, rel) in [
            (3.0, 1e-3, 16.266, 2.5e-2),
            (18.0, 1e-3, 42.312, 5e-3),
            (24.0, 1e-3, 51.179, 5e-3),
            (18.0, 1e-5, 55.683, 1e-2),
            (12.0, 1e-5, 45.076, 2e-2),
            (3.0, 1e-5, 25.902, 6e-2),
            (48.0, 0.975, 30.755, 1e-3),
        ] {
            let q = chi2_upper_quantile(k, a);
            std::println!("{k} {a}: {q} vs {exact}: {:.2e}", (q - exact) / exact);
            assert!((q - exact).abs() < rel * exact, "{k} {a}: {q} vs {exact}");
        }
    }
}
