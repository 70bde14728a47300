//! The small-swing check: a track's frames fitted by a harmonic swing, the global least squares
//! over the frequency, and a pendulum filter started from that fit to compete with the track's
//! when the two disagree.
//!
//! A long rope (beyond about 2 m, 0.15–0.3 Hz) swings by a few hundredths of a radian. Its length
//! is seen only through a vertical rise of a fraction of a millimetre, and an EKF started from a
//! pivot 0.2 m off explains the workpiece accelerating away from its assumed vertical with a
//! smaller frequency: the frequency runs to its bound within a second and stays there, a local
//! minimum the filter does not leave (`docs/estimator.md`, seed 1035). For small angles the
//! horizontal motion is linear in everything but the frequency and the decay,
//! `p(t) = c + e^{−στ}(A cos ωτ + B sin ωτ)` per axis, so for each ω (at the prior's decay) the
//! best `(c, A, B)` is a linear least squares, and the fit over ω is a one-dimensional search
//! over a grid finer than the window resolves — global, where the filter's is local — polished
//! by Gauss–Newton on all eight parameters.
//!
//! The fit is used only when its χ² says the frames are a harmonic swing (a change of motion in
//! the window, or a wandering pivot refuse it), when what the harmonic model leaves out (a large
//! swing's third harmonic) is below the frames' noise, and when the filter's horizontal
//! position, velocity and frequency are off the fit's by more than both their covariances
//! explain; the χ² tests are at [`FALSE_ALARM`]. Even then the fit does not replace the filter:
//! it knows nothing of the process noise (a workpiece nudged by what the model's noise stands
//! for wanders off any harmonic over seconds, and there the filter is right), so a filter
//! started from it becomes the track's rival, scored frame by frame as a jump's rivals are
//! (`rival.rs`), and takes over only once it explains the frames better by the still point's
//! odds (1e5 to 1). The frames are kept, not summed: the search evaluates the fit at any ω.
//!
//! The heights are fitted too, against the fitted displacement ([`Vertical`]): the rope's
//! curvature gives its length by a least squares (linear to first order), and when the heights resolve it, the
//! length is checked and handed over with the rest (the filter, which meets the length only
//! through its linearisation, can hold a wrong one with a variance the frames do not support).

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};

use super::super::estimate::BaseObservation;
use super::super::pendulum::{rope_angles, Pend, PendDyn, Seen};
use super::rival::Rival;
use super::{Snapshot, TargetEstimator};
use crate::math::{chi2_upper_quantile, exp, sincos, sq, sqrt};

/// Most frames the window keeps: when it is full every other one is dropped and from then on
/// only every other frame is kept, so the window spans the whole track at a coarser rate.
pub(in crate::vsdc) const HARMONIC_FRAMES: usize = 64;

/// Probability of each test (the fit's χ², the filter's disagreement with it) rejecting a
/// model that holds: the gate's (its 99.9 % quantile).
const FALSE_ALARM: f64 = 1e-3;

/// Finest step of the frequency grid, as a fraction of the window's resolution `π / span`: a
/// quarter, so the grid point nearest the least-squares minimum is within its valley.
const GRID_STEP: f64 = 0.25;

/// Most points of the frequency grid.
const GRID_MAX: usize = 64;

/// Least time between two checks of a track (s): a check costs about 0.1 ms (45–95 evaluations
/// of the fit over its frames), so a track is checked a few times, not per frame.
const CHECK_EVERY: f64 = 0.5;

/// The longest window checked, in bank windows: the fit knows nothing of the process noise,
/// whose wander off a harmonic grows with the window, and a track still wrong after this long
/// was checked six times.
const LONGEST: f64 = 2.0;

/// Golden-section iterations refining the best grid cell (the bracket shrinks 0.618× each).
const REFINE: usize = 24;

/// A track's frames for the fit, relative to its first one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::vsdc) struct Harmonic {
    /// Start time of the track the frames belong to.
    track: f64,
    /// The first frame's capture time and position: the fit's origin.
    t0: f64,
    origin: Vector3<f64>,
    /// `(t − t0, x, y, z, σ, σz)`, the position relative to `origin`, σ² the horizontal
    /// variance, σz² the vertical's;
    /// single precision (a micrometre over 10 m, a microsecond over 10 s): the estimator's
    /// state is copied into each of its history's records.
    frames: [[f32; 6]; HARMONIC_FRAMES],
    len: usize,
    /// Every `stride`-th frame is kept; `skipped` since the last kept one.
    stride: u32,
    skipped: u32,
    /// The window's span at the last check (s).
    checked: f64,
}

