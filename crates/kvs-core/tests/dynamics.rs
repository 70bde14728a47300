//! Identities between the dynamics algorithms, finite differences, energy, closed forms.

mod common;

use common::{frictionless, max_abs, random_model, Rng};
use kvs_core::dynamics::{
    aba, coriolis_matrix, coriolis_torque, crba, friction, gravity, kinetic_energy,
    nonlinear_effects, potential_energy, rnea,
};
use kvs_core::nalgebra::{SMatrix, SVector, Vector3};
use kvs_core::presets::{m16ib, planar2};
use kvs_core::{Data, Model};

fn check_identities<const N: usize>(model: &Model<N>, seed: u64) {
    let mut rng = Rng(seed);
    let mut d = Data::new(model);
    for _ in 0..50 {
        let q: SVector<f64, N> = rng.svec(3.0);
        let qd: SVector<f64, N> = rng.svec(2.0);
        let qdd: SVector<f64, N> = rng.svec(5.0);
        let tau = *rnea(model, &mut d, &q, &qd, &qdd);
        let m = *crba(model, &mut d, &q);
        let g = *gravity(model, &mut d, &q);
        let c = *coriolis_matrix(model, &mut d, &q, &qd);
        let cqd = *coriolis_torque(model, &mut d, &q, &qd);
        let nle = *nonlinear_effects(model, &mut d, &q, &qd);
        let f = friction(model, &qd);
        let scale = 1.0 + tau.amax();
        // M q̈ + C q̇ + G + F == RNEA
        let rec = m * qdd + c * qd + g + f;
        assert!(
            (rec - tau).amax() < 1e-9 * scale,
            "M qdd + C qd + G + F != rnea: {}",
            (rec - tau).amax()
        );
        assert!(
            (c * qd - cqd).amax() < 1e-9 * scale,
            "C qd != coriolis torque"
        );
        assert!((nle - cqd - g).amax() < 1e-9 * scale, "nle != C qd + G");
        // M symmetric positive definite.
        assert!(max_abs(&(m - m.transpose())) < 1e-12 * (1.0 + m.amax()));
        assert!(m.cholesky().is_some(), "mass matrix not positive definite");
        // ABA inverts RNEA.
        let qdd2 = *aba(model, &mut d, &q, &qd, &tau);
        assert!(
            (qdd2 - qdd).amax() < 1e-8 * (1.0 + qdd.amax()),
            "aba(rnea(qdd)) != qdd: {}",
            (qdd2 - qdd).amax()
        );
        // Ṁ − 2C is skew-symmetric (Ṁ by central differences along q̇).
        let h = 1e-6;
        let mp = *crba(model, &mut d, &(q + qd * h));
        let mm = *crba(model, &mut d, &(q - qd * h));
        let mdot = (mp - mm) / (2.0 * h);
        let s = mdot - c * 2.0;
        let skew_err = max_abs(&(s + s.transpose()));
        assert!(
            skew_err < 1e-5 * (1.0 + max_abs(&mdot)),
            "Mdot - 2C not skew: {skew_err}"
        );
        // C is linear in q̇: C(q, a + b) = C(q, a) + C(q, b).
        let qd2: SVector<f64, N> = rng.svec(2.0);
        let c2 = *coriolis_matrix(model, &mut d, &q, &qd2);
        let c12 = *coriolis_matrix(model, &mut d, &q, &(qd + qd2));
        assert!(max_abs(&(c12 - c - c2)) < 1e-9 * (1.0 + max_abs(&c12)));
    }
}

#[test]
fn identities_m16ib() {
    check_identities(&m16ib(), 1);
}

#[test]
fn identities_planar2() {
    check_identities(&planar2(), 2);
}

#[test]
fn identities_random_chains_with_prismatic_joint() {
    for seed in 0..5 {
        check_identities(&random_model::<7>(100 + seed), seed);
        check_identities(&random_model::<3>(200 + seed), seed);
    }
}

#[test]
fn gravity_is_gradient_of_potential_energy() {
    let model = m16ib();
    let mut d = Data::new(&model);
    let mut rng = Rng(7);
    for _ in 0..10 {
        let q: SVector<f64, 6> = rng.svec(2.0);
        let g = *gravity(&model, &mut d, &q);
        for i in 0..6 {
            let h = 1e-6;
            let mut qp = q;
            let mut qm = q;
            qp[i] += h;
            qm[i] -= h;
            let fd = (potential_energy(&model, &mut d, &qp)
                - potential_energy(&model, &mut d, &qm))
                / (2.0 * h);
            assert!(
                (fd - g[i]).abs() < 1e-5 * (1.0 + g[i].abs()),
                "dV/dq{i} = {fd} vs G = {}",
                g[i]
            );
        }
    }
}

fn energy<const N: usize>(
    m: &Model<N>,
    d: &mut Data<N>,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
) -> f64 {
    kinetic_energy(m, d, q, qd) + potential_energy(m, d, q)
}

fn rk4_free<const N: usize>(
    m: &Model<N>,
    d: &mut Data<N>,
    q: &mut SVector<f64, N>,
    qd: &mut SVector<f64, N>,
    dt: f64,
) {
    let z = SVector::<f64, N>::zeros();
    let mut acc = |q: &SVector<f64, N>, qd: &SVector<f64, N>| *aba(m, d, q, qd, &z);
    let (q0, v0) = (*q, *qd);
    let a1 = acc(&q0, &v0);
    let (q2, v2) = (q0 + v0 * (dt / 2.0), v0 + a1 * (dt / 2.0));
    let a2 = acc(&q2, &v2);
    let (q3, v3) = (q0 + v2 * (dt / 2.0), v0 + a2 * (dt / 2.0));
    let a3 = acc(&q3, &v3);
    let (q4, v4) = (q0 + v3 * dt, v0 + a3 * dt);
    let a4 = acc(&q4, &v4);
    *q = q0 + (v0 + v2 * 2.0 + v3 * 2.0 + v4) * (dt / 6.0);
    *qd = v0 + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (dt / 6.0);
}

