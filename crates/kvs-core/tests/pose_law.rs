//! The pose law for any arm on the UR10 (offset wrist) and the Panda (7 joints): its command
//! gives the tool exactly the commanded twist (against the tool Jacobian, itself checked
//! against Pinocchio), the null-space task never moves the tool, the damped inverse stays
//! bounded at a singularity, and the law brings a kinematic arm onto a moving target with the
//! Panda's joints away from their limits. `Law::auto` picks the tailored law only for a
//! spherical wrist.

use kvs_core::controller::Law;
use kvs_core::imaging::damped_pinv_null;
use kvs_core::kinematics::{forward_kinematics, frame_pose, jacobian};
use kvs_core::kvs::{
    null_space_task, pose_law, pose_law_about, tool_twist, KvsGains, PoseConfig, TargetMotion,
};
use kvs_core::nalgebra::{SMatrix, SVector, Vector3};
use kvs_core::spatial::{pose_error, rpy_to_matrix};
use kvs_core::{presets, Data, FrameId, Model, Transform};

/// A small deterministic generator (xorshift) for joint samples.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

fn inside<const N: usize>(model: &Model<N>, rng: &mut Rng, shrink: f64) -> SVector<f64, N> {
    SVector::from_fn(|i, _| {
        let l = model.joint(i).limits;
        let (lo, hi) = (l.lower.max(-3.0), l.upper.min(3.0));
        let pad = shrink * (hi - lo);
        rng.uniform(lo + pad, hi - pad)
    })
}

fn still(pose: Transform) -> TargetMotion {
    TargetMotion {
        pose,
        velocity: Vector3::zeros(),
        angular_velocity: Vector3::zeros(),
        acceleration: Vector3::zeros(),
    }
}

/// A target a few cm and degrees from the tool at `q`, moving.
fn near_target<const N: usize>(model: &Model<N>, q: &SVector<f64, N>) -> TargetMotion {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, q);
    let tool = frame_pose(model, &data, FrameId::Tool);
    TargetMotion {
        pose: Transform {
            rot: rpy_to_matrix([0.02, -0.03, 0.05]) * tool.rot,
            trans: tool.trans + Vector3::new(0.01, -0.005, 0.008),
        },
        velocity: Vector3::new(0.1, -0.2, 0.05),
        angular_velocity: Vector3::new(0.3, 0.1, -0.2),
        acceleration: Vector3::zeros(),
    }
}

fn command<const N: usize>(
    model: &Model<N>,
    cfg: &PoseConfig,
    gains: &KvsGains,
    q: &SVector<f64, N>,
    target: &TargetMotion,
) -> (SVector<f64, N>, Data<N>, kvs_core::kvs::LawReport) {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, q);
    let mut qd = SVector::zeros();
    let rep = pose_law(model, &data, cfg, gains, target, q, &mut qd);
    (qd, data, rep)
}

/// The twist the law asks for, from its definition (feedforward at the tool point + gains).
fn demanded<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    gains: &KvsGains,
    t: &TargetMotion,
) -> (Vector3<f64>, Vector3<f64>) {
    let tool = frame_pose(model, data, FrameId::Tool);
    let (ep, er) = pose_error(&tool, &t.pose);
    let i = kvs_core::nalgebra::Matrix3::identity();
    (
        t.velocity
            + t.angular_velocity.cross(&(tool.trans - t.pose.trans))
            + gains.position_term(&i, &ep),
        t.angular_velocity + gains.rotation_term(&i, &er),
    )
}

fn gives_the_demanded_twist<const N: usize>(model: &Model<N>, seed: u64) -> usize {
    let mut rng = Rng(seed);
    let cfg = PoseConfig::default();
    let gains = KvsGains::default();
    let mut checked = 0;
    for _ in 0..200 {
        let q = inside(model, &mut rng, 0.05);
        let t = near_target(model, &q);
        let (qd, data, rep) = command(model, &cfg, &gains, &q, &t);
        if rep.damping.lambda > 0.0 {
            continue; // near a singularity the damped inverse trades accuracy for a bound
        }
        let (v, w) = tool_twist(model, &data, &qd);
        let (v_d, w_d) = demanded(model, &data, &gains, &t);
        assert!(
            (v - v_d).norm() < 1e-9 && (w - w_d).norm() < 1e-9,
            "q {q:?}: twist off by {:.2e} m/s, {:.2e} rad/s",
            (v - v_d).norm(),
            (w - w_d).norm()
        );
        checked += 1;
    }
    checked
}

