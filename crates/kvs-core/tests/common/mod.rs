//! Shared helpers: a seeded generator and random models.
#![allow(dead_code, missing_docs)]

use kvs_core::nalgebra::{Matrix3, SVector, Vector3};
use kvs_core::spatial::{axis_angle, SpatialInertia, Transform};
use kvs_core::{Drive, Joint, JointLimits, Link, Model, Name};

/// SplitMix64: small, seeded, good enough for test inputs.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    pub fn vec3(&mut self, s: f64) -> Vector3<f64> {
        Vector3::new(
            self.uniform(-s, s),
            self.uniform(-s, s),
            self.uniform(-s, s),
        )
    }
    pub fn unit(&mut self) -> Vector3<f64> {
        loop {
            let v = self.vec3(1.0);
            let n = v.norm();
            if n > 0.2 && n < 1.0 {
                return v / n;
            }
        }
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform(f64::MIN_POSITIVE, 1.0);
        let v = self.uniform(0.0, 1.0);
        (-2.0 * u.ln()).sqrt() * (2.0 * core::f64::consts::PI * v).cos()
    }
    /// Independent normals of standard deviation `s`.
    pub fn normal3(&mut self, s: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * s
    }
    pub fn svec<const N: usize>(&mut self, s: f64) -> SVector<f64, N> {
        SVector::from_fn(|_, _| self.uniform(-s, s))
    }
}

/// A point pendulum of `length` (m), the exact nonlinear swing `θ̈ = −(g/ℓ) sin θ` by 1 ms RK4,
/// released from rest at `theta0` (rad), caught at `stop` (s; `f64::INFINITY`: never) and held:
/// the rope angle at each millisecond of `secs` (one more sample than the ticks).
pub fn pendulum_angles(length: f64, theta0: f64, stop: f64, secs: f64) -> Vec<f64> {
    const DT: f64 = 1e-3;
    let w2 = 9.80665 / length;
    let f = |th: f64| -w2 * th.sin();
    let (mut th, mut v) = (theta0, 0.0f64);
    let mut out = Vec::new();
    for k in 0..=(secs / DT) as usize + 1 {
        out.push(th);
        if k as f64 * DT >= stop {
            v = 0.0;
            continue;
        }
        (th, v) = rk4_step(th, v, DT, f);
    }
    out
}

/// One RK4 step of `θ̈ = f(θ)` over `dt` from `(θ, θ̇)`.
pub fn rk4_step(th: f64, v: f64, dt: f64, f: impl Fn(f64) -> f64) -> (f64, f64) {
    let (k1x, k1v) = (v, f(th));
    let (k2x, k2v) = (v + 0.5 * dt * k1v, f(th + 0.5 * dt * k1x));
    let (k3x, k3v) = (v + 0.5 * dt * k2v, f(th + 0.5 * dt * k2x));
    let (k4x, k4v) = (v + dt * k3v, f(th + dt * k3x));
    (
        th + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
        v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
    )
}

/// A feature on and off over seeds: prints each pair of figures (m) and the mean and worst of
/// each side (mm), and returns `[mean_on, worst_on, mean_off, worst_off]` (m).
pub fn on_off(what: &str, pairs: &[(f64, f64)]) -> [f64; 4] {
    for (i, (a, b)) in pairs.iter().enumerate() {
        eprintln!(
            "  {:2}: {:5.2} mm with {what}, {:5.2} without",
            i + 1,
            a * 1e3,
            b * 1e3
        );
    }
    let mean = |v: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = v.collect();
        (
            v.iter().sum::<f64>() / v.len() as f64,
            v.iter().copied().fold(0.0, f64::max),
        )
    };
    let (m_on, w_on) = mean(&mut pairs.iter().map(|p| p.0));
    let (m_off, w_off) = mean(&mut pairs.iter().map(|p| p.1));
    eprintln!(
        "over {} seeds: mean {:.2} mm, worst {:.2} with {what}; {:.2}, {:.2} without",
        pairs.len(),
        m_on * 1e3,
        w_on * 1e3,
        m_off * 1e3,
        w_off * 1e3
    );
    [m_on, w_on, m_off, w_off]
}

/// A camera on a point: frames of `truth(tick)` (its position at each 1 ms tick) every
/// `1/hz` s, `latency` late, with Gaussian noise of `std` per axis (its variance handed over),
/// given to `est` as they arrive, after its prediction to the tick; `each(tick, t, est)` after
/// every tick. Returns how many frames were given.
pub fn camera_run(
    est: &mut kvs_core::vsdc::TargetEstimator,
    rng: &mut Rng,
    secs: f64,
    cam: (f64, f64, f64),
    truth: impl Fn(usize) -> Vector3<f64>,
    each: impl FnMut(usize, f64, &kvs_core::vsdc::TargetEstimator),
) -> u64 {
    camera_run_stated(est, rng, secs, cam, cam.2, truth, each)
}

