//! One controller per robot: the command service takes one publisher, and a second is refused
//! with an error naming who is there; once the first is gone, a new one starts.

use kvs_ipc::msg::ControlCommand;
use kvs_ipc::{node, IpcError, Names, Ports};

#[test]
fn a_second_command_publisher_is_refused_and_the_first_can_be_replaced() {
    let prefix = format!("kvs/test-exclusive-{}", std::process::id());
    let a = node("kvs-controller-first").unwrap();
    let pa = Ports::new(&a, Names::new(&prefix).unwrap());
    let first = pa.exclusive_sender::<ControlCommand>("command", 0).unwrap();
    let b = node("kvs-controller-second").unwrap();
    let pb = Ports::new(&b, Names::new(&prefix).unwrap());
    match pb.exclusive_sender::<ControlCommand>("command", 0) {
        Err(IpcError::Busy(m)) => {
            assert!(
                m.contains("command") && m.contains("kvs-controller-first"),
                "{m}"
            );
        }
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("a second controller was let in"),
    }
    drop(first);
    assert!(pb.exclusive_sender::<ControlCommand>("command", 0).is_ok());
}

/// The transport enforces it, not a count taken before creating the publisher: any other
/// process's publisher on the command service (not only a second controller's) is refused,
/// and of two controllers started at the same moment exactly one gets the service.
#[test]
fn the_command_service_refuses_any_second_publisher_even_when_started_together() {
    let prefix = format!("kvs/test-exclusive2-{}", std::process::id());
    let a = node("kvs-controller-a").unwrap();
    let pa = Ports::new(&a, Names::new(&prefix).unwrap());
    let first = pa.sender::<ControlCommand>("command", 0).unwrap();
    let b = node("kvs-intruder").unwrap();
    let pb = Ports::new(&b, Names::new(&prefix).unwrap());
    assert!(
        matches!(
            pb.sender::<ControlCommand>("command", 9),
            Err(IpcError::Busy(_))
        ),
        "a foreign publisher on the command service"
    );
    drop(first);
    // Two at once, from two threads released together.
    let prefix2 = format!("kvs/test-exclusive3-{}", std::process::id());
    let barrier = std::sync::Arc::new(std::sync::Barrier::new(2));
    let (tx, rx) = std::sync::mpsc::channel();
    let handles: Vec<_> = (0..2)
        .map(|i| {
            let (barrier, tx, prefix2) = (barrier.clone(), tx.clone(), prefix2.clone());
            std::thread::spawn(move || {
                let n = node(&format!("kvs-controller-race-{i}")).unwrap();
                let p = Ports::new(&n, Names::new(&prefix2).unwrap());
                barrier.wait();
                let got = p.exclusive_sender::<ControlCommand>("command", 0);
                tx.send(got.is_ok()).unwrap();
                // Hold the publisher until both have tried.
                std::thread::sleep(std::time::Duration::from_millis(300));
                drop(got);
            })
        })
        .collect();
    let wins: usize = (0..2).map(|_| rx.recv().unwrap() as usize).sum();
    for h in handles {
        h.join().unwrap();
    }
    assert_eq!(
        wins, 1,
        "exactly one of two simultaneous controllers gets the service"
    );
}

/// A second writer on a camera's source id, over the real transport: each sample carries its
/// publisher's id, the samples of the writer that was not first are refused and counted while
/// the first is alive, and the first keeps the stream.
#[test]
fn a_second_writer_on_a_cameras_source_id_is_detected() {
    use kvs_ipc::msg::VisionMeasurement;
    use kvs_ipc::SourceTrackers;
    let prefix = format!("kvs/test-spoof-{}", std::process::id());
    let c = node("kvs-controller-spoof").unwrap();
    let pc = Ports::new(&c, Names::new(&prefix).unwrap());
    let rx = pc.receiver::<VisionMeasurement>("vision").unwrap();
    let cam = node("kvs-camera").unwrap();
    let mut camera = Ports::new(&cam, Names::new(&prefix).unwrap())
        .sender::<VisionMeasurement>("vision", 0)
        .unwrap();
    let spy = node("kvs-spoof").unwrap();
    let mut spoof = Ports::new(&spy, Names::new(&prefix).unwrap())
        .sender::<VisionMeasurement>("vision", 0)
        .unwrap();
    let mut tracker = SourceTrackers::default();
    let (mut kept, mut origins) = (Vec::new(), std::collections::BTreeSet::new());
    for k in 0..5 {
        let mut v = VisionMeasurement {
            position: [0.0, 0.0, 0.5],
            ..Default::default()
        };
        camera.send(v).unwrap();
        v.position = [0.03, 0.0, 0.5]; // the spoof's offset
        spoof.send(v).unwrap();
        while let Some((m, writer)) = rx.try_recv_with_origin().unwrap() {
            origins.insert(writer);
            if tracker.accept_from(m.header.source, m.header.seq, k * 33_000_000, Some(writer)) {
                kept.push(m.position[0]);
            }
        }
    }
    assert_eq!(origins.len(), 2, "two publishers, two origins");
    assert_eq!(kept, vec![0.0; 5], "the camera's stream only");
    assert_eq!(tracker.second_writer, 5);
}
