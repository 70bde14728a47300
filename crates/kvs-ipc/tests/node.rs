//! The controller process's logic without processes: `ControllerNode` fed messages directly.

use kvs_core::dof::AnyModel;
use kvs_core::dynamics::gravity;
use kvs_core::nalgebra::SVector;
use kvs_core::{Data, Model};
use kvs_ipc::msg::{mode_code, Header, JointState, Mode, VisionMeasurement, MAX_JOINTS};
use kvs_ipc::process::{controller_node, load_model, ProcessConfig};

const PERIOD_NS: u64 = 1_000_000;

fn config() -> ProcessConfig {
    let text = "[robot]\npreset = \"m16ib\"\n[controller.modes]\njoint_timeout = 0.005\n";
    ProcessConfig::from_toml(text, std::path::Path::new(".")).unwrap()
}

fn m16ib(cfg: &ProcessConfig) -> Model<6> {
    match load_model(&cfg.robot).unwrap() {
        AnyModel::D6(m) => m,
        other => panic!("m16ib has 6 joints, loaded {}", other.dof()),
    }
}

fn joint_state(seq: u64, stamp_ns: u64, q: &[f64; 6]) -> JointState {
    let mut js = JointState {
        header: Header {
            seq,
            stamp_ns,
            ..Default::default()
        },
        n: 6,
        ..Default::default()
    };
    js.q[..6].copy_from_slice(q);
    js
}

const Q: [f64; 6] = [0.1, 0.3, -0.2, 0.2, -0.9, 0.1];

#[test]
fn each_joint_state_gets_one_command_answering_it() {
    let cfg = config();
    let model = m16ib(&cfg);
    let mut node = controller_node::<6>(&cfg, &model).unwrap();
    assert!(node.tick(0).is_none(), "no joint state yet: no command");
    for k in 1..=50u64 {
        let t = 1_000_000_000 + k * PERIOD_NS;
        assert!(node.offer_joint_state(joint_state(k, t, &Q)));
        let (cmd, status) = node.tick(t).unwrap();
        assert_eq!(cmd.answers, k);
        assert_eq!(cmd.n, 6);
        assert!(cmd.tau[..6].iter().all(|x| x.is_finite()));
        assert_eq!(status.ticks, k);
        assert_ne!(cmd.mode, mode_code(Mode::SafeStop));
    }
    // A replayed (old) joint state is not taken; a newer one supersedes an unticked one.
    assert!(!node.offer_joint_state(joint_state(3, 0, &Q)));
    let t = 1_000_000_000 + 52 * PERIOD_NS;
    assert!(node.offer_joint_state(joint_state(51, t - PERIOD_NS, &Q)));
    assert!(node.offer_joint_state(joint_state(52, t, &Q)));
    assert_eq!(node.joint_superseded, 1);
    let (cmd, status) = node.tick(t).unwrap();
    assert_eq!(cmd.answers, 52);
    assert_eq!(status.joint_reordered, 1);
}

#[test]
fn a_missed_deadline_ticks_on_the_old_state_and_safe_stops() {
    let cfg = config();
    let model = m16ib(&cfg);
    let mut node = controller_node::<6>(&cfg, &model).unwrap();
    let t0 = 2_000_000_000;
    node.offer_joint_state(joint_state(1, t0, &Q));
    node.tick(t0).unwrap();
    // The driver goes quiet: the guard ticks with the old state, 10 ms later it is stale.
    let (cmd, status) = node.tick(t0 + 10 * PERIOD_NS).unwrap();
    assert_eq!(cmd.answers, 0, "a deadline tick answers no joint state");
    assert_eq!(status.deadline_ticks, 1);
    assert_eq!(cmd.mode, mode_code(Mode::SafeStop));
    let mut data = Data::new(&model);
    let g = *gravity(&model, &mut data, &SVector::from_column_slice(&Q));
    let limits = model.link_torque_limits();
    let frac = cfg.controller.safe_torque_fraction();
    for j in 0..6 {
        let want = g[j].clamp(-frac * limits[j], frac * limits[j]);
        assert!(
            (cmd.tau[j] - want).abs() < 1e-9,
            "joint {j}: {} vs {want}",
            cmd.tau[j]
        );
    }
}

