//! Jacobians against finite differences, wrist partition, inverse kinematics, reduced model.

mod common;

use common::{random_model, Rng};
use kvs_core::dynamics::rnea;
use kvs_core::kinematics::{forward_kinematics, frame_pose, jacobian, jacobian_dot_times_qdot};
use kvs_core::nalgebra::{Matrix3, Rotation3, SVector, Vector3, Vector6};
use kvs_core::presets::m16ib;
use kvs_core::reduced::{compare_simplified, freeze_tail, FreezePolicy};
use kvs_core::spatial::axis_angle;
use kvs_core::wrist::{ArmBranch, ArmWrist, Elbow, IkError, Shoulder};
use kvs_core::{Data, FrameId, Model};

/// Rotation vector of a small rotation from its skew part (accurate for tiny angles), and of a
/// large one through nalgebra.
fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * 0.5;
    if v.norm() < 1e-3 {
        v
    } else {
        Rotation3::from_matrix_unchecked(*r).scaled_axis()
    }
}

fn check_jacobian<const N: usize>(model: &Model<N>, frame: FrameId, seed: u64) {
    let mut rng = Rng(seed);
    let mut d = Data::new(model);
    for _ in 0..20 {
        let q: SVector<f64, N> = rng.svec(2.5);
        forward_kinematics(model, &mut d, &q);
        let j = jacobian(model, &d, frame);
        let h = 1e-7;
        for k in 0..N {
            let mut qp = q;
            qp[k] += h;
            forward_kinematics(model, &mut d, &qp);
            let xp = frame_pose(model, &d, frame);
            let mut qm = q;
            qm[k] -= h;
            forward_kinematics(model, &mut d, &qm);
            let xm = frame_pose(model, &d, frame);
            let lin = (xp.trans - xm.trans) / (2.0 * h);
            let ang = log_so3(&(xp.rot * xm.rot.transpose())) / (2.0 * h);
            let col = j.column(k);
            for r in 0..3 {
                assert!(
                    (col[r] - lin[r]).abs() < 1e-6,
                    "linear J[{r},{k}] {} vs fd {}",
                    col[r],
                    lin[r]
                );
                assert!(
                    (col[3 + r] - ang[r]).abs() < 1e-6,
                    "angular J[{r},{k}] {} vs fd {}",
                    col[3 + r],
                    ang[r]
                );
            }
        }
        // J̇ q̇ by central differences of J(q(t)) q̇ along q(t) = q + t q̇.
        let qd: SVector<f64, N> = rng.svec(1.5);
        let h = 1e-6;
        forward_kinematics(model, &mut d, &(q + qd * h));
        let vp = jacobian(model, &d, frame) * qd;
        forward_kinematics(model, &mut d, &(q - qd * h));
        let vm = jacobian(model, &d, frame) * qd;
        let fd: Vector6<f64> = (vp - vm) / (2.0 * h);
        let jdqd = jacobian_dot_times_qdot(model, &mut d, &q, &qd, frame);
        assert!(
            (fd - jdqd).amax() < 1e-5 * (1.0 + fd.amax()),
            "Jdot qdot {jdqd:?} vs fd {fd:?}"
        );
    }
}

#[test]
fn jacobians_match_finite_differences() {
    let m = m16ib();
    check_jacobian(&m, FrameId::Tool, 1);
    check_jacobian(&m, FrameId::Link(2), 2);
    let r = random_model::<7>(9);
    check_jacobian(&r, FrameId::Tool, 3);
    check_jacobian(&r, FrameId::Link(3), 4);
}

#[test]
fn m16ib_zero_pose_geometry() {
    let m = m16ib();
    let aw = ArmWrist::new(&m).unwrap();
    let w = aw.wrist_point(&m, &[0.0; 3]);
    assert!(
        (w - Vector3::new(0.890, 0.0, 1.395)).norm() < 1e-12,
        "wrist point {w:?}"
    );
    let mut d = Data::new(&m);
    forward_kinematics(&m, &mut d, &SVector::zeros());
    let flange = frame_pose(&m, &d, FrameId::Tool);
    assert!((flange.trans - Vector3::new(0.990, 0.0, 1.395)).norm() < 1e-12);
    // Tool z along +x at the zero pose.
    assert!((flange.rot.column(2) - Vector3::x()).norm() < 1e-12);
}