impl Harmonic {
    pub(in crate::vsdc) fn empty() -> Self {
        Self {
            track: f64::NAN,
            t0: 0.0,
            origin: Vector3::zeros(),
            frames: [[0.0; 6]; HARMONIC_FRAMES],
            len: 0,
            stride: 1,
            skipped: 0,
            checked: f64::NEG_INFINITY,
        }
    }

    /// Adds a fused frame of the track started at `track`; a new track starts a new window.
    fn push(&mut self, track: f64, obs: &BaseObservation) {
        if self.track != track {
            *self = Self::empty();
            self.track = track;
            self.t0 = obs.capture_time;
            self.origin = obs.position;
        }
        self.skipped += 1;
        if self.skipped < self.stride {
            return;
        }
        self.skipped = 0;
        if self.len == HARMONIC_FRAMES {
            for i in 0..HARMONIC_FRAMES / 2 {
                self.frames[i] = self.frames[2 * i];
            }
            self.len = HARMONIC_FRAMES / 2;
            self.stride *= 2;
        }
        let p = obs.position - self.origin;
        let var = 0.5 * (obs.position_cov[(0, 0)] + obs.position_cov[(1, 1)]);
        let var_z = obs.position_cov[(2, 2)];
        self.frames[self.len] = [
            obs.capture_time - self.t0,
            p.x,
            p.y,
            p.z,
            sqrt(var),
            sqrt(var_z),
        ]
        .map(|v| v as f32);
        self.len += 1;
    }

    /// The frames in double precision, the weights `1/σ²` and `1/σz²` last.
    fn frames(&self) -> impl Iterator<Item = [f64; 6]> + '_ {
        self.frames[..self.len].iter().map(|f| {
            let [t, x, y, z, s, sz] = f.map(f64::from);
            [t, x, y, z, 1.0 / (s * s), 1.0 / (sz * sz)]
        })
    }

    fn span(&self) -> f64 {
        if self.len == 0 {
            0.0
        } else {
            self.frames[self.len - 1][0] as f64
        }
    }

    /// The linear least squares at `omega` and decay rate `sigma`: per horizontal axis
    /// `(c, A, B)` of `c + e^{−στ} (A cos ωτ + B sin ωτ)` and the weighted residual sum of
    /// both; `None` when the normal equations are singular.
    fn solve(&self, omega: f64, sigma: f64) -> Option<(f64, [Vector3<f64>; 2])> {
        let mut n = Matrix3::zeros();
        let mut b = [Vector3::zeros(); 2];
        let mut ss = 0.0;
        for f in self.frames() {
            let (s, c) = sincos(omega * f[0]);
            let e = exp(-sigma * f[0]);
            let phi = Vector3::new(1.0, e * c, e * s);
            n += phi * phi.transpose() * f[4];
            b[0] += phi * (f[4] * f[1]);
            b[1] += phi * (f[4] * f[2]);
            ss += f[4] * (f[1] * f[1] + f[2] * f[2]);
        }
        let ch = n.cholesky()?;
        let coef = [ch.solve(&b[0]), ch.solve(&b[1])];
        let rss = ss - b[0].dot(&coef[0]) - b[1].dot(&coef[1]);
        Some((rss.max(0.0), coef))
    }

    /// The global fit over `[lo, hi]` (rad/s): the frequency on a grid and by golden section at
    /// the prior's decay `sigma`, then Gauss–Newton on all eight parameters (the decay with
    /// them: the workpiece's own damping, which the filter has as a state too, shrinks the
    /// swing by several per cent over the window). `None` when the window is too short, the
    /// best frequency is on the range's edge (the swing is not in it), or the fit is singular.
    fn fit(&self, lo: f64, hi: f64, sigma: f64) -> Option<Fit> {
        let span = self.span();
        if self.len < 12 || span <= 0.0 || hi <= lo {
            return None;
        }
        let step = GRID_STEP * core::f64::consts::PI / span;
        let n = (((hi - lo) / step) as usize + 2).min(GRID_MAX);
        let step = (hi - lo) / (n - 1) as f64;
        let rss = |w: f64| self.solve(w, sigma).map_or(f64::INFINITY, |r| r.0);
        let (mut best, mut best_rss) = (0, f64::INFINITY);
        for i in 0..n {
            let r = rss(lo + step * i as f64);
            if r < best_rss {
                (best, best_rss) = (i, r);
            }
        }
        if best == 0 || best == n - 1 || !best_rss.is_finite() {
            return None;
        }
        // Golden section within the best point's neighbours.
        let g = 0.5 * (sqrt(5.0) - 1.0);
        let (mut a, mut b) = (lo + step * (best - 1) as f64, lo + step * (best + 1) as f64);
        let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
        let (mut f1, mut f2) = (rss(x1), rss(x2));
        for _ in 0..REFINE {
            if f1 < f2 {
                (b, x2, f2) = (x2, x1, f1);
                x1 = b - g * (b - a);
                f1 = rss(x1);
            } else {
                (a, x1, f1) = (x1, x2, f2);
                x2 = a + g * (b - a);
                f2 = rss(x2);
            }
        }
        let omega = 0.5 * (a + b);
        let (_, coef) = self.solve(omega, sigma)?;
        let mut x = SVector::<f64, 8>::zeros();
        x[0] = omega;
        x[1] = sigma;
        for (k, c) in coef.iter().enumerate() {
            x.fixed_rows_mut::<3>(2 + 3 * k).copy_from(c);
        }
        let mut fit = Fit::at(self, x)?;
        for _ in 0..GAUSS_NEWTON {
            let next = Fit::at(self, fit.x + fit.step)?;
            if next.chi2 > fit.chi2 {
                break;
            }
            fit = next;
        }
        (fit.x[0] > lo && fit.x[0] < hi && fit.x[1] >= 0.0).then_some(fit)
    }
}

