//! Rigid-body dynamics of the chain: RNEA, gravity, CRBA, the Coriolis matrix and ABA.
//!
//! The equation of motion is the paper's eq. (1), link side:
//!
//! ```text
//! τ = M(q) q̈ + C(q, q̇) q̇ + F(q̇) + G(q)
//! ```
//!
//! `M` includes the reflected rotor inertia `r² J_m` on its diagonal; `F(q̇) = b q̇ + f_c sign(q̇)`
//! is the joint friction of [`crate::Drive`]. Every function writes into a [`Data`] and returns a
//! reference to its result; none allocates.

use nalgebra::{SMatrix, SVector};

use crate::data::Data;
use crate::kinematics::subspace;
use crate::model::Model;
use crate::spatial::{ArtInertia, Force, Motion};

#[inline]
fn base_acceleration<const N: usize>(model: &Model<N>, with_gravity: bool) -> Motion {
    if with_gravity {
        Motion::new(nalgebra::Vector3::zeros(), -model.gravity())
    } else {
        Motion::ZERO
    }
}

/// The Newton–Euler passes shared by the public entry points.
#[inline]
fn rnea_core<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
    qd: Option<&SVector<f64, N>>,
    qdd: Option<&SVector<f64, N>>,
    with_gravity: bool,
) {
    let a0 = base_acceleration(model, with_gravity);
    for i in 0..N {
        let x = model.joint(i).transform(q[i]);
        data.x_local[i] = x;
        let s = subspace(model, i);
        let (vp, ap) = if i == 0 {
            (Motion::ZERO, x.motion_to_child(&a0))
        } else {
            (
                x.motion_to_child(&data.v[i - 1]),
                x.motion_to_child(&data.a[i - 1]),
            )
        };
        let inertia = &model.link(i).inertia;
        let mut a = ap;
        if let Some(qdd) = qdd {
            a = a.add(&s.scale(qdd[i]));
        }
        match qd {
            Some(qd) => {
                let sq = s.scale(qd[i]);
                let v = vp.add(&sq);
                a = a.add(&v.cross_motion(&sq));
                data.v[i] = v;
                data.f[i] = inertia
                    .mul_motion(&a)
                    .add(&v.cross_force(&inertia.mul_motion(&v)));
            }
            None => {
                data.v[i] = Motion::ZERO;
                data.f[i] = inertia.mul_motion(&a);
            }
        }
        data.a[i] = a;
    }
    for i in (0..N).rev() {
        let s = subspace(model, i);
        data.tau[i] = s.dot(&data.f[i]);
        if i > 0 {
            let fp = data.x_local[i].force_to_parent(&data.f[i]);
            data.f[i - 1] = data.f[i - 1].add(&fp);
        }
    }
    if let Some(qdd) = qdd {
        for i in 0..N {
            data.tau[i] += model.armature()[i] * qdd[i];
        }
    }
}

/// Inverse dynamics by recursive Newton–Euler: `τ = M q̈ + C q̇ + F(q̇) + G` (N·m, link side).
///
/// Writes `data.tau` (returned), `data.x_local`, `data.v`, `data.a` (gravity included as a base
/// acceleration) and `data.f`.
pub fn rnea<'d, const N: usize>(
    model: &Model<N>,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    qdd: &SVector<f64, N>,
) -> &'d SVector<f64, N> {
    rnea_core(model, data, q, Some(qd), Some(qdd), true);
    for i in 0..N {
        data.tau[i] += model.joint(i).drive.friction(qd[i]);
    }
    &data.tau
}

/// Rigid-body inverse dynamics without friction: `τ = M q̈ + C q̇ + G`.
pub fn rnea_rigid<'d, const N: usize>(
    model: &Model<N>,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    qdd: &SVector<f64, N>,
) -> &'d SVector<f64, N> {
    rnea_core(model, data, q, Some(qd), Some(qdd), true);
    &data.tau
}