#[test]
fn wrist_point_is_independent_of_the_wrist_and_jacobian_matches_full() {
    let m = m16ib();
    let aw = ArmWrist::new(&m).unwrap();
    let mut d = Data::new(&m);
    let mut rng = Rng(5);
    for _ in 0..50 {
        let q: SVector<f64, 6> = rng.svec(2.0);
        let q3 = [q[0], q[1], q[2]];
        let w = aw.wrist_point(&m, &q3);
        forward_kinematics(&m, &mut d, &q);
        // The tool origin is 0.1 m from W along the J6 axis, whatever J4..J6 do.
        let tool = frame_pose(&m, &d, FrameId::Tool);
        assert!(((tool.trans - w).norm() - 0.100).abs() < 1e-12);
        assert!(((tool.trans - w).normalize() - tool.rot.column(2)).norm() < 1e-9);
        // 3×3 wrist Jacobian vs finite differences.
        let jw = aw.wrist_jacobian(&m, &q3);
        for k in 0..3 {
            let h = 1e-7;
            let mut a = q3;
            let mut b = q3;
            a[k] += h;
            b[k] -= h;
            let fd = (aw.wrist_point(&m, &a) - aw.wrist_point(&m, &b)) / (2.0 * h);
            assert!((jw.column(k) - fd).amax() < 1e-6);
        }
    }
}

#[test]
fn wrist_point_ik_round_trips_on_every_branch() {
    let m = m16ib();
    let aw = ArmWrist::new(&m).unwrap();
    assert!(aw.has_closed_form_ik());
    let mut rng = Rng(17);
    let mut hits = 0;
    for _ in 0..400 {
        let q = [
            rng.uniform(-2.9, 2.9),
            rng.uniform(-1.7, 2.7),
            rng.uniform(-2.9, 3.2),
        ];
        let p = aw.wrist_point(&m, &q);
        // Some branch must reproduce q exactly.
        let mut found = false;
        for shoulder in [Shoulder::Front, Shoulder::Back] {
            for elbow in [Elbow::Up, Elbow::Down] {
                if let Ok(s) = aw.inverse_position(&m, &p, ArmBranch { shoulder, elbow }) {
                    let back = aw.wrist_point(&m, &s);
                    assert!((back - p).norm() < 1e-9, "IK solution misses the point");
                    if (0..3).all(|k| (s[k] - q[k]).abs() < 1e-7) {
                        found = true;
                    }
                }
            }
        }
        assert!(found, "no branch reproduces {q:?}");
        let near = aw.inverse_position_nearest(&m, &p, &q).unwrap();
        assert!((0..3).all(|k| (near[k] - q[k]).abs() < 1e-7));
        hits += 1;
    }
    assert_eq!(hits, 400);
}

#[test]
fn wrist_point_ik_reports_unreachable_and_bad_input() {
    let m = m16ib();
    let aw = ArmWrist::new(&m).unwrap();
    let far = Vector3::new(3.0, 0.0, 1.0);
    match aw.inverse_position(&m, &far, ArmBranch::FRONT_UP) {
        Err(IkError::Unreachable { margin }) => assert!(margin > 0.5),
        other => panic!("expected Unreachable, got {other:?}"),
    }
    assert_eq!(
        aw.inverse_position(&m, &Vector3::new(f64::NAN, 0.0, 1.0), ArmBranch::FRONT_UP),
        Err(IkError::NonFinite)
    );
    // Front-up at the zero pose gives the zero pose.
    let q = aw
        .inverse_position(&m, &Vector3::new(0.890, 0.0, 1.395), ArmBranch::FRONT_UP)
        .unwrap();
    assert!(q.iter().all(|x| x.abs() < 1e-9), "{q:?}");
}