#[test]
fn the_command_gives_the_tool_the_demanded_twist_on_ur10_and_panda() {
    // Joint samples over the whole ranges; about half of the Panda's lie within ε of a
    // singularity (σ_min < 0.05), where the damped inverse is checked for its bound instead.
    let (ur, panda) = (
        gives_the_demanded_twist(&presets::ur10(), 7),
        gives_the_demanded_twist(&presets::panda(), 11),
    );
    assert!(
        ur > 100 && panda > 60,
        "checked {ur} UR10, {panda} Panda samples"
    );
}

#[test]
fn about_a_pivot_the_turn_leaves_the_pivot_where_the_law_moves_the_tool() {
    // A pivot 0.18 m off the tool (the arms' camera): the point moves at the law's own linear
    // velocity, the tool turns at its angular velocity, and with the pivot at the tool the
    // command is the plain law's.
    let model = presets::panda();
    let (cfg, gains) = (PoseConfig::default(), KvsGains::linear(5.0));
    let mut rng = Rng(23);
    let mut checked = 0;
    for _ in 0..100 {
        let q = inside(&model, &mut rng, 0.05);
        let t = near_target(&model, &q);
        let (plain, data, rep) = command(&model, &cfg, &gains, &q, &t);
        if rep.damping.lambda > 0.0 {
            continue;
        }
        let tool = frame_pose(&model, &data, FrameId::Tool);
        let pivot = tool.trans + tool.rot * Vector3::new(0.10, 0.0, -0.15);
        let mut qd = SVector::zeros();
        pose_law_about(&model, &data, &cfg, &gains, &t, &q, Some(&pivot), &mut qd);
        let (v, w) = tool_twist(&model, &data, &qd);
        let (v_d, w_d) = demanded(&model, &data, &gains, &t);
        let at_pivot = v + w.cross(&(pivot - tool.trans));
        assert!(
            (at_pivot - v_d).norm() < 1e-9 && (w - w_d).norm() < 1e-9,
            "pivot off by {:.2e} m/s, turn by {:.2e} rad/s",
            (at_pivot - v_d).norm(),
            (w - w_d).norm()
        );
        pose_law_about(
            &model,
            &data,
            &cfg,
            &gains,
            &t,
            &q,
            Some(&tool.trans),
            &mut qd,
        );
        assert!((qd - plain).norm() < 1e-12);
        checked += 1;
    }
    assert!(checked > 30, "checked {checked} samples");
}

#[test]
fn the_null_space_task_never_moves_the_tool() {
    let model = presets::panda();
    let cfg = PoseConfig::default();
    let mut rng = Rng(3);
    let mut worst: f64 = 0.0;
    for _ in 0..500 {
        let q = inside(&model, &mut rng, 0.0);
        let mut data = Data::new(&model);
        forward_kinematics(&model, &mut data, &q);
        let j: SMatrix<f64, 6, 7> = jacobian(&model, &data, FrameId::Tool);
        let (_, _, p) = damped_pinv_null(&j, &cfg.damping);
        let q0 = null_space_task(&model, &cfg, &q);
        worst = worst.max((j * (p * q0)).norm() / q0.norm().max(1e-12));
        // The projector is symmetric and idempotent, of rank N − 6 at full rank.
        assert!((p * p - p).norm() < 1e-10 && (p - p.transpose()).norm() < 1e-12);
        assert!((p.trace() - 1.0).abs() < 1e-9, "trace {}", p.trace());
    }
    assert!(
        worst < 1e-12,
        "null-space task moved the tool: {worst:.2e} per rad/s"
    );
}