/// Gauss–Newton iterations polishing the fit (each kept only if it lowers the χ²).
const GAUSS_NEWTON: usize = 4;

/// The fitted swing: `ω`, the decay rate `σ`, and per horizontal axis `(c, A, B)` of
/// `c + e^{−στ} (A cos ωτ + B sin ωτ)`; their joint covariance (the inverse of the
/// Gauss–Newton information), the fit's χ² and its next Gauss–Newton step.
struct Fit {
    /// `[ω, σ, cx, Ax, Bx, cy, Ay, By]`.
    x: SVector<f64, 8>,
    cov: SMatrix<f64, 8, 8>,
    step: SVector<f64, 8>,
    chi2: f64,
    dof: f64,
    /// The frames' mean horizontal variance (m²).
    noise_var: f64,
}

/// One axis's model at `tau`: `(e, U, R)` with `U = A cos + B sin`, `R = −A sin + B cos`, and
/// the sine and cosine: the displacement is `e U`, the velocity `e (ω R − σ U)`.
fn terms(x: &SVector<f64, 8>, k: usize, tau: f64) -> (f64, f64, f64, f64, f64) {
    let (s, c) = sincos(x[0] * tau);
    let e = exp(-x[1] * tau);
    let (a, b) = (x[3 + 3 * k], x[4 + 3 * k]);
    (e, a * c + b * s, -a * s + b * c, s, c)
}

impl Fit {
    /// The information, covariance, χ² and Gauss–Newton step at `x`.
    fn at(h: &Harmonic, x: SVector<f64, 8>) -> Option<Self> {
        let mut info = SMatrix::<f64, 8, 8>::zeros();
        let mut grad = SVector::<f64, 8>::zeros();
        let (mut chi2, mut var) = (0.0, 0.0);
        for f in h.frames() {
            let tau = f[0];
            var += 1.0 / f[4];
            for k in 0..2 {
                let (e, u, r, s, c) = terms(&x, k, tau);
                let mut j = SVector::<f64, 8>::zeros();
                j[0] = e * tau * r;
                j[1] = -tau * e * u;
                j[2 + 3 * k] = 1.0;
                j[3 + 3 * k] = e * c;
                j[4 + 3 * k] = e * s;
                let res = f[1 + k] - (x[2 + 3 * k] + e * u);
                info += j * j.transpose() * f[4];
                grad += j * (f[4] * res);
                chi2 += f[4] * res * res;
            }
        }
        let ch = info.cholesky()?;
        Some(Self {
            x,
            step: ch.solve(&grad),
            cov: ch.inverse(),
            chi2,
            dof: 2.0 * h.len as f64 - 8.0,
            noise_var: var / h.len as f64,
        })
    }