#[test]
fn spherical_wrist_solution_round_trips_and_is_continuous() {
    let m = m16ib();
    let aw = ArmWrist::new(&m).unwrap();
    let mut rng = Rng(23);
    let mut d = Data::new(&m);
    for _ in 0..300 {
        let q: SVector<f64, 6> = SVector::from_column_slice(&[
            rng.uniform(-2.0, 2.0),
            rng.uniform(-1.0, 2.0),
            rng.uniform(-1.0, 2.0),
            rng.uniform(-3.0, 3.0),
            rng.uniform(-2.3, 2.3),
            rng.uniform(-4.0, 4.0),
        ]);
        if q[4].abs() < 0.05 {
            continue;
        }
        forward_kinematics(&m, &mut d, &q);
        let q2 = frame_pose(&m, &d, FrameId::Tool).rot;
        let q1 = aw.arm_rotation(&m, &[q[0], q[1], q[2]]);
        // Seeded near the truth, the solver returns the truth.
        let cur = [q[3] + 0.1, q[4] - 0.1, q[5] + 0.1];
        let s = aw.wrist_angles(&q1, &q2, &cur);
        assert!(!s.singular && s.within_limits);
        assert!(s.residual < 1e-9, "residual {}", s.residual);
        for k in 0..3 {
            assert!(
                (s.q[k] - q[3 + k]).abs() < 1e-8,
                "wrist {k}: {} vs {}",
                s.q[k],
                q[3 + k]
            );
        }
        // The forward map agrees with the full kinematics.
        assert!((aw.tool_rotation(&q1, &s.q) - q2).amax() < 1e-9);
        // Seeded near the flipped branch, it returns the flipped branch: same rotation.
        let flip = [
            q[3] + std::f64::consts::PI,
            -q[4],
            q[5] + std::f64::consts::PI,
        ];
        let s2 = aw.wrist_angles(&q1, &q2, &flip);
        assert!((aw.tool_rotation(&q1, &s2.q) - q2).amax() < 1e-9);
        let dist = |a: &[f64; 3]| (0..3).map(|k| (a[k] - flip[k]).powi(2)).sum::<f64>();
        assert!(
            dist(&s2.q) <= dist(&[q[3], q[4], q[5]]) + 1e-9,
            "not the branch nearest the seed"
        );
    }
}

#[test]
fn spherical_wrist_singularity_holds_j4_and_keeps_the_rotation() {
    let m = m16ib();
    let aw = ArmWrist::new(&m).unwrap();
    let q1 = aw.arm_rotation(&m, &[0.2, 0.3, 0.1]);
    // J5 = 0: only q4 + q6 is defined.
    let q2 = aw.tool_rotation(&q1, &[0.4, 0.0, 0.3]);
    let s = aw.wrist_angles(&q1, &q2, &[1.0, 0.0, 0.0]);
    assert!(s.singular);
    assert!((s.q[0] - 1.0).abs() < 1e-12, "J4 held at its current value");
    assert!(
        (s.q[0] + s.q[2] - 0.7).abs() < 1e-9,
        "J4 + J6 carries the rotation"
    );
    assert!(s.residual < 1e-9);
    // Sweeping J5 through zero gives a continuous path of wrist angles.
    let mut cur = [0.4, -0.05, 0.3];
    let mut prev = cur;
    for k in 0..=100 {
        let q5 = -0.05 + 0.1 * k as f64 / 100.0;
        let target = aw.tool_rotation(&q1, &[0.4, q5, 0.3]);
        let s = aw.wrist_angles(&q1, &target, &cur);
        assert!(s.residual < 1e-3, "residual {} at q5 = {q5}", s.residual);
        for j in 0..3 {
            assert!(
                (s.q[j] - prev[j]).abs() < 0.05,
                "jump in J{} at q5 = {q5}: {:?} -> {:?}",
                j + 4,
                prev,
                s.q
            );
        }
        prev = s.q;
        cur = s.q;
    }
}

#[test]
fn frozen_tail_model_matches_full_model_when_the_wrist_is_still() {
    let full = m16ib();
    let mut rng = Rng(31);
    let mut df = Data::new(&full);
    for _ in 0..20 {
        let q: SVector<f64, 6> = rng.svec(2.0);
        let tail = [q[3], q[4], q[5]];
        let red: Model<3> = freeze_tail(&full, &tail).unwrap();
        let mut dr = Data::new(&red);
        let qd3: SVector<f64, 3> = rng.svec(1.0);
        let qdd3: SVector<f64, 3> = rng.svec(3.0);
        let qd = SVector::<f64, 6>::from_column_slice(&[qd3[0], qd3[1], qd3[2], 0.0, 0.0, 0.0]);
        let qdd = SVector::<f64, 6>::from_column_slice(&[qdd3[0], qdd3[1], qdd3[2], 0.0, 0.0, 0.0]);
        let tf = *rnea(&full, &mut df, &q, &qd, &qdd);
        let tr = *rnea(
            &red,
            &mut dr,
            &SVector::from_column_slice(&[q[0], q[1], q[2]]),
            &qd3,
            &qdd3,
        );
        for i in 0..3 {
            assert!((tf[i] - tr[i]).abs() < 1e-9 * (1.0 + tf[i].abs()));
        }
        // The tool frame is carried over.
        forward_kinematics(&full, &mut df, &q);
        kvs_core::kinematics::forward_kinematics(
            &red,
            &mut dr,
            &SVector::from_column_slice(&[q[0], q[1], q[2]]),
        );
        let a = frame_pose(&full, &df, FrameId::Tool);
        let b = frame_pose(&red, &dr, FrameId::Tool);
        assert!((a.trans - b.trans).norm() < 1e-12 && (a.rot - b.rot).amax() < 1e-12);
        assert_eq!(red.frame_id("link_6").map(|_| ()), Some(()));
    }
    assert!(freeze_tail::<6, 3>(&full, &[0.0; 2]).is_err());
    assert!(freeze_tail::<6, 3>(&full, &[f64::NAN, 0.0, 0.0]).is_err());
}