#[test]
fn the_final_command_is_the_core_safe_stop() {
    let cfg = config();
    let model = m16ib(&cfg);
    let mut node = controller_node::<6>(&cfg, &model).unwrap();
    assert!(
        node.final_command(0).is_none(),
        "nothing to hold before a joint state"
    );
    let t0 = 3_000_000_000;
    for k in 1..=20u64 {
        node.offer_joint_state(joint_state(k, t0 + k * PERIOD_NS, &Q));
        node.tick(t0 + k * PERIOD_NS).unwrap();
    }
    let (cmd, status) = node.final_command(t0 + 21 * PERIOD_NS).unwrap();
    assert_eq!(cmd.mode, mode_code(Mode::SafeStop));
    assert_eq!(status.final_status, 1);
    assert_eq!(
        status.header.stamp_ns,
        t0 + 21 * PERIOD_NS,
        "the final status has its stamp"
    );
    assert_eq!(status.ticks, 20, "and the counters");
    assert_eq!(status.mode, mode_code(Mode::SafeStop));
    assert_eq!(node.controller().mode(), kvs_core::Mode::SafeStop);
    let mut data = Data::new(&model);
    let g = *gravity(&model, &mut data, &SVector::from_column_slice(&Q));
    let limits = model.link_torque_limits();
    let frac = cfg.controller.safe_torque_fraction();
    for j in 0..6 {
        assert!(cmd.tau[j].abs() <= frac * limits[j] + 1e-12);
        let want = g[j].clamp(-frac * limits[j], frac * limits[j]);
        assert!((cmd.tau[j] - want).abs() < 1e-9);
        assert_eq!(cmd.qd_d[j], 0.0);
    }
    assert!(cmd.tau[6..MAX_JOINTS].iter().all(|x| *x == 0.0));
}

#[test]
fn vision_is_taken_per_source_and_the_newest_per_tick() {
    let cfg = config();
    let model = m16ib(&cfg);
    let mut node = controller_node::<6>(&cfg, &model).unwrap();
    let t0 = 4_000_000_000;
    node.offer_joint_state(joint_state(1, t0, &Q));
    node.tick(t0).unwrap();
    let vision = |source: u32, seq: u64| VisionMeasurement {
        header: Header {
            seq,
            stamp_ns: t0,
            source,
            ..Default::default()
        },
        position: [0.0, 0.0, 0.4],
        ..Default::default()
    };
    node.offer_vision(vision(1, 5));
    node.offer_vision(vision(1, 6));
    node.offer_vision(vision(1, 4)); // older than the last from source 1: dropped
    node.offer_vision(vision(2, 1)); // another source keeps its own sequence and slot
    assert_eq!(
        node.vision_superseded, 1,
        "only source 1's own newer one replaced it"
    );
    let t = t0 + PERIOD_NS;
    node.offer_joint_state(joint_state(2, t, &Q));
    let (_, status) = node.tick(t).unwrap();
    assert_eq!(status.vision_accepted, 3);
    assert_eq!(status.vision_reordered, 1);
    // One per tick: source 2's waits for the next tick.
    let processed =
        |s: &kvs_ipc::msg::ControllerStatus| s.vision_fused + s.vision_rejected.iter().sum::<u64>();
    assert_eq!(processed(&status), 1);
    let t = t0 + 2 * PERIOD_NS;
    node.offer_joint_state(joint_state(3, t, &Q));
    let (_, status) = node.tick(t).unwrap();
    assert_eq!(processed(&status), 2);
}