    /// The fitted swing's squared horizontal displacement from its centre at frame `f`'s time.
    fn displacement2(&self, f: &[f64; 6]) -> f64 {
        (0..2)
            .map(|k| {
                let (e, u, ..) = terms(&self.x, k, f[0]);
                sq(e * u)
            })
            .sum()
    }

    /// The small-angle frequency `ω₀` of the fitted swing (what the filter's `√k` is), the
    /// factor `∂ω₀/∂ω`, and the variance of what the correction leaves out: a swing of amplitude
    /// `θa` runs at `ω₀ (1 − θa²/16)`, `θa` the fitted displacement's amplitude on the rope of
    /// `ω₀`; the damped frequency is `√(ω₀² − σ²)`.
    fn small_angle_omega(&self, gravity: f64) -> (f64, f64, f64) {
        let (w, sg) = (self.x[0], self.x[1]);
        let w0 = sqrt(w * w + sg * sg);
        let theta2 = sq(self.amplitude(gravity));
        let c = 1.0 / (1.0 - theta2.min(1.0) / 16.0);
        (c * w0, c * w / w0, sq(0.5 * (c - 1.0) * w0))
    }

    /// The swing's amplitude (rad) on the rope of the fitted frequency, `ℓ = g/ω²`.
    fn amplitude(&self, gravity: f64) -> f64 {
        let w2 = sq(self.x[0]) + sq(self.x[1]);
        let amp2 = sq(self.x[3]) + sq(self.x[4]) + sq(self.x[6]) + sq(self.x[7]);
        sqrt(amp2) * w2 / gravity
    }

    /// Whether what the harmonic model leaves out is below half the frames' noise: the third
    /// harmonic of `ℓ sin θ` and of the pendulum's own nonlinearity, `ℓ θa³ (1/24 + 1/192)`.
    /// Beyond it (a 0.7 rad swing on a short rope: 7 mm) the fit's χ² and covariance no longer
    /// describe it, and the filter, which has the whole nonlinear model, is the better judge.
    fn harmonic_enough(&self, gravity: f64) -> bool {
        let theta = self.amplitude(gravity);
        let l = gravity / (sq(self.x[0]) + sq(self.x[1]));
        l * theta * theta * theta * (1.0 / 24.0 + 1.0 / 192.0) <= 0.5 * sqrt(self.noise_var)
    }

    /// Horizontal position and velocity at `tau` (s after the origin) and the small-angle
    /// frequency, with their Jacobian in the parameters: `[px, py, vx, vy, ω₀]`; and the
    /// displacement from the centre `[ux, uy]` with its Jacobian.
    #[allow(clippy::type_complexity)]
    fn predict(
        &self,
        tau: f64,
        gravity: f64,
    ) -> (
        SVector<f64, 5>,
        SMatrix<f64, 5, 8>,
        [f64; 2],
        SMatrix<f64, 2, 8>,
    ) {
        let (w, sg) = (self.x[0], self.x[1]);
        let mut y = SVector::<f64, 5>::zeros();
        let mut g = SMatrix::<f64, 5, 8>::zeros();
        let mut u = [0.0; 2];
        let mut gu = SMatrix::<f64, 2, 8>::zeros();
        for k in 0..2 {
            let (e, uu, r, s, c) = terms(&self.x, k, tau);
            u[k] = e * uu;
            let v = e * (w * r - sg * uu);
            y[k] = self.x[2 + 3 * k] + u[k];
            y[2 + k] = v;
            // The displacement's and the position's gradients (the centre only in the latter).
            let du = [e * tau * r, -tau * e * uu, e * c, e * s];
            for (col, d) in [0, 1, 3 + 3 * k, 4 + 3 * k].into_iter().zip(du) {
                gu[(k, col)] = d;
                g[(k, col)] = d;
            }
            g[(k, 2 + 3 * k)] = 1.0;
            g[(2 + k, 0)] = e * (r - w * tau * uu - sg * tau * r);
            g[(2 + k, 1)] = -tau * v - e * uu;
            g[(2 + k, 3 + 3 * k)] = e * (-w * s - sg * c);
            g[(2 + k, 4 + 3 * k)] = e * (w * c - sg * s);
        }
        let (w0, dw, _) = self.small_angle_omega(gravity);
        y[4] = w0;
        g[(4, 0)] = dw;
        (y, g, u, gu)
    }
}

