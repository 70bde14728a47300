//! Hostile vision messages over the real transport (iceoryx2 services, wire types, per-source
//! sequence tracking) into the controller node, in one process: a camera on source 1, and an
//! injector on source 2 that sends NaN, a reflection, a scaled (non-orthonormal) rotation, a far
//! position and a message from the future, interleaved with the camera's frames. The camera
//! keeps being fused; every hostile message is rejected by the estimator with its reason; every
//! command is finite and within the limits. (Sequence-number attacks, which the transport's
//! sender numbering prevents here, are tested on the core: `kvs-core/tests/adversarial.rs`.)

use kvs_core::dof::AnyModel;
use kvs_core::Model;
use kvs_ipc::msg::{ControllerStatus, Header, JointState, VisionMeasurement};
use kvs_ipc::process::{controller_node, load_model, ProcessConfig};
use kvs_ipc::{monotonic_ns, node, Names, Ports};

const Q: [f64; 6] = [0.1, 0.3, -0.2, 0.2, -0.9, 0.1];

#[test]
fn hostile_vision_over_the_transport_is_rejected_and_the_camera_still_fused() {
    let prefix = format!("kvs/test-hostile-{}", std::process::id());
    let text = "[robot]\npreset = \"m16ib\"\n[controller.modes]\nauto_engage = true\n";
    let cfg = ProcessConfig::from_toml(text, std::path::Path::new(".")).unwrap();
    let AnyModel::D6(model) = load_model(&cfg.robot).unwrap() else {
        panic!("m16ib has 6 joints")
    };
    let model: Model<6> = model;
    let limits = model.link_torque_limits();
    let mut ctl = controller_node::<6>(&cfg, &model).unwrap();
    let n = node("kvs-test-hostile").unwrap();
    let ports = Ports::new(&n, Names::new(&prefix).unwrap());
    let rx = ports.receiver::<VisionMeasurement>("vision").unwrap();
    let mut camera = ports.sender::<VisionMeasurement>("vision", 1).unwrap();
    let mut injector = ports.sender::<VisionMeasurement>("vision", 2).unwrap();
    let frame = |stamp_ns: u64, position: [f64; 3]| VisionMeasurement {
        header: Header {
            stamp_ns,
            ..Default::default()
        },
        position,
        rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        has_rotation: 1,
        ..Default::default()
    };
    let t0 = monotonic_ns();
    let mut frames = 0u64;
    let mut hostile = 0u64;
    let mut last: Option<ControllerStatus> = None;
    for k in 0..2000u64 {
        let t = t0 + k * 1_000_000;
        let mut js = JointState {
            header: Header {
                seq: k + 1,
                stamp_ns: t,
                ..Default::default()
            },
            n: 6,
            ..Default::default()
        };
        js.q[..6].copy_from_slice(&Q);
        ctl.offer_joint_state(js);
        if k % 33 == 0 && k > 33 {
            camera
                .send(frame(t - 33_000_000, [0.0, 0.02, 0.4]))
                .unwrap();
            frames += 1;
        }
        if k % 33 == 16 && k > 100 {
            hostile += 1;
            let mut v = frame(t - 33_000_000, [0.0, 0.02, 0.4]);
            match (k / 33) % 5 {
                0 => v.position[0] = f64::NAN,
                1 => v.rotation[8] = -1.0, // a reflection
                2 => v.position = [0.0, 0.0, 60.0],
                3 => v.header.stamp_ns = t + 1_000_000_000, // from the future
                _ => v.rotation[0] = 1.5,                   // not orthonormal
            }
            injector.send(v).unwrap();
        }
        while let Some(v) = rx.try_recv().unwrap() {
            ctl.offer_vision(v);
        }
        let (cmd, status) = ctl.tick(t).unwrap();
        for j in 0..6 {
            assert!(cmd.tau[j].is_finite() && cmd.tau[j].abs() <= limits[j] * (1.0 + 1e-12));
        }
        last = Some(status);
    }
    let s = last.unwrap();
    assert_eq!(s.vision_fused, frames, "every camera frame fused: {s:?}");
    let rejected: u64 = s.vision_rejected.iter().sum();
    assert_eq!(
        rejected, hostile,
        "every hostile message rejected: {:?}",
        s.vision_rejected
    );
    // Non-finite, future, bad rotation (reflection and scaled), out of range.
    assert!(s.vision_rejected[0] > 0 && s.vision_rejected[1] > 0);
    assert!(s.vision_rejected[6] > 0 && s.vision_rejected[7] > 0);
}