#[test]
fn the_damped_inverse_stays_bounded_at_the_ur10_wrist_singularity() {
    let model = presets::ur10();
    let cfg = PoseConfig::default();
    let gains = KvsGains::default();
    // J5 = 0 puts J4 and J6 on parallel axes: rank 5.
    let q = SVector::<f64, 6>::from_column_slice(&[0.3, -1.2, 1.5, -1.9, 0.0, 0.4]);
    let t = near_target(&model, &q);
    let (qd, data, rep) = command(&model, &cfg, &gains, &q, &t);
    assert!(rep.damping.sigma_min < 1e-9 && rep.damping.lambda > 0.0);
    let (v_d, w_d) = demanded(&model, &data, &gains, &t);
    let xd = (v_d.norm_squared() + w_d.norm_squared()).sqrt();
    // ‖J⁺_λ‖ ≤ max(1/σ_k over σ_k ≥ ε, 1/(2λ_max)) ≤ 1/ε here.
    let bound = xd / cfg.damping.epsilon.min(2.0 * cfg.damping.lambda_max);
    assert!(qd.norm() <= bound, "|qd| {} > {}", qd.norm(), bound);
    assert!(qd.iter().all(|x| x.is_finite()));
}

/// Integrates a kinematic arm (`q̇ = q̇_d`, 1 ms) under the law toward a target moving on a
/// circle; returns the final position and rotation error and the smallest distance of any
/// joint to its limits as a fraction of its range.
fn track<const N: usize>(model: &Model<N>, q0: SVector<f64, N>, seconds: f64) -> (f64, f64, f64) {
    let cfg = PoseConfig::default();
    let gains = KvsGains::default();
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &q0);
    let start = frame_pose(model, &data, FrameId::Tool);
    let centre = start.trans + Vector3::new(0.05, 0.0, -0.05);
    let (r, w) = (0.12, 2.0 * core::f64::consts::PI * 0.5);
    let target_at = |t: f64| TargetMotion {
        pose: Transform {
            rot: start.rot,
            trans: centre + Vector3::new(0.0, r * (w * t).sin(), r * (1.0 - (w * t).cos())),
        },
        velocity: Vector3::new(0.0, r * w * (w * t).cos(), r * w * (w * t).sin()),
        ..still(start)
    };
    let (mut q, dt) = (q0, 1e-3);
    let mut margin: f64 = 1.0;
    let mut last = (0.0, 0.0);
    for k in 0..(seconds / dt) as usize {
        let t = target_at(k as f64 * dt);
        let (qd, _, rep) = command(model, &cfg, &gains, &q, &t);
        q += qd * dt;
        for i in 0..N {
            let l = model.joint(i).limits;
            let range = l.upper - l.lower;
            let m = ((q[i] - l.lower).min(l.upper - q[i])) / range;
            margin = margin.min(m);
        }
        last = (rep.position_error.norm(), rep.rotation_error.norm());
    }
    (last.0, last.1, margin)
}

#[test]
fn the_law_tracks_a_moving_target_on_both_arms_with_the_panda_joints_off_their_limits() {
    let ur10 = SVector::<f64, 6>::from_column_slice(&[0.2, -1.4, 1.6, -1.8, -1.57, 0.3]);
    let (ep, er, _) = track(&presets::ur10(), ur10, 4.0);
    assert!(ep < 2e-4 && er < 1e-3, "UR10: {ep} m, {er} rad");
    // The Panda from near its "ready" pose with J3, the joint its self-motion mostly turns,
    // 4 % of its range from the upper limit: the null-space task moves it off while the tool
    // tracks.
    let panda =
        SVector::<f64, 7>::from_column_slice(&[0.0, -0.785, 2.66, -2.356, 0.0, 1.571, 0.785]);
    let (ep, er, margin) = track(&presets::panda(), panda, 4.0);
    assert!(ep < 2e-4 && er < 1e-3, "Panda: {ep} m, {er} rad");
    assert!(
        margin > 0.035,
        "a Panda joint came within {margin} of its range to a limit"
    );
}

#[test]
fn law_auto_picks_the_tailored_law_only_for_a_spherical_wrist() {
    assert!(matches!(Law::auto(&presets::m16ib()), Law::Tailored(_)));
    assert!(matches!(Law::auto(&presets::ur10()), Law::Pose(_)));
    assert!(matches!(Law::auto(&presets::panda()), Law::Pose(_)));
    assert!(matches!(Law::auto(&presets::planar2()), Law::Pose(_)));
}
