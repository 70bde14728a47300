//! The swinging-workpiece task closed-loop on the UR10 (offset wrist) and the Panda (7 joints)
//! with the pose law for any arm (`kvs-sim sweep --robots ur10,panda --laws jacobian` runs the
//! whole suite; CI runs the nominal case on a few seeds): every run passes the suite's criteria,
//! no joint crosses a limit, and the Panda's null-space task keeps every joint at least 5 % of
//! its range from its limits.

use kvs_sim::suite::{run_robot, Case, Law, Robot, Vision};

#[test]
fn ur10_and_panda_track_the_swinging_workpiece_with_the_pose_law() {
    for robot in [Robot::Ur10, Robot::Panda] {
        for seed in [11, 12, 13] {
            let r = run_robot(
                robot,
                Case::Nominal,
                Law::Jacobian,
                seed,
                None,
                None,
                Vision::Simulated,
            )
            .unwrap();
            assert!(
                r.ok,
                "{} seed {seed}: failed {:?} (RMS {:.2} mm, t→5 mm {:.2} s)",
                robot.name(),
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
fn the_spherical_wrist_laws_are_refused_on_the_other_arms_with_a_reason() {
    for robot in [Robot::Ur10, Robot::Panda] {
        for law in [Law::Tailored, Law::Optimal] {
            let e = robot.config(law).unwrap_err().to_string();
            assert!(e.contains("spherical wrist"), "{e}");
        }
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