/// Regression: a flood on a second source (10 per tick) starved the real camera, since only the
/// newest message of any source was used per tick.
#[test]
fn a_flooding_source_cannot_starve_the_camera() {
    let cfg = config();
    let model = m16ib(&cfg);
    let mut node = controller_node::<6>(&cfg, &model).unwrap();
    let t0 = 6_000_000_000;
    let mut flood_seq = 0;
    let mut camera = 0;
    let mut status = None;
    for k in 0..1000u64 {
        let t = t0 + k * PERIOD_NS;
        node.offer_joint_state(joint_state(k + 1, t, &Q));
        if k % 33 == 0 && k > 0 {
            // The camera, on source 1: the target 0.4 m ahead, captured 33 ms ago.
            camera += 1;
            node.offer_vision(VisionMeasurement {
                header: Header {
                    seq: camera,
                    stamp_ns: t - 33 * PERIOD_NS,
                    source: 1,
                    ..Default::default()
                },
                position: [0.0, 0.0, 0.4],
                ..Default::default()
            });
        }
        for _ in 0..10 {
            // The flood, on source 2: out of range, each newer than the last.
            flood_seq += 1;
            node.offer_vision(VisionMeasurement {
                header: Header {
                    seq: flood_seq,
                    stamp_ns: t,
                    source: 2,
                    ..Default::default()
                },
                position: [0.0, 0.0, 50.0],
                ..Default::default()
            });
        }
        status = node.tick(t).map(|(_, s)| s);
    }
    let s = status.unwrap();
    // Every camera frame reached the estimator and was fused (the first one initialises).
    assert_eq!(s.vision_fused, camera, "{s:?}");
    // The flood got the ticks the camera did not need, rejected as out of range.
    assert!(s.vision_rejected[7] >= 900, "{:?}", s.vision_rejected);
}

/// Regression: `log.queue = 1e12` passed validation and aborted the process allocating 616 TB.
#[test]
fn an_unbounded_log_queue_is_a_config_error() {
    let text = "[robot]\npreset = \"m16ib\"\n[log]\nmcap = \"x.mcap\"\nqueue = 1000000000000\n";
    let err = ProcessConfig::from_toml(text, std::path::Path::new(".")).unwrap_err();
    assert!(err.to_string().contains("log.queue"), "{err}");
    let ok = "[robot]\npreset = \"m16ib\"\n[log]\nmcap = \"x.mcap\"\nqueue = 8192\n";
    assert!(ProcessConfig::from_toml(ok, std::path::Path::new(".")).is_ok());
}

/// A (re)started controller waits for an operator unless its file says `auto_engage = true`.
#[test]
fn the_process_starts_disengaged_unless_the_config_says_otherwise() {
    let base = "[robot]\npreset = \"m16ib\"\n";
    let cfg = ProcessConfig::from_toml(base, std::path::Path::new(".")).unwrap();
    assert!(!cfg.controller.modes.auto_engage);
    let on = format!("{base}[controller.modes]\nauto_engage = true\n");
    let cfg = ProcessConfig::from_toml(&on, std::path::Path::new(".")).unwrap();
    assert!(cfg.controller.modes.auto_engage);
}

#[test]
fn operator_commands_engage_disengage_and_clear_a_safe_stop() {
    use kvs_ipc::msg::{Operation, OperatorCommand};
    let cfg = config();
    let model = m16ib(&cfg);
    let mut node = controller_node::<6>(&cfg, &model).unwrap();
    let op = |code: u32, stamp_ns: u64| OperatorCommand {
        header: Header {
            stamp_ns,
            ..Default::default()
        },
        operation: code,
        reserved: 0,
    };
    let t0 = 5_000_000_000;
    node.offer_joint_state(joint_state(1, t0, &Q));
    node.tick(t0).unwrap();
    // A stale joint state latches a safe stop; only an engage clears it.
    node.offer_joint_state(joint_state(2, t0, &Q));
    let (cmd, _) = node.tick(t0 + 20 * PERIOD_NS).unwrap();
    assert_eq!(cmd.mode, mode_code(Mode::SafeStop));
    let t = t0 + 21 * PERIOD_NS;
    node.offer_joint_state(joint_state(3, t, &Q));
    assert_eq!(
        node.tick(t).unwrap().0.mode,
        mode_code(Mode::SafeStop),
        "latched"
    );
    assert_eq!(node.offer_operator(&op(1, 10), t), Some(Operation::Engage));
    let t = t0 + 22 * PERIOD_NS;
    node.offer_joint_state(joint_state(4, t, &Q));
    assert_ne!(node.tick(t).unwrap().0.mode, mode_code(Mode::SafeStop));
    assert_eq!(
        node.offer_operator(&op(2, 11), t),
        Some(Operation::Disengage)
    );
    assert_eq!(node.controller().mode(), kvs_core::Mode::Idle);
    // A replay (not newer than the last applied) and an unknown code are refused and counted.
    assert_eq!(node.offer_operator(&op(1, 11), t), None);
    assert_eq!(node.offer_operator(&op(99, 12), t), None);
    assert_eq!(node.operator_commands, [2, 2]);
    assert_eq!(node.offer_operator(&op(3, 13), t), Some(Operation::Reset));
    // An engage stamped far in the future (forged, or a broken clock) neither acts nor locks
    // out the commands after it; a disengage acts whatever its stamp.
    assert_eq!(node.offer_operator(&op(1, u64::MAX - 1), t), None);
    assert_eq!(node.offer_operator(&op(1, 14), t), Some(Operation::Engage));
    assert_eq!(
        node.offer_operator(&op(2, u64::MAX), t),
        Some(Operation::Disengage)
    );
    assert_eq!(node.controller().mode(), kvs_core::Mode::Idle);
    assert_eq!(
        node.offer_operator(&op(2, 3), t),
        Some(Operation::Disengage),
        "a replayed stop still stops"
    );
    assert_eq!(
        node.offer_operator(&op(1, 15), t),
        Some(Operation::Engage),
        "and engage works after it"
    );
}