/// Gravity torque `G(q)` (N·m). Writes `data.tau`.
pub fn gravity<'d, const N: usize>(
    model: &Model<N>,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
) -> &'d SVector<f64, N> {
    rnea_core(model, data, q, None, None, true);
    &data.tau
}

/// Coriolis and centrifugal torque `C(q, q̇) q̇` (N·m), without gravity or friction. Writes `data.tau`.
pub fn coriolis_torque<'d, const N: usize>(
    model: &Model<N>,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
) -> &'d SVector<f64, N> {
    rnea_core(model, data, q, Some(qd), None, false);
    &data.tau
}

/// Nonlinear effects `C(q, q̇) q̇ + G(q)` (N·m), without friction (Pinocchio's `nle`).
pub fn nonlinear_effects<'d, const N: usize>(
    model: &Model<N>,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
) -> &'d SVector<f64, N> {
    rnea_core(model, data, q, Some(qd), None, true);
    &data.tau
}

/// Joint friction `F(q̇)` (N·m), see [`crate::Drive::friction`].
pub fn friction<const N: usize>(model: &Model<N>, qd: &SVector<f64, N>) -> SVector<f64, N> {
    SVector::from_fn(|i, _| model.joint(i).drive.friction(qd[i]))
}

/// Joint-space mass matrix `M(q)` by the composite-rigid-body algorithm, rotor inertia included.
/// Writes `data.mass` (returned, both triangles) and `data.x_local`.
pub fn crba<'d, const N: usize>(
    model: &Model<N>,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
) -> &'d SMatrix<f64, N, N> {
    for i in 0..N {
        data.x_local[i] = model.joint(i).transform(q[i]);
        data.ic[i] = model.link(i).inertia;
    }
    for i in (1..N).rev() {
        let shifted = data.ic[i].to_parent(&data.x_local[i]);
        data.ic[i - 1] = data.ic[i - 1].add(&shifted);
    }
    for i in 0..N {
        let si = subspace(model, i);
        let mut f = data.ic[i].mul_motion(&si);
        data.mass[(i, i)] = si.dot(&f) + model.armature()[i];
        let mut j = i;
        while j > 0 {
            f = data.x_local[j].force_to_parent(&f);
            j -= 1;
            let mij = subspace(model, j).dot(&f);
            data.mass[(i, j)] = mij;
            data.mass[(j, i)] = mij;
        }
    }
    &data.mass
}

/// The Coriolis matrix `C(q, q̇)` with `C q̇` = [`coriolis_torque`] and `Ṁ − 2C` skew-symmetric
/// (the Christoffel-consistent factorisation eq. (12) needs).
///
/// Computed in base coordinates as `C = Σᵢ Jᵢᵀ (Iᵢ J̇ᵢ + Bᵢ Jᵢ)` with
/// `Bᵢ = ½ (vᵢ×* Iᵢ − Iᵢ vᵢ× + (Iᵢ vᵢ)×̄)`, where `(f ×̄) v = v ×* f`, accumulated from the tip in
/// O(N²). Writes `data.coriolis` (returned), `data.x_world`, `data.v` (base coordinates here).
pub fn coriolis_matrix<'d, const N: usize>(
    model: &Model<N>,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
) -> &'d SMatrix<f64, N, N> {
    // World-frame motion subspaces and body velocities.
    let mut v_prev = Motion::ZERO;
    for i in 0..N {
        crate::kinematics::place_link(model, data, q, i);
        let s = data.x_world[i].motion_to_parent(&subspace(model, i));
        data.s_world[i] = s;
        v_prev = v_prev.add(&s.scale(qd[i]));
        data.v[i] = v_prev;
        data.acc[i] = Force::ZERO;
    }
    for i in (0..N).rev() {
        let inertia = model.link(i).inertia.to_parent(&data.x_world[i]);
        let v = data.v[i];
        let iv = inertia.mul_motion(&v);
        for k in 0..=i {
            let s = data.s_world[k];
            // Ṡ_k = v_k × S_k; v_k equals v of the body joint k moves.
            let sdot = data.v[k].cross_motion(&s);
            let is = inertia.mul_motion(&s);
            let b_s = v
                .cross_force(&is)
                .sub(&inertia.mul_motion(&v.cross_motion(&s)))
                .add(&s.cross_force(&iv))
                .scale(0.5);
            data.acc[k] = data.acc[k].add(&inertia.mul_motion(&sdot)).add(&b_s);
        }
        let si = data.s_world[i];
        for k in 0..=i {
            data.coriolis[(i, k)] = si.dot(&data.acc[k]);
        }
        for j in 0..i {
            data.coriolis[(j, i)] = data.s_world[j].dot(&data.acc[i]);
        }
    }
    &data.coriolis
}