/// The swing's vertical, fitted to the frames' heights against the fitted horizontal
/// displacement `u`: on a rope of length ℓ the point rises `ℓ − √(ℓ² − |u|²)` above the bottom
/// of its swing `c_z`, so the heights give the rope's length — a least squares in `(c_z, ℓ)`,
/// linear to first order (`|u|²/(2ℓ)`, where the fit starts) and polished by Gauss–Newton on
/// the exact rise (the first-order form biases ℓ by `θ²/4`, 3 % at 0.35 rad). Global where the
/// filter's is local: the filter meets the length only through the curvature of its
/// linearisation and, started from a wrong one, can hold it with a variance the frames do not
/// support (seed 12003 of the family: 3.3 ± 0.08 m on a 2.3 m rope, the height off by ±5 mm
/// twice a period).
struct Vertical {
    /// `[c_z, ℓ]` (m; the height relative to the fit's origin).
    x: Vector2<f64>,
    cov: Matrix2<f64>,
}

/// The rise `ℓ − √(ℓ² − q)` at the squared displacement `q` and its derivatives in `ℓ` and `q`;
/// `None` beyond the rope's reach.
fn rise(l: f64, q: f64) -> Option<[f64; 3]> {
    let r = sqrt((l * l - q).max(0.0));
    (r > 0.0).then(|| [l - r, 1.0 - l / r, 0.5 / r])
}

impl Vertical {
    /// The vertical of `fit` over `h`'s frames; `None` when the curvature is not resolved (the
    /// first-order `1/(2ℓ)` not above zero by the gate's quantile of χ²(1)) or the heights are
    /// not a rope's rise (their χ² beyond the gate's quantile: a pivot moving, a vertical
    /// nudge). The covariance is the frames' own scatter's (scaled by the reduced χ²).
    fn at(fit: &Fit, h: &Harmonic) -> Option<Self> {
        // First order: z = c + κ q, κ = 1/(2ℓ).
        let mut n = Matrix2::zeros();
        let mut b = Vector2::zeros();
        for f in h.frames() {
            let phi = Vector2::new(1.0, fit.displacement2(&f));
            n += phi * phi.transpose() * f[5];
            b += phi * (f[5] * f[3]);
        }
        let ch = n.cholesky()?;
        let k = ch.solve(&b);
        let k_var = ch.inverse()[(1, 1)];
        if k[1] <= 0.0 || k[1] * k[1] <= k_var * chi2_upper_quantile(1.0, FALSE_ALARM) {
            return None;
        }
        let mut x = Vector2::new(k[0], 0.5 / k[1]);
        // Gauss–Newton on the exact rise, each step kept only if it lowers the χ².
        let normal = |x: &Vector2<f64>| -> Option<(Matrix2<f64>, Vector2<f64>, f64)> {
            let (mut n, mut g, mut chi2) = (Matrix2::zeros(), Vector2::zeros(), 0.0);
            for f in h.frames() {
                let [r, dl, _] = rise(x[1], fit.displacement2(&f))?;
                let j = Vector2::new(1.0, dl);
                let res = f[3] - x[0] - r;
                n += j * j.transpose() * f[5];
                g += j * (f[5] * res);
                chi2 += f[5] * res * res;
            }
            Some((n, g, chi2))
        };
        let (mut n, mut g, mut chi2) = normal(&x)?;
        for _ in 0..GAUSS_NEWTON {
            let next = x + n.cholesky()?.solve(&g);
            match normal(&next) {
                Some(m) if m.2 < chi2 => (x, (n, g, chi2)) = (next, m),
                _ => break,
            }
        }
        let dof = h.len as f64 - 2.0;
        if dof < 1.0 || chi2 > chi2_upper_quantile(dof, FALSE_ALARM) {
            return None;
        }
        // The heights' scatter as the frames show it: the stated variances are the camera's
        // configured noise (with the camera pose's), which the frames may scatter well inside,
        // so the covariance is scaled by the reduced χ² (Birge's ratio), as a least squares
        // with an unknown noise scale is.
        let cov = n.cholesky()?.inverse() * (chi2.max(0.0) / dof);
        Some(Self { x, cov })
    }

    /// The rope's length and its variance.
    fn length(&self) -> (f64, f64) {
        (self.x[1], self.cov[(1, 1)])
    }