/// `--check` checks what a start would: the URDF loads, the log's directory is writable.
#[test]
fn check_fails_where_a_start_would() {
    let dir = std::env::temp_dir().join(format!("kvs-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ok = format!(
        "[robot]\npreset = \"m16ib\"\n[log]\nmcap = \"{}\"\n",
        dir.join("sub/log.mcap").display()
    );
    let cfg = ProcessConfig::from_toml(&ok, &dir).unwrap();
    kvs_ipc::process::check(&cfg).unwrap();
    assert!(
        dir.join("sub").is_dir(),
        "the log directory is made, as at start"
    );
    // A URDF that is not one.
    std::fs::write(dir.join("bad.urdf"), "<robot name=\"x\"><link name=\"a\"/>").unwrap();
    let bad = ProcessConfig::from_toml("[robot]\nurdf = \"bad.urdf\"\n", &dir).unwrap();
    let e = kvs_ipc::process::check(&bad).unwrap_err();
    assert!(e.to_string().contains("robot.urdf"), "{e}");
    // A log path that cannot be written.
    let nowhere = "[robot]\npreset = \"m16ib\"\n[log]\nmcap = \"/proc/kvs-no-such-dir/log.mcap\"\n";
    let cfg = ProcessConfig::from_toml(nowhere, &dir).unwrap();
    let e = kvs_ipc::process::check(&cfg).unwrap_err();
    assert!(e.to_string().contains("log.mcap"), "{e}");
}

/// `[realtime]` parses, and a value no OS grants is refused before anything is asked.
#[test]
fn the_realtime_section_is_checked_with_the_config() {
    let base = "[robot]\npreset = \"m16ib\"\n";
    let ok = format!(
        "{base}[realtime]\npriority = 80\nlock_memory = true\nprefault_stack_kib = 512\n\
         on_refusal = \"degrade\"\nbudget = 0.001\n"
    );
    let cfg = ProcessConfig::from_toml(&ok, std::path::Path::new(".")).unwrap();
    assert_eq!(cfg.realtime.priority, Some(80));
    assert_eq!(
        cfg.realtime.on_refusal,
        kvs_ipc::realtime::OnRefusal::Degrade
    );
    for bad in [
        "priority = 0",
        "priority = 120",
        "budget = -1.0",
        "prefault_stack_kib = 100000",
        "on_refusal = \"maybe\"",
        "sched = \"fifo\"",
    ] {
        let text = format!("{base}[realtime]\n{bad}\n");
        let err = ProcessConfig::from_toml(&text, std::path::Path::new(".")).unwrap_err();
        assert!(
            err.to_string().contains("realtime") || err.to_string().contains("unknown"),
            "{bad}: {err}"
        );
    }
}