#[test]
fn free_motion_conserves_energy() {
    let models = [frictionless(&m16ib())];
    for model in &models {
        let mut d = Data::new(model);
        let mut q = SVector::<f64, 6>::from_column_slice(&[0.3, 0.4, -0.2, 0.5, 0.8, -0.3]);
        let mut qd = SVector::<f64, 6>::from_column_slice(&[0.5, -0.3, 0.4, 1.0, -0.8, 1.5]);
        let e0 = energy(model, &mut d, &q, &qd);
        for _ in 0..2000 {
            rk4_free(model, &mut d, &mut q, &mut qd, 5e-4);
        }
        let e1 = energy(model, &mut d, &q, &qd);
        assert!(
            ((e1 - e0) / e0.abs()).abs() < 1e-7,
            "energy drift {e0} -> {e1}"
        );
    }
    // A random chain with a prismatic joint and gravity along an odd direction.
    let model = frictionless(&random_model::<5>(42));
    let mut d = Data::new(&model);
    let mut rng = Rng(3);
    let mut q: SVector<f64, 5> = rng.svec(1.0);
    let mut qd: SVector<f64, 5> = rng.svec(1.0);
    let e0 = energy(&model, &mut d, &q, &qd);
    for _ in 0..2000 {
        rk4_free(&model, &mut d, &mut q, &mut qd, 2e-4);
    }
    let e1 = energy(&model, &mut d, &q, &qd);
    assert!(
        ((e1 - e0) / (1.0 + e0.abs())).abs() < 1e-6,
        "energy drift {e0} -> {e1}"
    );
}

#[test]
fn planar_2r_matches_closed_form() {
    // Textbook planar 2R with the arm in a vertical plane: gravity along −y of the base.
    let model = planar2()
        .with_gravity(Vector3::new(0.0, -9.81, 0.0))
        .unwrap();
    let model = frictionless(&model);
    let l1 = 0.30;
    let (m1, m2) = (model.link(0).inertia.mass, model.link(1).inertia.mass);
    let (c1, c2) = (model.link(0).inertia.com().x, model.link(1).inertia.com().x);
    let (i1, i2) = (
        model.link(0).inertia.inertia_about_com()[(2, 2)],
        model.link(1).inertia.inertia_about_com()[(2, 2)],
    );
    let (a1, a2) = (model.armature()[0], model.armature()[1]);
    let mut d = Data::new(&model);
    let mut rng = Rng(11);
    for _ in 0..20 {
        let q: SVector<f64, 2> = rng.svec(3.0);
        let qd: SVector<f64, 2> = rng.svec(3.0);
        let (s2, k2) = (q[1].sin(), q[1].cos());
        let alpha = i1 + i2 + m1 * c1 * c1 + m2 * (l1 * l1 + c2 * c2);
        let beta = m2 * l1 * c2;
        let delta = i2 + m2 * c2 * c2;
        let mm = SMatrix::<f64, 2, 2>::new(
            alpha + 2.0 * beta * k2 + a1,
            delta + beta * k2,
            delta + beta * k2,
            delta + a2,
        );
        let cc = SMatrix::<f64, 2, 2>::new(
            -beta * s2 * qd[1],
            -beta * s2 * (qd[0] + qd[1]),
            beta * s2 * qd[0],
            0.0,
        );
        let g = 9.81;
        let gg = SVector::<f64, 2>::new(
            (m1 * c1 + m2 * l1) * g * q[0].cos() + m2 * c2 * g * (q[0] + q[1]).cos(),
            m2 * c2 * g * (q[0] + q[1]).cos(),
        );
        assert!(max_abs(&(crba(&model, &mut d, &q) - mm)) < 1e-12);
        assert!(
            max_abs(&(coriolis_matrix(&model, &mut d, &q, &qd) - cc)) < 1e-12,
            "C differs from the Christoffel form"
        );
        assert!((gravity(&model, &mut d, &q) - gg).amax() < 1e-12);
    }
}

#[test]
fn horizontal_planar_arm_has_no_gravity_torque() {
    let model = planar2();
    let mut d = Data::new(&model);
    let g = *gravity(&model, &mut d, &SVector::<f64, 2>::new(0.4, -1.1));
    assert!(g.amax() < 1e-12);
}

#[test]
fn friction_and_armature_enter_rnea() {
    let model = m16ib();
    let mut d = Data::new(&model);
    let q = SVector::<f64, 6>::zeros();
    let qd = SVector::<f64, 6>::from_element(0.1);
    let qdd = SVector::<f64, 6>::from_element(1.0);
    let with = *rnea(&model, &mut d, &q, &qd, &qdd);
    let rigid = *kvs_core::dynamics::rnea_rigid(&model, &mut d, &q, &qd, &qdd);
    for i in 0..6 {
        let dr = model.joint(i).drive;
        let expect = dr.viscous * 0.1 + dr.coulomb;
        assert!((with[i] - rigid[i] - expect).abs() < 1e-9);
    }
    // Armature: r² J_m on the mass-matrix diagonal, J1: 120² · 2e-4 = 2.88 kg m².
    assert!((model.armature()[0] - 2.88).abs() < 1e-12);
}