    /// The height at the squared displacement `q` (relative to the fit's origin), its
    /// variance, and its rate for `q̇`, with its variance.
    fn height(&self, q: f64, q_dot: f64) -> Option<[f64; 4]> {
        let [r, dl, dq] = rise(self.x[1], q)?;
        let j = Vector2::new(1.0, dl);
        // The rate `dq q̇` and its derivative in ℓ: `∂(1/(2√(ℓ²−q)))/∂ℓ = −ℓ/(2 (ℓ²−q)^{3/2})`.
        let dv = -self.x[1] * 4.0 * dq * dq * dq * q_dot;
        Some([
            self.x[0] + r,
            (j.transpose() * self.cov * j)[0],
            dq * q_dot,
            dv * dv * self.cov[(1, 1)],
        ])
    }
}

impl TargetEstimator {
    /// Adds the fused frame `obs` to the track's window and, on an established pendulum track
    /// (the bank closed, no fit pending) whose window has grown by [`CHECK_EVERY`] since the
    /// last check (up to [`LONGEST`] bank windows) and no rival competing, checks the filter `s` (at `obs`'s capture time)
    /// against the harmonic fit; when they disagree, a filter started from the fit becomes the
    /// track's rival.
    pub(super) fn check_swing(&mut self, s: &Snapshot, obs: &BaseObservation) {
        let Some(pd) = self.pdyn.filter(|_| self.cfg.swing_check) else {
            return;
        };
        let track = self.st.track_start;
        self.st.harmonic.push(track, obs);
        let h = &self.st.harmonic;
        let span = h.span();
        let window = self.cfg.hypothesis_window;
        if self.st.rivals.iter().any(Option::is_some)
            || span < window
            || span > LONGEST * window
            || span - h.checked < CHECK_EVERY
            || self.st.bank.alive() > 0
            || self.st.refit_from.is_some()
        {
            return;
        }
        self.st.harmonic.checked = span;
        // The frequencies the filter may take, up to the bank's highest.
        let lo = sqrt(pd.k_range[0]);
        let hi = (pd.omega + 2.0 * pd.omega_std).min(sqrt(pd.k_range[1]));
        let h = self.st.harmonic;
        // The decay at the prior's damping ratio, on the bank's middle frequency.
        let sigma0 = pd.zeta * pd.omega;
        let Some(fit) = h.fit(lo, hi, sigma0) else {
            return;
        };
        if fit.dof < 1.0
            || fit.chi2 > chi2_upper_quantile(fit.dof, FALSE_ALARM)
            || !fit.harmonic_enough(pd.gravity())
        {
            return;
        }
        let tau = obs.capture_time - h.t0;
        let (y, g, u, gu) = fit.predict(tau, pd.gravity());
        // The rope's length from the heights, when they resolve it.
        let vert = Vertical::at(&fit, &h);
        // The filter's `[px, py, vx, vy, ω, ℓ]` and its Jacobian in the state.
        let [p, v, _] = PendDyn::kinematics(&s.pend.x);
        let (hp, hv) = (PendDyn::h(&s.pend.x), PendDyn::h_velocity(&s.pend.x));
        let k = s.pend.x[8];
        let mut yf = SVector::<f64, 6>::zeros();
        let mut hf = SMatrix::<f64, 6, { super::super::config::PENDULUM_STATES }>::zeros();
        for r in 0..2 {
            yf[r] = p[r] - h.origin[r];
            yf[2 + r] = v[r];
            hf.set_row(r, &hp.row(r));
            hf.set_row(2 + r, &hv.row(r));
        }
        yf[4] = sqrt(k);
        hf[(4, 8)] = 0.5 / sqrt(k);
        yf[5] = s.pend.x[7];
        hf[(5, 7)] = 1.0;
        let mut sm = hf * s.pend.p * hf.transpose();
        let cf = g * fit.cov * g.transpose();
        let mut top = sm.fixed_view_mut::<5, 5>(0, 0);
        top += cf;
        let model_var = fit.small_angle_omega(pd.gravity()).2;
        sm[(4, 4)] += model_var;
        let mut d = SVector::<f64, 6>::zeros();
        d.fixed_rows_mut::<5>(0)
            .copy_from(&(y - yf.fixed_rows::<5>(0)));
        let dof = match &vert {
            // The fit's length is independent of the horizontal parameters to first order
            // (the displacement's scale and the curvature are separate terms of the heights).
            Some(vt) => {
                let (l, var) = vt.length();
                d[5] = l - yf[5];
                sm[(5, 5)] += var;
                6.0
            }
            // Unresolved: the length is left out of the test.
            None => {
                for c in 0..5 {
                    sm[(5, c)] = 0.0;
                    sm[(c, 5)] = 0.0;
                }
                sm[(5, 5)] = 1.0;
                5.0
            }
        };
        let Some(si) = sm.try_inverse() else { return };
        let d2 = (d.transpose() * si * d)[0];
        if d2.is_nan() || d2 <= chi2_upper_quantile(dof, FALSE_ALARM) {
            return;
        }
        // The length and the height from the vertical fit when it resolves them, else the
        // filter's (it has fused the heights all along).
        let vertical = match &vert {
            Some(vt) => {
                let (l, var) = vt.length();
                let q = sq(u[0]) + sq(u[1]);
                let q_dot = 2.0 * (u[0] * y[2] + u[1] * y[3]);
                let Some([z, z_var, vz, vz_var]) = vt.height(q, q_dot) else {
                    return;
                };
                [l, sqrt(var), h.origin.z + z, z_var, vz, vz_var]
            }
            None => [
                s.pend.x[7],
                sqrt(s.pend.p[(7, 7)]),
                p.z,
                (hp.row(2) * s.pend.p * hp.row(2).transpose())[0],
                v.z,
                (hv.row(2) * s.pend.p * hv.row(2).transpose())[0],
            ],
        };
        let fit_in = (&fit, &y, &g, model_var);
        let Some(pend) = self.swing_start(&pd, fit_in, u, &gu, &h.origin, vertical) else {
            return;
        };
        // The fit's filter competes with the track on the frames to come, as a jump's rivals do
        // (the track's own filter is right when the frames were not a pure harmonic swing: a
        // workpiece nudged by what the model's process noise stands for).
        self.st.rivals = [Some(Rival::from_fit(pend, obs.capture_time)), None];
    }