/// Forward dynamics by the articulated-body algorithm: `q̈ = M⁻¹ (τ − C q̇ − F(q̇) − G)`.
///
/// `tau` is the joint torque (N·m, link side). Writes `data.ddq` (returned), `data.x_local`,
/// `data.v`, `data.a`. O(N); used by the simulator.
pub fn aba<'d, const N: usize>(
    model: &Model<N>,
    data: &'d mut Data<N>,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    tau: &SVector<f64, N>,
) -> &'d SVector<f64, N> {
    for i in 0..N {
        let x = model.joint(i).transform(q[i]);
        data.x_local[i] = x;
        let sq = subspace(model, i).scale(qd[i]);
        let vp = if i == 0 {
            Motion::ZERO
        } else {
            x.motion_to_child(&data.v[i - 1])
        };
        let v = vp.add(&sq);
        data.v[i] = v;
        data.c[i] = v.cross_motion(&sq);
        let inertia = &model.link(i).inertia;
        data.ia[i] = ArtInertia::from_rigid(inertia);
        data.pa[i] = v.cross_force(&inertia.mul_motion(&v));
    }
    for i in (0..N).rev() {
        let s = subspace(model, i);
        let u = data.ia[i].mul_motion(&s);
        let d = s.dot(&u) + model.armature()[i];
        let ui = tau[i] - model.joint(i).drive.friction(qd[i]) - s.dot(&data.pa[i]);
        data.uu[i] = u;
        data.dd[i] = d;
        data.u[i] = ui;
        if i > 0 {
            let ia = data.ia[i].sub_outer(&u, 1.0 / d);
            let pa = data.pa[i]
                .add(&ia.mul_motion(&data.c[i]))
                .add(&u.scale(ui / d));
            let x = data.x_local[i];
            let add = ia.expressed_in_parent(&x, model.joint(i).elementary_axis());
            data.ia[i - 1].add_assign(&add);
            let fp = x.force_to_parent(&pa);
            data.pa[i - 1] = data.pa[i - 1].add(&fp);
        }
    }
    let a0 = base_acceleration(model, true);
    for i in 0..N {
        let ap = if i == 0 { a0 } else { data.a[i - 1] };
        let a_pre = data.x_local[i].motion_to_child(&ap).add(&data.c[i]);
        let qdd = (data.u[i] - a_pre.dot(&data.uu[i])) / data.dd[i];
        data.ddq[i] = qdd;
        data.a[i] = a_pre.add(&subspace(model, i).scale(qdd));
    }
    &data.ddq
}

/// Kinetic energy `½ q̇ᵀ M q̇` (J), rotor inertia included. Writes `data.mass`.
pub fn kinetic_energy<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
) -> f64 {
    let m = crba(model, data, q);
    0.5 * qd.dot(&(m * qd))
}

/// Potential energy in gravity, `−Σ mᵢ gᵀ cᵢ` (J, zero at the base origin). Writes `data.x_world`.
pub fn potential_energy<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
) -> f64 {
    crate::kinematics::forward_kinematics(model, data, q);
    let mut e = 0.0;
    for i in 0..N {
        let l = &model.link(i).inertia;
        let c = data.x_world[i].transform_point(&l.com());
        e -= l.mass * model.gravity().dot(&c);
    }
    e
}