#[test]
fn simplified_model_error_is_small_but_not_zero_with_wrist_motion() {
    let full = m16ib();
    // A smooth trajectory with all joints moving.
    let n = 600;
    let mut traj = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * 1e-3;
        let w = [1.1, 0.9, 1.3, 2.0, 1.7, 2.5];
        let amp = [0.5, 0.3, 0.4, 0.8, 0.6, 1.0];
        let q = SVector::<f64, 6>::from_fn(|i, _| amp[i] * (w[i] * t).sin());
        let qd = SVector::<f64, 6>::from_fn(|i, _| amp[i] * w[i] * (w[i] * t).cos());
        let qdd = SVector::<f64, 6>::from_fn(|i, _| -amp[i] * w[i] * w[i] * (w[i] * t).sin());
        traj.push((q, qd, qdd));
    }
    let stats = compare_simplified::<6, 3, _>(
        &full,
        traj.iter().map(|(a, b, c)| (a, b, c)),
        FreezePolicy::EveryK(33),
    )
    .unwrap();
    assert_eq!(stats.samples, n);
    let rel = stats.relative_rms();
    for i in 0..3 {
        assert!(
            stats.rms_error[i] > 0.0,
            "wrist motion must show up as error"
        );
        assert!(rel[i] < 0.10, "joint {i}: relative RMS error {}", rel[i]);
    }
    let each = compare_simplified::<6, 3, _>(
        &full,
        traj.iter().map(|(a, b, c)| (a, b, c)),
        FreezePolicy::EachSample,
    )
    .unwrap();
    for i in 0..3 {
        assert!(each.rms_error[i] <= stats.rms_error[i] * 1.0001 + 1e-12);
    }
}

#[test]
fn rotation_helper_consistency() {
    let r = axis_angle(&Vector3::z(), 0.3);
    assert!((log_so3(&r) - Vector3::new(0.0, 0.0, 0.3)).norm() < 1e-12);
}

#[test]
fn m16ib_gravity_needs_at_most_60_percent_of_the_motor_limits_in_the_workspace() {
    // The swinging-target workspace in front of the robot, tool pointing forward (+x).
    let m = m16ib();
    let aw = ArmWrist::new(&m).unwrap();
    let limits = m.link_torque_limits();
    let mut d = Data::new(&m);
    let mut worst = [0.0f64; 6];
    let tool_fwd = kvs_core::spatial::rpy_to_matrix([0.0, std::f64::consts::FRAC_PI_2, 0.0]);
    for ix in 0..=4 {
        for iy in 0..=6 {
            for iz in 0..=6 {
                let tool = Vector3::new(
                    0.9 + 0.1 * ix as f64,
                    -0.45 + 0.15 * iy as f64,
                    0.7 + 0.12 * iz as f64,
                );
                let w = tool - Vector3::new(0.1, 0.0, 0.0);
                let q3 = aw.inverse_position(&m, &w, ArmBranch::FRONT_UP).unwrap();
                let q1 = aw.arm_rotation(&m, &q3);
                let s = aw.wrist_angles(&q1, &tool_fwd, &[0.0; 3]);
                let q = SVector::<f64, 6>::from_column_slice(&[
                    q3[0], q3[1], q3[2], s.q[0], s.q[1], s.q[2],
                ]);
                let g = *kvs_core::dynamics::gravity(&m, &mut d, &q);
                for i in 0..6 {
                    worst[i] = worst[i].max(g[i].abs() / limits[i]);
                }
            }
        }
    }
    println!("gravity share of the joint torque limits, worst over the workspace: {worst:.3?}");
    for i in 0..6 {
        assert!(
            worst[i] <= 0.60,
            "joint {}: gravity needs {:.0} % of the limit",
            i + 1,
            100.0 * worst[i]
        );
    }
    // And the limits are not trivially loose: J2 or J3 needs a real share at the far reach.
    assert!(worst[1].max(worst[2]) > 0.25, "{worst:?}");
}