    /// The pendulum filter at the fit's current point: the fitted frequency, the rope along the
    /// fitted displacement, the pivot above the fitted centre. The rope's length, the height and
    /// its rate (`vertical`: length, its std, height, its variance, rate, its variance) are the
    /// vertical fit's when it resolves them, else the track filter's: the length is seen only
    /// through the vertical, and a pendulum's length is `g/ω₀²` only for a point mass.
    fn swing_start(
        &self,
        pd: &PendDyn,
        (fit, y, g, model_var): (&Fit, &SVector<f64, 5>, &SMatrix<f64, 5, 8>, f64),
        u: [f64; 2],
        gu: &SMatrix<f64, 2, 8>,
        origin: &Vector3<f64>,
        vertical: [f64; 6],
    ) -> Option<Pend> {
        let omega = y[4];
        let [l, l_std, z, z_var, vz, vz_var] = vertical;
        let cy = g * fit.cov * g.transpose();
        let cu = gu * fit.cov * gu.transpose();
        // The rope from the pivot, `ℓ` above the centre, to the displaced point.
        let down = -sqrt((l * l - u[0] * u[0] - u[1] * u[1]).max(0.0));
        let [tx, ty] = rope_angles(&(Vector3::new(u[0], u[1], down) / l));
        let seen = Seen {
            position: Vector3::new(origin.x + y[0], origin.y + y[1], z),
            position_var: Vector3::new(cy[(0, 0)], cy[(1, 1)], z_var),
            velocity: Vector3::new(y[2], y[3], vz),
            velocity_std: sqrt(cy[(2, 2)].max(cy[(3, 3)]).max(vz_var)),
            angles: [tx, ty],
            angle_std: [sqrt(cu[(1, 1)]) / l, sqrt(cu[(0, 0)]) / l],
        };
        if !seen
            .position
            .iter()
            .chain(seen.velocity.iter())
            .all(|v| v.is_finite())
        {
            return None;
        }
        let omega_std = sqrt(cy[(4, 4)] + model_var);
        let mut p = pd.start_at(&seen, omega, omega_std, l, l_std);
        // The damping `b = 2σ` the fit found (`start_at` sets the prior's).
        p.x[9] = 2.0 * fit.x[1];
        p.p[(9, 9)] = 4.0 * fit.cov[(1, 1)];
        pd.clamp(&mut p.x);
        Some(p)
    }
}
