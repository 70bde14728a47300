//! The swinging-workpiece task closed-loop on the UR10 (offset wrist) and the Panda (7 joints)
//! with the pose law for any arm and with the optimal law planning every joint
//! (`kvs-sim sweep --robots ur10,panda --laws jacobian,optimal` runs the whole suite; CI runs
//! the nominal case on a few seeds): every run passes the suite's criteria, no joint crosses a
//! limit, and the Panda's null-space task keeps every joint at least 5 % of its range from its
//! limits.

use kvs_sim::suite::{run_robot, Case, Law, Robot, Vision};

/// One judged run with the arm's preset and the simulated camera.
fn run(robot: Robot, case: Case, law: Law, seed: u64) -> kvs_sim::suite::RunRecord {
    run_robot(robot, case, law, seed, None, None, Vision::Simulated).unwrap()
}

#[test]
fn ur10_and_panda_track_the_swinging_workpiece_with_the_pose_law() {
    track_with(Law::Jacobian);
}

#[cfg(feature = "qp")]
#[test]
fn ur10_and_panda_track_the_swinging_workpiece_with_the_optimal_law() {
    track_with(Law::Optimal);
}

/// Behind a 20° half-angle lens the Panda's approach starts with the workpiece 16° off the
/// camera's axis: the look-at task turns the tool about the camera, so the turn points it
/// without moving it, and the workpiece is back in view within the first half second (with the
/// turn about the tool point, 16/24 passed on seeds 3001–3024, the view lost for 1.1 s).
#[test]
fn the_panda_keeps_the_workpiece_in_view_behind_a_narrow_lens() {
    let mut laws = vec![Law::Jacobian];
    #[cfg(feature = "qp")]
    laws.push(Law::Optimal);
    for law in laws {
        for seed in [11, 12, 13, 14] {
            let r = run(Robot::Panda, Case::NarrowLens, law, seed);
            assert!(
                r.ok && r.out_of_view_engaged < 0.75,
                "{} seed {seed}: failed {:?}, out of view {:.2} s after engagement",
                law.name(),
                r.failed,
                r.out_of_view_engaged
            );
        }
    }
}

fn track_with(law: Law) {
    for robot in [Robot::Ur10, Robot::Panda] {
        for seed in [11, 12, 13] {
            let r = run(robot, Case::Nominal, law, seed);
            assert!(
                r.ok,
                "{} {} seed {seed}: failed {:?} (RMS {:.2} mm, t→5 mm {:.2} s)",
                robot.name(),
                law.name(),
                r.failed,
                r.rms_mm,
                r.time_to_5mm
            );
            assert!(
                r.rms_mm < 2.0,
                "{} seed {seed}: RMS {:.2} mm",
                robot.name(),
                r.rms_mm
            );
            let floor = if robot == Robot::Panda { 0.05 } else { 0.0 };
            assert!(
                r.limit_margin > floor,
                "{} seed {seed}: a joint came within {:.3} of its range to a limit",
                robot.name(),
                r.limit_margin
            );
        }
    }
}

#[test]
fn the_tailored_law_is_refused_on_the_other_arms_with_a_reason() {
    for robot in [Robot::Ur10, Robot::Panda] {
        let e = robot.config(Law::Tailored).unwrap_err().to_string();
        assert!(e.contains("spherical wrist"), "{e}");
        assert!(robot.has_case(Case::Flex8Hz) && !robot.has_case(Case::Random));
        let e = run_robot(
            robot,
            Case::Random,
            Law::Jacobian,
            1,
            None,
            None,
            Vision::Simulated,
        )
        .unwrap_err();
        assert!(e.to_string().contains("M-16iB only"), "{e}");
    }
}

/// A case's start out of the arm's reach moves toward the grasp until the arm reaches it: the
/// Panda's 0.6 m (`offset_0p6m`) and 0.9 m + 0.2 m aside (`far_start`) starts build, at rest,
/// inside the joint limits and closer to the grasp than asked.
#[test]
fn an_unreachable_start_moves_toward_the_grasp() {
    use kvs_sim::kvs_core::kinematics::{forward_kinematics, frame_pose};
    use kvs_sim::kvs_core::nalgebra::SVector;
    use kvs_sim::kvs_core::{Data, FrameId};
    let arm = kvs_sim::arms::panda().unwrap();
    for case in [Case::Offset0p6m, Case::FarStart] {
        let sc = kvs_sim::suite::arm_scenario(&arm, case, 1).unwrap();
        assert!(sc.model.within_position_limits(&sc.q0), "{}", case.name());
        let mut d = Data::new(&sc.model);
        forward_kinematics(&sc.model, &mut d, &SVector::from_column_slice(&sc.q0));
        let tool = frame_pose(&sc.model, &d, FrameId::Tool);
        let g0 = sc.target.clone().state(0.0).pose;
        let back = (g0.trans - tool.trans).dot(&g0.rot.column(2));
        assert!(
            back > 0.2 && back < case.start().0,
            "{}: {back} m",
            case.name()
        );
    }
}