/// [`camera_run`] with the frames' variance stated as `stated` per axis (m) whatever their
/// noise: a camera configured with a cautious noise (the eye-in-hand default's 5 mm, which
/// lumps in the arm's pose error) that scatters well inside it.
pub fn camera_run_stated(
    est: &mut kvs_core::vsdc::TargetEstimator,
    rng: &mut Rng,
    secs: f64,
    (hz, latency, std): (f64, f64, f64),
    stated: f64,
    truth: impl Fn(usize) -> Vector3<f64>,
    mut each: impl FnMut(usize, f64, &kvs_core::vsdc::TargetEstimator),
) -> u64 {
    const DT: f64 = 1e-3;
    let mut pending = std::collections::VecDeque::new();
    let mut k = 0u64;
    for tick in 0..=(secs / DT) as usize {
        let t = tick as f64 * DT;
        if t + 1e-9 >= k as f64 / hz {
            pending.push_back(kvs_core::vsdc::BaseObservation {
                source: 0,
                seq: k + 1,
                capture_time: t,
                position: truth(tick) + rng.normal3(std),
                position_cov: Matrix3::from_diagonal_element(stated * stated),
                rotation: None,
            });
            k += 1;
        }
        est.predict(t);
        while let Some(o) = pending
            .front()
            .filter(|o: &&kvs_core::vsdc::BaseObservation| o.capture_time + latency <= t + 1e-9)
            .copied()
        {
            pending.pop_front();
            est.update(&o);
        }
        each(tick, t, est);
    }
    k
}

/// [`camera_run`], and per frame's arrival (a fused or rejected frame) the time and the
/// estimate's distance from `truth`.
pub fn camera_arrivals(
    est: &mut kvs_core::vsdc::TargetEstimator,
    rng: &mut Rng,
    secs: f64,
    cam: (f64, f64, f64),
    truth: impl Fn(usize) -> Vector3<f64>,
) -> Vec<(f64, f64)> {
    let mut errs = Vec::new();
    let mut seen = 0;
    camera_run(est, rng, secs, cam, &truth, |tick, t, est| {
        let e = est.estimate();
        let n = e.counters.fused + e.counters.rejected.iter().sum::<u64>();
        if n > seen {
            seen = n;
            errs.push((t, (e.position - truth(tick)).norm()));
        }
    });
    errs
}

/// A random physically valid inertia.
pub fn random_inertia(rng: &mut Rng) -> SpatialInertia {
    let m = rng.uniform(0.5, 5.0);
    let d = Vector3::new(
        rng.uniform(0.01, 0.2),
        rng.uniform(0.01, 0.2),
        rng.uniform(0.01, 0.2),
    );
    // Principal moments from a box satisfy the triangle inequality.
    let i_p = Matrix3::from_diagonal(&Vector3::new(
        m * (d.y * d.y + d.z * d.z) / 12.0,
        m * (d.x * d.x + d.z * d.z) / 12.0,
        m * (d.x * d.x + d.y * d.y) / 12.0,
    ));
    let r = axis_angle(&rng.unit(), rng.uniform(-3.0, 3.0));
    SpatialInertia::from_com(m, rng.vec3(0.2), r * i_p * r.transpose())
}

/// A random N-joint chain: random axes and origins, joint 2 prismatic (if N > 2), rotor inertia,
/// friction, gravity along an arbitrary direction.
pub fn random_model<const N: usize>(seed: u64) -> Model<N> {
    let mut rng = Rng(seed);
    let links = core::array::from_fn(|i| {
        let origin = Transform::new(
            axis_angle(&rng.unit(), rng.uniform(-3.0, 3.0)),
            rng.vec3(0.4),
        );
        let axis = rng.unit();
        let joint = if i == 2 {
            Joint::prismatic(&format!("j{i}"), origin, axis)
        } else {
            Joint::revolute(&format!("j{i}"), origin, axis)
        };
        let joint = joint.with_limits(JointLimits::default()).with_drive(Drive {
            gear_ratio: rng.uniform(1.0, 100.0),
            rotor_inertia: rng.uniform(0.0, 1e-4),
            viscous: rng.uniform(0.0, 2.0),
            coulomb: rng.uniform(0.0, 1.0),
            motor_torque_limit: 10.0,
        });
        Link {
            name: Name::new(&format!("l{i}")),
            joint,
            inertia: random_inertia(&mut rng),
        }
    });
    Model::new("random", links)
        .unwrap()
        .with_gravity(rng.unit() * 9.81)
        .unwrap()
        .with_tool(Transform::new(axis_angle(&rng.unit(), 0.7), rng.vec3(0.2)))
        .unwrap()
}

/// The same model with friction removed (for energy and smoothness checks).
pub fn frictionless<const N: usize>(m: &Model<N>) -> Model<N> {
    let mut out = *m;
    for i in 0..N {
        let mut d = out.joint(i).drive;
        d.viscous = 0.0;
        d.coulomb = 0.0;
        out = out.with_drive(i, d).unwrap();
    }
    out
}

pub fn max_abs<const R: usize, const C: usize>(m: &kvs_core::nalgebra::SMatrix<f64, R, C>) -> f64 {
    m.iter().fold(0.0f64, |a, b| a.max(b.abs()))
}

/// The M-16iB-like arm with a 0.15 m TCP, and a start configuration away from singularities.
pub fn arm() -> (Model<6>, SVector<f64, 6>) {
    let flange = *kvs_core::presets::m16ib().tool();
    let tcp = flange.compose(&Transform::from_translation(Vector3::new(0.0, 0.0, 0.15)));
    let model = kvs_core::presets::m16ib().with_tool(tcp).unwrap();
    (
        model,
        SVector::<f64, 6>::new(0.1, 0.3, -0.2, 0.2, -0.9, 0.1),
    )
}
